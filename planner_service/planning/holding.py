"""Where a UAV whose strike is done waits for the others: a safe point near it.

Flying straight on after its strike takes a UAV out of the area, and flying home takes it
across enemies that are still fighting. Instead it is planned toward the best of K points on a
circle of radius L around it that lie ``margin`` inside the area, or, ranked after those, on the
legs toward the other points cut short at the area's edge (at least L / 2 long).
``holding_point`` ranks them: clear of the live enemies first, then of the other UAVs, then
inside the margin, then near its heading, preferring those no more than 60 deg off, then those
an equal-step path can reach within eq. 1 (``spread_rad``: the turn spread evenly over the turn
at O and the m waypoints, (m + 2) / 2 x max_yaw, 90 deg for m = 4 at 30 deg), then 90 deg (a
U-turn takes 15 s at 12 deg/s), then the largest clearance from the enemies. With no enemy
near, the point is L ahead and inside the margin, so a UAV nearing the edge finds no point
ahead and turns back in good time, flying a racetrack inside the area; with enemies closing
from inland it may fly along the edge instead. The path there is then optimised under the same
constraints as every other. The same points serve a hunting UAV whose approach is blocked
(``rhc.RhcPlanner``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner_service.planning.snapshot import EnemyState
from swarm_common.zones import Airspace, clearance_at, push_out

DIRECTIONS = 72
"""Every 5 deg: near the area's edge the flyable directions are a narrow fan (at 16 directions a
UAV 3.2 km from the edge and heading at it found none, and was sent 91 deg off its heading)."""
AHEAD_RAD = math.radians(60.0)
"""Points this far off the heading come first: a path there can spread its turn over the
waypoints within eq. 1's 30 deg each (about 2 x 60 / (m + 1) = 24 deg for m = 4), and the
vehicle can fly it (the arc's radius, L / (2 sin 60 deg), is 2.9 km for L = 5 km)."""


@dataclass(frozen=True)
class EscapeCheck:
    """The escape tier's test (``terms.escape_term``) for a holding leg: for the first
    ``seconds``, the UAV turning from its heading at ``turn_rate_rad_s`` onto the leg and flying
    it (and then held at its end), at every second t, |p(t) - e_0| >= r + v_e t for every live
    enemy, r = ``missile_km`` plus its track's uncertainty, v_e its speed or ours if slower."""

    missile_km: float
    seconds: float
    turn_rate_rad_s: float


def holding_point(
    position: tuple[float, float],
    heading_rad: float,
    enemies: Sequence[EnemyState],
    speed_kmps: float,
    radius_km: float,
    half_width_km: float,
    spread_rad: float = math.pi / 2,
    companions: Sequence[EnemyState] = (),
    spacing_km: float = 0.0,
    safe_km: float = 0.0,
    area_half_width_km: float | None = None,
    escape: EscapeCheck | None = None,
    airspaces: Sequence[Airspace] = (),
    zone_margin_km: float = 0.0,
) -> tuple[float, float]:
    """The best candidate, compared in the planner's order of what a miss costs in flight:
    first, with ``escape``, how far its leg breaks the escape tier (``EscapeCheck``: a leg that
    runs into the area's edge with an enemy behind breaks it), then how far its leg comes
    inside ``safe_km`` of a live enemy (flying on at constant velocity), then how far inside
    ``spacing_km`` of a companion (another own UAV, flying on at its velocity), then inside the
    margin or not, then how far off the heading it lies (within 60 deg, within ``spread_rad``,
    within 90 deg, beyond), then the largest clearance from the enemies. Two UAVs done near
    each other were sent to points 500 m apart, and only bending their paths past eq. 1 kept
    them d_min apart; spacing before enemies lost one UAV to a live enemy.

    With ``area_half_width_km``, points between ``half_width_km`` and the area's edge are
    candidates too (their leg cut short at the area's edge, kept if at least L / 2 long), ranked
    after those inside the margin: the margin keeps the racetrack, but a UAV 3 km from the edge
    with enemies closing from inland must be free to fly along the edge (one sent inland
    instead was shot down between two of them), as long as it is not pinned against it.

    With ``airspaces`` (no-fly zones, fences), right after the enemies: how far its leg, flown
    straight, comes within ``zone_margin_km`` of an exclusion zone or of leaving the inclusions
    (a UAV sent to hold across a zone flew into it, its turn radius too wide to get out once
    the leg was set); the point chosen is then pushed out of any zone (``zones.push_out``)."""
    live = [e for e in enemies if e.alive]
    around = [_candidate(position, radius_km, k) for k in range(DIRECTIONS)]
    inside = [c for c in around if max(abs(c[0]), abs(c[1])) <= half_width_km]
    if area_half_width_km is None:
        pool = inside or [_clamp(c, half_width_km) for c in around]
    else:
        edge = [_clipped(position, c, area_half_width_km) for c in around]
        pool = inside + [c for c in edge if c is not None and c not in inside and
                         math.dist(position, c) >= radius_km / 2.0]  # fmt: skip
        pool = pool or [_clamp(c, half_width_km) for c in around]  # outside: back in

    deficits = _escape_deficits(position, heading_rad, pool, speed_kmps, live, escape)
    trapped = dict(zip(pool, deficits, strict=True))
    zoned = dict(zip(pool, _zone_deficits(position, pool, airspaces, zone_margin_km),
                     strict=True))  # fmt: skip

    def key(point: tuple[float, float]) -> tuple[float, float, float, float, bool, int, float]:
        clearance = min((_leg_cpa(position, point, speed_kmps, e) for e in live), default=math.inf)
        spacing = min(
            (_leg_cpa(position, point, speed_kmps, o) for o in companions), default=math.inf
        )
        off = _off_heading(position, point, heading_rad)
        turn = 0 if off <= AHEAD_RAD else 1 if off <= spread_rad else 2 if off <= math.pi / 2 else 3
        margin = max(abs(point[0]), abs(point[1])) > half_width_km
        return (trapped[point], max(safe_km - clearance, 0.0), zoned[point],
                max(spacing_km - spacing, 0.0), margin, turn, -clearance)  # fmt: skip

    best = min(pool, key=key) if pool else position
    if not airspaces:
        return best
    half = half_width_km if area_half_width_km is None else area_half_width_km
    return push_out(tuple(airspaces), best[0], best[1], zone_margin_km, half)


ZONE_STEP_KM = 0.1


def _zone_deficits(
    position: tuple[float, float],
    points: Sequence[tuple[float, float]],
    airspaces: Sequence[Airspace],
    margin_km: float,
) -> list[float]:
    """Per point, how far the straight leg to it (sampled every 100 m) comes inside
    ``margin_km`` of what the airspaces allow, at its worst; zeros without zones."""
    if not any(airspaces) or not points:
        return [0.0] * len(points)
    ends = np.array(points)
    length = float(np.hypot(*(ends - np.array(position)).T).max())
    f = np.linspace(0.0, 1.0, max(2, int(length / ZONE_STEP_KM) + 1))
    x = position[0] + f[None, :] * (ends[:, 0:1] - position[0])
    y = position[1] + f[None, :] * (ends[:, 1:2] - position[1])
    worst = np.full(len(points), np.inf)
    for a in airspaces:
        if a:
            worst = np.minimum(worst, clearance_at(a, x, y).min(axis=1))
    return [float(d) for d in np.maximum(margin_km - worst, 0.0)]


def _escape_deficits(
    position: tuple[float, float],
    heading_rad: float,
    points: Sequence[tuple[float, float]],
    speed_kmps: float,
    enemies: Sequence[EnemyState],
    escape: EscapeCheck | None,
) -> list[float]:
    """Per point, the sum over enemies and seconds of r + v_e t - |p(t) - e_0| where positive
    (``EscapeCheck``); zeros without a check, an enemy or a point."""
    if escape is None or not enemies or not points or escape.seconds < 1.0:
        return [0.0] * len(points)
    start = np.array(position)
    ends = np.array(points)  # (P, 2)
    bearing = np.arctan2(ends[:, 1] - start[1], ends[:, 0] - start[0])
    left = np.hypot(*(ends - start).T)  # km still to fly on each leg
    heading = np.full(len(points), heading_rad)
    at = np.repeat(start[None], len(points), axis=0)
    foes = np.array([(e.x_km, e.y_km) for e in enemies])  # (K, 2)
    reach = np.array([escape.missile_km + e.uncertainty_km for e in enemies])
    speed = np.maximum(np.hypot([e.vx_kmps for e in enemies], [e.vy_kmps for e in enemies]),
                       speed_kmps)  # fmt: skip
    deficit = np.zeros(len(points))
    for t in range(1, int(escape.seconds) + 1):
        off = (bearing - heading + math.pi) % (2.0 * math.pi) - math.pi
        heading = heading + np.clip(off, -escape.turn_rate_rad_s, escape.turn_rate_rad_s)
        step = np.minimum(speed_kmps, left)
        left = left - step
        at = at + step[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
        gap = np.hypot(at[:, None, 0] - foes[None, :, 0], at[:, None, 1] - foes[None, :, 1])
        deficit += np.maximum(reach + speed * t - gap, 0.0).sum(axis=1)
    return [float(x) for x in deficit]


def _candidate(position: tuple[float, float], radius: float, k: int) -> tuple[float, float]:
    angle = 2.0 * math.pi * k / DIRECTIONS
    return (position[0] + radius * math.cos(angle), position[1] + radius * math.sin(angle))


def _clipped(
    start: tuple[float, float], end: tuple[float, float], half: float
) -> tuple[float, float] | None:
    """The leg start -> end cut where it leaves the square |x|, |y| <= half; None if the start
    is outside it."""
    if max(abs(start[0]), abs(start[1])) > half:
        return None
    f = 1.0
    for a, b in ((start[0], end[0]), (start[1], end[1])):
        if abs(b) > half:
            f = min(f, (math.copysign(half, b) - a) / (b - a))
    return (start[0] + f * (end[0] - start[0]), start[1] + f * (end[1] - start[1]))


def _clamp(p: tuple[float, float], half: float) -> tuple[float, float]:
    return (min(max(p[0], -half), half), min(max(p[1], -half), half))


def _off_heading(p: tuple[float, float], q: tuple[float, float], heading: float) -> float:
    bearing = math.atan2(q[1] - p[1], q[0] - p[0])
    return abs((bearing - heading + math.pi) % (2.0 * math.pi) - math.pi)


def _leg_cpa(
    start: tuple[float, float], end: tuple[float, float], speed: float, e: EnemyState
) -> float:
    """Closest approach between the straight leg start -> end flown at ``speed`` and the enemy."""
    dx, dy = end[0] - start[0], end[1] - start[1]
    length = math.hypot(dx, dy)
    duration = length / speed if speed > 0 else 0.0
    vx = dx / duration - e.vx_kmps if duration > 0 else -e.vx_kmps
    vy = dy / duration - e.vy_kmps if duration > 0 else -e.vy_kmps
    rx, ry = start[0] - e.x_km, start[1] - e.y_km
    vv = vx * vx + vy * vy
    t = 0.0 if vv == 0 else min(max(-(rx * vx + ry * vy) / vv, 0.0), duration)
    return math.hypot(rx + vx * t, ry + vy * t)
