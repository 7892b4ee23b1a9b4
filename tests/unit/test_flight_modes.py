"""The flight-mode codec (swarm_common.flight_modes) and how the world model flies each mode.

The codec is checked against pymavlink's own maps (what MAVProxy shows and sends), and against
HEARTBEATs encoded to real MAVLink bytes and decoded again by pymavlink's ``mode_string_v10``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from sim.world import ACCEPTANCE_RADIUS_KM, TICK_S, OwnUav, Steering, World
from swarm_common import flight_modes as fm
from swarm_common.mavlink import Decoder, Encoder, mavlink2
from swarm_common.scenario import Scenario

PX4 = mavlink2.MAV_AUTOPILOT_PX4
ARDUPILOT = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
GENERIC = mavlink2.MAV_AUTOPILOT_GENERIC
AUTOPILOTS = (PX4, ARDUPILOT, GENERIC)
CUSTOM = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED

# --- codec -----------------------------------------------------------------------------------


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
def test_every_mode_of_a_table_round_trips(autopilot: int) -> None:
    names = fm.mode_names(autopilot)
    assert len(names) == len(set(names)) >= 3
    for name in names:
        base, custom = fm.encode(autopilot, name)
        assert not base & ARMED  # armed is a state, not a mode: the vehicle adds it
        decoded = fm.decode(autopilot, base | ARMED, custom)
        assert decoded.name == name
        assert fm.decode(autopilot, base, custom) == decoded


def test_only_the_mission_modes_fly_the_mission() -> None:
    missions = {
        ap: [n for n in fm.mode_names(ap) if fm.decode(ap, *fm.encode(ap, n)).mission]
        for ap in AUTOPILOTS
    }
    assert missions == {PX4: ["MISSION"], ARDUPILOT: ["AUTO"], GENERIC: ["AUTO"]}
    assert fm.decode(PX4, 157, fm.px4_custom_mode(4, 4)) == fm.FlightMode("MISSION", True)
    assert fm.decode(PX4, 157, fm.px4_custom_mode(4, 3)) == fm.FlightMode("LOITER", False)
    assert fm.decode(ARDUPILOT, 217, 10) == fm.FlightMode("AUTO", True)
    assert fm.decode(ARDUPILOT, 217, 12) == fm.FlightMode("LOITER", False)


def test_px4_agrees_with_pymavlink() -> None:
    for main in range(12):
        for sub in range(12):
            theirs = mavutil.interpret_px4_mode(0, fm.px4_custom_mode(main, sub))
            ours = fm.decode(PX4, CUSTOM, fm.px4_custom_mode(main, sub)).name
            if theirs != "UNKNOWN":
                assert ours == theirs, (main, sub)
    for name, (base, main, sub) in mavutil.px4_map.items():
        assert fm.encode(PX4, name) == (base, fm.px4_custom_mode(main, sub)), name
    # AUTO.MISSION: main mode 4 in byte 2, sub mode 4 in byte 3 (px4_custom_mode.h)
    assert fm.encode(PX4, "MISSION")[1] == (4 << 16) | (4 << 24)


def test_arduplane_agrees_with_pymavlink() -> None:
    theirs = mavutil.mode_mapping_bynumber(mavlink2.MAV_TYPE_FIXED_WING)
    assert theirs is not None
    assert {fm.encode(ARDUPILOT, n)[1]: n for n in fm.mode_names(ARDUPILOT)} == theirs
    for number, name in theirs.items():
        assert fm.decode(ARDUPILOT, CUSTOM | ARMED, number).name == name
    assert [fm.encode(ARDUPILOT, n)[1] for n in ("MANUAL", "CIRCLE", "AUTO", "RTL", "LOITER",
                                                 "GUIDED")] == [0, 1, 10, 11, 12, 15]  # fmt: skip


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
def test_pymavlink_reads_our_heartbeats_as_we_do(autopilot: int) -> None:
    """Encode HEARTBEATs to bytes and let pymavlink name their modes, as MAVProxy does."""
    enc, dec = Encoder(1, 1), Decoder()
    for name in fm.mode_names(autopilot):
        base, custom = fm.encode(autopilot, name)
        hb = mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_FIXED_WING, autopilot, base | ARMED, custom, 4, 3
        )
        (got,) = dec.decode(enc.encode(hb))
        theirs = mavutil.mode_string_v10(got)
        ours = fm.decode(got.autopilot, got.base_mode, got.custom_mode).name
        if autopilot == GENERIC:
            assert theirs == f"Mode(0x{base | ARMED:08x})"  # pymavlink names no generic modes
        elif theirs != "UNKNOWN":
            assert ours == theirs


def test_generic_modes_are_the_mav_mode_values() -> None:
    """The spec's MAV_MODE enum: the base_mode flags are the whole mode."""
    assert fm.encode(GENERIC, "AUTO") == (mavlink2.MAV_MODE_AUTO_DISARMED, 0)
    assert fm.encode(GENERIC, "MANUAL") == (mavlink2.MAV_MODE_MANUAL_DISARMED, 0)
    assert fm.decode(GENERIC, mavlink2.MAV_MODE_AUTO_ARMED, 0) == fm.FlightMode("AUTO", True)
    assert fm.decode(GENERIC, mavlink2.MAV_MODE_GUIDED_ARMED, 0).name == "GUIDED"
    # Any base mode with the AUTO flag is the mission mode, whatever else it carries.
    assert fm.decode(GENERIC, mavlink2.MAV_MODE_FLAG_AUTO_ENABLED | CUSTOM, 7).mission


