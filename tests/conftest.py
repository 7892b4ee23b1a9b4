"""Shared fixtures: the paper scenario and its t = 0 snapshot."""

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
