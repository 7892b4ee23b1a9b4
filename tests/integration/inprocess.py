"""The daemon's ``Service`` and the SITL in one event loop on loopback, for tests that read the
service's state while it flies (vehicle faults, assignment)."""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from dataclasses import replace
from pathlib import Path

from planner_service.config import FenceConfig
from planner_service.demo import config_for, free_udp_port
from planner_service.service import CycleMetrics, Service
from sim.dropout import Dropout
from sim.kill import Kill
from sim.link import OutAddress
from sim.profiles import PROFILES
from sim.runner import Sim, SimConfig
from swarm_common.scenario import load_scenario

SPEED = 4.0


@asynccontextmanager
async def sim_and_service(
    work: Path, scenario_path: Path, dropouts: tuple[Dropout, ...] = (),
    kills: tuple[Kill, ...] = (), profile: str = "px4", extra_ports: tuple[int, ...] = (),
    fence: FenceConfig | None = None,
) -> AsyncIterator[tuple[Sim, Service, list[CycleMetrics]]]:  # fmt: skip
    """``extra_ports``: the sim sends to these too (a MAVProxy); ``fence``: the daemon's
    geofence settings (default: the shipped ones)."""
    scenario = load_scenario(scenario_path)
    port = free_udp_port()
    config = config_for(scenario, port, work / "c.sock", speed=SPEED, profile=profile, seed=1)
    if fence is not None:
        config = replace(config, fence=fence)
    cycles: list[CycleMetrics] = []
    service = Service(config, on_cycle=cycles.append, control=False)
    outs = tuple(OutAddress("127.0.0.1", p) for p in (port, *extra_ports))
    sim = Sim(
        SimConfig(scenario, outs, PROFILES[profile], speed=SPEED, seed=1, dropouts=dropouts,
                  kills=kills)
    )  # fmt: skip
    stop = asyncio.Event()
    tasks: list[asyncio.Task[None]] = []
    await service.start()
    try:
        await sim.start()
        tasks = [asyncio.create_task(service.run(stop)), asyncio.create_task(sim.run(stop))]
        yield sim, service, cycles
    finally:
        stop.set()
        await asyncio.gather(*tasks, return_exceptions=True)
        sim.close()
        await service.stop()


async def wait_for(cond: Callable[[], bool], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "condition not met in time"
        await asyncio.sleep(0.05)
