"""Success rate and violations against link loss: the daemon demo over seeds and loss levels.

    python -m bench.reliability [--quick] [--speed X] [--seeds N] [--json PATH]

Each run is ``planner-service demo`` (uav-sim as a process, the daemon in this one, judged from
the truth log) with loss P in both directions plus 50 +- 30 ms delay and 2 % duplicates, as the
issue's lossy link; P runs over 0, 10, 20, 30, 40 % (``--quick``: 0, 20, 40 % and one seed).
Prints one row per loss level: success rate, runs with any violation, violations by kind
(summed over seeds), minimum threat distance and separation, uploads accepted and timed out.

The SITL's delays are wall clock while it runs ``--speed`` X times faster, so the sweep hands it
50/X +- 30/X ms: 50 +- 30 ms of *vehicle* time, the radio the issue describes (``--wall-delay``
hands it 50 +- 30 ms of wall clock instead, i.e. X times that latency in flight). The
mission-protocol timers (the vehicle's 250 ms item retry, our 0.3 s wait) stay wall clock, so at
X > 1 a lost packet still costs X times more flight than on a real link: speed 1 is the
faithful setting, higher speeds are harsher and keep the sweep short.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path
from typing import Any

from planner_service.demo import DemoOptions, run_demo

PAPER = Path(__file__).resolve().parent.parent / "config" / "scenario-paper.yaml"
LOSSES = (0.0, 0.1, 0.2, 0.3, 0.4)
QUICK_LOSSES = (0.0, 0.2, 0.4)
DELAY_MS, JITTER_MS, DUP = 50.0, 30.0, 0.02


def run_one(loss: float, seed: int, speed: float, wall_delay: bool = False) -> dict[str, Any]:
    scale = 1.0 if wall_delay else 1.0 / speed
    options = DemoOptions(
        scenario=PAPER, speed=speed, seed=seed, quiet=True,
        loss=loss, delay_ms=DELAY_MS * scale if loss else 0.0,
        jitter_ms=JITTER_MS * scale if loss else 0.0, dup=DUP if loss else 0.0,
    )  # fmt: skip
    return asyncio.run(run_demo(options))


def row(loss: float, runs: list[dict[str, Any]]) -> dict[str, Any]:
    kinds = ("threat", "separation", "yaw", "boundary")
    return {
        "loss": loss,
        "runs": len(runs),
        "success_rate": sum(r["outcome"] == "success" for r in runs) / len(runs),
        "runs_with_violations": sum(any(r["violations"].values()) for r in runs),
        "violations": {k: sum(r["violations"][k] for r in runs) for k in kinds},
        "min_threat_distance_km": min(r["min_threat_distance_km"] for r in runs),
        "min_separation_km": min(r["min_separation_km"] for r in runs),
        "uploads_accepted": sum(r["uploads_accepted_total"] for r in runs),
        "upload_timeouts": sum(r["upload_timeouts"] for r in runs),
        "engagement_time_s": [r["engagement_time_s"] for r in runs],
        "judge_agrees": all(r["judge_agrees"] for r in runs),
    }


def table(rows: list[dict[str, Any]]) -> str:
    head = "loss  runs  success  w/viol  threat sep yaw bnd  min thr km  min sep km  up ok  up t/o"
    lines = [head]
    for r in rows:
        v = r["violations"]
        lines.append(
            f"{r['loss']:4.0%}  {r['runs']:4d}  {r['success_rate']:7.0%}  "
            f"{r['runs_with_violations']:6d}  {v['threat']:6d} {v['separation']:3d} "
            f"{v['yaw']:3d} {v['boundary']:3d}  {r['min_threat_distance_km']:10.3f}  "
            f"{r['min_separation_km']:10.3f}  {r['uploads_accepted']:5d}  {r['upload_timeouts']:6d}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.reliability", description=__doc__)
    p.add_argument("--quick", action="store_true", help="0/20/40 %% loss, one seed")
    p.add_argument("--speed", type=float, default=4.0, help="SITL speed-up (default 4)")
    p.add_argument("--seeds", type=int, help="seeds per loss level (default 2; quick 1)")
    p.add_argument("--json", type=Path, help="also write the rows as JSON here")
    p.add_argument("--wall-delay", action="store_true", help="delays in wall-clock ms")
    args = p.parse_args(argv)
    losses = QUICK_LOSSES if args.quick else LOSSES
    seeds = args.seeds or (1 if args.quick else 2)
    rows = []
    t0 = time.monotonic()
    for loss in losses:
        runs = []
        for seed in range(1, seeds + 1):
            r = run_one(loss, seed, args.speed, args.wall_delay)
            print(
                f"loss {loss:.0%} seed {seed}: {r['outcome']}, violations {r['violations']}, "
                f"{r['engagement_time_s']:.0f} s",
                file=sys.stderr,
                flush=True,
            )
            runs.append(r)
        rows.append(row(loss, runs))
    print(
        f"paper scenario, speed {args.speed:g}, delay {DELAY_MS:g} +- {JITTER_MS:g} ms "
        f"({'wall clock' if args.wall_delay else 'vehicle time'}) and dup {DUP:.0%} when lossy, "
        f"{seeds} seed(s), {time.monotonic() - t0:.0f} s"
    )
    print(table(rows))
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
