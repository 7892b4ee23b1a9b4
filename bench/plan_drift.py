"""How far ahead a plan holds: ``python -m bench.plan_drift SCENARIO[:SEED] ...``.

Every cycle replans every UAV, so the position a plan gives a UAV t seconds ahead drifts from
where the UAV flies by then, the more so the further ahead. For each run (offline, planner
against the world model) and each cycle's plan of each UAV, the modelled flight
(``FlownPath.position_at``) at t = 1..30 s ahead is compared with the flown track at that
instant; the table gives percentiles of that distance per t over all runs. It is what
``planner.separation_growth_kmps`` is derived from (``docs/reliability.md`` "Own separation
ahead"). The runs go to a process pool (``--jobs``, default 2).
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from planner_service.runtime import tune_for_planning
from planner_service.simulate import run_engagement
from swarm_common.scenario import load_scenario

AHEAD_S = (1, 2, 5, 10, 15, 20, 25, 30)
MATCH_S = 0.06  # a track sample within this of the instant (the SITL ticks every 0.1 s)


def drift(run: tuple[str, int]) -> dict[int, list[float]]:
    """Per t ahead, the distances (km) between each plan's position and the flown track."""
    path, seed = run
    tune_for_planning()
    result = run_engagement(load_scenario(path), seed=seed, keep_plans=True)
    tracks = {k: np.array(v) for k, v in result.tracks.items()}
    out: dict[int, list[float]] = {t: [] for t in AHEAD_S}
    for cycle in result.plans:
        for plan in cycle.plans:
            if plan.flight is None:
                continue
            track = tracks[plan.id]
            for ahead in AHEAD_S:
                at = cycle.t_s + ahead
                i = int(np.searchsorted(track[:, 0], at - 1e-6))
                if i >= len(track) or abs(track[i, 0] - at) > MATCH_S:
                    continue  # the engagement ended before
                x, y = plan.flight.position_at(float(ahead))
                out[ahead].append(math.hypot(track[i, 1] - x, track[i, 2] - y))
    return out


def _run(arg: str) -> tuple[str, int]:
    path, _, seed = arg.partition(":")
    return path, int(seed or 1)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", metavar="SCENARIO[:SEED]", type=_run)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    total: dict[int, list[float]] = {t: [] for t in AHEAD_S}
    with ProcessPoolExecutor(args.jobs) as pool:
        for out in pool.map(drift, args.runs):
            for t in AHEAD_S:
                total[t] += out[t]
    for t in AHEAD_S:
        a = np.array(total[t])
        if not len(a):
            continue
        p50, p90, p99 = np.percentile(a, [50, 90, 99])
        print(f"{t:3d} s ahead  plans {len(a):6d}  p50 {p50:.3f}  p90 {p90:.3f}  "
              f"p99 {p99:.3f} km")  # fmt: skip


if __name__ == "__main__":
    main()
