"""A MAVLink geofence (``MAV_MISSION_TYPE_FENCE`` items) <-> the zones of an ``Airspace``.

The items (mavlink-devguide services/mission.md and common.xml MAV_CMD 5000-5004), each one
MISSION_ITEM_INT with x/y = latitude/longitude in degE7 in a global frame:
- 5001 / 5002 POLYGON_VERTEX_INCLUSION / _EXCLUSION: one item per vertex, sent in a run, each with
  param1 = the polygon's vertex count (>= 3, the same on every vertex of the run);
- 5003 / 5004 CIRCLE_INCLUSION / _EXCLUSION: param1 = radius in metres;
- 5000 RETURN_POINT: at most one; kept as a point, not a zone (rally points do its job here).
param2 of the inclusion commands is the spec's inclusion group; neither ArduPilot (AC_PolyFenceItem
has no group) nor PX4 (mission_fence_point_s has none) stores it, so it is carried but not used.

Which points an inclusion set allows differs between autopilots, so ``held_to`` says it per
autopilot: PX4 (navigator/geofence.cpp checkPolygons) allows a point inside ANY inclusion zone;
ArduPilot (AC_PolyFence_loader::breached) by default requires ALL of them (the intersection; the
union only with FENCE_OPTIONS INCLUSION_UNION). The zones of ``swarm_common.zones`` mean the
union, so the intersection is expressed as one Airspace per inclusion zone. Any other autopilot
(MAV_AUTOPILOT_GENERIC: the spec's groups, a union of intersections that a tuple of Airspaces
cannot express in general) is held to the intersection too: the stricter reading, inside every
zone is inside any group.

Parsing is strict: a fence that cannot be read whole is refused with ``FenceError`` (which item,
why), never half taken. Pure functions; no MAVLink transport here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from swarm_common import geo, zones
from swarm_common.scenario import GeoOrigin
from swarm_common.zones import Airspace, CircleZone, PolygonZone, Zone

RETURN_POINT = 5000  # MAV_CMD_NAV_FENCE_RETURN_POINT
POLYGON_INCLUSION = 5001  # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
POLYGON_EXCLUSION = 5002  # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_INCLUSION = 5003  # MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
CIRCLE_EXCLUSION = 5004  # MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
FENCE_COMMANDS = frozenset(
    {RETURN_POINT, POLYGON_INCLUSION, POLYGON_EXCLUSION, CIRCLE_INCLUSION, CIRCLE_EXCLUSION}
)
_POLYGONS = frozenset({POLYGON_INCLUSION, POLYGON_EXCLUSION})
_CIRCLES = frozenset({CIRCLE_INCLUSION, CIRCLE_EXCLUSION})

MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FENCE_FRAMES = frozenset(
    {MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_INT,
     MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
)  # fmt: skip
"""Frames whose x/y are latitude/longitude (what both autopilots accept for fence items)."""

MAX_DISTANCE_KM = 200.0
"""A fence point further than this from the origin is a typo or a wrong file, not our airspace:
the mission area is +-10 km and the local frame is a flat-earth one."""


class FenceError(ValueError):
    """A fence that cannot be taken: ``seq`` names the first offending item (None: the whole)."""

    def __init__(self, seq: int | None, reason: str) -> None:
        super().__init__(f"fence item {seq}: {reason}" if seq is not None else f"fence: {reason}")
        self.seq = seq
        self.reason = reason


class FenceItemLike(Protocol):
    """What is read of a MISSION_ITEM_INT (the sim's and the daemon's item types both have it)."""

    @property
    def seq(self) -> int: ...
    @property
    def frame(self) -> int: ...
    @property
    def command(self) -> int: ...
    @property
    def param1(self) -> float: ...
    @property
    def param2(self) -> float: ...
    @property
    def x(self) -> int: ...
    @property
    def y(self) -> int: ...


@dataclass(frozen=True)
class FenceItem:
    """One fence item to send (MISSION_ITEM_INT fields that carry the fence)."""

    seq: int
    command: int
    param1: float
    x: int  # latitude degE7
    y: int  # longitude degE7
    frame: int = MAV_FRAME_GLOBAL_INT
    param2: float = 0.0


@dataclass(frozen=True)
class Fence:
    """A fence read from its items: the zones (local km) and the return point, if any."""

    airspace: Airspace
    return_point_km: tuple[float, float] | None = None

    @property
    def zone_count(self) -> int:
        return len(self.airspace.zones)


# --- items -> zones ---------------------------------------------------------------------------


def parse_fence(
    items: Sequence[FenceItemLike], origin: GeoOrigin, max_distance_km: float = MAX_DISTANCE_KM
) -> Fence:
    """The fence these items (in seq order) describe; raises FenceError on the first bad item."""
    for i, it in enumerate(items):
        if int(it.seq) != i:
            raise FenceError(int(it.seq), f"out of order (expected seq {i})")
    zones: list[Zone] = []
    return_point: tuple[float, float] | None = None
    i = 0
    while i < len(items):
        it = items[i]
        _check_item(it)
        command = int(it.command)
        if command in _POLYGONS:
            run = _polygon_run(items, i)
            vertices = tuple(_local(v, origin, max_distance_km) for v in run)
            _check_polygon(vertices, int(run[0].seq))
            zones.append(PolygonZone(vertices, inclusion=command == POLYGON_INCLUSION))
            i += len(run)
            continue
        point = _local(it, origin, max_distance_km)
        if command in _CIRCLES:
            zones.append(CircleZone(point[0], point[1], float(it.param1) / 1000.0,
                                    inclusion=command == CIRCLE_INCLUSION))  # fmt: skip
        else:  # the return point
            if return_point is not None:
                raise FenceError(int(it.seq), "a second return point (only one is allowed)")
            return_point = point
        i += 1
    return Fence(Airspace(tuple(zones)), return_point)


def _check_item(it: FenceItemLike) -> None:
    seq, command = int(it.seq), int(it.command)
    if command not in FENCE_COMMANDS:
        raise FenceError(seq, f"command {command} is not a fence command (5000-5004)")
    if int(it.frame) not in FENCE_FRAMES:
        raise FenceError(seq, f"frame {int(it.frame)} is not a global (lat/lon) frame")
    p1 = float(it.param1)
    if command in _CIRCLES and not (math.isfinite(p1) and p1 > 0.0):
        raise FenceError(seq, f"circle radius {p1} m is not positive")


def _polygon_run(items: Sequence[FenceItemLike], start: int) -> Sequence[FenceItemLike]:
    """The vertices of the polygon whose first vertex is ``items[start]``."""
    first = items[start]
    command, p1 = int(first.command), float(first.param1)
    if not (math.isfinite(p1) and p1 == int(p1) and p1 >= 3):
        raise FenceError(int(first.seq), f"vertex count {p1} (param1) is not an integer >= 3")
    count = int(p1)
    run = items[start : start + count]
    for v in run:
        if int(v.command) != command or float(v.param1) != p1:
            raise FenceError(
                int(v.seq),
                f"polygon from item {int(first.seq)} has {count} vertices, but this item is "
                f"command {int(v.command)} with vertex count {float(v.param1):g}",
            )
        _check_item(v)
    if len(run) < count:
        raise FenceError(int(first.seq), f"polygon of {count} vertices has only {len(run)} items")
    return run


def _local(it: FenceItemLike, origin: GeoOrigin, max_distance_km: float) -> tuple[float, float]:
    seq, lat, lon = int(it.seq), int(it.x) / 1e7, int(it.y) / 1e7
    if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
        raise FenceError(seq, f"latitude/longitude {lat}, {lon} out of range")
    p = _on_plane(lat, lon, origin)
    if not (math.isfinite(p.x_km) and math.isfinite(p.y_km)):
        raise FenceError(seq, "position is not finite")
    distance = math.hypot(p.x_km, p.y_km)
    if distance > max_distance_km:
        raise FenceError(
            seq, f"{distance:.1f} km from the origin (more than {max_distance_km:g} km)"
        )
    return p.x_km, p.y_km


def _on_plane(lat: float, lon: float, origin: GeoOrigin) -> geo.LocalPoint:
    """The local-frame point at height 0 (on the tangent plane) under lat/lon: a fence has no
    altitude, and the plane's point lies above the origin's altitude by the Earth's curvature
    (10 m at 11 km), so the height is refined twice, as ``fence_items`` wrote it."""
    alt = origin.alt_m
    for _ in range(2):
        p = geo.to_local(geo.GeoPoint(lat, lon, alt), origin)
        alt = geo.to_geodetic(geo.LocalPoint(p.x_km, p.y_km, 0.0), origin).alt_m
    return geo.to_local(geo.GeoPoint(lat, lon, alt), origin)


def _check_polygon(vertices: Sequence[tuple[float, float]], seq: int) -> None:
    """Spec: 'the polygon must not be self-intersecting'; nor may it be flat."""
    crossing = zones.self_intersection(tuple(vertices))
    if crossing is not None:
        raise FenceError(seq, f"polygon is self-intersecting (edges {crossing[0]} and "
                              f"{crossing[1]} meet)")  # fmt: skip
    n = len(vertices)
    perimeter = sum(math.dist(vertices[k], vertices[(k + 1) % n]) for k in range(n))
    # Scale-free: thinner than a 2 km x 16 cm sliver (degE7 rounding alone is 1 cm).
    if abs(_signed_area(vertices)) <= 1e-5 * perimeter**2:
        raise FenceError(seq, "polygon has no area (its vertices are collinear or repeated)")


def _signed_area(v: Sequence[tuple[float, float]]) -> float:
    n = len(v)
    return 0.5 * sum(v[k][0] * v[(k + 1) % n][1] - v[(k + 1) % n][0] * v[k][1] for k in range(n))


# --- zones -> items ---------------------------------------------------------------------------


def fence_items(
    airspace: Airspace, origin: GeoOrigin, return_point_km: tuple[float, float] | None = None
) -> list[FenceItem]:
    """The items that upload ``airspace`` (return point first, as MAVProxy writes it)."""
    out: list[FenceItem] = []

    def add(command: int, param1: float, x_km: float, y_km: float) -> None:
        g = geo.to_geodetic(geo.LocalPoint(x_km, y_km, 0.0), origin)
        out.append(FenceItem(len(out), command, param1, round(g.lat_deg * 1e7),
                             round(g.lon_deg * 1e7)))  # fmt: skip

    if return_point_km is not None:
        add(RETURN_POINT, 0.0, *return_point_km)
    for z in airspace.zones:
        if isinstance(z, CircleZone):
            add(CIRCLE_INCLUSION if z.inclusion else CIRCLE_EXCLUSION, z.radius_km * 1000.0,
                z.x_km, z.y_km)  # fmt: skip
        else:
            command = POLYGON_INCLUSION if z.inclusion else POLYGON_EXCLUSION
            for x, y in z.vertices_km:
                add(command, float(len(z.vertices_km)), x, y)
    return out


# --- what a vehicle is held to ----------------------------------------------------------------

INCLUSION_UNION = "union"  # PX4: inside any inclusion zone
INCLUSION_INTERSECTION = "intersection"  # ArduPilot's default: inside every inclusion zone


def held_to(airspace: Airspace, inclusion_rule: str) -> tuple[Airspace, ...]:
    """The airspaces (each held on its own) that a fence means under ``inclusion_rule``.

    Union: the fence as one Airspace. Intersection: the exclusions with the first inclusion,
    then one Airspace per further inclusion zone, so that every one of them must hold.
    """
    if not airspace:
        return ()
    inclusions = airspace.inclusions
    if inclusion_rule == INCLUSION_UNION or len(inclusions) <= 1:
        return (airspace,)
    first = Airspace((*airspace.exclusions, inclusions[0]))
    return (first, *(Airspace((z,)) for z in inclusions[1:]))


def inclusion_rule_for(autopilot: int | None) -> str:
    """The rule of a HEARTBEAT.autopilot: PX4 (12) unites; ArduPilot, and anything not known
    to unite, intersects (the stricter reading: a plan inside every zone is inside any)."""
    return INCLUSION_UNION if autopilot == 12 else INCLUSION_INTERSECTION


def allowed(point: tuple[float, float], airspaces: Sequence[Airspace]) -> bool:
    """Whether ``point`` (km) satisfies every airspace (swarm_common.zones.allowed, each)."""
    return all(zones.allowed(a, *point) for a in airspaces)


def contains(zone: Zone, point: tuple[float, float]) -> bool:
    """Point in zone (its boundary counts as inside)."""
    return zones.signed_distance(zone, *point) <= 0.0
