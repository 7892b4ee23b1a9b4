"""Airspace zones: where the swarm may fly (inclusion) and where it must not (exclusion).

Plain data shared by the scenario (``no_fly:``), the geofence a vehicle holds (MAVLink
``MAV_MISSION_TYPE_FENCE``), the planner (a cost constraint) and the referee (the flown tracks).
Frame: the scenario's local ENU in km, origin at the centre of the mission area.

The semantics are the MAVLink fence's (mavlink-devguide services/mission.md, "Fence"): a point
is allowed when it is outside every exclusion zone and, if there is any inclusion zone, inside
at least one of them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class CircleZone:
    x_km: float
    y_km: float
    radius_km: float
    inclusion: bool = False  # False: an exclusion (no-fly) zone


@dataclass(frozen=True)
class PolygonZone:
    vertices_km: tuple[tuple[float, float], ...]  # >= 3, in order, not closed (last != first)
    inclusion: bool = False


Zone = CircleZone | PolygonZone


@dataclass(frozen=True)
class Airspace:
    """The zones one vehicle (or the whole scenario) is held to; empty: no constraint."""

    zones: tuple[Zone, ...] = ()

    @property
    def exclusions(self) -> tuple[Zone, ...]:
        return tuple(z for z in self.zones if not z.inclusion)

    @property
    def inclusions(self) -> tuple[Zone, ...]:
        return tuple(z for z in self.zones if z.inclusion)

    def __bool__(self) -> bool:
        return bool(self.zones)


def airspace_from_dict(d: Mapping[str, Any]) -> Airspace:
    """The inverse of ``dataclasses.asdict`` on an Airspace (as the truth log writes them):
    a zone with ``radius_km`` is a circle, one with ``vertices_km`` a polygon."""
    zones: list[Zone] = []
    for z in d.get("zones", ()):
        inclusion = bool(z.get("inclusion", False))
        if "radius_km" in z:
            zones.append(CircleZone(float(z["x_km"]), float(z["y_km"]), float(z["radius_km"]),
                                    inclusion))  # fmt: skip
        else:
            vertices = tuple((float(x), float(y)) for x, y in z["vertices_km"])
            zones.append(PolygonZone(vertices, inclusion))
    return Airspace(tuple(zones))


# -- plain geometry on the zones (the scenario's checks, the referee, aim points) -------------
# The planner's cost has its own compiled form of the same measures (planning/terms.zone_term);
# these are for one point at a time, in float64.


def _segment_distance(
    px: float, py: float, ax: float, ay: float, bx: float, by: float
) -> float:
    """Distance from (px, py) to the segment a-b (clamped foot point)."""
    dx, dy = bx - ax, by - ay
    ll = dx * dx + dy * dy
    u = 0.0 if ll <= 0.0 else min(max(((px - ax) * dx + (py - ay) * dy) / ll, 0.0), 1.0)
    return math.hypot(px - ax - u * dx, py - ay - u * dy)


def polygon_edges(
    vertices: tuple[tuple[float, float], ...],
) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The closed polygon's edges, last vertex back to the first."""
    return [(vertices[i], vertices[(i + 1) % len(vertices)]) for i in range(len(vertices))]


def inside_polygon(vertices: tuple[tuple[float, float], ...], x: float, y: float) -> bool:
    """Even-odd rule (a ray toward +x): right for non-convex polygons too."""
    inside = False
    for (x0, y0), (x1, y1) in polygon_edges(vertices):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def signed_distance(zone: Zone, x: float, y: float) -> float:
    """km from the zone's boundary: negative inside the zone, positive outside it."""
    if isinstance(zone, CircleZone):
        return math.hypot(x - zone.x_km, y - zone.y_km) - zone.radius_km
    d = min(_segment_distance(x, y, *a, *b) for a, b in polygon_edges(zone.vertices_km))
    return -d if inside_polygon(zone.vertices_km, x, y) else d


def zone_clearance(zone: Zone, x: float, y: float) -> float:
    """km (x, y) keeps clear of one zone: outside an exclusion, inside an inclusion (negative:
    the wrong side of its boundary, by that much)."""
    sd = signed_distance(zone, x, y)
    return -sd if zone.inclusion else sd


