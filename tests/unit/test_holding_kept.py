"""A UAV held off its target stays a candidate for holding while the hunt breaks a constraint.

The cycle is t = 61 s of a generated 6 v 6 (``data/held_side_by_side.json``, whose ``source``
says how it was made). UAV1 and UAV5 flew side by side to holding points, 1.1 km apart, both
held the cycle before. UAV1's own path to its target is clear now, so it is not blocked; hunting
it again while UAV5 holds takes the two inside d_min, and no hunting plan from there keeps them
apart (the 10x and 30x checks agree). The flight had 16 s of separation under 1 km (0.83 km).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from planner_service import typed_json
from planner_service.planning.problem import TIER_SEPARATION
from planner_service.planning.rhc import CyclePlan, RhcPlanner
from planner_service.planning.snapshot import Snapshot
from planner_service.simulate import CycleRecord, recheck
from swarm_common.scenario import Scenario, load_scenario

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def cycle() -> tuple[Scenario, Snapshot, dict]:
    record = json.loads((DATA / "held_side_by_side.json").read_text())
    snapshot = typed_json.from_json(Snapshot, record["snapshot"])
    return load_scenario(DATA / "gen-s7-022.yaml"), snapshot, record


def _step(cycle, held: frozenset[str]) -> tuple[RhcPlanner, CyclePlan]:
    """The cycle planned by a planner that held ``held`` the cycle before."""
    scenario, snapshot, record = cycle
    planner = RhcPlanner(
        scenario.rules, scenario.planner, scenario.speed_mps, scenario.area_half_width_km,
        seed=1, turn_rate_dps=scenario.turn_rate_dps,
    )  # fmt: skip
    for w in record["warm_start"]:
        planner.warm_start[(w["id"], w["holding"])] = np.array(w["path"])
    planner.held = held
    return planner, planner.step(snapshot)


def test_held_side_by_side_stay_held_and_apart(cycle) -> None:
    planner, plan = _step(cycle, frozenset(cycle[2]["held"]))
    assert plan.breakdown.tiers[TIER_SEPARATION] == 0.0, plan.breakdown.tiers
    assert plan.breakdown.min_separation_km >= 1.0, plan.breakdown.min_separation_km
    assert {"UAV1", "UAV5"} <= {p.id for p in plan.plans if p.holding}
    assert planner.held == {p.id for p in plan.plans if p.holding}  # handed to the next cycle


def test_without_last_cycles_holding_the_hunt_takes_them_inside_d_min(cycle) -> None:
    """The same cycle posed by a planner that held nobody: what the flight had."""
    _, plan = _step(cycle, frozenset())
    assert plan.breakdown.tiers[TIER_SEPARATION] > 0.1, plan.breakdown.tiers
    assert "UAV1" not in {p.id for p in plan.plans if p.holding}


def test_recheck_poses_the_cycle_with_the_holding_it_was_planned_with(cycle) -> None:
    """``simulate.recheck`` (the corpus's 10x check) must start from the same hold, or it
    judges another problem than the one the planner had."""
    scenario, snapshot, record = cycle
    warm = {(w["id"], w["holding"]): np.array(w["path"]) for w in record["warm_start"]}
    kept = CycleRecord(61.0, 0.0, None, None, 6, snapshot=snapshot, warm=warm,
                       held=tuple(record["held"]))  # fmt: skip
    again = recheck(scenario, kept, factor=1)
    assert again is not None and again.tiers[TIER_SEPARATION] == 0.0, again
    fresh = recheck(scenario, replace(kept, held=()), factor=1)
    assert fresh is not None and fresh.tiers[TIER_SEPARATION] > 0.1, fresh
