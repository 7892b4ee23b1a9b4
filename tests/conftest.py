"""Shared fixtures: the paper scenario and its t = 0 snapshot; the order tests run in."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner_service.planning.snapshot import Snapshot
from planner_service.simulate import snapshot_of
from sim.world import World
from swarm_common.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "config" / "scenario-paper.yaml"


@pytest.fixture(scope="session")
def paper() -> Scenario:
    return load_scenario(PAPER)


@pytest.fixture(scope="session")
def snapshot0(paper: Scenario) -> Snapshot:
    return snapshot_of(World(paper, seed=0))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The long tests (``slow``) first, each module's own order kept: pytest-xdist hands work
    out in this order, and a long test started last would hold the run up alone at its end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
