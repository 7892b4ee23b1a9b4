"""End-to-end latency: position snapshot -> plan -> all four missions ACCEPTED, on loopback.

    python -m bench.e2e [--profile px4|ardupilot|spec] [--iterations N] [--json PATH]

Starts ``uav-sim`` (the paper scenario, real time) as a subprocess and the daemon's ``Service``
in this process (control socket off), waits until every aircraft has been heard, then N times:
take one snapshot, plan it in the worker thread, submit the four missions and wait for the four
MISSION_ACKs. Wall clock with ``time.perf_counter``; the upload tolerance is 0 so that every
iteration uploads. Figures (ms):

- ``e2e``: snapshot taken -> last of the 4 MISSION_ACK ACCEPTED (plan included);
- ``plan``: the RHC step alone, in the worker thread;
- ``upload``: plans ready -> last ACCEPTED (MISSION_COUNT .. MISSION_ACK for 4 vehicles at once);
- ``set_current``: ACCEPTED -> MISSION_CURRENT confirmed, not part of ``e2e``;
plus the event loop's worst blocking while this ran. Prints one JSON document.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from planner_service.demo import SitlProcess, config_for, free_udp_port
from planner_service.service import Service
from swarm_common.scenario import load_scenario

PAPER = Path(__file__).resolve().parent.parent / "config" / "scenario-paper.yaml"


def _stats(xs: list[float]) -> dict[str, float]:
    a = np.array(xs)
    return {
        "p50": round(float(np.percentile(a, 50)), 2),
        "p95": round(float(np.percentile(a, 95)), 2),
        "max": round(float(a.max()), 2),
    }


async def measure(profile: str, iterations: int) -> dict[str, Any]:
    scenario = load_scenario(PAPER)
    with tempfile.TemporaryDirectory(prefix="e2e-") as tmp:
        port = free_udp_port()
        config = config_for(
            scenario, port, Path(tmp) / "c.sock", speed=1.0, profile=profile, seed=1
        )
        config = replace(config, planner=replace(config.planner, upload_tolerance_m=0.0))
        sitl = await SitlProcess.start(PAPER, [port], 1.0, profile, Path(tmp) / "t.jsonl", 1)
        service = Service(config, control=False)
        e2e, plan, upload, current = [], [], [], []
        loop = asyncio.get_running_loop()
        try:
            await service.start()
            while not service.tracks.all_heard():
                await asyncio.sleep(0.05)
            for k in range(iterations):
                t0 = time.perf_counter()
                snap = service.take_snapshot()
                cycle = await loop.run_in_executor(service._executor, service.planner.step, snap)
                t1 = time.perf_counter()
                jobs, _ = service._submit(k, cycle, time.time())
                outcomes = await asyncio.gather(*(j.done for j in jobs))
                t2 = time.perf_counter()
                if any(o.status != "accepted" for o in outcomes) or len(outcomes) != 4:
                    raise RuntimeError(f"iteration {k}: {outcomes}")
                last_ack = max(o.upload_ms for o in outcomes)
                e2e.append((t1 - t0) * 1000.0 + last_ack)
                plan.append((t1 - t0) * 1000.0)
                upload.append(last_ack)
                current.append((t2 - t1) * 1000.0 - last_ack)
                await asyncio.sleep(0.2)
            block = service.probe.max_block_ms
        finally:
            await service.stop()
            await sitl.stop()
    return {
        "profile": profile,
        "iterations": iterations,
        "e2e_ms": _stats(e2e),
        "plan_ms": _stats(plan),
        "upload_ms": _stats(upload),
        "set_current_ms": _stats(current),
        "loop_max_block_ms": round(block, 2),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.e2e", description=__doc__.split("\n")[0])
    p.add_argument("--profile", choices=("px4", "ardupilot", "spec"), action="append")
    p.add_argument("--iterations", type=int, default=40)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    results = [asyncio.run(measure(prof, args.iterations)) for prof in args.profile or ["px4"]]
    doc = json.dumps(results if len(results) > 1 else results[0], indent=2)
    print(doc)
    if args.json is not None:
        args.json.write_text(doc + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
