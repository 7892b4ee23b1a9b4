"""Track store against real pymavlink messages: wild values rejected and counted, staleness."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from planner_service.config import load_config
from planner_service.mavlink.tracks import TrackStore
from swarm_common import geo
from swarm_common.mavlink import Decoder, Encoder, Message, mavlink2, to_deg_e7
from tests.integration.conftest import ROOT

CONFIG = load_config(ROOT / "config" / "planner.yaml")


def wire(msg: Message, sysid: int, compid: int = 1) -> Message:
    """Through real MAVLink 2 bytes, so that the source ids are set as on the wire."""
    (out,) = Decoder().decode(Encoder(sysid, compid).encode(msg))
    return out


def gpi(lat: float = 47.40, lon: float = 8.55, hdg: int = 9000, vy: int = 20000) -> Message:
    return mavlink2.MAVLink_global_position_int_message(
        0, to_deg_e7(lat), to_deg_e7(lon), 1_488_000, 1_000_000, 0, vy, 0, hdg
    )


def adsb(icao: int, flags: int = 0x1FF, lat: float = 47.40) -> Message:
    return mavlink2.MAVLink_adsb_vehicle_message(
        icao, to_deg_e7(lat), to_deg_e7(8.55), 1, 1_488_000, 9000, 20000, 0, b"E", 14, 0, flags, 0
    )


@pytest.mark.parametrize(
    ("msg", "sysid", "reason"),
    [
        (gpi(lat=91.0), 1, "position_out_of_range"),
        (gpi(hdg=65535), 1, "unknown_heading"),
        (gpi(), 77, "unknown_sysid"),
        (gpi(vy=30000), 1, "speed_out_of_range"),  # 300 m/s > the 250 m/s limit below
        (gpi(lat=10.0), 1, "far_outside_area"),
        (adsb(0xABCDEF), 1, "unknown_icao"),
        (adsb(0xE0A001, flags=0), 1, "adsb_fields_invalid"),
    ],
)
def test_wild_values_are_rejected_and_counted(msg: Message, sysid: int, reason: str) -> None:
    store = TrackStore(replace(CONFIG, tracks=replace(CONFIG.tracks, max_speed_mps=250.0)))
    store.on_message(wire(msg, sysid), now=0.0)
    assert store.rejected == {reason: 1} and store.accepted == 0


def test_snapshot_extrapolates_then_drops_and_marks_silent() -> None:
    config = replace(CONFIG, time_scale=2.0)
    store = TrackStore(config)
    for sysid in (1, 2, 3, 4, 101, 102, 103, 104):
        store.on_message(wire(gpi(), sysid), now=0.0)
    store.on_message(wire(adsb(0xE0A001), 1, 156), now=0.0)
    assert store.all_heard() and store.accepted == 9
    p = geo.to_local(geo.GeoPoint(47.40, 8.55, 1488.0), config.origin)
    snap, report = store.snapshot(now=2.0, t_s=4.0, done=set())
    e0 = snap.enemy("ENEMY0")
    assert e0 is not None and e0.vx_kmps == pytest.approx(0.2)  # 200 m/s east, from hdg 90
    assert e0.x_km == pytest.approx(p.x_km + 0.2 * 2.0 * 2.0)  # 2 s wall at time scale 2
    assert math.isclose(snap.own[0].heading_rad, 0.0, abs_tol=1e-9)  # east = 0 rad (paper)
    assert report.extrapolated_enemies and not report.silent_own
    snap, report = store.snapshot(now=6.0, t_s=12.0, done={"UAV0"})
    assert report.silent_own == ("UAV0", "UAV1", "UAV2", "UAV3")
    assert not any(u.heard for u in snap.own) and snap.own[0].done
    assert report.dropped_enemies == ("ENEMY0", "ENEMY1", "ENEMY2", "ENEMY3")
    assert snap.enemies == ()
