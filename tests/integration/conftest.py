"""Fixtures: the bundled SITL as a process on free loopback ports, the daemon in-process."""

from __future__ import annotations

import asyncio
import sys
import tempfile
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager
from pathlib import Path

import pytest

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
    work: Path, profile: str = "px4", speed: float = 4.0, extra_outs: int = 0
) -> AsyncIterator[tuple[SitlProcess, Service, list[int], asyncio.Event]]:
    """The sim sending to the daemon's port (and to ``extra_outs`` more ports); the daemon
    started, planning in a task until the yielded event is set. Everything is stopped on exit."""
    scenario = load_scenario(PAPER)
    ports = [free_udp_port() for _ in range(1 + extra_outs)]
    config = config_for(
        scenario, ports[0], work / "control.sock", speed=speed, profile=profile, seed=1
    )
    sitl = await SitlProcess.start(PAPER, ports, speed, profile, work / "truth.jsonl", 1)
    service = Service(config)
    stop = asyncio.Event()
    runner: asyncio.Task[None] | None = None
    try:
        await service.start()
        runner = asyncio.create_task(service.run(stop))
        yield sitl, service, ports, stop
    finally:
        stop.set()
        if runner is not None:
            await runner
        await service.stop()
        await sitl.stop()


@pytest.fixture(autouse=True)
async def no_leftover_tasks() -> AsyncIterator[None]:
    """Fail a test that leaves tasks running behind it."""
    yield
    await asyncio.sleep(0)
    me = asyncio.current_task()
    left = [t for t in asyncio.all_tasks() if t is not me and not t.done()]
    assert not left, f"tasks left running: {left}"
