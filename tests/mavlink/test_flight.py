"""Flight, streams, referee events and the truth log, through real MAVLink on loopback."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from conftest import running_sim, with_rules
from mavgcs import Wp, waypoint

from sim.enemies import ADSB_FLAGS, EnemyFeed
from swarm_common import geo
from swarm_common.mavlink import mavlink2
from swarm_common.scenario import EnemySpec, OwnSpec, Scenario

# Timing bounds (deadlines, timeouts) that another test's CPU load beside it could break: run
# alone, after the parallel part of the suite (Makefile, test).
pytestmark = pytest.mark.serial

UAV = 1


def harmless(s: Scenario) -> Scenario:
    """The paper scenario with nobody lost and no strike, to watch pure flight."""
    return with_rules(s, enemy_missile_range_km=0.0, strike_range_km=0.001)


def records(path: Path) -> list[dict]:  # type: ignore[type-arg]
    return [json.loads(line) for line in path.read_text().splitlines()]


def wp_at(s: Scenario, x_km: float, y_km: float) -> Wp:
    g = geo.to_geodetic(geo.LocalPoint(x_km, y_km, s.altitude_m), s.origin)
    return Wp(g.lat_deg, g.lon_deg, s.altitude_m)


async def test_reaches_waypoints_within_turn_limit(paper: Scenario, tmp_path: Path) -> None:
    s = harmless(paper)
    truth = tmp_path / "truth.jsonl"
    targets = [(-8.0, -5.0), (-3.0, -5.0)]  # a left turn of 60 deg, then a right turn
    async with running_sim(s, "px4", speed=25, truth_path=truth) as (sim, gcs):
        items = [waypoint(UAV, i, wp_at(s, x, y), int(i == 0)) for i, (x, y) in enumerate(targets)]
        assert await gcs.upload(UAV, items) == mavlink2.MAV_MISSION_ACCEPTED
        r0 = await gcs.expect("MISSION_ITEM_REACHED", timeout=10, src=UAV)
        r1 = await gcs.expect("MISSION_ITEM_REACHED", timeout=10, src=UAV)
        assert (r0.seq, r1.seq) == (0, 1)
        mc = await gcs.expect("MISSION_CURRENT", timeout=2, src=UAV)
        assert mc.mission_state == mavlink2.MISSION_STATE_COMPLETE
        end_heading = sim.world.own[0].heading_rad
        t_end = sim.world.t
        await gcs.expect("MISSION_CURRENT", timeout=2, src=UAV)
        assert sim.world.t > t_end
        assert sim.world.own[0].heading_rad == end_heading  # holds its course after the last item
    track = [
        a
        for r in records(truth)
        if r["type"] == "state"
        for a in r["aircraft"]
        if a["id"] == "UAV0"
    ]
    for x, y in targets:
        closest = min(math.hypot(a["x_km"] - x, a["y_km"] - y) for a in track)
        assert closest <= 0.1 + 0.02  # acceptance radius, plus one tick of travel
    max_step = max(
        abs((b["heading_deg"] - a["heading_deg"] + 180) % 360 - 180)
        for a, b in itertools.pairwise(track)
    )
    assert max_step <= s.turn_rate_dps * 0.1 + 1e-6  # 12 deg/s, one 0.1 s tick
    assert max_step > 0.5 * s.turn_rate_dps * 0.1  # it did turn at the limit
    assert sim.referee.max_turn_deg <= s.rules.max_yaw_deg + 1e-6


async def test_streams_in_sim_time_and_positions_match_truth(
    paper: Scenario, tmp_path: Path
) -> None:
    s = harmless(paper)
    truth = tmp_path / "truth.jsonl"
    async with running_sim(s, "spec", speed=10, truth_path=truth) as (_, gcs):
        gcs.flush()
        positions = []
        heartbeats = 0
        while len(positions) < 30:  # 3 sim seconds
            m = await gcs.expect(("GLOBAL_POSITION_INT", "HEARTBEAT"), src=UAV)
            if m.get_type() == "HEARTBEAT":
                heartbeats += 1
            else:
                positions.append(m)
    times = [p.time_boot_ms for p in positions]
    assert all(b - a == 100 for a, b in itertools.pairwise(times))  # 10 Hz sim time
    assert heartbeats in (2, 3, 4)  # 1 Hz over 3 sim seconds
    first = positions[0]
    assert first.hdg == 4500  # paper heading 45 deg ccw from east = compass 45 deg
    assert first.vx == first.vy == round(200 * 100 * math.sqrt(0.5))  # cm/s north, east
    state = {r["t"]: r for r in records(truth) if r["type"] == "state"}
    for p in positions:
        own0 = next(a for a in state[p.time_boot_ms / 1000]["aircraft"] if a["id"] == "UAV0")
        local = geo.to_local(geo.GeoPoint(p.lat / 1e7, p.lon / 1e7, p.alt / 1000), s.origin)
        err_m = 1000 * math.hypot(local.x_km - own0["x_km"], local.y_km - own0["y_km"])
        assert err_m < 1.0


async def test_enemy_feeds(paper: Scenario) -> None:
    async with running_sim(paper, "spec", speed=10, enemy_feed=EnemyFeed.ADSB) as (_, gcs):
        adsb = await gcs.expect("ADSB_VEHICLE", lambda m: m.ICAO_address == 0xE0A001)
        assert adsb.callsign == "ENEMY0"
        assert adsb.flags == ADSB_FLAGS
        assert adsb.flags & mavlink2.ADSB_FLAGS_VALID_COORDS
        assert adsb.heading == 27000  # paper 180 deg = due west
        assert adsb.hor_velocity == 20000
        assert adsb.get_srcSystem() == 1 and adsb.get_srcComponent() == mavlink2.MAV_COMP_ID_ADSB
        gcs.flush()
        for _ in range(50):
            m = await gcs.expect(("GLOBAL_POSITION_INT", "ADSB_VEHICLE"))
            assert m.get_srcSystem() < 100  # no enemy sysids on the ADS-B feed
    async with running_sim(paper, "spec", speed=10, enemy_feed=EnemyFeed.SYSID) as (_, gcs):
        gpi = await gcs.expect("GLOBAL_POSITION_INT", src=101)
        assert gpi.hdg == 27000
        hb = await gcs.expect("HEARTBEAT", src=101)
        assert hb.autopilot == mavlink2.MAV_AUTOPILOT_INVALID
        for _ in range(50):
            assert (await gcs.expect(("GLOBAL_POSITION_INT", "ADSB_VEHICLE"))).get_type() != (
                "ADSB_VEHICLE"
            )


def duel(s: Scenario, target_x: float, threat_x: float) -> Scenario:
    """One own UAV at the origin flying east; its target and a non-target enemy both ahead on
    the x axis flying west (toward it), patrol turns far in the future."""
    own = (OwnSpec("UAV0", 1, 0.0, 0.0, 0.0, "T"),)
    enemies = (
        EnemySpec("T", 101, 0xE0A001, "T", target_x, 0.0, 180.0),
        EnemySpec("E", 102, 0xE0A002, "E", threat_x, 0.5, 180.0),
    )
    return replace(s, own=own, enemies=enemies, course_change_s=1000.0)


async def test_strike_then_end(paper: Scenario, tmp_path: Path) -> None:
    s = duel(paper, target_x=5.01, threat_x=9.0)  # closing at 400 m/s: 3 km after 5.025 s
    truth = tmp_path / "truth.jsonl"
    async with running_sim(s, "spec", speed=20, truth_path=truth) as (sim, gcs):
        await gcs.expect("GLOBAL_POSITION_INT", timeout=5, src=101)
        while sim.world.t < 5.5:
            await gcs.expect("GLOBAL_POSITION_INT", src=UAV)
        gcs.flush()
        for _ in range(20):  # the struck target no longer reports
            assert (await gcs.expect("GLOBAL_POSITION_INT")).get_srcSystem() != 101
    events = [r for r in records(truth) if r["type"] == "event"]
    assert events[0] == {"type": "event", "t": 5.1, "event": "strike", "id": "UAV0", "target": "T"}
    assert events[1] == {"type": "event", "t": 5.1, "event": "end", "id": None,
                         "outcome": "success"}  # fmt: skip
    after = [r for r in records(truth) if r["type"] == "state" and r["t"] > 5.1]
    assert all(not a["alive"] for r in after for a in r["aircraft"] if a["id"] == "T")


async def test_lost_then_end(paper: Scenario, tmp_path: Path) -> None:
    s = duel(paper, target_x=9.5, threat_x=4.0)  # threat within 2 km after ~5 s
    truth = tmp_path / "truth.jsonl"
    async with running_sim(s, "spec", speed=20, truth_path=truth) as (_sim, gcs):
        hb = await gcs.expect(
            "HEARTBEAT", lambda m: m.system_status == mavlink2.MAV_STATE_FLIGHT_TERMINATION,
            timeout=5, src=UAV,
        )  # fmt: skip
        assert hb.type == mavlink2.MAV_TYPE_FIXED_WING
        g1 = await gcs.expect("GLOBAL_POSITION_INT", src=UAV)
        g2 = await gcs.expect("GLOBAL_POSITION_INT", src=UAV)
        assert (g1.lat, g1.lon, g2.vx, g2.vy) == (g2.lat, g2.lon, 0, 0)  # down, not flying
    events = [r for r in records(truth) if r["type"] == "event"]
    # 2 km reached when the along-track gap is sqrt(2^2 - 0.5^2): t = 5.159 s, the 5.2 s tick
    expected_t = round(math.ceil(((4.0 - math.sqrt(4.0 - 0.25)) / 0.4) * 10) / 10, 3)
    assert expected_t == 5.2
    assert events[0]["event"] == "lost" and events[0]["id"] == "UAV0" and events[0]["by"] == "E"
    assert events[0]["t"] == expected_t
    assert events[1]["event"] == "end" and events[1]["outcome"] == "lost"


async def test_truth_log_format(paper: Scenario, tmp_path: Path) -> None:
    truth = tmp_path / "truth.jsonl"
    async with running_sim(paper, "spec", speed=20, truth_path=truth, duration_s=2.0) as (sim, _):
        while sim.world.t < 2.0 - 1e-9:
            await _sleep_tick()
    rs = records(truth)
    assert rs[0] == {
        "type": "scenario", "threat_radius_km": 3.0, "enemy_missile_range_km": 2.0,
        "strike_range_km": 3.0, "min_separation_km": 1.0, "area_half_width_km": 10.0,
        "max_yaw_deg": 30.0, "min_segment_km": 0.5, "speed_mps": 200.0, "max_time_s": 300.0,
        "tick_s": 0.1, "assignment": "fixed",
        "own": [{"id": f"UAV{i}", "sysid": i + 1, "target": f"ENEMY{i}"} for i in range(4)],
        "enemies": [{"id": f"ENEMY{i}", "sysid": 101 + i} for i in range(4)],
    }  # fmt: skip
    states = [r for r in rs if r["type"] == "state"]
    assert [r["t"] for r in states][:21] == [round(0.1 * k, 3) for k in range(21)]  # 10 per s
    a = states[0]["aircraft"][0]
    assert set(a) == {"id", "side", "x_km", "y_km", "heading_deg", "alive"}
    assert (a["id"], a["side"], a["x_km"], a["y_km"], a["heading_deg"], a["alive"]) == (
        "UAV0", "own", -9.8, -9.8, 45.0, True,
    )  # fmt: skip
    assert {x["side"] for x in states[0]["aircraft"]} == {"own", "enemy"}


async def _sleep_tick() -> None:
    import asyncio

    await asyncio.sleep(0.01)
