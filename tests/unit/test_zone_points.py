"""No-fly zones outside the cost: holding points and aim points keep out of them, and the
subproblems of a decomposed cycle keep their UAVs' zones."""

from __future__ import annotations

import math

import numpy as np

from planner_service.planning.cost import breakdown
from planner_service.planning.decompose import subproblem
from planner_service.planning.holding import holding_point
from planner_service.planning.rhc import aim_for, build_problem
from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot
from swarm_common.scenario import PlannerParams, Rules
from swarm_common.zones import Airspace, CircleZone, PolygonZone, allowed, clearance_km

WALL = Airspace((PolygonZone(((3.0, -3.0), (4.0, -3.0), (4.0, 3.0), (3.0, 3.0))),))


def test_a_holding_point_is_not_sent_across_a_zone():
    # Heading east with nothing else near, the point 5 km ahead is the natural choice; a wall
    # across that leg sends it elsewhere, and the leg keeps the margin.
    free = holding_point((0.0, 0.0), 0.0, (), 0.2, 5.0, 8.0)
    assert free == (5.0, 0.0)
    held = holding_point((0.0, 0.0), 0.0, (), 0.2, 5.0, 8.0, airspaces=(WALL,),
                         zone_margin_km=0.1)  # fmt: skip
    assert held != free
    leg = np.linspace(0.0, 1.0, 200)
    assert all(clearance_km(WALL, held[0] * f, held[1] * f) >= 0.1 for f in leg)


def test_an_aim_point_in_a_zone_is_pushed_out():
    # The target sits in a no-fly zone: the path's end T is moved to just outside it.
    zone = Airspace((CircleZone(6.0, 0.0, 1.5),))
    uav = OwnState("U", 0.0, 0.0, 0.0, "E", airspaces=(zone,))
    snap = Snapshot(0.0, (uav,), (EnemyState("E", 6.0, 0.0),))
    params = PlannerParams(target_model="current")
    aim = aim_for(uav, snap, Rules(), params, 0.2, 10.0)
    assert allowed(zone, *aim) and clearance_km(zone, *aim) >= params.zone_margin_km
    assert math.dist(aim, (6.0, 0.0)) < 1.5 + params.zone_margin_km + 0.15
    free = OwnState("U", 0.0, 0.0, 0.0, "E")
    assert aim_for(free, snap, Rules(), params, 0.2, 10.0) == (6.0, 0.0)


def test_subproblems_keep_their_uavs_zones():
    # UAV A is held to the wall, B is not: their paths cross it alike, only A's is infeasible,
    # in the whole problem and in each part.
    a = OwnState("A", 0.0, 0.0, 0.0, "EA", airspaces=(WALL,))
    b = OwnState("B", 0.0, 8.0, 0.0, "EB")
    snap = Snapshot(0.0, (a, b), (EnemyState("EA", 9.0, 0.0), EnemyState("EB", 9.0, 8.0)))
    params = PlannerParams(target_model="current")
    p = build_problem(snap, [a, b], Rules(), params, 0.2, 10.0)
    assert len(p.airspaces) == 1 and p.held.tolist() == [[True], [False]]
    straight = np.zeros((2, params.waypoints))
    assert breakdown(p, straight).violations["zone"] > 0
    part_a, part_b = subproblem(p, np.array([0])), subproblem(p, np.array([1]))
    assert breakdown(part_a, straight[:1]).violations["zone"] > 0
    assert breakdown(part_b, straight[1:]).violations["zone"] == 0
    bare = build_problem(Snapshot(0.0, (b,), snap.enemies), [b], Rules(), params, 0.2, 10.0)
    assert bare.airspaces == ()


def test_an_airspace_comes_back_from_its_json_record() -> None:
    """``airspace_from_dict``: what the truth log writes (``asdict``, through JSON) reads back
    equal, circles and polygons, inclusions and exclusions (the judge compares airspaces)."""
    import dataclasses
    import json

    from swarm_common.zones import airspace_from_dict, zone_clearance

    airspace = Airspace((PolygonZone(((-9.0, -9.0), (9.0, -9.0), (0.0, 9.5)), inclusion=True),
                         CircleZone(1.5, -2.25, 0.8)))  # fmt: skip
    record = json.loads(json.dumps(dataclasses.asdict(airspace)))
    assert airspace_from_dict(record) == airspace
    assert airspace_from_dict({"zones": []}) == Airspace() and not airspace_from_dict({})
    inside, outside = airspace.zones
    assert zone_clearance(inside, 0.0, 0.0) > 0.0 > zone_clearance(inside, 0.0, 9.8)
    assert zone_clearance(outside, 1.5, -2.25) == -0.8
