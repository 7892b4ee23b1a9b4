"""The daemon SIGKILLed mid-engagement and started again resumes from the live streams.

The SITL runs in-process (px4 profile, atomic mission swap) at speed 4; the daemon runs as a
process (``planner-service run``) and is killed with SIGKILL while it uploads every Δt. Right
after the kill every vehicle must hold a whole mission (what it accepted last, never a mix), and
the restarted daemon must have uploaded to all four vehicles within its first two cycles.
"""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from planner_service.control import request
from sim.link import OutAddress
from sim.profiles import PROFILES
from sim.runner import Sim, SimConfig
from swarm_common.scenario import load_scenario
from tests.integration.conftest import CLI, PAPER
from tests.integration.test_daemon_process import BASE, write_config

SPEED = 4.0


def whole(sim: Sim) -> bool:
    """Every vehicle holds a complete mission: seq 0..n-1, each a waypoint in our area."""
    for v in sim.vehicles:
        items = v.missions.download_items()
        if not items or [i.seq for i in items] != list(range(len(items))):
            return False
        if any(abs(i.x) > 900_000_000 or i.command != 16 for i in items):
            return False
    return True


async def status_when(control: Path, cond, timeout: float) -> dict:  # type: ignore[no-untyped-def,type-arg]
    deadline = time.monotonic() + timeout
    while True:
        try:
            s = await asyncio.to_thread(request, control, "status", 1.0)
            if cond(s):
                return s  # type: ignore[no-any-return]
        except Exception:
            pass
        assert time.monotonic() < deadline, "daemon did not get there in time"
        await asyncio.sleep(0.05)


def all_uploaded(s: dict) -> bool:  # type: ignore[type-arg]
    return all(u["accepted"] >= 1 for u in s["uploads"].values())


@pytest.mark.slow
async def test_sigkill_and_restart_resumes_within_two_cycles(short_dir: Path) -> None:
    config = write_config(short_dir, BASE.replace("time_scale: 1.0", f"time_scale: {SPEED}"))
    port = int(config.read_text().split("udpin:127.0.0.1:")[1].split()[0])
    control = short_dir / "control.sock"
    sim = Sim(
        SimConfig(
            load_scenario(PAPER), (OutAddress("127.0.0.1", port),), PROFILES["px4"],
            speed=SPEED, seed=1,
        )
    )  # fmt: skip
    stop = asyncio.Event()
    await sim.start()
    runner = asyncio.create_task(sim.run(stop))
    procs: list[subprocess.Popen[str]] = []
    try:
        for attempt in range(2):
            proc = subprocess.Popen(
                [*CLI, "run", "--config", str(config)], stderr=subprocess.DEVNULL, text=True
            )
            procs.append(proc)
            s = await status_when(control, all_uploaded, 30.0)
            assert s["cycles_run"] <= 2 + 1, json.dumps(s["last_cycles"])  # upload in 2 cycles
            if attempt == 0:
                await status_when(control, lambda s: s["cycles_run"] >= 6, 10.0)
                proc.send_signal(signal.SIGKILL)  # mid-engagement, uploads every cycle
                proc.wait(5.0)
                assert whole(sim)
        assert whole(sim)
        assert sim.referee.verdict().violations["separation"] == 0
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.terminate()
                proc.wait(10.0)
        stop.set()
        await runner
        sim.close()
