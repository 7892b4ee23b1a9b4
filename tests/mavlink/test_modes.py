"""Flight modes of the SITL's UAVs through real MAVLink on loopback: raw DO_SET_MODE / SET_MODE,
MAVProxy and MAVSDK, what HEARTBEAT and MISSION_CURRENT report, how each mode flies, the truth log.
"""

from __future__ import annotations

import asyncio
import json
import math
import socket
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

# MAVSDK and MAVProxy are dev dependencies: a missing one is a broken install, not a skip.
import mavsdk.asyncio as mavsdk
import pytest
from conftest import running_sim, with_rules
from mavgcs import Gcs, Wp, waypoint
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.telemetry import FlightMode as MavsdkMode
from pymavlink import mavutil

from sim.link import OutAddress
from sim.profiles import PROFILES
from sim.runner import Sim, SimConfig
from swarm_common import flight_modes as fm
from swarm_common import geo
from swarm_common.mavlink import Message, mavlink2
from swarm_common.scenario import OwnSpec, Scenario
from tests.mavproxy import MavProxy, start_mavproxy

DO_SET_MODE = mavlink2.MAV_CMD_DO_SET_MODE
CUSTOM = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
PX4 = mavlink2.MAV_AUTOPILOT_PX4
ARDUPILOT = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
UAV = 2  # UAV1 of the paper scenario
R_KM = 0.955  # loiter radius at 200 m/s and 12 deg/s: V / turn rate, above both loiter params
TOL_KM = 0.03


def harmless(s: Scenario) -> Scenario:
    return with_rules(s, enemy_missile_range_km=0.0, strike_range_km=0.001)


LAUNCH = (-9.0, 0.0)


def solo(s: Scenario) -> Scenario:
    """One own UAV (sysid 1) at LAUNCH flying east and one enemy, nobody lost or struck. MAVProxy
    follows the first vehicle it hears, so there must be only one; and little traffic keeps the
    sped-up runs light on a busy machine."""
    own = (OwnSpec("UAV0", 1, *LAUNCH, 0.0, "ENEMY0"),)
    return replace(harmless(s), own=own, enemies=s.enemies[:1])


