"""Fixtures: the bundled SITL as a process on free loopback ports, the daemon in-process."""

from __future__ import annotations

import asyncio
import sys
import tempfile
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from planner_service.config import RecordsConfig
from planner_service.demo import SitlProcess, config_for, free_udp_port
from planner_service.service import Service
from swarm_common.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"
CLI = [sys.executable, "-c", "import sys; from planner_service.cli import main; sys.exit(main())"]


@pytest.fixture
def short_dir() -> Iterator[Path]:
    """AF_UNIX paths are limited to 108 bytes; pytest's tmp_path can be longer."""
    with tempfile.TemporaryDirectory(prefix="ps-") as d:
        yield Path(d)


@asynccontextmanager
async def sitl_and_daemon(
    work: Path,
    profile: str = "px4",
    speed: float = 4.0,
    extra_outs: int = 0,
    records: RecordsConfig | None = None,
    params: dict[str, Any] | None = None,
) -> AsyncIterator[tuple[SitlProcess, Service, list[int], asyncio.Event]]:
    """The sim sending to the daemon's port (and to ``extra_outs`` more ports); the daemon
    started, planning in a task until the yielded event is set. Everything is stopped on exit.
    ``records``: the daemon keeps flight records so; ``params``: planner settings changed."""
    scenario = load_scenario(PAPER)
    ports = [free_udp_port() for _ in range(1 + extra_outs)]
    config = config_for(
        scenario, ports[0], work / "control.sock", speed=speed, profile=profile, seed=1
    )
    config = replace(config, records=records)
    if params:
        planner = config.planner
        config = replace(config, planner=replace(planner, params=replace(planner.params,
                                                                         **params)))  # fmt: skip
    # The daemon first (its planner processes take seconds to start), then the vehicles.
    service = Service(config)
    await service.start()
    sitl: SitlProcess | None = None
    stop = asyncio.Event()
    runner: asyncio.Task[None] | None = None
    try:
        sitl = await SitlProcess.start(PAPER, ports, speed, profile, work / "truth.jsonl", 1)
        runner = asyncio.create_task(service.run(stop))
        yield sitl, service, ports, stop
    finally:
        stop.set()
        if runner is not None:
            await asyncio.gather(runner, return_exceptions=True)
        await service.stop()
        if sitl is not None:
            await sitl.stop()


TEST_DEADLINE_S = 480.0
"""No test here runs for more than about 2 minutes; one that hangs is stopped at this, with
every task's stack on stderr, instead of holding CI until its own limit."""


@pytest.fixture(autouse=True)
async def no_leftover_tasks() -> AsyncIterator[None]:
    """Fail a test that leaves tasks running behind it, or that runs past TEST_DEADLINE_S."""
    expiry = asyncio.create_task(_expire(TEST_DEADLINE_S), name="test-deadline")
    yield
    expiry.cancel()
    await asyncio.gather(expiry, return_exceptions=True)
    await asyncio.sleep(0)
    me = asyncio.current_task()
    left = [t for t in asyncio.all_tasks() if t is not me and not t.done()]
    assert not left, f"tasks left running: {left}"


async def _expire(after_s: float) -> None:
    await asyncio.sleep(after_s)
    me = asyncio.current_task()
    print(f"test past its {after_s:g} s deadline; the tasks running:", file=sys.stderr)
    for task in asyncio.all_tasks():
        if task is not me:
            task.print_stack(limit=12, file=sys.stderr)
            task.cancel()
