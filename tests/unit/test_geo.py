"""Local frame <-> WGS84: the fast closed-form inverse against pymap3d, and the round trip."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from swarm_common import geo
from swarm_common.scenario import GeoOrigin

ORIGINS = [GeoOrigin(47.40, 8.55, 488.0), GeoOrigin(-33.9, 151.2, 0.0), GeoOrigin(78.2, 15.6, 20.0),
           GeoOrigin(0.0, -179.99, 5.0), GeoOrigin(-89.5, 0.0, 2800.0)]  # fmt: skip


@pytest.mark.parametrize("origin", ORIGINS, ids=lambda o: f"{o.lat_deg},{o.lon_deg}")
def test_to_geodetic_matches_pymap3d_and_round_trips(origin: GeoOrigin) -> None:
    rng = np.random.default_rng(7)
    for x_km, y_km, up_m in zip(
        rng.uniform(-200, 200, 200),
        rng.uniform(-200, 200, 200),
        rng.uniform(-100, 12000, 200),
        strict=True,
    ):
        p = geo.LocalPoint(float(x_km), float(y_km), float(up_m))
        g = geo.to_geodetic(p, origin)
        lat, lon, alt = pymap3d.enu2geodetic(
            p.x_km * 1e3, p.y_km * 1e3, p.up_m, origin.lat_deg, origin.lon_deg, origin.alt_m
        )
        assert g.lat_deg == pytest.approx(float(lat), abs=1e-10)  # 1e-10 deg: 11 micrometres
        assert (g.lon_deg - float(lon) + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-10)
        assert g.alt_m == pytest.approx(float(alt), abs=1e-5)
        back = geo.to_local(g, origin)
        assert back.x_km == pytest.approx(p.x_km, abs=1e-8)  # 10 micrometres
        assert back.y_km == pytest.approx(p.y_km, abs=1e-8)
        assert back.up_m == pytest.approx(p.up_m, abs=1e-5)


def test_to_geodetic_at_the_poles_and_the_centre_line() -> None:
    pole = GeoOrigin(90.0, 0.0, 0.0)
    g = geo.to_geodetic(geo.LocalPoint(0.0, 0.0, 100.0), pole)
    assert g.lat_deg == pytest.approx(90.0, abs=1e-9) and g.alt_m == pytest.approx(100.0, abs=1e-6)
