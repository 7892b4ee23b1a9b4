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

Fences (``MAV_MISSION_TYPE_FENCE``, the same state machine, one transfer at a time; never touching
the stored mission), see sim/mission_server.py:
- ``ardupilot``: libraries/GCS_MAVLink/MissionItemProtocol_Fence.cpp. Items are buffered
  (``_new_items``) and written on completion by AC_PolyFence_loader::write_fence, whose
  validate_fence (vertex count >= 3 and the same through a run, positive radius, one return
  point, valid lat/lon) failing answers MAV_MISSION_ERROR with STATUSTEXT "Fence validation
  failed" and keeps the old fence. Per item: a frame other than GLOBAL(_INT), GLOBAL_RELATIVE_ALT
  (_INT), GLOBAL_TERRAIN_ALT(_INT) is MAV_MISSION_UNSUPPORTED_FRAME, a non-fence command
  MAV_MISSION_UNSUPPORTED. At most 84 items ("84 items on PixHawk", max_items()). Served back in
  frame GLOBAL (0: the reply is zero-initialised) with z 0 and param2 dropped.
- ``px4``: src/modules/mavlink/mavlink_mission.cpp. Written to the inactive dataman slot and
  swapped in on completion (update_geofence_count), its CRC32 as MISSION_ACK.opaque_id and as
  MISSION_CURRENT.fence_id (extension fields our pymavlink 2.4.50 common.xml does not carry, so
  the sim cannot send them). Per item: a frame other than GLOBAL(_RELATIVE_ALT)(_INT) is
  MAV_MISSION_UNSUPPORTED_FRAME, an unknown command MAV_MISSION_UNSUPPORTED, a polygon vertex
  count < 3 MAV_MISSION_ERROR (its "feasibility check"). At most 64 items (DM_KEY_FENCE_POINTS_MAX).
  Served back in frame GLOBAL_INT, param2 dropped. PX4 leaves the rest of the checking to its
  geofence module, which skips polygons it cannot use; this sim refuses such a fence at the end
  (MAV_MISSION_ERROR) instead, so that a vehicle's fence is always one its referee can read.
- ``spec``: a bad param1 (vertex count, radius) is MAV_MISSION_INVALID_PARAM1 on its item.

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
    # Fences (module docstring): what each autopilot accepts and how it answers.
    fence_max_items: int = 255
    fence_frames: frozenset[int] = field(default=frozenset({0, 3, 5, 6}), hash=False)
    fence_param1_result: int | None = None  # per-item result for a bad param1; None: at the end
    fence_download_frame: int | None = None  # the frame served back; None: as uploaded
    fence_keeps_param2: bool = True  # False: the inclusion group is not stored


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
        fence_param1_result=mavlink2.MAV_MISSION_INVALID_PARAM1,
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
        fence_max_items=64,
        fence_param1_result=mavlink2.MAV_MISSION_ERROR,
        fence_download_frame=mavlink2.MAV_FRAME_GLOBAL_INT,
        fence_keeps_param2=False,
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
        fence_max_items=84,
        fence_frames=frozenset({0, 3, 5, 6, 10, 11}),  # + GLOBAL_TERRAIN_ALT(_INT)
        fence_download_frame=mavlink2.MAV_FRAME_GLOBAL,
        fence_keeps_param2=False,
    ),
}
