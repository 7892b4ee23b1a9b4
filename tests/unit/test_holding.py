"""Holding points and the hold-or-hunt choice when enemies close in (``planning.holding``).

The geometry is cycle t = 22 s of a generated 6 v 9 scenario (``bench.scenarios --seed 7``,
gen-s7-003) in which UAV2 was lost: UAV2 flies east 2.9 km from the area's southern edge while
two enemies as fast as it come south at it, 5.6 km off. Its holding points were drawn only from
those 2 km or more inside the area, so the south and east were ruled out and it was sent north,
into the gap between the two, and shot down 16 s later.
"""

import math
from dataclasses import replace

from planner_service.planning.holding import (
    EscapeCheck,
    _escape_deficits,
    _leg_cpa,
    holding_point,
)
from planner_service.planning.problem import TIER_CRITICAL, TIER_ESCAPE
from planner_service.planning.rhc import RhcPlanner
from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot

HALF_WIDTH_KM = 11.132
OWN = (
    OwnState("UAV0", 2.231, 5.133, -2.5821, "ENEMY7"),
    OwnState("UAV1", -2.33, 8.17, -2.6004, "ENEMY1"),
    OwnState("UAV2", -5.585, -8.265, -0.1216, "ENEMY3"),
    OwnState("UAV3", -7.433, -7.355, -2.8262, "ENEMY0"),
    OwnState("UAV4", -0.563, -6.699, 0.1099, "ENEMY6"),
    OwnState("UAV5", 1.567, -4.844, 1.6629, "ENEMY4"),
)
ENEMIES = (
    EnemyState("ENEMY0", -6.908, -2.861, -0.0436, -0.1952),
    EnemyState("ENEMY1", -8.937, 1.412, -0.0031, -0.2),
    EnemyState("ENEMY2", -3.719, -2.44, 0.096, -0.1754),
    EnemyState("ENEMY3", 6.917, 0.945, 0.1929, -0.0528),
    EnemyState("ENEMY4", -10.653, 0.945, 0.1742, -0.0982),
    EnemyState("ENEMY5", 5.77, 1.07, -0.0035, 0.2),
    EnemyState("ENEMY6", 10.827, -4.422, -0.1758, 0.0954),
    EnemyState("ENEMY7", -7.766, -1.282, 0.0615, -0.1903),
    EnemyState("ENEMY8", -9.386, -0.832, -0.1768, -0.0936),
)


def test_a_uav_near_the_edge_is_held_along_it_clear_of_enemies_closing_in(paper):
    uav = OWN[2]
    p = paper.planner
    point = holding_point(
        (uav.x_km, uav.y_km), uav.heading_rad, ENEMIES, 0.2, p.holding_radius_km,
        HALF_WIDTH_KM - p.holding_margin_km, safe_km=paper.rules.threat_radius_km,
        area_half_width_km=HALF_WIDTH_KM - p.aim_margin_km,
    )  # fmt: skip
    assert max(abs(point[0]), abs(point[1])) <= HALF_WIDTH_KM
    clearance = min(_leg_cpa((uav.x_km, uav.y_km), point, 0.2, e) for e in ENEMIES)
    assert clearance >= paper.rules.threat_radius_km


def test_far_from_enemies_a_holding_point_keeps_its_margin_from_the_edge(paper):
    """The racetrack: with nothing near, a point is never taken inside the holding margin."""
    p = paper.planner
    uav = OwnState("U", 0.0, -8.0, -math.pi / 2, "E")
    far = (EnemyState("E", 0.0, 9.0),)
    point = holding_point(
        (uav.x_km, uav.y_km), uav.heading_rad, far, 0.2, p.holding_radius_km,
        HALF_WIDTH_KM - p.holding_margin_km, safe_km=paper.rules.threat_radius_km,
        area_half_width_km=HALF_WIDTH_KM - p.aim_margin_km,
    )  # fmt: skip
    assert max(abs(point[0]), abs(point[1])) <= HALF_WIDTH_KM - p.holding_margin_km + 1e-9


def test_a_pincered_uav_gets_a_plan_that_keeps_its_escape(paper):
    """The whole swarm planned at that instant: no plan into a missile range, none without an
    escape from an enemy turning toward it (tiers 0 and 2), though its target lies beyond."""
    params = replace(paper.planner)
    planner = RhcPlanner(paper.rules, params, paper.speed_mps, HALF_WIDTH_KM, seed=1)
    plan = planner.step(Snapshot(22.0, OWN, ENEMIES))
    assert plan.breakdown is not None
    assert plan.breakdown.tiers[TIER_CRITICAL] == 0.0
    assert plan.breakdown.tiers[TIER_ESCAPE] == 0.0


def test_a_holding_leg_keeps_the_escape_when_a_leg_that_does_exists(paper):
    """Heading north 2.3 km from the east edge, an enemy 4.5 km west closing at 206 m/s: the
    leg that is clear of it on its present course (a U-turn to the south, 15 s at 12 deg/s,
    through the enemy's reach if it turns now) breaks the escape tier, and one that does not
    exists (out to the north-east). Ranking by the closest approach alone chose the U-turn; a
    UAV of gen-s7-015 flown so was shot down at t = 105.6 s."""
    p, rules = paper.planner, paper.rules
    uav = (9.0, -1.5)
    enemy = (EnemyState("E", 4.5, -1.5, 0.2, 0.05),)
    check = EscapeCheck(rules.enemy_missile_range_km, 15.0, math.radians(12.0))
    args = (uav, math.pi / 2, enemy, 0.2, p.holding_radius_km, 11.266 - p.holding_margin_km)
    kw = {"safe_km": rules.threat_radius_km, "area_half_width_km": 11.266 - p.aim_margin_km}
    chosen = holding_point(*args, **kw, escape=check)
    assert _escape_deficits(uav, math.pi / 2, [chosen], 0.2, enemy, check) == [0.0]
    blind = holding_point(*args, **kw)
    assert _escape_deficits(uav, math.pi / 2, [blind], 0.2, enemy, check)[0] > 1.0


def test_a_uav_outside_the_area_is_held_back_inside_it(paper):
    """Blown out of the area (fleeing an enemy ranks above the area): 3 km beyond the east
    edge, heading out. No point of the circle lies inside, and no leg from outside can be cut
    at the edge; the candidates clamped into the area bring it back (an empty pool had sent it
    to its own position, and it flew on straight out of the area for good)."""
    p = paper.planner
    point = holding_point(
        (14.3, 0.0), 0.0, (EnemyState("E", -5.0, 0.0),), 0.2, p.holding_radius_km,
        HALF_WIDTH_KM - p.holding_margin_km, safe_km=paper.rules.threat_radius_km,
        area_half_width_km=HALF_WIDTH_KM - p.aim_margin_km,
    )  # fmt: skip
    assert max(abs(point[0]), abs(point[1])) <= HALF_WIDTH_KM - p.holding_margin_km + 1e-9
