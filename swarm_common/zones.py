"""Airspace zones: where the swarm may fly (inclusion) and where it must not (exclusion).

Plain data shared by the scenario (``no_fly:``), the geofence a vehicle holds (MAVLink
``MAV_MISSION_TYPE_FENCE``), the planner (a cost constraint) and the referee (the flown tracks).
Frame: the scenario's local ENU in km, origin at the centre of the mission area.

The semantics are the MAVLink fence's (mavlink-devguide services/mission.md, "Fence"): a point
is allowed when it is outside every exclusion zone and, if there is any inclusion zone, inside
at least one of them.
"""

from __future__ import annotations

from dataclasses import dataclass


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
