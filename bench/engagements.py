"""Closed-loop engagements over many seeds: ``python -m bench.engagements``.

Flies the offline engagement (planner against the world model, judged by the referee) once
per seed and prints JSON: outcomes, violations, engagement times, plan times, and every
accepted mission that broke eq. 1-2 with its cycle's tiers and a 10x recheck (``yaw_plans``).
Settings of the scenario's ``planner:`` section can be overridden (``--set warm_start=false``)
to measure what a decision buys.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from planner_service.runtime import tune_for_planning
from planner_service.simulate import EngagementResult, recheck, run_engagement
from sim.world import TICK_S, World
from swarm_common.scenario import PlannerParams, Scenario, load_scenario

RECHECK_FACTOR = 10
DEFAULT_SCENARIO = Path(__file__).resolve().parent.parent / "config" / "scenario-paper.yaml"


def _override(params: PlannerParams, assignments: list[str]) -> PlannerParams:
    types = {f.name: f.type for f in fields(PlannerParams)}
    changes: dict[str, Any] = {}
    for item in assignments:
        key, _, text = item.partition("=")
        if key not in types:
            raise SystemExit(f"--set: unknown planner setting {key!r}")
        kind = str(types[key])
        if kind == "bool":
            changes[key] = text.lower() in ("1", "true", "yes", "on")
        elif kind == "int":
            changes[key] = int(text)
        elif kind == "float":
            changes[key] = float(text)
        else:
            changes[key] = text
    return replace(params, **changes)


def strike_lower_bound(scenario: Scenario, seed: int) -> float | None:
    """Earliest time any planner could finish this seed's engagement.

    A UAV starting at O with speed V can be anywhere within V t of O at time t, and nowhere
    else, so it cannot strike its target before the first t with |E(t) - O| <= V t + R, where
    E(t) is the target's true patrol (which no own UAV influences before its strike). The
    engagement cannot end before the latest of these over the UAVs. Turn limits and threats
    only make it later.
    """
    world = World(scenario, seed)
    speed = scenario.speed_mps / 1000.0
    reach = scenario.rules.strike_range_km
    first: dict[str, float] = {}
    while world.t < scenario.max_time_s and len(first) < len(world.own):
        for uav, spec in zip(world.own, scenario.own, strict=True):
            target = world.enemy(uav.target)
            gap = math.hypot(target.x_km - spec.x_km, target.y_km - spec.y_km)
            if uav.id not in first and gap <= speed * world.t + reach:
                first[uav.id] = round(world.t, 3)
        world.step(TICK_S)
    return max(first.values()) if len(first) == len(world.own) else None


def _one(args: tuple[Scenario, str, int]) -> dict[str, Any]:
    tune_for_planning()  # in each worker process
    scenario, algo, seed = args
    result = run_engagement(scenario, algorithm=algo, seed=seed, keep_snapshots=True)
    summary = result.summary()
    summary["seed"] = seed
    summary["lower_bound_s"] = strike_lower_bound(scenario, seed)
    summary["yaw_plans"] = yaw_plans(scenario, result)
    return summary


def yaw_plans(scenario: Scenario, result: EngagementResult) -> list[dict[str, Any]]:
    """Every accepted mission that broke eq. 1-2 (the referee's plan check), with what the
    planner knew: the turn tier of its cycle, and whether that cycle posed again with ten
    times the budget (``simulate.recheck``) finds a plan feasible in every tier."""
    out = []
    for episode in result.episodes():
        if episode["kind"] != "yaw":
            continue
        cycle = result.cycle_at(float(episode["t_start"]))  # type: ignore[arg-type]
        if cycle is None:
            continue
        again = recheck(scenario, cycle, RECHECK_FACTOR, seed=int(cycle.t_s) + 1)
        out.append({
            "t_s": cycle.t_s, "ids": episode["ids"], "worst_deg": episode["worst"],
            "plan_tiers": [round(x, 4) for x in cycle.tiers],
            "recheck_feasible": again is not None and again.feasible,
        })  # fmt: skip
    return out


def run(scenario: Scenario, algo: str, seeds: list[int], jobs: int) -> dict[str, Any]:
    work = [(scenario, algo, s) for s in seeds]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        runs = []
        for summary in pool.map(_one, work):
            runs.append(summary)
            v = summary["violations"]
            print(
                f"seed {summary['seed']:3d}: {summary['outcome']:8s} "
                f"{summary['engagement_time_s']:6.1f} s (bound {summary['lower_bound_s']} s)  "
                f"violations {sum(v.values())}",
                file=sys.stderr,
                flush=True,
            )
    clean = [r for r in runs if r["outcome"] == "success" and not any(r["violations"].values())]
    times = [r["engagement_time_s"] for r in runs if r["outcome"] == "success"]
    plan_medians = [r["plan_time_ms"]["median"] for r in runs]
    return {
        "algorithm": algo,
        "seeds": seeds,
        "planner": {f.name: getattr(scenario.planner, f.name) for f in fields(PlannerParams)},
        "success": sum(r["outcome"] == "success" for r in runs),
        "success_without_violation": len(clean),
        "lost": sum(r["outcome"] == "lost" for r in runs),
        "violations_total": {
            k: sum(r["violations"][k] for r in runs) for k in runs[0]["violations"]
        },
        "engagement_time_s": {
            "median": float(np.median(times)) if times else None,
            "min": min(times) if times else None,
            "max": max(times) if times else None,
        },
        "lower_bound_s_median": _median([r["lower_bound_s"] for r in runs]),
        "yaw_plans": _yaw_summary(runs),
        "min_threat_distance_km": min(r["min_threat_distance_km"] for r in runs),
        "min_separation_km": min(r["min_separation_km"] for r in runs),
        "plan_time_ms_median_of_medians": float(np.median(plan_medians)),
        "runs": runs,
    }


def _yaw_summary(runs: list[dict[str, Any]]) -> dict[str, int]:
    plans = [p for r in runs for p in r["yaw_plans"]]
    return {
        "plans": len(plans),
        "seeds": sum(1 for r in runs if r["yaw_plans"]),
        "in_infeasible_cycles": sum(1 for p in plans if any(p["plan_tiers"])),
        "safety_tiers_broken": sum(1 for p in plans if any(p["plan_tiers"][:-1])),
        "recheck_feasible": sum(1 for p in plans if p["recheck_feasible"]),
    }


def _median(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return float(np.median(known)) if known else None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.engagements", description=__doc__)
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    p.add_argument("--algo", choices=("ifa", "fa"), default="ifa")
    p.add_argument("--seeds", type=int, default=20, help="seeds 1..N")
    p.add_argument("--jobs", type=int, default=2, help="processes (each flies whole engagements)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", type=Path, help="also write the JSON here")
    args = p.parse_args(argv)
    scenario = load_scenario(args.scenario)
    scenario = replace(scenario, planner=_override(scenario.planner, args.set))
    result = run(scenario, args.algo, list(range(1, args.seeds + 1)), max(1, args.jobs))
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
