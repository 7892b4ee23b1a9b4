"""Autopilot profiles: where the vehicle-side mission protocol of real autopilots differs.

Sources (see shared notes/mavlink-facts.md §1-2):
- ``spec``: mavlink-devguide services/mission.md. Out-of-sequence items are dropped and the
  expected one re-requested; a new mission replaces the old one only once fully accepted;
  retry 250 ms, 5 retries then cancel.
- ``px4``: src/modules/mavlink/mavlink_mission.cpp. MISSION_REQUEST_INT; out-of-sequence items are
  ignored (PR #18084) and the 250 ms retry timer recovers; the mission is written to the inactive
  dataman slot and swapped in on completion; the item with current=1 becomes current, else the old
  index constrained to the new mission; 5 s protocol timeout without a message, then idle (no ACK).
- ``ardupilot``: libraries/GCS_MAVLink/MissionItemProtocol.cpp. seq 0 is home; items are requested
  with the deprecated MISSION_REQUEST; an out-of-sequence item is answered with MISSION_ACK
  INVALID_SEQUENCE and the transfer goes on; the store is truncated on MISSION_COUNT and written in
  place; the vehicle keeps flying its in-RAM current command after an upload; re-request every 1 s,
  MISSION_ACK OPERATION_CANCELLED after 8 s without an item.

Protocol timeouts are wall-clock seconds, not sim seconds: they belong to the link and to the
partner, which run in wall time whatever ``--speed`` says.

Flight modes (swarm_common.flight_modes for how HEARTBEAT carries them): each profile models a few
of its autopilot's modes and says how each flies (sim.world.Steering); DO_SET_MODE / SET_MODE to
any other mode is DENIED. A vehicle starts in the profile's mission mode.
- ``px4``: MISSION (AUTO.MISSION) flies the mission; LOITER (AUTO.LOITER, "Hold") circles; RTL
  (AUTO.RTL) flies home and circles there (NAV_LOITER_RAD 80 m); MANUAL, STABILIZED, ACRO, ALTCTL
  and POSCTL fly straight on, sticks centred. SET_MODE is answered with COMMAND_ACK for
  MAV_CMD_DO_SET_MODE, as PX4's commander acknowledges the vehicle command it becomes.
- ``ardupilot`` (ArduPlane): AUTO flies the mission; LOITER, CIRCLE and GUIDED (which loiters
  where it is until given a guided target, which this sim does not take) circle; RTL flies home
  and circles there (WP_LOITER_RAD 60 m); MANUAL, STABILIZE, TRAINING, ACRO, FBWA, FBWB and CRUISE
  fly straight on. SET_MODE is answered with COMMAND_ACK command 11, SET_MODE's message id
  (GCS_MAVLINK::handle_set_mode).
- ``spec`` (MAV_AUTOPILOT_GENERIC): MAV_MODE base modes only: AUTO flies the mission, MANUAL and
  STABILIZE fly straight on; there is no standard base mode for loiter or return.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from sim.world import Steering
from swarm_common.mavlink import mavlink2


class OutOfSequence(enum.Enum):
    REREQUEST = "re-request the expected item"
    IGNORE = "ignore, the retry timer recovers"
    NACK = "MISSION_ACK INVALID_SEQUENCE, transfer goes on"


class CurrentAfterUpload(enum.Enum):
    FLAGGED_OR_FIRST = "item with current=1, else the first item"
    FLAGGED_OR_KEEP = "item with current=1, else the old index constrained to the new mission"
    KEEP = "keep flying the current command until told otherwise"


@dataclass(frozen=True)
class Profile:
    name: str
    autopilot: int  # HEARTBEAT.autopilot (MAV_AUTOPILOT)
    mission_mode: str  # the flight mode that flies the mission, and the one it starts in
    # The modelled flight modes (swarm_common.flight_modes names) and how each flies.
    modes: dict[str, Steering] = field(hash=False)
    loiter_radius_m: float  # the autopilot's loiter radius setting; the flown one is at least V/ω
    set_mode_ack_command: int  # COMMAND_ACK.command answering a SET_MODE message
    home_at_seq0: bool
    request_int: bool  # MISSION_REQUEST_INT (True) or the deprecated MISSION_REQUEST
    out_of_sequence: OutOfSequence
    atomic: bool  # swap in on completion (True) or write in place (False)
    current_after_upload: CurrentAfterUpload
    retry_s: float  # re-request an item not received within this
    max_retries: int | None  # cancel after this many re-requests of one item (None: no limit)
    timeout_s: float  # give up when nothing arrived from the partner for this long
    ack_on_timeout: bool  # MISSION_ACK OPERATION_CANCELLED when giving up


_STRAIGHT = Steering.STRAIGHT
_PX4_MODES = {
    "MISSION": Steering.MISSION,
    "LOITER": Steering.LOITER,
    "RTL": Steering.RTL,
    **dict.fromkeys(("MANUAL", "STABILIZED", "ACRO", "ALTCTL", "POSCTL"), _STRAIGHT),
}
_ARDUPLANE_MODES = {
    "AUTO": Steering.MISSION,
    **dict.fromkeys(("LOITER", "CIRCLE", "GUIDED"), Steering.LOITER),
    "RTL": Steering.RTL,
    **dict.fromkeys(("MANUAL", "STABILIZE", "TRAINING", "ACRO", "FBWA", "FBWB", "CRUISE"),
                    _STRAIGHT),
}  # fmt: skip
_GENERIC_MODES = {"AUTO": Steering.MISSION, "MANUAL": _STRAIGHT, "STABILIZE": _STRAIGHT}

PROFILES: dict[str, Profile] = {
    "spec": Profile(
        name="spec",
        autopilot=mavlink2.MAV_AUTOPILOT_GENERIC,
        mission_mode="AUTO",
        modes=_GENERIC_MODES,
        loiter_radius_m=80.0,
        set_mode_ack_command=mavlink2.MAV_CMD_DO_SET_MODE,
        home_at_seq0=False,
        request_int=True,
        out_of_sequence=OutOfSequence.REREQUEST,
        atomic=True,
        current_after_upload=CurrentAfterUpload.FLAGGED_OR_FIRST,
        retry_s=0.25,
        max_retries=5,
        timeout_s=1.5,
        ack_on_timeout=True,
    ),
    "px4": Profile(
        name="px4",
        autopilot=mavlink2.MAV_AUTOPILOT_PX4,
        mission_mode="MISSION",
        modes=_PX4_MODES,
        loiter_radius_m=80.0,  # NAV_LOITER_RAD
        set_mode_ack_command=mavlink2.MAV_CMD_DO_SET_MODE,
        home_at_seq0=False,
        request_int=True,
        out_of_sequence=OutOfSequence.IGNORE,
        atomic=True,
        current_after_upload=CurrentAfterUpload.FLAGGED_OR_KEEP,
        retry_s=0.25,
        max_retries=None,
        timeout_s=5.0,
        ack_on_timeout=False,
    ),
    "ardupilot": Profile(
        name="ardupilot",
        autopilot=mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mission_mode="AUTO",
        modes=_ARDUPLANE_MODES,
        loiter_radius_m=60.0,  # WP_LOITER_RAD
        set_mode_ack_command=mavlink2.MAVLINK_MSG_ID_SET_MODE,
        home_at_seq0=True,
        request_int=False,
        out_of_sequence=OutOfSequence.NACK,
        atomic=False,
        current_after_upload=CurrentAfterUpload.KEEP,
        retry_s=1.0,
        max_retries=None,
        timeout_s=8.0,
        ack_on_timeout=True,
    ),
}
