"""A silent UAV is flown on along its mission, and the planner keeps clear of that path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner_service.planning.rhc import build_problem
from planner_service.planning.snapshot import OwnState, Snapshot
from planner_service.silent_track import RUN_OUT_KM, fly_along, predicted_path
from swarm_common.scenario import Scenario


def test_flies_on_along_the_remaining_waypoints() -> None:
    wps = [(0.0, 10.0), (10.0, 10.0), (10.0, 0.0)]
    # Heard at (0, 5) flying to waypoint 0; 8 km later it has turned the corner at (0, 10).
    path = predicted_path((0.0, 5.0), age_s=40.0, speed_kmps=0.2, waypoints=wps, current=0)
    assert path[0] == pytest.approx((3.0, 10.0))
    assert path[1:3] == ((10.0, 10.0), (10.0, 0.0))
    assert path[-1] == pytest.approx((10.0, -RUN_OUT_KM))  # straight on past the end


def test_past_the_end_it_flies_straight_on() -> None:
    path = fly_along([(0.0, 0.0), (1.0, 0.0)], 5.0)
    assert path[0] == pytest.approx((5.0, 0.0))
    assert math.isclose(path[-1][0], 1.0 + RUN_OUT_KM)


def test_zero_age_starts_where_last_heard() -> None:
    path = predicted_path((1.0, 1.0), 0.0, 0.2, [(5.0, 1.0)], current=0)
    assert path[0] == (1.0, 1.0) and path[1] == (5.0, 1.0)


def test_planner_gets_the_predicted_path_as_fixed_track(
    snapshot0: Snapshot, paper: Scenario
) -> None:
    silent = snapshot0.own[1]
    route = ((silent.x_km, silent.y_km), (silent.x_km + 3.0, silent.y_km + 4.0), (0.0, 0.0))
    own = tuple(
        OwnState(u.id, u.x_km, u.y_km, u.heading_rad, u.target, heard=False, predicted_path=route)
        if u.id == silent.id
        else u
        for u in snapshot0.own
    )
    snap = Snapshot(snapshot0.t_s, own, snapshot0.enemies)
    planned = [u for u in own if u.heard]
    p = build_problem(snap, planned, paper.rules, paper.planner, paper.speed_mps / 1000, 50.0)
    assert len(p.fixed) == 1
    np.testing.assert_allclose(p.fixed[0].x, [r[0] for r in route])
    np.testing.assert_allclose(p.fixed[0].y, [r[1] for r in route])
    # Without a prediction it is the straight track along its heading, as before.
    plain = Snapshot(snap.t_s, tuple(
        OwnState(u.id, u.x_km, u.y_km, u.heading_rad, u.target, heard=u.heard) for u in own
    ), snap.enemies)  # fmt: skip
    q = build_problem(plain, planned, paper.rules, paper.planner, paper.speed_mps / 1000, 50.0)
    assert len(q.fixed[0].x) == 2
    assert math.isclose(
        math.atan2(q.fixed[0].y[1] - q.fixed[0].y[0], q.fixed[0].x[1] - q.fixed[0].x[0]),
        silent.heading_rad,
    )