def test_unknown_modes_decode_to_a_non_mission_name() -> None:
    assert fm.decode(PX4, CUSTOM, fm.px4_custom_mode(12, 0)) == fm.FlightMode(
        "PX4(main=12,sub=0)", False
    )
    assert fm.decode(PX4, CUSTOM, fm.px4_custom_mode(4, 77)) == fm.FlightMode(
        "PX4(main=4,sub=77)", False
    )
    assert fm.decode(ARDUPILOT, CUSTOM, 9) == fm.FlightMode("ARDUPILOT(mode=9)", False)
    # ArduCopter numbers modes differently: its 3 (AUTO) is not ArduPlane's; never a mission.
    copter = fm.decode(ARDUPILOT, CUSTOM, 10, mav_type=mavlink2.MAV_TYPE_QUADROTOR)
    assert copter == fm.FlightMode("ARDUPILOT(type=2,mode=10)", False)


@settings(derandomize=True, max_examples=400, deadline=None, database=None)
@given(
    autopilot=st.integers(0, 255),
    base=st.integers(0, 255),
    custom=st.integers(0, 2**32 - 1),
    mav_type=st.integers(0, 255),
)
def test_decoding_is_total(autopilot: int, base: int, custom: int, mav_type: int) -> None:
    mode = fm.decode(autopilot, base, custom, mav_type=mav_type)
    head, unknown, _ = mode.name.partition("(")
    assert head and head == head.upper()
    if mode.mission:
        assert mode.name in ("AUTO", "MISSION")
    assert not (unknown and mode.mission)  # what the table lacks is never the mission mode


def test_encode_refuses_what_the_table_lacks_and_knows_the_usual_aliases() -> None:
    with pytest.raises(fm.UnknownMode, match="PX4"):
        fm.encode(PX4, "FBWA")
    with pytest.raises(fm.UnknownMode):
        fm.encode(ARDUPILOT, "MISSION")
    assert fm.encode(PX4, "hold") == fm.encode(PX4, "LOITER")  # QGC / MAVSDK say Hold
    assert fm.encode(PX4, "AUTO") == fm.encode(PX4, "MISSION")
    assert fm.encode(PX4, "RETURN") == fm.encode(PX4, "RTL")


def test_do_set_mode_params_give_the_heartbeat_custom_mode() -> None:
    # What MAVSDK's action.hold() sends to PX4: param2 main mode, param3 sub mode.
    assert fm.command_custom_mode(PX4, 4.0, 3.0) == fm.encode(PX4, "LOITER")[1]
    assert fm.command_custom_mode(ARDUPILOT, 12.0, 0.0) == 12
    assert fm.command_custom_mode(GENERIC, 0.0, 0.0) == 0


# --- how the world model flies each mode ------------------------------------------------------


def turn_radius_km(uav: OwnUav) -> float:
    return uav.speed_kmps / uav.turn_rate_rps


def fly(world: World, seconds: float, uav: OwnUav) -> tuple[list[tuple[float, float]], list]:
    track, reached, prev = [], [], uav.heading_rad
    for _ in range(round(seconds / TICK_S)):
        reached += [e for e in world.step() if e.kind == "reached" and e.id == uav.id]
        turn = abs((uav.heading_rad - prev + math.pi) % (2 * math.pi) - math.pi)
        assert turn <= uav.turn_rate_rps * TICK_S + 1e-12
        prev = uav.heading_rad
        track.append((uav.x_km, uav.y_km))
    return track, reached


