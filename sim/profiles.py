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
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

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
    custom_mode: int  # HEARTBEAT.custom_mode of the vehicle's auto/mission mode
    home_at_seq0: bool
    request_int: bool  # MISSION_REQUEST_INT (True) or the deprecated MISSION_REQUEST
    out_of_sequence: OutOfSequence
    atomic: bool  # swap in on completion (True) or write in place (False)
    current_after_upload: CurrentAfterUpload
    retry_s: float  # re-request an item not received within this
    max_retries: int | None  # cancel after this many re-requests of one item (None: no limit)
    timeout_s: float  # give up when nothing arrived from the partner for this long
    ack_on_timeout: bool  # MISSION_ACK OPERATION_CANCELLED when giving up


# PX4 custom_mode: main mode AUTO (4) in bits 16-23, sub mode AUTO_MISSION (4) in bits 24-31.
_PX4_AUTO_MISSION = (4 << 16) | (4 << 24)
_ARDUPLANE_AUTO = 10

PROFILES: dict[str, Profile] = {
    "spec": Profile(
        name="spec",
        autopilot=mavlink2.MAV_AUTOPILOT_GENERIC,
        custom_mode=0,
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
        custom_mode=_PX4_AUTO_MISSION,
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
        custom_mode=_ARDUPLANE_AUTO,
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
