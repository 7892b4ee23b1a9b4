"""`planner-service`: the command line.

Subcommands: ``run`` (the daemon), ``compile`` (its kernels, ahead of the first start),
``missions`` and ``status`` (ask the daemon, or the vehicles), ``demo`` (the daemon against the
bundled SITL, end to end), ``replay`` (a flight record re-planned offline), ``simulate``
(offline closed-loop engagement), ``convergence`` (Figure 7), ``schema`` (the JSON Schema of a
scenario file or of planner.yaml, for editors).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from planner_service import mission_view, report, status_view
from planner_service.config import DEFAULT_CONTROL_SOCKET, load_config, parse_endpoint
from planner_service.control import ControlError, request
from planner_service.mavlink.mission_client import MissionError
from swarm_common.scenario import ALGORITHMS, Scenario, load_scenario
from swarm_common.yamlfields import ConfigError

DEFAULT_SCENARIO = Path(__file__).resolve().parent.parent / "config" / "scenario-paper.yaml"
DEFAULT_CONTROL = Path(DEFAULT_CONTROL_SOCKET)
EXIT_FAILURE = 1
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
    except (ControlError, MissionError, OSError) as exc:
        print(f"planner-service: {exc}", file=sys.stderr)
        return EXIT_FAILURE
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
    sim.add_argument(
        "--kill",
        action="append",
        default=[],
        metavar="SYSID:T",
        help="shoot this own UAV down at T s (as uav-sim --kill); repeat for several",
    )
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

    run = sub.add_parser(
        "run",
        help="the planner daemon: tracks in, missions out, every Δt",
        description="Ingest own and enemy positions over MAVLink, plan every Δt and upload each "
        "UAV's waypoints. SIGTERM/SIGINT stop it cleanly; under systemd (Type=notify) it sends "
        "READY=1, WATCHDOG=1 and STOPPING=1.",
    )
    run.add_argument(
        "--config", type=Path, required=True, help="service YAML (config/planner.yaml)"
    )
    run.set_defaults(handler=_cmd_run)

    compile_ = sub.add_parser(
        "compile",
        help="compile the planner's kernels into numba's cache (else the first start does)",
        description="Plan one made-up engagement so that numba compiles the cost kernels "
        "and caches them (in NUMBA_CACHE_DIR, or next to the package). The daemon's first start "
        "otherwise spends about 40 s on this before READY=1. Run it after every install.",
    )
    compile_.add_argument(
        "--config",
        type=Path,
        help="service YAML whose planner to compile for (default: the "
        "bundled paper scenario's settings)",
    )
    compile_.set_defaults(handler=_cmd_compile)

    missions = sub.add_parser(
        "missions",
        help="the missions planned and uploaded, per UAV (or what the vehicles hold)",
    )
    missions.add_argument("--control", type=Path, default=DEFAULT_CONTROL, help="control socket")
    missions.add_argument("--format", choices=("table", "json", "wpl"), default="table")
    missions.add_argument(
        "--from-vehicles",
        metavar="URL",
        help="download from the vehicles instead, over this MAVLink endpoint "
        "(udpin:HOST:PORT or udpout:HOST:PORT, loopback)",
    )
    missions.add_argument(
        "--sysid", type=_sysid, action="append", default=[], help="only this vehicle (repeat)"
    )
    missions.add_argument(
        "--source-sysid",
        type=_sysid,
        default=246,
        help="our sysid for --from-vehicles (default 246: not the daemon's 245)",
    )
    missions.set_defaults(handler=_cmd_missions)

    status = sub.add_parser("status", help="links, track ages, last cycles' timings, uploads")
    status.add_argument("--control", type=Path, default=DEFAULT_CONTROL, help="control socket")
    status.add_argument("--json", action="store_true", help="the whole status as JSON")
    status.set_defaults(handler=_cmd_status)

    demo = sub.add_parser(
        "demo",
        help="end to end: the daemon against the bundled SITL, judged from the truth log",
        description="Start uav-sim with the paper scenario on free loopback ports, run the "
        "daemon against it until the sim's referee ends the engagement, and print the summary "
        "an independent judge computes from the sim's truth log. Exit 0 only on success.",
    )
    demo.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO, help="scenario YAML")
    demo.add_argument("--speed", type=_positive_float, default=4.0, help="sim speed-up (default 4)")
    demo.add_argument("--algo", choices=ALGORITHMS, help="ifa or fa; default: scenario")
    demo.add_argument("--seed", type=int, default=1, help="seed of the patrols and the optimiser")
    demo.add_argument(
        "--profile", choices=("spec", "px4", "ardupilot"), default="px4", help="SITL autopilot"
    )
    demo.add_argument("--json", type=Path, help="write the summary as JSON here")
    demo.add_argument("--plot", type=Path, help="draw the flown engagement to this PNG")
    demo.add_argument("--truth", type=Path, help="keep the sim's truth log (JSON lines) here")
    demo.add_argument("--quiet", action="store_true", help="no progress lines")
    faults = demo.add_argument_group("faults (handed to uav-sim, each direction, seeded)")
    faults.add_argument("--loss", type=_probability, default=0.0, metavar="P", help="drop rate")
    faults.add_argument("--delay-ms", type=_non_negative, default=0.0, metavar="D")
    faults.add_argument("--jitter-ms", type=_non_negative, default=0.0, metavar="J",
                        help="extra uniform delay in [0, J] ms; reorders")  # fmt: skip
    faults.add_argument("--dup", type=_probability, default=0.0, metavar="P", help="duplicates")
    faults.add_argument(
        "--dropout",
        action="append",
        default=[],
        metavar="SYSID:START_S:DURATION_S",
        help="silence one UAV's link for a while (sim time); repeat for several",
    )
    faults.add_argument(
        "--kill",
        action="append",
        default=[],
        metavar="SYSID:T",
        help="shoot one UAV down at T s of sim time (uav-sim --kill); repeat for several",
    )
    demo.add_argument(
        "--signing",
        action="store_true",
        help="MAVLink 2 signing on both sides with a fresh key, unsigned packets refused",
    )
    demo.add_argument("--records", type=Path, metavar="DIR",
                      help="keep the flight records (.tlog, planner log) in DIR")  # fmt: skip
    demo.add_argument(
        "--web",
        type=_port,
        metavar="PORT",
        help="serve the live map on http://127.0.0.1:PORT/ (0: any free port; the URL is printed)",
    )
    demo.set_defaults(handler=_cmd_demo)
    _replay_parser(sub)
    return p


def _replay_parser(sub: Any) -> None:
    replay = sub.add_parser(
        "replay",
        help="re-plan a flight record offline and compare with the missions it uploaded",
        description="Rebuild every cycle's snapshot from the recorded telemetry, plan it again "
        "with the recorded configuration and seed, and compare with the missions uploaded at "
        "the time (MISSION_ITEM_INT in the tlog). Exit 0 when they match, 1 when not.",
    )
    replay.add_argument("tlog", type=Path, help="a .tlog written by the daemon's records")
    replay.add_argument(
        "--from",
        dest="from_s",
        type=_non_negative,
        metavar="S",
        help="compare from this cycle time on (s; earlier cycles are "
        "re-planned too: each cycle's plan starts from the previous one)",
    )
    replay.add_argument(
        "--to", dest="to_s", type=_non_negative, metavar="S", help="stop after this cycle time (s)"
    )
    replay.add_argument("--json", type=Path, help="write the whole report as JSON here")
    replay.add_argument("--plot", type=Path, help="draw the differences per cycle to this PNG")
    replay.add_argument(
        "--tolerance-m",
        type=_non_negative,
        default=1.0,
        help="largest waypoint distance that counts as the same (default 1 m)",
    )
    replay.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change a planner parameter for the replay "
        "(e.g. iterations=50, seed=2): tries another planner on this flight",
    )
    replay.add_argument("--quiet", action="store_true", help="no progress lines")
    replay.set_defaults(handler=_cmd_replay)

    schema = sub.add_parser(
        "schema",
        help="print the JSON Schema of a scenario file or of planner.yaml",
        description="The JSON Schema (draft 2020-12) of a scenario file (scenario) or of the "
        "daemon's configuration (config), for an editor to complete and check them, e.g. with "
        "'# yaml-language-server: $schema=PATH' as a file's first line. It checks each key's "
        "type, range and spelling; the rules between keys (unique ids and sysids, targets that "
        "exist, positions inside the area) are checked when the file is loaded.",
    )
    schema.add_argument("file", choices=("scenario", "config"), help="which file's schema")
    schema.add_argument("--out", type=Path, help="write it here instead of to stdout")
    schema.set_defaults(handler=_cmd_schema)


def _engagement_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO, help="scenario YAML")
    p.add_argument("--algo", choices=ALGORITHMS, help="ifa (improved FA) or fa; default: scenario")
    p.add_argument("--seed", type=int, default=1, help="seed of the patrols and the optimiser")
    p.add_argument("--dt", type=_positive_float, help="RHC control horizon Δt in s")
    p.add_argument("--json", type=Path, help="write the summary as JSON here")
    p.add_argument("--plot", type=Path, help="draw the engagement to this PNG (needs [plot])")
    p.add_argument("--quiet", action="store_true", help="no progress line per cycle")


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be 0..65535, got {value}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _number(lo: float, *, lo_open: bool = False, hi: float = math.inf) -> Callable[[str], float]:
    """An argparse type: a finite number in [lo, hi] (or (lo, hi] with ``lo_open``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        low_ok = value > lo if lo_open else value >= lo
        if not (low_ok and value <= hi and math.isfinite(value)):
            bracket = "(" if lo_open else "["
            raise argparse.ArgumentTypeError(f"must be in {bracket}{lo:g}, {hi:g}], got {text}")
        return value

    return parse


_positive_float = _number(0.0, lo_open=True)
_non_negative = _number(0.0)
_probability = _number(0.0, hi=1.0)


def _sysid(text: str) -> int:
    value = _positive_int(text)
    if value > 255:
        raise argparse.ArgumentTypeError(f"a sysid is 1..255, got {value}")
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


def _cmd_schema(args: argparse.Namespace) -> int:
    from planner_service.config_file import config_schema
    from swarm_common.scenario_file import scenario_schema

    schema = scenario_schema() if args.file == "scenario" else config_schema()
    if args.out is None:
        print(json.dumps(schema, indent=2))
    else:
        _check_writable(args.out)
        _write_json(args.out, schema)
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    # The offline runner flies the sim's world model; only these commands load it, never the
    # daemon.
    from planner_service.runtime import tune_for_planning
    from planner_service.simulate import run_engagement
    from sim.kill import check_kills, parse_kill

    tune_for_planning()
    scenario = load_scenario(args.scenario)
    try:
        kills = [parse_kill(k) for k in args.kill]
        check_kills(kills, [o.sysid for o in scenario.own])
    except ValueError as exc:
        raise OutputError(f"--kill: {exc}") from None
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
        kills=kills,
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


def _km(value: float) -> str:
    """A planned closest approach; none within the look-ahead shows as '-'."""
    return "   -   " if math.isinf(value) else f"{value:5.2f}km"


def _progress_line(record: Any, strikes: int, uavs: int) -> None:
    cost = "   -   " if record.cost is None else f"{record.cost:7.3f}"
    viol = "  -  " if record.violation is None else f"{record.violation:.3f}"
    b = record.breakdown
    margins = (
        ""
        if b is None
        else f"  plan: threat>={_km(b.min_threat_distance_km)} sep>={_km(b.min_separation_km)} "
        f"yaw<={b.max_yaw_deg:4.1f}deg"
    )
    print(
        f"t={record.t_s:6.1f}s  planned={record.planned}  cost={cost}  violation={viol}  "
        f"plan={record.plan_ms:6.1f}ms  strikes={strikes}/{uavs}{margins}",
        flush=True,
    )


def _cmd_convergence(args: argparse.Namespace) -> int:
    from planner_service.convergence import run_convergence
    from planner_service.runtime import tune_for_planning

    tune_for_planning()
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


def _cmd_run(args: argparse.Namespace) -> int:
    from planner_service.service import run_daemon

    config = load_config(args.config)
    logging.basicConfig(
        level=config.log_level_number,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
        stream=sys.stderr,
    )
    return asyncio.run(run_daemon(config))


def _cmd_compile(args: argparse.Namespace) -> int:
    import os
    import time

    from planner_service.config import PlannerConfig
    from planner_service.plan_worker import PlannerSpec, warm_up
    from planner_service.runtime import tune_for_planning

    if args.config is not None:
        planner = load_config(args.config).planner
    else:
        sc = load_scenario(DEFAULT_SCENARIO)
        planner = PlannerConfig(
            sc.rules, sc.planner, sc.speed_mps, sc.area_half_width_km, sc.altitude_m,
            turn_rate_dps=sc.turn_rate_dps,
        )  # fmt: skip
    tune_for_planning()
    start = time.perf_counter()
    warm_up(PlannerSpec.of(planner), strict=True)
    where = os.environ.get("NUMBA_CACHE_DIR") or "next to the package (__pycache__)"
    print(
        f"planner kernels ({planner.params.precision}) ready in "
        f"{time.perf_counter() - start:.1f} s; cache: {where}"
    )
    return 0


def _cmd_missions(args: argparse.Namespace) -> int:
    if args.from_vehicles is not None:
        from planner_service.config import Identity
        from planner_service.vehicle_missions import download_missions

        try:
            endpoint = parse_endpoint(args.from_vehicles)
        except ValueError as exc:
            raise ConfigError("--from-vehicles", "", str(exc)) from None
        held = asyncio.run(
            download_missions(endpoint, args.sysid, Identity(args.source_sysid, 190))
        )
        missions = [mission_view.from_vehicle(sysid, items) for sysid, items in held.items()]
    else:
        missions = mission_view.from_service(request(args.control, "missions"))
        if args.sysid:
            missions = [m for m in missions if m.sysid in args.sysid]
    if args.format == "json":
        print(mission_view.as_json(missions))
    elif args.format == "wpl":
        print("\n".join(mission_view.as_wpl(m) for m in missions), end="")
    else:
        print(mission_view.as_table(missions))
    return 0


def _cmd_status(args: argparse.Namespace) -> int:
    data = request(args.control, "status")
    print(json.dumps(data, indent=2) if args.json else status_view.status_text(data))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from planner_service.demo import DemoOptions, run_demo

    _check_writable(args.json, args.plot, args.truth)
    if args.plot is not None:
        report.require_matplotlib()
    logging.basicConfig(
        level=logging.WARNING, format="%(name)s %(levelname)s %(message)s", stream=sys.stderr
    )
    options = DemoOptions(
        scenario=args.scenario,
        speed=args.speed,
        algorithm=args.algo,
        seed=args.seed,
        profile=args.profile,
        truth=args.truth,
        plot=args.plot,
        quiet=args.quiet,
        loss=args.loss,
        delay_ms=args.delay_ms,
        jitter_ms=args.jitter_ms,
        dup=args.dup,
        dropouts=tuple(args.dropout),
        kills=tuple(args.kill),
        signing=args.signing,
        records=args.records,
        web_port=args.web,
    )
    summary = asyncio.run(run_demo(options))
    print(report.engagement_text(summary))
    if args.json is not None:
        _write_json(args.json, summary)
    return 0 if summary["outcome"] == "success" and summary.get("judge_agrees", True) else 1


def _cmd_replay(args: argparse.Namespace) -> int:
    from planner_service.replay import ReplayError, ReplayOptions, replay_file

    _check_writable(args.json, args.plot)
    if args.plot is not None:
        report.require_matplotlib()
    options = ReplayOptions(args.from_s, args.to_s, args.tolerance_m, tuple(args.overrides),
                            progress=not args.quiet)  # fmt: skip
    try:
        result = replay_file(args.tlog, options)
    except ReplayError as exc:
        print(f"planner-service replay: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(result.text())
    if args.json is not None:
        _write_json(args.json, result.to_json())
    if args.plot is not None:
        from planner_service.replay_plot import plot_replay

        plot_replay(result, args.plot)
    return 0 if result.matched else EXIT_FAILURE


if __name__ == "__main__":
    raise SystemExit(main())