def records(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def mode_events(path: Path) -> list[dict[str, Any]]:
    return [r for r in records(path) if r["type"] == "event" and r["event"] == "mode"]


def track(path: Path, uav_id: str) -> list[tuple[float, float, float, float]]:
    """(t, x, y, heading_rad) of one UAV from the truth log."""
    return [
        (r["t"], a["x_km"], a["y_km"], math.radians(a["heading_deg"]))
        for r in records(path) if r["type"] == "state"
        for a in r["aircraft"] if a["id"] == uav_id
    ]  # fmt: skip


def wp_at(s: Scenario, x_km: float, y_km: float) -> Wp:
    g = geo.to_geodetic(geo.LocalPoint(x_km, y_km, s.altitude_m), s.origin)
    return Wp(g.lat_deg, g.lon_deg, s.altitude_m)


async def heartbeat(gcs: Gcs, src: int = UAV) -> Message:
    gcs.flush()
    return await gcs.expect("HEARTBEAT", timeout=5, src=src)


async def set_mode(gcs: Gcs, *params: float, target: int = UAV) -> int:
    ack = await gcs.command_long(target, DO_SET_MODE, *params, timeout=5)
    return int(ack.result)


# --- raw MAVLink -----------------------------------------------------------------------------


async def test_do_set_mode_changes_heartbeat_mission_current_and_truth(
    paper: Scenario, tmp_path: Path
) -> None:
    truth = tmp_path / "truth.jsonl"
    async with running_sim(harmless(paper), "px4", speed=5, truth_path=truth) as (sim, gcs):
        hb = await heartbeat(gcs)
        assert mavutil.mode_string_v10(hb) == "MISSION"  # starts in its mission mode
        assert hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        # MAVSDK's hold: custom mode enabled (+ armed), main mode AUTO 4, sub mode LOITER 3
        t_asked = sim.world.t
        assert await set_mode(gcs, CUSTOM | 128, 4, 3) == mavlink2.MAV_RESULT_ACCEPTED
        t_acked = sim.world.t
        hb = await heartbeat(gcs)
        assert hb.custom_mode == (4 << 16) | (3 << 24)
        assert mavutil.mode_string_v10(hb) == "LOITER"
        assert fm.decode(hb.autopilot, hb.base_mode, hb.custom_mode) == fm.FlightMode(
            "LOITER", False
        )
        mc = await gcs.expect("MISSION_CURRENT", timeout=3, src=UAV)
        assert mc.mission_mode == 2  # suspended: not in mission mode
        other = await heartbeat(gcs, src=1)
        assert mavutil.mode_string_v10(other) == "MISSION"  # only the addressed UAV changed
        assert await set_mode(gcs, CUSTOM, 4, 4) == mavlink2.MAV_RESULT_ACCEPTED
        hb = await heartbeat(gcs)
        assert mavutil.mode_string_v10(hb) == "MISSION"
        mc = await gcs.expect("MISSION_CURRENT", timeout=3, src=UAV)
        assert mc.mission_mode == 1
        assert await set_mode(gcs, CUSTOM, 4, 4) == mavlink2.MAV_RESULT_ACCEPTED  # no change
        await heartbeat(gcs)
    events = mode_events(truth)
    assert [(e["id"], e["mode"], e["mission"], e["by_sysid"], e["by_compid"]) for e in events] == [
        ("UAV1", "LOITER", False, 245, 190),
        ("UAV1", "MISSION", True, 245, 190),
    ]
    assert t_asked <= events[0]["t"] <= t_acked
    assert set(events[0]) == {"type", "t", "event", "id", "mode", "mission", "by_sysid",
                              "by_compid"}  # fmt: skip


@pytest.mark.serial
async def test_a_mission_uploaded_in_loiter_is_stored_and_flown_back_in_mission(
    paper: Scenario,
) -> None:
    s = solo(paper)
    async with running_sim(s, "px4", speed=25) as (sim, gcs):
        assert await set_mode(gcs, CUSTOM, 4, 3, target=1) == mavlink2.MAV_RESULT_ACCEPTED
        item = waypoint(1, 0, wp_at(s, -5.0, 0.0), current=1)  # 4 km ahead of the launch point
        assert await gcs.upload(1, [item]) == mavlink2.MAV_MISSION_ACCEPTED  # as autopilots do
        assert [m.x for m in await gcs.download(1, timeout=3.0)] == [item.x]
        t_upload = sim.world.t
        await wait_until(lambda: sim.world.t > t_upload + 30.0, 10)  # a full circle
        assert sim.world.own[0].current == 0  # held: the waypoint was not flown
        assert await set_mode(gcs, CUSTOM, 4, 4, target=1) == mavlink2.MAV_RESULT_ACCEPTED
        reached = await gcs.expect("MISSION_ITEM_REACHED", timeout=10, src=1)
        assert reached.seq == 0


async def test_command_int_and_set_mode_message_on_ardupilot(paper: Scenario) -> None:
    async with running_sim(harmless(paper), "ardupilot", speed=5) as (_sim, gcs):
        assert mavutil.mode_string_v10(await heartbeat(gcs)) == "AUTO"
        gcs.send(mavlink2.MAVLink_command_int_message(
            UAV, 1, 0, DO_SET_MODE, 0, 0, CUSTOM, 11, 0, 0, 0, 0, 0.0,
        ))  # fmt: skip
        ack = await gcs.expect("COMMAND_ACK", lambda m: m.command == DO_SET_MODE, src=UAV)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED and ack.target_system == 245
        hb = await heartbeat(gcs)
        assert (hb.custom_mode, mavutil.mode_string_v10(hb)) == (11, "RTL")
        gcs.send(mavlink2.MAVLink_set_mode_message(UAV, CUSTOM, 0))  # MANUAL
        # ArduPilot acknowledges the SET_MODE message with COMMAND_ACK command = its msgid 11.
        ack = await gcs.expect("COMMAND_ACK", lambda m: m.command == 11, src=UAV)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        hb = await heartbeat(gcs)
        assert (hb.custom_mode, mavutil.mode_string_v10(hb)) == (0, "MANUAL")
        assert hb.base_mode & mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED


async def test_set_mode_message_on_px4_is_acked_as_do_set_mode(paper: Scenario) -> None:
    async with running_sim(harmless(paper), "px4", speed=5) as (_sim, gcs):
        gcs.send(mavlink2.MAVLink_set_mode_message(UAV, CUSTOM, fm.px4_custom_mode(4, 5)))
        ack = await gcs.expect("COMMAND_ACK", lambda m: m.command == DO_SET_MODE, src=UAV)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        assert mavutil.mode_string_v10(await heartbeat(gcs)) == "RTL"


async def test_spec_modes_are_base_modes(paper: Scenario) -> None:
    async with running_sim(harmless(paper), "spec", speed=5) as (_sim, gcs):
        hb = await heartbeat(gcs)
        assert (hb.base_mode, hb.custom_mode) == (mavlink2.MAV_MODE_AUTO_ARMED, 0)
        result = await set_mode(gcs, mavlink2.MAV_MODE_MANUAL_ARMED)
        assert result == mavlink2.MAV_RESULT_ACCEPTED
        hb = await heartbeat(gcs)
        assert hb.base_mode == mavlink2.MAV_MODE_MANUAL_ARMED
        assert not fm.decode(hb.autopilot, hb.base_mode, hb.custom_mode).mission
        assert await set_mode(gcs, mavlink2.MAV_MODE_AUTO_ARMED) == mavlink2.MAV_RESULT_ACCEPTED
        assert (await heartbeat(gcs)).base_mode == mavlink2.MAV_MODE_AUTO_ARMED


UNMODELLED = {
    "px4": [(CUSTOM, 6, 0), (CUSTOM, 4, 6), (CUSTOM, 12, 0), (mavlink2.MAV_MODE_AUTO_ARMED, 0, 0)],
    "ardupilot": [(CUSTOM, 18, 0), (CUSTOM, 9, 0), (CUSTOM, 13, 0), (0, 12, 0)],
    "spec": [(mavlink2.MAV_MODE_GUIDED_ARMED, 0, 0), (CUSTOM, 12, 0)],
}


@pytest.mark.parametrize("profile", sorted(UNMODELLED))
async def test_unmodelled_modes_are_denied_and_change_nothing(
    paper: Scenario, profile: str, tmp_path: Path
) -> None:
    truth = tmp_path / "truth.jsonl"
    async with running_sim(harmless(paper), profile, speed=5, truth_path=truth) as (_s, gcs):
        before = await heartbeat(gcs)
        for params in UNMODELLED[profile]:
            assert await set_mode(gcs, *params) == mavlink2.MAV_RESULT_DENIED, params
        after = await heartbeat(gcs)
        assert (after.base_mode, after.custom_mode) == (before.base_mode, before.custom_mode)
    assert mode_events(truth) == []


# --- flight in each mode, driven by ground software --------------------------------------------


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@asynccontextmanager
async def sim_to(port: int, scenario: Scenario, profile: str, speed: float,
                 truth: Path) -> AsyncIterator[Sim]:  # fmt: skip
    """The sim in-process, streaming to a GCS listening on ``port``."""
    sim = Sim(SimConfig(scenario, (OutAddress("127.0.0.1", port),), PROFILES[profile],
                        speed=speed, truth_path=truth))  # fmt: skip
    stop = asyncio.Event()
    task: asyncio.Task[None] | None = None
    try:
        await sim.start()
        task = asyncio.create_task(sim.run(stop))
        yield sim
    finally:
        stop.set()
        if task is not None:
            await task
        sim.close()


def wpl(s: Scenario, points: list[tuple[float, float]], home: bool) -> str:
    """QGC WPL 110; ArduPilot's seq 0 is home (here the launch point), PX4's is the first item."""
    lines = ["QGC WPL 110"]
    rows = [LAUNCH, *points] if home else points
    for seq, (x, y) in enumerate(rows):
        w = wp_at(s, x, y)
        frame = 0 if home and seq == 0 else 3
        lines.append(f"{seq}\t{int(seq == 0)}\t{frame}\t16\t0\t0\t0\t0\t{w.lat:.7f}\t{w.lon:.7f}"
                     f"\t{w.alt:.1f}\t1")  # fmt: skip
    return "\n".join(lines) + "\n"


# MAVProxy's `mode NAME` cannot switch a PX4 vehicle: for PX4 it passes pymavlink's px4_map tuple
# as param1 and fails with "required argument is not a float" (MAVProxy 1.8.75, pymavlink 2.4.50)
# before sending anything. Its `long DO_SET_MODE` sends the same COMMAND_LONG that `mode` would.
MAVPROXY_MODES = {
    "ardupilot": {"LOITER": "mode LOITER", "mission": "mode AUTO", "name": "AUTO"},
    "px4": {"LOITER": "long DO_SET_MODE 1 4 3", "mission": "long DO_SET_MODE 1 4 4",
            "name": "MISSION"},
}  # fmt: skip


async def wait_until(cond: Any, timeout: float) -> None:
    async with asyncio.timeout(timeout):
        while not cond():
            await asyncio.sleep(0.02)


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
async def test_mavproxy_loiter_then_auto(paper: Scenario, profile: str, tmp_path: Path) -> None:
    s = solo(paper)
    wp0, wp1 = (7.0, 0.0), (7.0, 4.0)  # 16 km ahead: not reached before the LOITER
    mission = tmp_path / "mission.txt"
    mission.write_text(wpl(s, [wp0, wp1], home=profile == "ardupilot"))
    truth = tmp_path / "truth.jsonl"
    port = free_udp_port()
    cmds = MAVPROXY_MODES[profile]
    proc = await start_mavproxy(port, 1, tmp_path)
    mp = MavProxy(proc)
    try:
        await mp.wait_for("Waiting for heartbeat", 20)
        async with sim_to(port, s, profile, 25.0, truth) as sim:
            uav = sim.world.own[0]
            await mp.wait_for("ARMED", 20)
            await mp.command(f"wp load {mission}")
            await mp.wait_for("Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
            await mp.command(cmds["LOITER"])
            assert "ACCEPTED" in await mp.wait_for("DO_SET_MODE")
            await mp.wait_for("Mode LOITER")  # MAVProxy read it from the HEARTBEAT
            t_hold = sim.world.t
            await wait_until(lambda: sim.world.t > t_hold + 45.0, 10)  # 1.5 laps
            assert uav.current == 0  # took no waypoint
            await mp.command(cmds["mission"])
            await mp.wait_for(f"Mode {cmds['name']}")
            await wait_until(lambda: uav.current >= 1, 15)  # flies to its mission again
    finally:
        proc.kill()
        await proc.wait()
    events = mode_events(truth)
    assert [(e["mode"], e["by_sysid"]) for e in events] == [("LOITER", 250), (cmds["name"], 250)]
    t0, t1 = events[0]["t"], events[1]["t"]
    states = track(truth, "UAV0")
    _, hx, hy, hh = next(p for p in states if p[0] == t0)  # where it was told to hold
    cx, cy = hx + R_KM * math.sin(hh), hy - R_KM * math.cos(hh)  # centre: R to its right
    loiter = [(x, y) for t, x, y, _ in states if t0 < t <= t1]
    assert len(loiter) > 400
    assert max(abs(math.hypot(x - cx, y - cy) - R_KM) for x, y in loiter) < TOL_KM
    assert max(math.hypot(x - hx, y - hy) for x, y in loiter) <= 2 * R_KM + TOL_KM
    after = [(x, y) for t, x, y, _ in states if t > t1]
    assert min(math.hypot(x - wp0[0], y - wp0[1]) for x, y in after) <= 0.1 + 0.02


async def test_mavsdk_hold_and_return_to_launch_on_px4(paper: Scenario, tmp_path: Path) -> None:
    s = solo(paper)
    truth = tmp_path / "truth.jsonl"
    port = free_udp_port()
    config = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    async with mavsdk.Mavsdk(config) as m, sim_to(port, s, "px4", 10.0, truth) as sim:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = None
        for _ in range(100):
            await asyncio.sleep(0.1)
            systems = {await x.get_system_id(): x for x in await m.get_systems()}
            if 1 in systems:
                system = systems[1]
                break
        assert system is not None
        modes = TelemetryAsync(system).subscribe_flight_mode()
        try:
            assert await anext(modes) == MavsdkMode.MISSION
            await ActionAsync(system).hold()
            assert sim.vehicles[0].mode == fm.FlightMode("LOITER", False)
            async with asyncio.timeout(5):
                while await anext(modes) != MavsdkMode.HOLD:
                    pass
            await ActionAsync(system).return_to_launch()
            assert sim.vehicles[0].mode.name == "RTL"
            async with asyncio.timeout(5):
                while await anext(modes) != MavsdkMode.RETURN_TO_LAUNCH:
                    pass
        finally:
            await modes.aclose()
    assert [e["mode"] for e in mode_events(truth)] == ["LOITER", "RTL"]


@pytest.mark.serial
async def test_rtl_heads_to_the_launch_point_and_circles_there(
    paper: Scenario, tmp_path: Path
) -> None:
    s = solo(paper)
    truth = tmp_path / "truth.jsonl"
    async with running_sim(s, "ardupilot", speed=25, truth_path=truth) as (sim, gcs):
        far = wp_at(s, 5.0, 0.0)
        items = [waypoint(1, i, far, int(i == 1)) for i in range(2)]  # seq 0 is home
        assert await gcs.upload(1, items) == mavlink2.MAV_MISSION_ACCEPTED
        await wait_until(lambda: sim.world.t > 20.0, 10)  # 4 km out, heading away
        assert await set_mode(gcs, CUSTOM, 11, target=1) == mavlink2.MAV_RESULT_ACCEPTED
        t_rtl = sim.world.t
        mc = await gcs.expect("MISSION_CURRENT", timeout=5, src=1)
        assert mc.mission_mode == 2
        await wait_until(lambda: sim.world.t > t_rtl + 90.0, 15)
    states = [(t, x, y) for t, x, y, _ in track(truth, "UAV0") if t > t_rtl]
    d = [math.hypot(x - LAUNCH[0], y - LAUNCH[1]) for _, x, y in states]
    assert d[0] > 3.9
    arrive = next(i for i, di in enumerate(d) if di <= 0.1 + 0.02)
    assert states[arrive][0] - t_rtl < 45.0  # 15 s turn back, then 4 km at 200 m/s
    assert max(d[arrive:]) <= 2 * R_KM + TOL_KM  # circles over the launch point
    assert len(d) - arrive > 300
