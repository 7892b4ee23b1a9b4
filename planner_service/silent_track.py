"""Where a silent UAV is: flown on along the mission it accepted from us, not in a straight line.

A UAV whose link drops out keeps flying the mission it holds (the autopilot does not need the
ground). The service knows that mission (``MissionRecord``) and the item it was flying when last
heard (MISSION_CURRENT), so it predicts the UAV's position by flying the last heard position on
along the rest of the mission at the common speed, and hands the planner the remaining polyline
as a fixed track to keep the others separated from. Past the mission's end it is assumed to fly
straight on along the last leg (a loiter is not modelled).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

from planner_service.planning.snapshot import OwnState

Point = tuple[float, float]
RUN_OUT_KM = 20.0  # beyond the last waypoint, straight on this far (as rhc.FIXED_TRACK_KM)


def remaining_route(position: Point, waypoints: Sequence[Point], current: int) -> list[Point]:
    """The polyline still to fly: the position, then waypoint ``current`` onwards."""
    current = min(max(current, 0), len(waypoints))
    return [position, *waypoints[current:]]


def fly_along(route: Sequence[Point], distance_km: float) -> list[Point]:
    """The route after flying ``distance_km`` along it, extended straight past its end."""
    route = _extended(route)
    left = max(distance_km, 0.0)
    for i in range(len(route) - 1):
        (x0, y0), (x1, y1) = route[i], route[i + 1]
        leg = math.hypot(x1 - x0, y1 - y0)
        if left <= leg or i == len(route) - 2:
            f = 0.0 if leg == 0.0 else min(left / leg, 1.0)
            here = (x0 + f * (x1 - x0), y0 + f * (y1 - y0))
            return [here, *route[i + 1 :]]
        left -= leg
    return list(route)


def _extended(route: Sequence[Point]) -> list[Point]:
    pts = list(route)
    if len(pts) < 2:
        return pts
    (x0, y0), (x1, y1) = pts[-2], pts[-1]
    leg = math.hypot(x1 - x0, y1 - y0)
    if leg > 0.0:
        pts.append((x1 + RUN_OUT_KM * (x1 - x0) / leg, y1 + RUN_OUT_KM * (y1 - y0) / leg))
    return pts


def predicted_path(
    last_heard: Point, age_s: float, speed_kmps: float, waypoints: Sequence[Point], current: int
) -> tuple[Point, ...]:
    """The silent UAV's path from now: last heard position flown on ``age_s`` along the rest of
    its mission (``current`` = index into ``waypoints`` of the item it was flying to)."""
    route = remaining_route(last_heard, waypoints, current)
    if len(route) < 2:
        return (last_heard,)
    return tuple(fly_along(route, speed_kmps * age_s))


def flown_on(
    uav: OwnState,
    last_heard: Point,
    age_s: float,
    speed_kmps: float,
    waypoints: Sequence[Point],
    current: int,
) -> OwnState:
    """The silent UAV where ``predicted_path`` has it now, with that path to keep clear of (a
    path of one point, no mission: straight on along its heading, ``rhc._fixed_track``)."""
    path = predicted_path(last_heard, age_s, speed_kmps, waypoints, current)
    return replace(uav, x_km=path[0][0], y_km=path[0][1], predicted_path=path)
