"""Track store against real pymavlink messages: wild values rejected and counted, staleness."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from planner_service.config import load_config
from planner_service.mavlink.tracks import TrackStore
from planner_service.planning.rhc import is_done
from swarm_common import flight_modes, geo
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


def mission_heartbeat() -> Message:
    base, custom = flight_modes.encode(mavlink2.MAV_AUTOPILOT_PX4, "MISSION")
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_FIXED_WING, mavlink2.MAV_AUTOPILOT_PX4, base, custom, 4, 3
    )


def test_snapshot_extrapolates_coasts_then_holds_a_silent_enemy_never_dropping_it() -> None:
    config = replace(CONFIG, time_scale=2.0)
    store = TrackStore(config)
    for sysid in (1, 2, 3, 4, 101, 102, 103, 104):
        store.on_message(wire(gpi(), sysid), now=0.0)
    assert not store.all_heard()  # own modes not known yet: no first plan
    for sysid in (1, 2, 3, 4):
        store.on_message(wire(mission_heartbeat(), sysid), now=0.0)
    store.on_message(wire(adsb(0xE0A001), 1, 156), now=0.0)
    assert store.all_heard() and store.accepted == 9
    p = geo.to_local(geo.GeoPoint(47.40, 8.55, 1488.0), config.origin)
    # 0.5 s wall at time scale 2: 1 vehicle second, still fresh.
    snap, report = store.snapshot(now=0.5, t_s=1.0, done=set())
    e0 = snap.enemy("ENEMY0")
    assert e0 is not None and e0.fresh and e0.vx_kmps == pytest.approx(0.2)  # east, hdg 90
    assert e0.x_km == pytest.approx(p.x_km + 0.2 * 1.0)
    assert e0.uncertainty_km == pytest.approx(0.2 * 1.0)  # could have gone 200 m elsewhere
    assert math.isclose(snap.own[0].heading_rad, 0.0, abs_tol=1e-9)  # east = 0 rad (paper)
    # 2 s wall = 4 vehicle s: coasting, flown on, its uncertainty V x age.
    snap, report = store.snapshot(now=2.0, t_s=4.0, done=set())
    e0 = snap.enemy("ENEMY0")
    assert e0 is not None and e0.track == "coasting" and e0.alive
    assert e0.x_km == pytest.approx(p.x_km + 0.2 * 4.0)
    assert e0.uncertainty_km == pytest.approx(0.8)
    assert set(report.coasting_enemies) == {"ENEMY0", "ENEMY1", "ENEMY2", "ENEMY3"}
    # Beyond enemy_coast_s (20 vehicle s): lost, held where predicted then, still a threat.
    snap, report = store.snapshot(now=30.0, t_s=60.0, done={"UAV1"})
    assert set(report.lost_enemies) == {"ENEMY0", "ENEMY2", "ENEMY3"}
    assert report.silent_own == ("UAV0", "UAV1", "UAV2", "UAV3")
    e0 = snap.enemy("ENEMY0")
    assert e0 is not None and e0.track == "lost" and e0.alive and (e0.vx_kmps, e0.vy_kmps) == (0, 0)
    assert e0.x_km == pytest.approx(p.x_km + 0.2 * 20.0)
    assert e0.uncertainty_km == pytest.approx(0.2 * 20.0)
    assert len(snap.enemies) == 4  # nobody dropped
    # Only a strike seen makes an enemy not alive: UAV1's target, ENEMY1.
    assert [e.id for e in snap.enemies if not e.alive] == ["ENEMY1"]


def test_a_report_older_than_the_one_held_is_dropped() -> None:
    store = TrackStore(CONFIG)

    def report(boot_ms: int, lat: float, now: float) -> None:
        msg = mavlink2.MAVLink_global_position_int_message(
            boot_ms, to_deg_e7(lat), to_deg_e7(8.55), 1_488_000, 1_000_000, 0, 0, 0, 9000
        )
        store.on_message(wire(msg, 1), now=now)

    report(10_000, 47.400, now=0.0)
    report(9_900, 47.401, now=0.1)  # reordered behind the first: older, dropped
    assert store.rejected["out_of_order"] == 1
    assert store.own["UAV0"].heard_at == 0.0
    report(10_100, 47.402, now=0.2)
    assert store.own["UAV0"].heard_at == 0.2
    report(300, 47.403, now=0.3)  # 9.8 s back: the vehicle rebooted, its clock starts anew
    assert store.own["UAV0"].heard_at == 0.3 and store.rejected["out_of_order"] == 1
    report(200, 47.404, now=0.4)  # and is ordered again from there
    assert store.rejected["out_of_order"] == 2


def test_adsb_age_is_its_tslc_and_older_reports_are_dropped() -> None:
    store = TrackStore(CONFIG)

    def report(tslc: int, now: float) -> None:
        msg = mavlink2.MAVLink_adsb_vehicle_message(
            0xE0A001, to_deg_e7(47.4), to_deg_e7(8.55), 1, 1_488_000, 9000, 20000, 0, b"E", 14,
            tslc, 0x1FF, 0,
        )  # fmt: skip
        store.on_message(wire(msg, 1, 156), now=now)

    report(tslc=3, now=10.0)
    assert store.enemies["ENEMY0"].age_s(10.0) == pytest.approx(3.0)
    report(tslc=5, now=10.5)  # last heard at 5.5: older than the report held (7.0)
    assert store.rejected["out_of_order"] == 1 and store.enemies["ENEMY0"].heard_at == 7.0
    report(tslc=0, now=11.0)
    assert store.enemies["ENEMY0"].heard_at == 11.0


def test_a_vehicle_is_commanded_only_in_its_mission_mode() -> None:
    store = TrackStore(CONFIG)
    assert store.own_mode("UAV0") == "UNKNOWN"  # no HEARTBEAT yet: not known to be ours

    def heartbeat(name: str, compid: int = 1) -> None:
        base, custom = flight_modes.encode(mavlink2.MAV_AUTOPILOT_PX4, name)
        msg = mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_FIXED_WING, mavlink2.MAV_AUTOPILOT_PX4, base, custom, 4, 3
        )
        store.on_message(wire(msg, 1, compid), now=0.0)

    heartbeat("MISSION")
    assert store.own_mode("UAV0") is None
    heartbeat("LOITER")
    assert store.own_mode("UAV0") == "LOITER"
    heartbeat("MISSION", compid=191)  # a companion computer's heartbeat is not the vehicle's
    assert store.own_mode("UAV0") == "LOITER"


def test_a_strike_is_seen_only_on_a_fresh_own_report_not_on_dead_reckoning() -> None:
    """The field defect (demo, paper scenario, auto, UAV1 shot down at 20 s, time scale 4): the
    daemon still held UAV1 as heard for own_silent_s (3.5 wall s, 14 vehicle s), flew its last
    report on at its velocity, and at t = 31 s that dead-reckoned position came within strike
    range of its target. The enemy was taken for struck and nobody hunted it again for 140 s.
    An own report, like an enemy's, is evidence only while fresh (tracks.enemy_fresh_s)."""
    config = replace(CONFIG, time_scale=4.0)
    store = TrackStore(config)
    store.on_message(wire(mission_heartbeat(), 1), now=0.0)
    store.on_message(wire(gpi(), 1), now=0.0)  # UAV0 east at 200 m/s; it hunts ENEMY0
    east_km = 75.0 * 0.053  # ENEMY0 about 4 km east of it, standing

    def enemy(now: float) -> None:
        msg = mavlink2.MAVLink_adsb_vehicle_message(
            0xE0A001, to_deg_e7(47.40), to_deg_e7(8.603), 1, 1_488_000, 9000, 0, 0, b"E", 14,
            0, 0x1FF, 0,
        )  # fmt: skip
        store.on_message(wire(msg, 1, 156), now=now)

    enemy(0.0)
    rules = config.planner.rules
    snap, _ = store.snapshot(now=0.1, t_s=0.4, done=set())
    uav, target = snap.own[0], snap.enemy("ENEMY0")
    assert uav.target == "ENEMY0" and target is not None and target.fresh
    assert math.hypot(target.x_km - uav.x_km, target.y_km - uav.y_km) > rules.strike_range_km
    assert not is_done(uav, snap, rules)
    # 2 wall s later (8 vehicle s), no own report since: still heard (it stays planned), and
    # flown on 1.6 km east, within strike range of the fresh enemy, but no evidence of a strike.
    enemy(2.0)
    snap, _ = store.snapshot(now=2.0, t_s=8.0, done=set())
    uav, target = snap.own[0], snap.enemy("ENEMY0")
    assert uav.heard and target is not None and target.fresh
    assert math.hypot(target.x_km - uav.x_km, target.y_km - uav.y_km) < rules.strike_range_km
    assert east_km > rules.strike_range_km
    assert not is_done(uav, snap, rules)
    # A fresh report from there is evidence.
    store.on_message(wire(gpi(lon=8.55 + 1.6 / 75.0), 1), now=2.05)
    snap, _ = store.snapshot(now=2.1, t_s=8.4, done=set())
    assert is_done(snap.own[0], snap, rules)
