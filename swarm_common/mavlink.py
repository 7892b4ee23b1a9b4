"""Shared MAVLink 2 plumbing for the SITL and the planning service: dialect, ids, codec.

pymavlink picks its wire version from the ``MAVLINK20`` environment variable at import time, so it
is set here before the dialect is imported; import pymavlink through this module only.

The codec works on whole UDP datagrams (MAVLink over UDP puts one or more complete packets in a
datagram; nothing carries over to the next one), so asyncio datagram endpoints can use it without
any blocking ``mavutil`` receive loop.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from dataclasses import dataclass
from typing import Any, TypeAlias

from pymavlink.dialects.v20 import common as mavlink2

from swarm_common.signing import (
    Signing,
    SigningStats,
    follow_clock,
    sign_outgoing,
    verify_incoming,
    verifying_mavlink_class,
)

Message: TypeAlias = Any
"""A pymavlink ``MAVLink_message`` (pymavlink is untyped for mypy here)."""

# --- ids (minimal.xml MAV_COMPONENT, common.xml) -------------------------------------------
MAV_COMP_ID_ALL = mavlink2.MAV_COMP_ID_ALL  # 0: targeting only, never a source
MAV_COMP_ID_AUTOPILOT1 = mavlink2.MAV_COMP_ID_AUTOPILOT1  # 1
MAV_COMP_ID_ADSB = mavlink2.MAV_COMP_ID_ADSB  # 156
MAV_COMP_ID_MISSIONPLANNER = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190

MAV_MISSION_TYPE_MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
MAV_MISSION_TYPE_ALL = mavlink2.MAV_MISSION_TYPE_ALL
MAV_MISSION_TYPE_FENCE = mavlink2.MAV_MISSION_TYPE_FENCE

UINT16_MAX = 65535
INT32_MAX = 2**31 - 1

MISSION_RESULT_NAMES: dict[int, str] = {
    value: entry.name for value, entry in mavlink2.enums["MAV_MISSION_RESULT"].items()
}
"""MAV_MISSION_RESULT value -> name, e.g. 13 -> "MAV_MISSION_INVALID_SEQUENCE"."""


def mission_result_name(value: int) -> str:
    return MISSION_RESULT_NAMES.get(value, f"MAV_MISSION_RESULT({value})")


# --- degE7 ---------------------------------------------------------------------------------


def to_deg_e7(deg: float) -> int:
    """Degrees -> the int32 degrees * 1e7 of *_INT messages (about 1 cm resolution)."""
    return round(deg * 1e7)


def from_deg_e7(value: int) -> float:
    return value / 1e7


# --- codec ---------------------------------------------------------------------------------


@dataclass
class DecodeStats:
    datagrams: int = 0
    messages: int = 0
    malformed: int = 0  # datagrams with bad framing, CRC, unknown id or trailing bytes
    signature_rejected: int = 0  # packets dropped by the signing policy (see ``signing``)


SIGNATURE_REJECTED = "Invalid signature"  # pymavlink's MAVError text for a refused packet
_VerifyingMAVLink = verifying_mavlink_class(mavlink2.MAVLink)


class Encoder:
    """Packs messages as one MAVLink 2 source (sysid/compid) with its own sequence counter;
    signed (pymavlink ``sign_outgoing``) when given a ``Signing``, each packet stamped
    max(previous + 1, now) so that receivers started at any time accept the stream."""

    def __init__(self, sysid: int, compid: int, signing: Signing | None = None) -> None:
        if not 1 <= sysid <= 255 or not 1 <= compid <= 255:
            raise ValueError(f"invalid source ids {sysid}/{compid}: compid 0 is for targeting only")
        self._mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._signing = signing
        if signing is not None:
            sign_outgoing(self._mav, signing)

    @property
    def sysid(self) -> int:
        return int(self._mav.srcSystem)

    @property
    def compid(self) -> int:
        return int(self._mav.srcComponent)

    def encode(self, msg: Message) -> bytes:
        if self._signing is not None:
            follow_clock(self._mav.signing, self._signing.clock)
        data = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        return data


class Decoder:
    """Turns one datagram into the messages it holds; anything malformed is dropped and counted.

    With a ``Signing``, packets the policy refuses (unsigned when required, bad signature,
    replayed timestamp) are dropped too and counted in ``signing_stats``, not as malformed."""

    def __init__(self, signing: Signing | None = None) -> None:
        self._mav = _VerifyingMAVLink(None)
        self._mav.robust_parsing = True
        self.stats = DecodeStats()
        self.signing_stats: SigningStats | None = None
        if signing is not None:
            self.signing_stats = SigningStats()
            verify_incoming(self._mav, signing, self.signing_stats)

    def decode(self, datagram: bytes) -> list[Message]:
        self.stats.datagrams += 1
        mav = self._mav
        # A datagram is self-contained: forget whatever a previous bad one left behind.
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        messages: list[Message] = []
        bad = False
        try:
            m = mav.parse_char(datagram)
            while m is not None:
                if isinstance(m, mavlink2.MAVLink_bad_data):
                    if m.reason == SIGNATURE_REJECTED:
                        self.stats.signature_rejected += 1
                    else:
                        bad = True
                else:
                    messages.append(m)
                m = mav.parse_char(b"")
        except Exception:  # pymavlink raises assorted errors on hostile bytes; a datagram is data
            bad = True
        if mav.buf_len() > 0:  # truncated packet at the end
            bad = True
        if bad:
            self.stats.malformed += 1
        self.stats.messages += len(messages)
        return messages
