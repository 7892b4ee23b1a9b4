"""Mission items as the vehicle stores them (MISSION_ITEM_INT fields, mission_type 0)."""

from __future__ import annotations

from dataclasses import dataclass

from swarm_common.mavlink import Message, from_deg_e7, mavlink2, to_deg_e7

GLOBAL_FRAMES = frozenset(
    {
        mavlink2.MAV_FRAME_GLOBAL,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink2.MAV_FRAME_GLOBAL_INT,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)
"""Frames whose x/y are latitude/longitude; z is metres (relative to home for *RELATIVE_ALT*)."""

RELATIVE_ALT_FRAMES = frozenset(
    {mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
)


@dataclass(frozen=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int  # latitude, degE7
    y: int  # longitude, degE7
    z: float  # altitude, m
    mission_type: int = mavlink2.MAV_MISSION_TYPE_MISSION

    @classmethod
    def from_message(cls, msg: Message) -> MissionItem:
        """From MISSION_ITEM_INT, or the deprecated float MISSION_ITEM (degrees -> degE7)."""
        if msg.get_type() == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        else:
            x, y = to_deg_e7(float(msg.x)), to_deg_e7(float(msg.y))
        return cls(
            seq=int(msg.seq),
            frame=int(msg.frame),
            command=int(msg.command),
            current=int(msg.current),
            autocontinue=int(msg.autocontinue),
            param1=float(msg.param1),
            param2=float(msg.param2),
            param3=float(msg.param3),
            param4=float(msg.param4),
            x=x,
            y=y,
            z=float(msg.z),
            mission_type=int(getattr(msg, "mission_type", 0)),
        )

    def with_seq(self, seq: int, current: int) -> MissionItem:
        return MissionItem(
            seq,
            self.frame,
            self.command,
            current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.x,
            self.y,
            self.z,
            self.mission_type,
        )

    def to_item_int(self, target_system: int, target_component: int) -> Message:
        return mavlink2.MAVLink_mission_item_int_message(
            target_system,
            target_component,
            self.seq,
            self.frame,
            self.command,
            self.current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.x,
            self.y,
            self.z,
            self.mission_type,
        )

    def to_item_float(self, target_system: int, target_component: int) -> Message:
        """The deprecated MISSION_ITEM, for a partner that downloads with MISSION_REQUEST."""
        return mavlink2.MAVLink_mission_item_message(
            target_system,
            target_component,
            self.seq,
            self.frame,
            self.command,
            self.current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            from_deg_e7(self.x),
            from_deg_e7(self.y),
            self.z,
            self.mission_type,
        )

    def check(self) -> int:
        """MAV_MISSION_RESULT for storing this item as a flyable waypoint."""
        if self.command != mavlink2.MAV_CMD_NAV_WAYPOINT:
            return int(mavlink2.MAV_MISSION_UNSUPPORTED)
        if self.frame not in GLOBAL_FRAMES:
            return int(mavlink2.MAV_MISSION_UNSUPPORTED_FRAME)
        if abs(self.x) > 900_000_000:
            return int(mavlink2.MAV_MISSION_INVALID_PARAM5_X)
        if abs(self.y) > 1_800_000_000:
            return int(mavlink2.MAV_MISSION_INVALID_PARAM6_Y)
        return int(mavlink2.MAV_MISSION_ACCEPTED)
