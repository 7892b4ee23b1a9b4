"""Local ENU kilometres <-> WGS84, and the one heading conversion of the project.

The planning frame is the paper's: a flat local East-North-Up frame in km whose origin is the
scenario's geodetic origin (x east, y north). Aircraft fly at a height ``up_m`` above that origin.
The conversions are pymap3d's ENU functions with the same ``up_m`` both ways, except the last
step of local -> WGS84: pymap3d's ``ecef2geodetic`` costs 0.34-0.6 ms a call on scalars (numpy
overhead), which at 8 aircraft and 10 Hz held the SITL below 15x real time and starved its mission
protocol. Heikkinen's closed form (``_ecef_to_geodetic``) takes a few microseconds and agrees
with pymap3d to 1e-10 deg and 10 micrometres (tests/unit/test_geo.py), so a position survives the
round trip to well under a millimetre, and any client that converts the reported lat/lon/alt back
with pymap3d gets the same x/y. The other steps are pymap3d's formulas written out on floats with
the origin's terms computed once (``_frame``): on scalars pymap3d spends about 45 us a call in
numpy overhead and ellipsoid lookups, which at 64 v 64 (1,280 reports a second decoded by the
daemon, as many encoded by the SITL) was the largest single cost of both (tests/unit/test_geo.py
holds them to pymap3d's results).

Headings: the paper measures counter-clockwise from +x (east) in radians; MAVLink ``hdg`` and
ADSB_VEHICLE ``heading`` are clockwise from north in centidegrees (common.xml). The conversion
``compass = (90 - math) mod 360`` lives here and nowhere else.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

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


# WGS84 (pymap3d's default ellipsoid).
_A = 6378137.0
_F = 1.0 / 298.257223563
_B = _A * (1.0 - _F)
_E2 = 1.0 - (_B / _A) ** 2  # first eccentricity squared
_EP2 = (_A / _B) ** 2 - 1.0  # second eccentricity squared


@dataclass(frozen=True)
class _Frame:
    """An origin's ECEF position and the sines and cosines of its ENU rotation."""

    x0: float
    y0: float
    z0: float
    sin_lat: float
    cos_lat: float
    sin_lon: float
    cos_lon: float


def _geodetic_to_ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """pymap3d.geodetic2ecef on floats (WGS84)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sin_lat, cos_lat = math.sin(lat), math.cos(lat)
    n = _A**2 / math.sqrt(_A**2 * cos_lat**2 + _B**2 * sin_lat**2)
    return (
        (n + alt_m) * cos_lat * math.cos(lon),
        (n + alt_m) * cos_lat * math.sin(lon),
        (n * (_B / _A) ** 2 + alt_m) * sin_lat,
    )


@functools.lru_cache(maxsize=16)
def _frame(origin: GeoOrigin) -> _Frame:
    lat, lon = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    x0, y0, z0 = _geodetic_to_ecef(origin.lat_deg, origin.lon_deg, origin.alt_m)
    return _Frame(x0, y0, z0, math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon))


def to_geodetic(p: LocalPoint, origin: GeoOrigin) -> GeoPoint:
    """Local ENU (km, km, m) -> WGS84 (pymap3d.enu2ecef, then Heikkinen)."""
    f = _frame(origin)
    e, n, u = p.x_km * 1000.0, p.y_km * 1000.0, p.up_m
    t = f.cos_lat * u - f.sin_lat * n
    w = f.sin_lat * u + f.cos_lat * n
    x = f.x0 + f.cos_lon * t - f.sin_lon * e
    y = f.y0 + f.sin_lon * t + f.cos_lon * e
    return _ecef_to_geodetic(x, y, f.z0 + w)


def _ecef_to_geodetic(x: float, y: float, z: float) -> GeoPoint:
    """ECEF metres -> WGS84, Heikkinen's exact closed form (Heikkinen 1982; Zhu 1994, eq. 1-13):
    no iteration, valid everywhere except within metres of the Earth's centre."""
    r2 = x * x + y * y
    r = math.sqrt(r2)
    z2 = z * z
    f = 54.0 * _B * _B * z2
    g = r2 + (1.0 - _E2) * z2 - _E2 * (_A * _A - _B * _B)
    c = _E2 * _E2 * f * r2 / (g * g * g)
    s = (1.0 + c + math.sqrt(c * c + 2.0 * c)) ** (1.0 / 3.0)
    k = s + 1.0 + 1.0 / s
    big_p = f / (3.0 * k * k * g * g)
    q = math.sqrt(1.0 + 2.0 * _E2 * _E2 * big_p)
    r0 = -(big_p * _E2 * r) / (1.0 + q) + math.sqrt(
        max(0.0, 0.5 * _A * _A * (1.0 + 1.0 / q) - big_p * (1.0 - _E2) * z2 / (q * (1.0 + q))
            - 0.5 * big_p * r2)
    )  # fmt: skip
    u = math.hypot(r - _E2 * r0, z)
    v = math.sqrt((r - _E2 * r0) ** 2 + (1.0 - _E2) * z2)
    z0 = _B * _B * z / (_A * v)
    alt = u * (1.0 - _B * _B / (_A * v))
    lat = math.atan2(z + _EP2 * z0, r)
    return GeoPoint(math.degrees(lat), math.degrees(math.atan2(y, x)), alt)


def to_local(g: GeoPoint, origin: GeoOrigin) -> LocalPoint:
    """WGS84 -> local ENU (km, km, m) (pymap3d.geodetic2enu on floats)."""
    f = _frame(origin)
    x, y, z = _geodetic_to_ecef(g.lat_deg, g.lon_deg, g.alt_m)
    dx, dy, dz = x - f.x0, y - f.y0, z - f.z0
    t = f.cos_lon * dx + f.sin_lon * dy
    e = -f.sin_lon * dx + f.cos_lon * dy
    u = f.cos_lat * t + f.sin_lat * dz
    n = -f.sin_lat * t + f.cos_lat * dz
    return LocalPoint(e / 1000.0, n / 1000.0, u)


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