def clearance_km(airspace: Airspace, x: float, y: float) -> float:
    """How far (x, y) is inside what the airspace allows (positive: allowed, by that much;
    negative: how deep it is in an exclusion zone or how far outside the inclusions). An empty
    airspace allows everything: infinity."""
    clear = math.inf
    for z in airspace.exclusions:
        clear = min(clear, signed_distance(z, x, y))
    inclusions = airspace.inclusions
    if inclusions:
        clear = min(clear, max(-signed_distance(z, x, y) for z in inclusions))
    return clear


def allowed(airspace: Airspace, x: float, y: float) -> bool:
    return clearance_km(airspace, x, y) >= 0.0


def segments_cross(
    a: tuple[float, float], b: tuple[float, float], c: tuple[float, float],
    d: tuple[float, float],
) -> bool:  # fmt: skip
    """Whether segments a-b and c-d share a point (touching and collinear overlap count)."""

    def orient(p: tuple[float, float], q: tuple[float, float], r: tuple[float, float]) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    def on(p: tuple[float, float], q: tuple[float, float], r: tuple[float, float]) -> bool:
        return (min(p[0], q[0]) <= r[0] <= max(p[0], q[0])
                and min(p[1], q[1]) <= r[1] <= max(p[1], q[1]))  # fmt: skip

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if ((o1 > 0 and o2 < 0) or (o1 < 0 and o2 > 0)) and (
        (o3 > 0 and o4 < 0) or (o3 < 0 and o4 > 0)
    ):
        return True
    return ((o1 == 0 and on(a, b, c)) or (o2 == 0 and on(a, b, d))
            or (o3 == 0 and on(c, d, a)) or (o4 == 0 and on(c, d, b)))  # fmt: skip


def self_intersection(vertices: tuple[tuple[float, float], ...]) -> tuple[int, int] | None:
    """The first two non-adjacent edges (by their first vertex's index) that touch or cross;
    None for a simple polygon."""
    edges = polygon_edges(vertices)
    n = len(edges)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # adjacent through the closing vertex
            if segments_cross(*edges[i], *edges[j]):
                return i, j
    return None


def push_out(
    airspaces: tuple[Airspace, ...], x: float, y: float, margin_km: float, half_width_km: float
) -> tuple[float, float]:
    """The nearest point to (x, y) (searched on rings every 100 m out to 20 km, 72 directions)
    that every airspace allows with ``margin_km`` to spare and that lies within
    ±``half_width_km``; (x, y) itself when it already is, or when none is found."""

    def ok(px: float, py: float) -> bool:
        return max(abs(px), abs(py)) <= half_width_km and all(
            clearance_km(a, px, py) >= margin_km for a in airspaces if a
        )

    if not any(airspaces) or ok(x, y):
        return (x, y)
    for ring in range(1, 201):
        r = 0.1 * ring
        for k in range(72):
            angle = 2.0 * math.pi * k / 72
            px, py = x + r * math.cos(angle), y + r * math.sin(angle)
            if ok(px, py):
                return (px, py)
    return (x, y)


def clearance_at(airspace: Airspace, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``clearance_km`` at many points at once (arrays of one shape); inf where nothing holds."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    clear = np.full(x.shape, np.inf)
    best_inside = np.full(x.shape, -np.inf)
    for z in airspace.zones:
        sd = _signed_at(z, x, y)
        if z.inclusion:
            best_inside = np.maximum(best_inside, -sd)
        else:
            clear = np.minimum(clear, sd)
    if airspace.inclusions:
        clear = np.minimum(clear, best_inside)
    return clear


def _signed_at(zone: Zone, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    if isinstance(zone, CircleZone):
        return np.hypot(x - zone.x_km, y - zone.y_km) - zone.radius_km
    d = np.full(x.shape, np.inf)
    inside = np.zeros(x.shape, dtype=bool)
    for (x0, y0), (x1, y1) in polygon_edges(zone.vertices_km):
        ex, ey = x1 - x0, y1 - y0
        ll = max(ex * ex + ey * ey, 1e-18)
        u = np.clip(((x - x0) * ex + (y - y0) * ey) / ll, 0.0, 1.0)
        d = np.minimum(d, np.hypot(x - x0 - u * ex, y - y0 - u * ey))
        if y0 != y1:
            crosses = ((y0 > y) != (y1 > y)) & (x < x0 + (y - y0) * ex / ey)
            inside ^= crosses
    return np.where(inside, -d, d)
