"""Auto assignment against fixed pairs, over seeds: ``python -m bench.assignment``.

Flies issue 12's checks offline (planner against the world model, judged by the referee) and
prints one line per run and then JSON:

- ``paper-kill``: the paper's engagement under ``assignment: auto`` with UAV1 (sysid 2) shot down
  at t = 20 s: every enemy must be struck by the others, with no further loss and no violation;
- ``4v6``: four UAVs against six enemies, all of them targets: all six struck;
- ``6v3``: six UAVs against three under auto, against fixed pairs: the three paired UAVs of the
  same scenario (UAV_i -> ENEMY_i, the paper's pairing) alone, flying the same patrols (the
  patrols' random stream depends on the enemies only). Fixed pairs cannot use the spare UAVs,
  and leaving them out only clears the sky for the pairs, so the comparison favours fixed.
  The check: the median engagement time under auto is no later than with fixed pairs.

The runs go to a process pool (``--jobs``, default 2: the machine's two cores).
"""

from __future__ import annotations

import argparse
import json
import statistics
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

from planner_service.runtime import tune_for_planning
from planner_service.simulate import run_engagement
from sim.kill import Kill
from swarm_common.scenario import Scenario, load_scenario

CONFIG = Path(__file__).resolve().parent.parent / "config"


def fixed_pairs(s: Scenario) -> Scenario:
    """The first len(enemies) UAVs, each paired with the enemy of its index, under fixed."""
    pairs = tuple(replace(o, target=e.id) for o, e in zip(s.own, s.enemies, strict=False))
    params = replace(s.planner, assignment="fixed")
    return replace(s, name=f"{s.name}-fixed-pairs", own=pairs, planner=params)


def run(case: str, scenario: Scenario, seed: int, kills: tuple[Kill, ...] = ()) -> dict[str, Any]:
    tune_for_planning()
    s = run_engagement(scenario, seed=seed, kills=kills).summary()
    return {
        "case": case,
        "seed": seed,
        "outcome": s["outcome"],
        "engagement_time_s": s["engagement_time_s"],
        "struck": len(s["struck_by"]),  # type: ignore[arg-type]
        "enemies": len(scenario.enemies),
        "struck_by": s["struck_by"],
        "killed": s["killed"],
        "lost": s["lost"],
        "violations": s["violations"],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.assignment", description=__doc__)
    p.add_argument("--seeds", type=int, default=5, help="seeds 1..N (default 5)")
    p.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    p.add_argument("--json", type=Path, help="write the results here too")
    args = p.parse_args(argv)
    paper = load_scenario(CONFIG / "scenario-paper-auto.yaml")
    four_six = load_scenario(CONFIG / "scenario-4v6-auto.yaml")
    six_three = load_scenario(CONFIG / "scenario-6v3-auto.yaml")
    seeds = range(1, args.seeds + 1)
    jobs: list[tuple[str, Scenario, int, tuple[Kill, ...]]] = []
    for seed in seeds:
        jobs += [
            ("paper-kill", paper, seed, (Kill(2, 20.0),)),
            ("4v6", four_six, seed, ()),
            ("6v3-auto", six_three, seed, ()),
            ("6v3-fixed-pairs", fixed_pairs(six_three), seed, ()),
        ]
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(run, *job) for job in jobs]
        results = []
        for f in futures:
            r = f.result()
            results.append(r)
            print(f"{r['case']:<16} seed {r['seed']}: {r['outcome']:<8} "
                  f"{r['engagement_time_s']:6.1f} s, struck {r['struck']}/{r['enemies']}, "
                  f"killed {r['killed'] or '-'}, lost {r['lost'] or '-'}, "
                  f"violations {sum(r['violations'].values())} {r['violations']}",
                  flush=True)  # fmt: skip
    summary = {case: _summary([r for r in results if r["case"] == case])
               for case in ("paper-kill", "4v6", "6v3-auto", "6v3-fixed-pairs")}  # fmt: skip
    auto, fixed = summary["6v3-auto"]["median_s"], summary["6v3-fixed-pairs"]["median_s"]
    summary["6v3: auto median no later than fixed pairs"] = auto <= fixed
    print(json.dumps(summary, indent=2))
    if args.json is not None:
        args.json.write_text(json.dumps({"summary": summary, "runs": results}, indent=2) + "\n")
    return 0


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    times = [r["engagement_time_s"] for r in runs]
    return {
        "runs": len(runs),
        "success": sum(r["outcome"] == "success" for r in runs),
        "all_struck": sum(r["struck"] == r["enemies"] for r in runs),
        "further_losses": sum(len(r["lost"]) for r in runs),
        "violations": sum(sum(r["violations"].values()) for r in runs),
        "median_s": statistics.median(times),
        "times_s": times,
    }


if __name__ == "__main__":
    raise SystemExit(main())
