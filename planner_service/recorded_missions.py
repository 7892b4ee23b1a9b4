"""The mission uploads of a recorded run, rebuilt from its packets (what was on the wire).

An upload (mission protocol, ``mavlink/mission_client.py``) starts with our MISSION_COUNT to a
vehicle and ends with the vehicle's MISSION_ACK to us; the items are our MISSION_ITEM_INT
answers to its requests, the last copy of each seq counting (retries re-send items). A
MISSION_COUNT re-sent before any item went out is the same transfer. As the client does: an
INVALID_SEQUENCE ACK (ArduPilot's non-fatal complaint) does not end it, nor does an ACCEPTED
before the last item went out (a stale one), and ACKs meant for another GCS are not ours. Only
mission_type MISSION; downloads (the vehicle's MISSION_COUNT and items) are not uploads.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from planner_service.mavlink.mission_client import MissionItemInt
from swarm_common.mavlink import MAV_MISSION_TYPE_MISSION, Message, mavlink2


@dataclass(frozen=True)
class RecordedUpload:
    sysid: int
    first_packet: int  # run packet number of its MISSION_COUNT
    t_us: int
    items: tuple[MissionItemInt, ...]  # by seq; an item never sent is missing
    count: int
    result: int | None  # MAV_MISSION_RESULT of the vehicle's ACK; None: none recorded

    @property
    def complete(self) -> bool:
        return len(self.items) == self.count

    @property
    def accepted(self) -> bool:
        return self.result == mavlink2.MAV_MISSION_ACCEPTED


@dataclass
class _Transfer:
    first_packet: int
    t_us: int
    count: int
    items: dict[int, MissionItemInt] = field(default_factory=dict)

    def done(self, sysid: int, result: int | None) -> RecordedUpload:
        items = tuple(self.items[s] for s in sorted(self.items) if s < self.count)
        return RecordedUpload(sysid, self.first_packet, self.t_us, items, self.count, result)


class UploadTracker:
    """Feed every packet of the run in order (``ours``: sent by the daemon); ``uploads()``."""

    def __init__(self, own_sysids: set[int], gcs_sysid: int) -> None:
        self._own = own_sysids
        self._gcs = gcs_sysid
        self._open: dict[int, _Transfer] = {}
        self._done: list[RecordedUpload] = []

    def feed(self, index: int, t_us: int, msg: Message, ours: bool) -> None:
        kind = msg.get_type()
        if kind not in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ACK"):
            return
        if int(getattr(msg, "mission_type", 0)) != MAV_MISSION_TYPE_MISSION:
            return
        if ours:
            self._sent(index, t_us, msg, kind)
        elif kind == "MISSION_ACK" and int(msg.target_system) == self._gcs:
            sysid = int(msg.get_srcSystem())
            t = self._open.get(sysid)
            result = int(msg.type)
            if t is None or result == mavlink2.MAV_MISSION_INVALID_SEQUENCE:
                return
            if result == mavlink2.MAV_MISSION_ACCEPTED and t.count and (t.count - 1) not in t.items:
                return  # stale: from an earlier transfer
            del self._open[sysid]
            self._done.append(t.done(sysid, result))

    def _sent(self, index: int, t_us: int, msg: Message, kind: str) -> None:
        sysid = int(msg.target_system)
        if sysid not in self._own:
            return
        t = self._open.get(sysid)
        if kind == "MISSION_COUNT":
            count = int(msg.count)
            if t is not None and not t.items and t.count == count:
                return  # re-sent while the vehicle had not asked yet
            if t is not None:  # abandoned (timed out) without an ACK
                self._done.append(t.done(sysid, None))
            self._open[sysid] = _Transfer(index, t_us, count)
        elif kind == "MISSION_ITEM_INT" and t is not None:
            item = MissionItemInt.of(msg)
            t.items[item.seq] = item

    def uploads(self) -> list[RecordedUpload]:
        """Every upload seen, in the order they started (those still open: no result)."""
        out = self._done + [t.done(s, None) for s, t in self._open.items()]
        return sorted(out, key=lambda u: u.first_packet)
