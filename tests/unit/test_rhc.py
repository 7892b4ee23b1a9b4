import math
from dataclasses import replace

import numpy as np
import pytest

from planner_service.planning.rhc import RhcPlanner, is_done
from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot


def planner(paper, **kw):
    params = replace(paper.planner, **kw)
    return RhcPlanner(paper.rules, params, paper.speed_mps, paper.area_half_width_km, seed=5)


def test_t0_cycle_plans_every_uav_feasibly_to_its_intercept_point(paper, snapshot0):
    plan = planner(paper).step(snapshot0)
    assert [p.id for p in plan.plans] == ["UAV0", "UAV1", "UAV2", "UAV3"]
    assert all(len(p.waypoints) == paper.planner.waypoints + 1 for p in plan.plans)
    assert plan.feasible and plan.breakdown is not None and plan.breakdown.feasible
    # UAV0's path ends where ENEMY0, flying west, can first be struck (55.3 s out).
    x, y = plan.plans[0].waypoints[-1]
    assert y == pytest.approx(4.0) and x == pytest.approx(4.0 - 0.2 * 371.88 / 6.72)
    assert plan.breakdown.max_yaw_deg <= paper.rules.max_yaw_deg + 1e-3


def test_current_target_model_ends_at_the_target(paper, snapshot0):
    plan = planner(paper, target_model="current", iterations=5).step(snapshot0)
    assert plan.plans[0].waypoints[-1] == pytest.approx((4.0, 4.0))


def test_same_seed_same_plan(paper, snapshot0):
    a = planner(paper, iterations=20).step(snapshot0)
    b = planner(paper, iterations=20).step(snapshot0)
    assert a.plans == b.plans


def test_done_uav_is_planned_to_a_holding_point_and_others_keep_hunting(paper, snapshot0):
    own = list(snapshot0.own)
    own[0] = replace(own[0], done=True)
    enemies = list(snapshot0.enemies)
    enemies[0] = replace(enemies[0], alive=False)
    snap = Snapshot(10.0, tuple(own), tuple(enemies))
    assert is_done(own[0], snap, paper.rules)
    plan = planner(paper, iterations=10).step(snap)
    end = np.array(plan.plans[0].waypoints[-1])
    start = np.array([own[0].x_km, own[0].y_km])
    assert np.linalg.norm(end - start) <= paper.planner.holding_radius_km + 1e-9
    assert [u.id for u in planner(paper, hold_when_done=False).planned_uavs(snap)] == [
        "UAV1",
        "UAV2",
        "UAV3",
    ]


def test_engagement_complete_when_every_target_is_struck(paper):
    own = (OwnState("UAV0", 0.0, 0.0, 0.0, "E"),)
    alive = Snapshot(0.0, own, (EnemyState("E", 5.0, 0.0),))
    near = Snapshot(0.0, own, (EnemyState("E", 2.9, 0.0),))
    dead = Snapshot(0.0, own, (EnemyState("E", 5.0, 0.0, alive=False),))
    p = RhcPlanner(paper.rules, paper.planner, paper.speed_mps, paper.area_half_width_km, seed=1)
    assert not p.engagement_complete(alive)
    assert p.engagement_complete(near) and p.engagement_complete(dead)
    assert math.isclose(paper.rules.strike_range_km, 3.0)