def test_loiter_circles_through_the_hold_point_at_the_turn_limit(paper: Scenario) -> None:
    w = World(paper, 1)
    uav = w.own[0]
    uav.set_mission([(5.0, 5.0), (6.0, -5.0)])  # straight ahead, 21 km away
    fly(w, 5.0, uav)
    hold = (uav.x_km, uav.y_km)
    heading = uav.heading_rad
    uav.set_steering(Steering.LOITER)
    orbit = uav.orbit
    assert orbit is not None
    r = turn_radius_km(uav)
    assert orbit.radius_km == pytest.approx(r) == pytest.approx(0.955, abs=0.001)
    # Clockwise, as PX4 and ArduPlane loiter by default: the centre is R to the right.
    right = (math.sin(heading), -math.cos(heading))
    assert (orbit.x_km, orbit.y_km) == pytest.approx(
        (hold[0] + r * right[0], hold[1] + r * right[1])
    )
    track, reached = fly(w, 65.0, uav)  # two laps and a bit
    assert reached == [] and uav.current == 0
    from_centre = [math.hypot(x - orbit.x_km, y - orbit.y_km) for x, y in track]
    assert max(abs(d - r) for d in from_centre) < 0.015
    from_hold = [math.hypot(x - hold[0], y - hold[1]) for x, y in track]
    assert max(from_hold) == pytest.approx(2 * r, abs=0.02)  # it does fly the whole circle
    assert min(from_hold[300:]) < 0.02  # and comes back over the hold point


def test_loiter_radius_parameter_wins_when_larger(paper: Scenario) -> None:
    w = World(paper, 1)
    uav = w.own[0]
    uav.loiter_radius_km = 2.0
    uav.set_steering(Steering.LOITER)
    assert uav.orbit is not None and uav.orbit.radius_km == 2.0
    prev = uav.heading_rad
    track, _ = fly(w, 10.0, uav)
    turn = (prev - uav.heading_rad) / 10.0
    assert turn == pytest.approx(uav.speed_kmps / 2.0, rel=1e-6)  # V / R, under the limit
    assert (
        max(abs(math.hypot(x - uav.orbit.x_km, y - uav.orbit.y_km) - 2.0) for x, y in track) < 0.015
    )


def outbound(uav: OwnUav, w: World) -> None:
    uav.set_mission([(5.0, 5.0)])
    fly(w, 20.0, uav)  # 4 km out, launch point straight behind


def abeam(uav: OwnUav, w: World) -> None:
    # 0.5 km east of the launch point flying north: the point is inside the left turn circle,
    # where chasing it at the turn limit would circle it for ever.
    uav.x_km, uav.heading_rad = uav.launch[0] + 0.5, math.pi / 2


@pytest.mark.parametrize("start", [outbound, abeam])
def test_rtl_flies_to_the_launch_point_then_circles_there(
    paper: Scenario, start: Callable[[OwnUav, World], None]
) -> None:
    w = World(paper, 1)
    uav = w.own[0]
    launch = (uav.x_km, uav.y_km)
    assert uav.launch == launch
    start(uav, w)
    uav.set_steering(Steering.RTL)
    track, reached = fly(w, 150.0, uav)
    assert reached == []
    d = [math.hypot(x - launch[0], y - launch[1]) for x, y in track]
    arrive = next(i for i, di in enumerate(d) if di <= ACCEPTANCE_RADIUS_KM)
    assert arrive * TICK_S < 80.0
    assert uav.steering is Steering.RTL and uav.orbit is not None
    r = turn_radius_km(uav)
    assert max(d[arrive:]) <= 2 * r + 0.03  # circles there, through the launch point
    assert max(d[arrive:]) > 1.5 * r


def test_straight_holds_its_heading_and_a_mission_waits_for_mission_mode(paper: Scenario) -> None:
    w = World(paper, 1)
    uav = w.own[0]
    uav.set_steering(Steering.STRAIGHT)
    heading = uav.heading_rad
    uav.set_mission([(-5.0, -9.0), (-5.0, -3.0)])  # stored, as autopilots store it
    _, reached = fly(w, 30.0, uav)
    assert reached == [] and uav.heading_rad == heading and uav.current == 0
    uav.set_steering(Steering.MISSION)  # resumes from its current item
    _, reached = fly(w, 120.0, uav)
    assert [e.detail["seq"] for e in reached] == [0, 1]
