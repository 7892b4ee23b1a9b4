"""Fixtures: the sim in-process on real loopback sockets, and a test GCS bound to port 0."""

from __future__ import annotations

import asyncio
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from mavgcs import Gcs

from sim.link import Faults, OutAddress
from sim.profiles import PROFILES
from sim.runner import Sim, SimConfig
from swarm_common.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"


@pytest.fixture
def paper() -> Scenario:
    return load_scenario(PAPER)


@asynccontextmanager
async def running_sim(
    scenario: Scenario, profile: str = "spec", speed: float = 1.0, **options: Any
) -> AsyncIterator[tuple[Sim, Gcs]]:
    """Start a sim sending to a fresh GCS socket; stop both on exit, whatever happens."""
    gcs = Gcs()
    port = await gcs.open()
    faults = options.pop("faults", Faults())
    config = SimConfig(
        scenario, (OutAddress("127.0.0.1", port),), PROFILES[profile], speed=speed,
        faults=faults, **options,
    )  # fmt: skip
    sim = Sim(config)
    stop = asyncio.Event()
    task: asyncio.Task[None] | None = None
    try:
        await sim.start()
        task = asyncio.create_task(sim.run(stop))
        await gcs.expect("HEARTBEAT", timeout=5.0)  # learns the sim's address
        yield sim, gcs
    finally:
        stop.set()
        if task is not None:
            await task
        sim.close()
        gcs.close()


def with_rules(s: Scenario, **kw: Any) -> Scenario:
    return replace(s, rules=replace(s.rules, **kw))


@pytest.fixture(autouse=True)
async def no_leftover_tasks() -> AsyncIterator[None]:
    """Fail a test that leaves tasks running behind it."""
    yield
    await asyncio.sleep(0)
    me = asyncio.current_task()
    left = [t for t in asyncio.all_tasks() if t is not me and not t.done()]
    assert not left, f"tasks left running: {left}"
