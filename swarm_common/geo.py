"""Local ENU kilometres <-> WGS84, and the one heading conversion of the project.

The planning frame is the paper's: a flat local East-North-Up frame in km whose origin is the
scenario's geodetic origin (x east, y north). Aircraft fly at a height ``up_m`` above that origin.
Every conversion goes through pymap3d's ENU functions with the same ``up_m`` both ways, so a
position survives the round trip exactly (to the float precision), and any client that converts the
reported lat/lon/alt back with pymap3d gets the same x/y.

Headings: the paper measures counter-clockwise from +x (east) in radians; MAVLink ``hdg`` and
ADSB_VEHICLE ``heading`` are clockwise from north in centidegrees (common.xml). The conversion
``compass = (90 - math) mod 360`` lives here and nowhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d

from swarm_common.scenario import GeoOrigin

UINT16_MAX = 65535


@dataclass(frozen=True)
class GeoPoint:
    """A WGS84 position; ``alt_m`` is the ellipsoidal height, reported as MSL altitude."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class LocalPoint:
    """A position in the local frame: km east and north of the origin, metres above it."""

    x_km: float
    y_km: float
    up_m: float = 0.0


def to_geodetic(p: LocalPoint, origin: GeoOrigin) -> GeoPoint:
    """Local ENU (km, km, m) -> WGS84."""
    lat, lon, alt = pymap3d.enu2geodetic(
        p.x_km * 1000.0, p.y_km * 1000.0, p.up_m, origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return GeoPoint(float(lat), float(lon), float(alt))


def to_local(g: GeoPoint, origin: GeoOrigin) -> LocalPoint:
    """WGS84 -> local ENU (km, km, m)."""
    e, n, u = pymap3d.geodetic2enu(
        g.lat_deg, g.lon_deg, g.alt_m, origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return LocalPoint(float(e) / 1000.0, float(n) / 1000.0, float(u))


def height_above_origin(g: GeoPoint, origin: GeoOrigin) -> float:
    """Metres above the origin's altitude: GLOBAL_POSITION_INT.relative_alt (home = origin)."""
    return g.alt_m - origin.alt_m


# --- headings ------------------------------------------------------------------------------


def compass_deg_from_math(heading_rad: float) -> float:
    """Paper heading (rad, ccw from +x) -> compass degrees in [0, 360), clockwise from north."""
    return (90.0 - math.degrees(heading_rad)) % 360.0


def math_from_compass_deg(compass_deg: float) -> float:
    """Compass degrees (cw from north) -> paper heading in rad, folded into [-pi, pi)."""
    a = math.radians(90.0 - compass_deg)
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def compass_cdeg_from_math(heading_rad: float) -> int:
    """Paper heading -> MAVLink ``hdg``/``heading`` centidegrees in [0, 35999]."""
    return round(compass_deg_from_math(heading_rad) * 100.0) % 36000


def math_from_compass_cdeg(cdeg: int) -> float | None:
    """MAVLink centidegrees -> paper heading in rad; None for UINT16_MAX ("unknown")."""
    if cdeg == UINT16_MAX:
        return None
    return math_from_compass_deg(cdeg / 100.0)


def velocity_ne_from_math(speed: float, heading_rad: float) -> tuple[float, float]:
    """Speed along a paper heading -> (north, east) components, the order GLOBAL_POSITION_INT's
    vx (north) / vy (east) use."""
    return speed * math.sin(heading_rad), speed * math.cos(heading_rad)
