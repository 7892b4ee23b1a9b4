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


def _yaw_ok(plan, rules) -> bool:
    from sim.referee import plan_breaks_limits

    return not any(
        plan_breaks_limits(list(p.waypoints), rules.max_yaw_deg, rules.min_segment_km)[0]
        for p in plan.plans
    )


def test_a_done_uav_turning_back_from_the_edge_gets_a_flyable_plan(paper):
    """Paper seed 5 at t = 84 s: UAV0 has struck, heads north 3.2 km from the edge and must turn
    90 deg to its holding point; a plan within eq. 1-2 exists (the turn spread over the
    waypoints, 30 deg each), and the planner used to hand it a 159 deg zigzag instead."""
    own = (
        OwnState("UAV0", -8.2474, 6.7627, 1.58335, "ENEMY0", done=True),
        OwnState("UAV1", -3.2657, -2.3637, 2.03813, "ENEMY1"),
        OwnState("UAV2", 5.2548, -5.3280, -2.74889, "ENEMY2", done=True),
        OwnState("UAV3", 2.9293, 2.1928, -1.16653, "ENEMY3"),
    )
    enemies = (
        EnemyState("ENEMY0", -8.2764, 9.6773, alive=False),
        EnemyState("ENEMY1", -6.4212, 0.3543, -0.07121, 0.18689),
        EnemyState("ENEMY2", 7.0949, -3.8942, alive=False),
        EnemyState("ENEMY3", 5.5168, -0.6287, 0.04461, -0.19496),
    )
    p = RhcPlanner(paper.rules, paper.planner, paper.speed_mps, paper.area_half_width_km,
                   seed=5, turn_rate_dps=paper.turn_rate_dps)  # fmt: skip
    plan = p.step(Snapshot(84.0, own, enemies))
    assert plan.feasible and _yaw_ok(plan, paper.rules)


@pytest.mark.parametrize("case", range(12))
def test_a_heading_far_off_the_path_gets_the_turn_spread_over_the_waypoints(paper, case):
    """One UAV, no threat near, its target 6-14 km away and up to 85 deg off its heading: the
    plan keeps every turn within eq. 1 (a feasible one exists: the turn spread evenly)."""
    rng = np.random.default_rng(case)
    off = math.radians(rng.uniform(40.0, 85.0)) * rng.choice([-1.0, 1.0])
    dist = rng.uniform(6.0, 14.0)
    bearing = rng.uniform(-math.pi, math.pi)
    x0, y0 = rng.uniform(-2.0, 2.0, 2)
    own = (OwnState("UAV0", x0, y0, bearing + off, "E"),)
    target = EnemyState("E", x0 + dist * math.cos(bearing), y0 + dist * math.sin(bearing))
    params = replace(paper.planner, target_model="current")
    p = RhcPlanner(paper.rules, params, paper.speed_mps, paper.area_half_width_km * 2, seed=case,
                   turn_rate_dps=paper.turn_rate_dps)  # fmt: skip
    plan = p.step(Snapshot(0.0, own, (target,)))
    assert plan.feasible and _yaw_ok(plan, paper.rules), plan.breakdown
