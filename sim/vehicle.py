"""One own UAV as a MAVLink 2 system (scenario sysid, compid 1): streams, commands, missions.

Streams, in sim time: HEARTBEAT 1 Hz (MAV_TYPE_FIXED_WING, armed, its flight mode encoded as its
autopilot does: swarm_common.flight_modes), GLOBAL_POSITION_INT 10 Hz, MISSION_CURRENT 1 Hz (with
mission_mode 1 in the mission mode, 2 suspended in any other), SYSTEM_TIME 1 Hz, and
MISSION_ITEM_REACHED when an item is reached. It answers what real clients ask on connect so that
they do not stall (AUTOPILOT_VERSION, PARAM_REQUEST_LIST; any other command gets COMMAND_ACK
UNSUPPORTED, as the command protocol requires an ACK for every COMMAND_LONG/COMMAND_INT).

Flight modes: it starts in its profile's mission mode and changes mode only when a ground station
asks, with MAV_CMD_DO_SET_MODE (COMMAND_LONG or COMMAND_INT: param1 base mode, param2 custom main
mode or ArduPilot mode number, param3 PX4 sub mode) or the SET_MODE message: COMMAND_ACK ACCEPTED,
or DENIED for a mode its profile does not model (and, as ArduPilot, for a PX4/ArduPilot request
without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED). How each mode flies is sim.world.Steering.

A lost UAV is down: it stops flying (``alive`` false in the truth log) but keeps its MAVLink link,
reporting MAV_STATE_FLIGHT_TERMINATION and a frozen position, so that ground software keeps its
connection and can still be inspected after the engagement.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from sim.link import Route
from sim.mission_items import RELATIVE_ALT_FRAMES, MissionItem
from sim.mission_server import MissionResult, MissionServer, Partner
from sim.profiles import Profile
from sim.world import ACCEPTANCE_RADIUS_KM, OwnUav, Steering
from swarm_common import fence, flight_modes, geo
from swarm_common.mavlink import (
    MAV_COMP_ID_ALL,
    MAV_COMP_ID_AUTOPILOT1,
    UINT16_MAX,
    Encoder,
    Message,
    from_deg_e7,
    mavlink2,
    to_deg_e7,
)
from swarm_common.scenario import OwnSpec, Scenario
from swarm_common.signing import Signing
from swarm_common.zones import Airspace

log = logging.getLogger(__name__)

TICKS_PER_SECOND = 10  # world ticks of 0.1 s
SLOW_STREAM_EVERY = 10  # HEARTBEAT, MISSION_CURRENT, SYSTEM_TIME: 1 Hz

# Autopilots whose modes are custom modes: a mode request without the flag names none of them.
_CUSTOM_MODE_AUTOPILOTS = frozenset(
    {mavlink2.MAV_AUTOPILOT_PX4, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA}
)
_CAPABILITIES = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)


class Transmit(Protocol):
    def broadcast(self, data: bytes) -> None: ...

    def reply(self, data: bytes, route: Route) -> None: ...


@dataclass(frozen=True)
class Param:
    name: str
    value: float


@dataclass(frozen=True)
class ModeChange:
    """A flight-mode change and who asked for it, for the truth log."""

    name: str  # swarm_common.flight_modes name
    mission: bool  # the new mode flies the mission
    by_sysid: int
    by_compid: int


class Vehicle:
    def __init__(
        self,
        uav: OwnUav,
        spec: OwnSpec,
        scenario: Scenario,
        profile: Profile,
        links: Transmit,
        wall_clock: Callable[[], float],
        unix_epoch_s: float,
        on_mission_result: Callable[[str, MissionResult], None],
        signing: Signing | None = None,
        on_mode_change: Callable[[str, ModeChange], None] | None = None,
        on_fence_change: Callable[[str, tuple[Airspace, ...]], None] | None = None,
    ) -> None:
        self.uav = uav
        self.sysid = spec.sysid
        self.compid = MAV_COMP_ID_AUTOPILOT1
        self._scenario = scenario
        self._origin = scenario.origin
        self._profile = profile
        self._links = links
        self._encoder = Encoder(self.sysid, self.compid, signing)
        self._unix_epoch_s = unix_epoch_s
        self._t = 0.0
        self._on_mode_change = on_mode_change
        self.mode = flight_modes.decode(
            profile.autopilot, *flight_modes.encode(profile.autopilot, profile.mission_mode)
        )
        uav.loiter_radius_km = profile.loiter_radius_m / 1000.0
        uav.set_steering(profile.modes[self.mode.name])
        self._params = (
            Param("SYSID_THISMAV", float(self.sysid)),
            Param("WP_RADIUS", ACCEPTANCE_RADIUS_KM * 1000.0),
        )
        home_pos = geo.to_geodetic(geo.LocalPoint(spec.x_km, spec.y_km, 0.0), self._origin)
        home = MissionItem(
            seq=0,
            frame=mavlink2.MAV_FRAME_GLOBAL,
            command=mavlink2.MAV_CMD_NAV_WAYPOINT,
            current=0,
            autocontinue=1,
            param1=0.0,
            param2=0.0,
            param3=0.0,
            param4=0.0,
            x=to_deg_e7(home_pos.lat_deg),
            y=to_deg_e7(home_pos.lon_deg),
            z=home_pos.alt_m,
        )
        self.missions = MissionServer(
            profile,
            self.sysid,
            self.compid,
            home,
            self,
            self._send,
            wall_clock,
            lambda r: on_mission_result(uav.id, r),
            origin=self._origin,
            on_fence=self._fence_changed,
        )
        self._on_fence_change = on_fence_change
        # What the stored fence holds this UAV to, kept for the referee's every tick.
        self.fence_held: tuple[Airspace, ...] = ()

    @property
    def alive(self) -> bool:
        return self.uav.alive

    # --- the geofence it holds ---------------------------------------------------------------

    def fence_airspace(self) -> Airspace:
        """The stored fence's zones in the local frame (km); empty without a fence. The server
        only stores fences that read whole (MissionServer._commit_fence)."""
        return fence.parse_fence(self.missions.fence, self._origin).airspace

    def fence_airspaces(self) -> tuple[Airspace, ...]:
        """What the fence holds this vehicle to, under its autopilot's inclusion rule
        (swarm_common.fence.held_to): what a referee judges its flown track against."""
        rule = fence.inclusion_rule_for(self._profile.autopilot)
        return fence.held_to(self.fence_airspace(), rule)

    def _fence_changed(self) -> None:
        self.fence_held = self.fence_airspaces()
        if self._on_fence_change is not None:
            self._on_fence_change(self.uav.id, self.fence_held)

    # --- MissionTarget ------------------------------------------------------------------------

    def fly(self, waypoints: Sequence[MissionItem], index: int, keep_active_leg: bool) -> None:
        wps = [self.item_km(it) for it in waypoints]
        uav = self.uav
        if keep_active_leg and uav.mission:
            if uav.current >= len(uav.mission):
                index = len(wps)  # the mission was complete: it stays complete
            elif uav.current < len(wps):
                # ArduPilot flies its in-RAM copy of the current command to completion.
                wps[uav.current] = uav.mission[uav.current]
                index = uav.current
        uav.set_mission(wps, index)
        self._send_mission_current()

    def current_index(self) -> int:
        n = len(self.uav.mission)
        return -1 if n == 0 else min(self.uav.current, n - 1)

    def item_km(self, item: MissionItem) -> tuple[float, float]:
        """A mission item's position in the local frame (km)."""
        alt = item.z + self._origin.alt_m if item.frame in RELATIVE_ALT_FRAMES else item.z
        p = geo.to_local(geo.GeoPoint(from_deg_e7(item.x), from_deg_e7(item.y), alt), self._origin)
        return p.x_km, p.y_km

    # --- world events ---------------------------------------------------------------------

    def on_tick(self, tick: int, t: float) -> None:
        """Send the streams due at this tick (tick counts 0.1 s of sim time)."""
        self._t = t
        # Spread the 1 Hz messages of different vehicles over the second.
        if (tick + self.sysid) % SLOW_STREAM_EVERY == 0:
            self._send(self._heartbeat(), None)
            self._send_mission_current()
            self._send(self._system_time(), None)
        self._send(self.global_position_int(), None)

    def on_reached(self, index: int) -> None:
        seq = index + self.missions.first_seq
        self._send(mavlink2.MAVLink_mission_item_reached_message(seq), None)

    def shoot_down(self) -> None:
        self.uav.alive = False

    # --- messages out -----------------------------------------------------------------------

    def _send(self, msg: Message, to: Partner | None) -> None:
        data = self._encoder.encode(msg)
        if to is None:
            self._links.broadcast(data)
        else:
            assert isinstance(to.route, Route)
            self._links.reply(data, to.route)

    def _heartbeat(self) -> Message:
        base_mode, custom_mode = flight_modes.encode(self._profile.autopilot, self.mode.name)
        return mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_FIXED_WING,
            self._profile.autopilot,
            base_mode | mavlink2.MAV_MODE_FLAG_SAFETY_ARMED,
            custom_mode,
            self._system_status(),
            3,
        )

    def _system_status(self) -> int:
        return mavlink2.MAV_STATE_ACTIVE if self.alive else mavlink2.MAV_STATE_FLIGHT_TERMINATION

    def global_position_int(self) -> Message:
        uav = self.uav
        g = geo.to_geodetic(
            geo.LocalPoint(uav.x_km, uav.y_km, self._scenario.altitude_m), self._origin
        )
        speed = uav.speed_kmps * 1e5 if uav.alive else 0.0  # cm/s
        v_north, v_east = geo.velocity_ne_from_math(speed, uav.heading_rad)
        return mavlink2.MAVLink_global_position_int_message(
            round(self._t * 1000.0),
            to_deg_e7(g.lat_deg),
            to_deg_e7(g.lon_deg),
            round(g.alt_m * 1000.0),
            round(geo.height_above_origin(g, self._origin) * 1000.0),
            round(v_north),
            round(v_east),
            0,
            geo.compass_cdeg_from_math(uav.heading_rad),
        )

    def _mission_current(self) -> Message:
        total = self.missions.total
        uav = self.uav
        if total == 0:
            state = mavlink2.MISSION_STATE_NO_MISSION
        elif uav.current >= len(uav.mission):
            state = mavlink2.MISSION_STATE_COMPLETE
        else:
            state = mavlink2.MISSION_STATE_ACTIVE
        seq = max(self.missions.current_seq(), 0)
        return mavlink2.MAVLink_mission_current_message(
            seq,
            total if total else UINT16_MAX,
            state,
            1 if self.mode.mission else 2,  # mission_mode: 1 in mission mode, 2 suspended
        )

    def _send_mission_current(self) -> None:
        self._send(self._mission_current(), None)

    def _system_time(self) -> Message:
        return mavlink2.MAVLink_system_time_message(
            round((self._unix_epoch_s + self._t) * 1e6), round(self._t * 1000.0)
        )

    # --- messages in ------------------------------------------------------------------------

    def handle(self, msg: Message, route: Route) -> None:
        """A message whose target_system is this vehicle (or broadcast)."""
        if self.missions.handle(msg, route):
            return
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if int(msg.target_component) in (self.compid, MAV_COMP_ID_ALL):
                self._on_command(msg, Partner.of(msg, route))
        elif kind == "PARAM_REQUEST_LIST":
            for i in range(len(self._params)):
                self._send(self._param_value(i), Partner.of(msg, route))
        elif kind == "PARAM_REQUEST_READ":
            self._on_param_read(msg, Partner.of(msg, route))
        elif kind == "PARAM_SET":
            # Read-only parameters: the reply carries the unchanged value, as the spec wants.
            self._on_param_read(msg, Partner.of(msg, route))
        elif kind == "SET_MODE":  # superseded by DO_SET_MODE, still sent (pymavlink, scripts)
            self._on_set_mode_msg(msg, Partner.of(msg, route))

    def _on_command(self, msg: Message, partner: Partner) -> None:
        command = int(msg.command)
        result = mavlink2.MAV_RESULT_UNSUPPORTED
        follow_up: Message | None = None
        if command == mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok = self.missions.set_current(int(msg.param1))
            result = mavlink2.MAV_RESULT_ACCEPTED if ok else mavlink2.MAV_RESULT_FAILED
        elif command == mavlink2.MAV_CMD_DO_SET_MODE:
            custom = flight_modes.command_custom_mode(
                self._profile.autopilot, float(msg.param2), float(msg.param3)
            )
            result = self._request_mode(_flags(float(msg.param1)), custom, partner)
        elif command == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, follow_up = mavlink2.MAV_RESULT_ACCEPTED, self._autopilot_version()
        elif command == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            follow_up = self._requested_message(int(msg.param1))
            if follow_up is not None:
                result = mavlink2.MAV_RESULT_ACCEPTED
        self._send(
            mavlink2.MAVLink_command_ack_message(
                command, result, 0, 0, partner.sysid, partner.compid
            ),
            partner,
        )
        if follow_up is not None:
            self._send(follow_up, partner)

    def _on_set_mode_msg(self, msg: Message, partner: Partner) -> None:
        result = self._request_mode(int(msg.base_mode), int(msg.custom_mode), partner)
        self._send(
            mavlink2.MAVLink_command_ack_message(
                self._profile.set_mode_ack_command, result, 0, 0, partner.sysid, partner.compid
            ),
            partner,
        )

    def _request_mode(self, base_mode: int, custom_mode: int, by: Partner) -> int:
        """Switch to the requested mode if the profile models it; returns the MAV_RESULT."""
        autopilot = self._profile.autopilot
        custom_flag = base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if not self.alive or (autopilot in _CUSTOM_MODE_AUTOPILOTS and not custom_flag):
            return mavlink2.MAV_RESULT_DENIED  # down for good; or no custom mode named
        mode = flight_modes.decode(autopilot, base_mode, custom_mode)
        steering = self._profile.modes.get(mode.name)
        if steering is None:
            log.info("sysid %d: mode %s denied (not modelled)", self.sysid, mode.name)
            return mavlink2.MAV_RESULT_DENIED
        if mode != self.mode:  # the mode it is in already is not entered again
            self._enter(mode, steering, by)
        return mavlink2.MAV_RESULT_ACCEPTED

    def _enter(self, mode: flight_modes.FlightMode, steering: Steering, by: Partner) -> None:
        self.mode = mode
        self.uav.set_steering(steering)
        if self._on_mode_change is not None:
            self._on_mode_change(
                self.uav.id, ModeChange(mode.name, mode.mission, by.sysid, by.compid)
            )

    def _requested_message(self, msg_id: int) -> Message | None:
        makers: dict[int, Callable[[], Message]] = {
            mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
            mavlink2.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT: self._mission_current,
            mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
        }
        make = makers.get(msg_id)
        return make() if make is not None else None

    def _autopilot_version(self) -> Message:
        return mavlink2.MAVLink_autopilot_version_message(
            _CAPABILITIES, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid
        )

    def _param_value(self, index: int) -> Message:
        p = self._params[index]
        return mavlink2.MAVLink_param_value_message(
            p.name.encode(), p.value, mavlink2.MAV_PARAM_TYPE_REAL32, len(self._params), index
        )

    def _on_param_read(self, msg: Message, partner: Partner) -> None:
        raw = msg.param_id
        name = (raw if isinstance(raw, str) else raw.decode(errors="replace")).rstrip("\x00")
        index = getattr(msg, "param_index", -1)
        for i, p in enumerate(self._params):
            if p.name == name or (index >= 0 and i == index and not name):
                self._send(self._param_value(i), partner)
                return


def _flags(param: float) -> int:
    """A base mode carried in a float command parameter (NaN and out of range: no flags)."""
    return int(param) & 0xFF if 0.0 <= param < 256.0 else 0
