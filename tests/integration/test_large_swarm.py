"""A 32 v 32 swarm through the real chain: ``uav-sim`` as a process sending to the daemon's
``Service`` over UDP on loopback, real time, every plan uploaded (tolerance 0).

What a large swarm broke (issue 13 item 5) is asserted as counts, not wall-time figures, so that
a loaded machine slows the test without failing it: no datagram dropped unread by the daemon's
socket, every report accepted and none rejected, every upload completed (none timed out or
rejected, each vehicle accepting missions from us as the sim's truth log shows), no error logged.
The figures (loop blocks, cycle time, latency) are ``python -m bench.chain``'s.
"""

from __future__ import annotations

import asyncio
import json
import logging
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from bench.layouts import tiled_scenario
from planner_service.demo import SitlProcess, config_for, free_udp_port
from planner_service.service import CycleMetrics, Service
from swarm_common.scenario import load_scenario
from tests.integration.inprocess import wait_for

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"
N = 32
CYCLES = 8
# A small budget keeps the plan short (the planner's own time is bench.planner's); escape 5 s
# keeps the first plan of the tiled layout feasible, so the planner does not polish for seconds.
PLANNER = {"population": 10, "iterations": 5, "escape_s": 5.0}


def write_scenario(work: Path) -> Path:
    path = work / f"scenario-{N}v{N}.yaml"
    path.write_text(yaml.safe_dump(tiled_scenario(N, load_scenario(PAPER), PLANNER)))
    return path


@pytest.mark.slow
async def test_32v32_chain_drops_nothing_and_uploads_everything(
    short_dir: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.ERROR)
    scenario_path = write_scenario(short_dir)
    scenario = load_scenario(scenario_path)
    port = free_udp_port()
    config = config_for(
        scenario, port, short_dir / "c.sock", speed=1.0, profile="px4", seed=1
    )
    planner = replace(config.planner, upload_tolerance_m=0.0, cycle_timeout_s=60.0)
    config = replace(config, planner=planner)
    cycles: list[CycleMetrics] = []
    service = Service(config, on_cycle=cycles.append, control=False)
    await service.start()
    stop = asyncio.Event()
    runner: asyncio.Task[None] | None = None
    sitl: SitlProcess | None = None
    truth = short_dir / "truth.jsonl"
    try:
        sitl = await SitlProcess.start(scenario_path, [port], 1.0, "px4", truth, 1)
        runner = asyncio.create_task(service.run(stop))
        await wait_for(lambda: len(cycles) >= CYCLES or runner.done(), 150.0)
    finally:
        stop.set()
        if runner is not None:
            await asyncio.gather(runner, return_exceptions=True)
        overruns = service.link.receive_overruns()
        await service.stop()
        if sitl is not None:
            await sitl.stop()
    assert runner is not None and runner.done() and runner.exception() is None
    assert len(cycles) >= CYCLES
    assert overruns == 0, f"{overruns} datagrams dropped unread by the daemon"
    assert service.tracks.all_heard()
    assert not service.tracks.rejected, dict(service.tracks.rejected)
    counters = [up.counters for up in service.uploaders.values()]
    assert sum(c.timeouts for c in counters) == 0
    assert sum(c.rejected for c in counters) == 0
    assert all(c.accepted >= 1 for c in counters), [c.accepted for c in counters]
    assert sum(c.failed for c in cycles) == 0
    # Every cycle planned every UAV, and each of its uploads went up (none left unchanged).
    assert all(c.planned == N and c.unchanged == 0 for c in cycles)
    ours = {
        e["id"]
        for e in map(json.loads, truth.read_text().splitlines())
        if e.get("event") == "mission_accepted" and e["partner_sysid"] == 245
    }
    assert ours == {o.id for o in scenario.own}
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]
