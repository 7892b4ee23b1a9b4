"""Fence items <-> zones (swarm_common/fence.py): round trips, validation, the inclusion rules."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_common import fence
from swarm_common.fence import FenceError, FenceItem, fence_items, parse_fence
from swarm_common.scenario import GeoOrigin
from swarm_common.zones import Airspace, CircleZone, PolygonZone

ORIGIN = GeoOrigin(47.40, 8.55, 488.0)
SQUARE = PolygonZone(((-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0)), inclusion=True)
KEEP_OUT = PolygonZone(((0.5, 0.5), (1.5, 0.5), (1.0, 1.5)))
DISC = CircleZone(-1.0, 1.0, 0.4)

coord = st.floats(-15.0, 15.0, allow_nan=False)


def _star(cx: float, cy: float, r: float, n: int) -> PolygonZone:
    """A convex polygon: never self-intersecting, never flat."""
    pts = tuple(
        (cx + r * math.cos(2 * math.pi * k / n), cy + r * math.sin(2 * math.pi * k / n))
        for k in range(n)
    )
    return PolygonZone(pts, inclusion=bool(n % 2))


zones = st.one_of(
    st.builds(CircleZone, coord, coord, st.floats(0.05, 5.0), st.booleans()),
    st.builds(_star, coord, coord, st.floats(0.2, 5.0), st.integers(3, 9)),
)


def _close(a: Airspace, b: Airspace) -> None:
    assert len(a.zones) == len(b.zones)
    for za, zb in zip(a.zones, b.zones, strict=True):
        assert type(za) is type(zb) and za.inclusion == zb.inclusion
        if isinstance(za, CircleZone) and isinstance(zb, CircleZone):
            assert (za.x_km, za.y_km) == pytest.approx((zb.x_km, zb.y_km), abs=2e-5)
            assert za.radius_km == pytest.approx(zb.radius_km, abs=1e-6)
        else:
            assert isinstance(za, PolygonZone) and isinstance(zb, PolygonZone)
            for p, q in zip(za.vertices_km, zb.vertices_km, strict=True):
                assert p == pytest.approx(q, abs=2e-5)  # degE7 is 1.1 cm


@settings(max_examples=60, deadline=None)
@given(st.lists(zones, min_size=0, max_size=5), st.one_of(st.none(), st.tuples(coord, coord)))
def test_round_trip(zs: list[CircleZone | PolygonZone], ret: tuple[float, float] | None) -> None:
    airspace = Airspace(tuple(zs))
    items = fence_items(airspace, ORIGIN, ret)
    got = parse_fence(items, ORIGIN)
    _close(got.airspace, airspace)
    if ret is None:
        assert got.return_point_km is None
    else:
        assert got.return_point_km == pytest.approx(ret, abs=2e-5)


def test_items_as_mavproxy_writes_them() -> None:
    items = fence_items(Airspace((SQUARE, DISC)), ORIGIN, (0.0, 0.0))
    assert [i.command for i in items] == [5000, 5001, 5001, 5001, 5001, 5004]
    assert [i.param1 for i in items[1:5]] == [4.0] * 4
    assert items[5].param1 == pytest.approx(400.0)
    assert [i.seq for i in items] == list(range(6))


def _bad(items: list[FenceItem], seq: int | None, words: str) -> None:
    with pytest.raises(FenceError) as err:
        parse_fence(items, ORIGIN)
    assert err.value.seq == seq
    assert words in str(err.value)


def test_bad_fences_name_the_item_and_the_reason() -> None:
    good = fence_items(Airspace((SQUARE, KEEP_OUT)), ORIGIN)
    short = [dataclasses.replace(i, param1=5.0) if i.seq < 4 else i for i in good]
    _bad(short, 4, "has 5 vertices")  # the run meets the next polygon's vertex
    two = [dataclasses.replace(i, param1=2.0) for i in good[:2]]
    _bad(two, 0, "is not an integer >= 3")
    mixed = [*good[:2], dataclasses.replace(good[2], param1=3.0), *good[3:]]
    _bad(mixed, 2, "vertex count 3")
    truncated = good[:3]
    _bad(truncated, 0, "only 3 items")
    circle = fence_items(Airspace((DISC,)), ORIGIN)
    _bad([dataclasses.replace(circle[0], param1=0.0)], 0, "radius")
    _bad([dataclasses.replace(circle[0], param1=math.nan)], 0, "radius")
    _bad([dataclasses.replace(circle[0], frame=1)], 0, "frame 1")
    _bad([dataclasses.replace(circle[0], command=16)], 0, "not a fence command")
    _bad([dataclasses.replace(circle[0], x=1_000_000_000)], 0, "out of range")
    far = fence_items(Airspace((CircleZone(500.0, 0.0, 1.0),)), ORIGIN)
    _bad(far, 0, "from the origin")
    _bad([dataclasses.replace(circle[0], seq=3)], 3, "out of order")
    ret = fence_items(Airspace(), ORIGIN, (0.0, 0.0))
    _bad([ret[0], dataclasses.replace(ret[0], seq=1)], 1, "second return point")


def test_degenerate_polygons_are_refused() -> None:
    flat = PolygonZone(((0.0, 0.0), (1.0, 0.0), (2.0, 0.0)))
    _bad(fence_items(Airspace((flat,)), ORIGIN), 0, "no area")
    bowtie = PolygonZone(((0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)))
    _bad(fence_items(Airspace((bowtie,)), ORIGIN), 0, "self-intersecting")


def test_return_point_is_not_a_zone() -> None:
    got = parse_fence(fence_items(Airspace((DISC,)), ORIGIN, (3.0, 4.0)), ORIGIN)
    assert got.zone_count == 1
    assert got.return_point_km == pytest.approx((3.0, 4.0), abs=2e-5)


def test_inclusion_rules() -> None:
    a = CircleZone(0.0, 0.0, 1.0, inclusion=True)
    b = CircleZone(1.5, 0.0, 1.0, inclusion=True)
    airspace = Airspace((a, b, DISC))
    union = fence.held_to(airspace, fence.INCLUSION_UNION)
    both = fence.held_to(airspace, fence.INCLUSION_INTERSECTION)
    assert union == (airspace,)
    assert len(both) == 2
    only_a, overlap = (-0.5, 0.0), (0.75, 0.0)
    assert fence.allowed(only_a, union) and not fence.allowed(only_a, both)
    assert fence.allowed(overlap, union) and fence.allowed(overlap, both)
    inside_disc = (DISC.x_km, DISC.y_km)
    assert not fence.allowed(inside_disc, union) and not fence.allowed(inside_disc, both)
    assert fence.held_to(Airspace(), fence.INCLUSION_UNION) == ()
    assert fence.inclusion_rule_for(12) == fence.INCLUSION_UNION
    assert fence.inclusion_rule_for(3) == fence.INCLUSION_INTERSECTION
    assert fence.inclusion_rule_for(None) == fence.INCLUSION_INTERSECTION


def test_contains() -> None:
    assert fence.contains(SQUARE, (0.0, 0.0)) and not fence.contains(SQUARE, (3.0, 0.0))
    assert fence.contains(KEEP_OUT, (1.0, 0.8)) and not fence.contains(KEEP_OUT, (0.0, 0.0))
