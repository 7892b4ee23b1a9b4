"""`planner-service`: the command line.

Subcommands: ``simulate`` (offline closed-loop engagement), ``convergence`` (Figure 7),
``demo`` (the quick-start demonstration).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from planner_service import report
from swarm_common.scenario import ALGORITHMS, Scenario, load_scenario
from swarm_common.yamlfields import ConfigError

DEFAULT_SCENARIO = Path(__file__).resolve().parent.parent / "config" / "scenario-paper.yaml"
EXIT_USAGE = 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args))
    except ConfigError as exc:
        print(f"planner-service: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (OutputError, report.PlotUnavailable) as exc:
        print(f"planner-service: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("planner-service: interrupted", file=sys.stderr)
        return 130


class OutputError(RuntimeError):
    """An output file that cannot be written."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="planner-service",
        description="RHC + improved firefly planner for a UAV swarm against moving targets.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser(
        "simulate",
        help="fly one offline engagement (no MAVLink) and print its verdict",
        description="Closed-loop engagement of the RHC planner against the bundled world "
        "model; judged by the sim's referee on the flown tracks.",
    )
    _engagement_args(sim)
    sim.set_defaults(handler=_cmd_simulate)

    conv = sub.add_parser(
        "convergence",
        help="best cost against iteration for the t = 0 subproblem (the paper's Figure 7)",
    )
    conv.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO, help="scenario YAML")
    conv.add_argument("--algo", choices=(*ALGORITHMS, "both"), default="both")
    conv.add_argument("--seeds", type=_positive_int, default=20, help="runs per algorithm")
    conv.add_argument("--json", type=Path, help="write the figures as JSON here")
    conv.add_argument("--plot", type=Path, help="draw the curves to this PNG (needs [plot])")
    conv.add_argument("--quiet", action="store_true", help="no progress lines")
    conv.set_defaults(handler=_cmd_convergence)

    demo = sub.add_parser(
        "demo",
        help="the quick-start demonstration: the paper's engagement, offline",
    )
    _engagement_args(demo)
    demo.set_defaults(handler=_cmd_simulate)
    return p


def _engagement_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO, help="scenario YAML")
    p.add_argument("--algo", choices=ALGORITHMS, help="ifa (improved FA) or fa; default: scenario")
    p.add_argument("--seed", type=int, default=1, help="seed of the patrols and the optimiser")
    p.add_argument("--dt", type=_positive_float, help="RHC control horizon Δt in s")
    p.add_argument("--json", type=Path, help="write the summary as JSON here")
    p.add_argument("--plot", type=Path, help="draw the engagement to this PNG (needs [plot])")
    p.add_argument("--quiet", action="store_true", help="no progress line per cycle")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _check_writable(*paths: Path | None) -> None:
    """Fail before a long run, not after it, when an output cannot be written."""
    for path in paths:
        if path is not None and not path.parent.resolve().is_dir():
            raise OutputError(f"{path}: directory {path.parent} does not exist")


def _write_json(path: Path, data: Any) -> None:
    try:
        path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from exc


def _cmd_simulate(args: argparse.Namespace) -> int:
    # The offline runner flies the sim's world model; only these commands load it, never the
    # daemon.
    from planner_service.simulate import run_engagement

    scenario = load_scenario(args.scenario)
    _check_writable(args.json, args.plot)
    if args.plot is not None:
        report.require_matplotlib()
    algo = args.algo or scenario.planner.algorithm
    if not args.quiet:
        print(
            f"engagement {scenario.name}: {len(scenario.own)} v {len(scenario.enemies)}, "
            f"algorithm {algo}, seed {args.seed}, dt {args.dt or scenario.planner.dt_s:g} s",
            flush=True,
        )
    result = run_engagement(
        scenario,
        algorithm=algo,
        seed=args.seed,
        dt_s=args.dt,
        keep_plans=args.plot is not None,
        on_cycle=None if args.quiet else _progress_line,
    )
    summary = result.summary()
    summary.update({"scenario": scenario.name, "algorithm": algo, "seed": args.seed})
    print(report.engagement_text(summary))
    if args.json is not None:
        _write_json(args.json, summary)
    if args.plot is not None:
        report.plot_engagement(scenario, result, args.plot)
        print(f"plot written to {args.plot}")
    return 0 if summary["outcome"] == "success" else 1


def _progress_line(record: Any, strikes: int, uavs: int) -> None:
    cost = "   -   " if record.cost is None else f"{record.cost:7.3f}"
    viol = "  -  " if record.violation is None else f"{record.violation:.3f}"
    print(
        f"t={record.t_s:6.1f}s  planned={record.planned}  cost={cost}  violation={viol}  "
        f"plan={record.plan_ms:6.1f}ms  strikes={strikes}/{uavs}",
        flush=True,
    )


def _cmd_convergence(args: argparse.Namespace) -> int:
    from planner_service.convergence import run_convergence

    scenario: Scenario = load_scenario(args.scenario)
    _check_writable(args.json, args.plot)
    if args.plot is not None:
        report.require_matplotlib()
    algos = list(ALGORITHMS) if args.algo == "both" else [args.algo]
    runs = {}
    for algo in algos:
        params = replace(scenario.planner, algorithm=algo)
        runs[algo] = run_convergence(
            scenario,
            params,
            seeds=args.seeds,
            progress=None if args.quiet else lambda msg: print(msg, file=sys.stderr, flush=True),
        )
    data = {algo: run.summary() for algo, run in runs.items()}
    print(report.convergence_text(data))
    if args.json is not None:
        _write_json(args.json, {algo: run.to_json() for algo, run in runs.items()})
    if args.plot is not None:
        report.plot_convergence(runs, args.plot)
        print(f"plot written to {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
