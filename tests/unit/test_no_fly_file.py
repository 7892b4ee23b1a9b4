"""The scenario file's no_fly: zones: read in the local frame or as lat/lon, and bad zones
refused with the file, the dotted key and the reason."""

from __future__ import annotations

import math

import pytest

from swarm_common.geo import GeoPoint, to_local
from swarm_common.scenario import load_scenario
from swarm_common.yamlfields import ConfigError
from swarm_common.zones import CircleZone, PolygonZone

from ..conftest import ROOT

BASE = (ROOT / "config" / "scenario-paper.yaml").read_text()


def write(tmp_path, zones: str):
    path = tmp_path / "s.yaml"
    path.write_text(BASE + "no_fly:\n" + zones)
    return path


def test_zones_are_read_in_either_frame(tmp_path):
    path = write(tmp_path, (
        "  - {name: wall, polygon: [[-3, -6], [-1, -6], [3, 0], [1, 0]]}\n"
        "  - {inclusion: true, circle: {x_km: 0, y_km: 0, radius_km: 30}}\n"
        "  - circle: {lat_deg: 47.40, lon_deg: 8.55, radius_m: 800}\n"
        "  - polygon: [{lat_deg: 47.39, lon_deg: 8.50}, {lat_deg: 47.38, lon_deg: 8.50},"
        " {lat_deg: 47.38, lon_deg: 8.51}]\n"
    ))  # fmt: skip
    s = load_scenario(path)
    wall, fence, circle, triangle = s.no_fly.zones
    assert wall == PolygonZone(((-3.0, -6.0), (-1.0, -6.0), (3.0, 0.0), (1.0, 0.0)))
    assert fence == CircleZone(0.0, 0.0, 30.0, inclusion=True)
    assert s.no_fly.inclusions == (fence,) and len(s.no_fly.exclusions) == 3
    centre = to_local(GeoPoint(47.40, 8.55, s.origin.alt_m), s.origin)
    assert isinstance(circle, CircleZone) and circle.radius_km == pytest.approx(0.8)
    assert (circle.x_km, circle.y_km) == pytest.approx((centre.x_km, centre.y_km))
    assert isinstance(triangle, PolygonZone) and len(triangle.vertices_km) == 3
    side = math.dist(triangle.vertices_km[0], triangle.vertices_km[1])
    assert side == pytest.approx(1.11, abs=0.01)  # 0.01 deg of latitude


def test_no_key_no_zones():
    assert not load_scenario(ROOT / "config" / "scenario-paper.yaml").no_fly


@pytest.mark.parametrize(
    ("zones", "key", "reason"),
    [
        ("  - polygon: [[0, 0], [1, 0]]\n", "no_fly[0].polygon", "needs at least 3 vertices"),
        ("  - polygon: [[0, 0], [1, 0], [1, 1], [0, 0]]\n", "no_fly[0].polygon[3]",
         "repeats the first vertex"),
        ("  - polygon: [[0, 0], [1, 0], [1, 1], [1, 0], [0, 1]]\n", "no_fly[0].polygon[3]",
         "repeats vertex 1"),
        ("  - circle: {x_km: 0, y_km: 0, radius_km: 1}\n"
         "  - polygon: [[0, 0], [2, 0], [0, 2], [2, 2]]\n", "no_fly[1].polygon[3]",
         "crosses edge 1-2"),
        ("  - polygon: [[0, 0], [1, 0], [2, 0]]\n", "no_fly[0].polygon", "has no area"),
        ("  - circle: {x_km: 0, y_km: 0, radius_km: 0}\n", "no_fly[0].circle.radius_km",
         "must be > 0"),
        ("  - circle: {lat_deg: 47.4, lon_deg: 8.5, radius_m: -5}\n",
         "no_fly[0].circle.radius_m", "must be > 0"),
        ("  - circle: {x_km: .nan, y_km: 0, radius_km: 1}\n", "no_fly[0].circle.x_km",
         "must be finite"),
        ("  - polygon: [[0, 0], [1, .nan], [1, 1]]\n", "no_fly[0].polygon[1]",
         "must be [x_km, y_km]"),
        ("  - circle: {x_km: 30, y_km: 0, radius_km: 1}\n", "no_fly[0].circle",
         "wholly outside the area"),
        ("  - polygon: [[11, 11], [12, 11], [12, 12]]\n", "no_fly[0].polygon",
         "wholly outside the area"),
        ("  - {name: home, circle: {x_km: -9, y_km: -9, radius_km: 1.5}}\n", "own[0]",
         "starts inside exclusion zone home"),
        ("  - {inclusion: true, circle: {x_km: 0, y_km: 0, radius_km: 5}}\n", "own[0]",
         "starts outside every inclusion zone"),
        ("  - {circle: {x_km: 0, y_km: 0, radius_km: 1}, polygon: [[0, 0], [1, 0], [1, 1]]}\n",
         "no_fly[0]", "exactly one of circle: or polygon:"),
        ("  - circle: {x_km: 0, y_km: 0, radius_m: 100}\n", "no_fly[0].circle", "not both"),
        ("  - circle: {x_km: 0, radius_km: 1}\n", "no_fly[0].circle.y_km", "is required"),
        ("  - {circle: {x_km: 0, y_km: 0, radius_km: 1}, inclusoin: true}\n",
         "no_fly[0].inclusoin", "unknown key"),
    ],
)
def test_bad_zones_name_the_file_the_key_and_the_reason(tmp_path, zones, key, reason):
    path = write(tmp_path, zones)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert err.value.path == str(path)
    assert err.value.key == key
    assert reason in err.value.reason
