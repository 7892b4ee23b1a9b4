"""GCS side of the MAVLink mission protocol for one vehicle: upload, download, set current.

Protocol (mavlink-devguide services/mission.md; DESIGN.md "MAVLink mapping"):
- upload: MISSION_COUNT -> the vehicle pulls each item with MISSION_REQUEST_INT (ArduPilot: the
  deprecated MISSION_REQUEST; both are answered with MISSION_ITEM_INT) -> MISSION_ACK. We only
  answer requests and never push items on a timer (that provokes INVALID_SEQUENCE on ArduPilot);
  MISSION_COUNT is re-sent while no request has come. INVALID_SEQUENCE mid-transfer is ArduPilot's
  non-fatal complaint and does not end the transfer; any other error ACK does, with that error.
- download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT/MISSION_ITEM_INT per item
  (we pull, re-requesting on the item timeout) -> MISSION_ACK ACCEPTED; of the mission, or with
  ``mission_type`` MAV_MISSION_TYPE_FENCE of the geofence the vehicle holds (same protocol).
- set current: MAV_CMD_DO_SET_MISSION_CURRENT in COMMAND_LONG; if the vehicle does not support it,
  the superseded MISSION_SET_CURRENT; either way confirmed by MISSION_CURRENT.seq.

Replies are filtered by source system/component, by target_system/target_component (replies meant
for another GCS on the network are not ours) and by mission_type: the type of the transfer running
(one at a time; callers serialise), so a late reply of a fence download never ends an upload.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from planner_service.config import LinkConfig
from planner_service.mavlink.link import Link
from swarm_common.mavlink import (
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    Message,
    mavlink2,
    mission_result_name,
)

MISSION_TYPES = frozenset(
    {
        "MISSION_REQUEST",
        "MISSION_REQUEST_INT",
        "MISSION_ACK",
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_CURRENT",
        "COMMAND_ACK",
    }
)


MAX_FENCE_ITEMS = 255
"""More fence items than any autopilot stores (ArduPilot: at most 255, PX4: 64) is not a fence."""


class MissionError(Exception):
    """A mission transfer that did not complete."""


class MissionTimeout(MissionError):
    pass


class MissionRejected(MissionError):
    def __init__(self, result: int, during: str) -> None:
        super().__init__(f"{during}: vehicle answered {mission_result_name(result)}")
        self.result = result


class SetCurrentFailed(MissionError):
    pass


@dataclass(frozen=True)
class MissionItemInt:
    """One MISSION_ITEM_INT as sent or received (mission_type MISSION)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    x: int  # latitude degE7
    y: int  # longitude degE7
    z: float  # metres
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0

    def message(self, target_system: int, target_component: int) -> Message:
        return mavlink2.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4,
            self.x, self.y, self.z, MAV_MISSION_TYPE_MISSION,
        )  # fmt: skip

    @classmethod
    def of(cls, msg: Message) -> MissionItemInt:
        return cls(
            seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
            current=int(msg.current), autocontinue=int(msg.autocontinue),
            x=int(msg.x), y=int(msg.y), z=float(msg.z),
            param1=float(msg.param1), param2=float(msg.param2),
            param3=float(msg.param3), param4=float(msg.param4),
        )  # fmt: skip


@dataclass(frozen=True)
class UploadReport:
    result: int  # MAV_MISSION_RESULT of the final ACK
    count: int
    retries: int  # COUNT re-sends, repeated requests and re-sent final items
    invalid_sequence: int  # ArduPilot's non-fatal INVALID_SEQUENCE ACKs seen
    elapsed_ms: float
    opaque_id: int

    @property
    def result_name(self) -> str:
        return mission_result_name(self.result)


class MissionClient:
    """The mission protocol with one vehicle (sysid/compid) over the service's link.

    One transfer at a time per vehicle: callers serialise (the service's uploader does).
    ``timing`` is one link's settings, or every link's in ``link.endpoints`` order: then each
    transfer runs with the settings of the link the vehicle was last heard on (the first link's
    while it has not been heard), looked up when the transfer starts.
    """

    def __init__(
        self, link: Link, sysid: int, compid: int, timing: LinkConfig | Sequence[LinkConfig]
    ) -> None:
        self.link = link
        self.sysid = sysid
        self.compid = compid
        self._timings = (timing,) if isinstance(timing, LinkConfig) else tuple(timing)
        if not self._timings:
            raise ValueError("MissionClient needs the timing of at least one link")
        self._queue: asyncio.Queue[Message] = asyncio.Queue()
        self._stop_listening: Callable[[], None] | None = None
        self.current_seq: int | None = None  # last MISSION_CURRENT.seq
        self._mission_type = MAV_MISSION_TYPE_MISSION  # of the transfer running (or last run)

    @property
    def timing(self) -> LinkConfig:
        """The settings of the link the vehicle is heard on now (the first link's if none)."""
        heard = self.link.systems.get(self.sysid)
        if heard is not None and heard.endpoint < len(self._timings):
            return self._timings[heard.endpoint]
        return self._timings[0]

    def __enter__(self) -> MissionClient:
        self._stop_listening = self.link.listen(self._on_message, self.sysid)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._stop_listening is not None:
            self._stop_listening()
            self._stop_listening = None

    # --- filtering ------------------------------------------------------------------------

    def _on_message(self, msg: Message) -> None:
        kind = msg.get_type()
        if kind not in MISSION_TYPES or msg.get_srcSystem() != self.sysid:
            return
        if msg.get_srcComponent() != self.compid:
            return
        if kind == "MISSION_CURRENT":
            self.current_seq = int(msg.seq)
        elif not self._for_us(msg):
            return
        self._queue.put_nowait(msg)

    def _for_us(self, msg: Message) -> bool:
        me = self.link.identity
        if msg.get_type() == "COMMAND_ACK":
            # target ids are MAVLink 2 extensions: 0 from senders that leave them out.
            return int(msg.target_system) in (me.sysid, 0) and int(msg.target_component) in (
                me.compid,
                0,
            )
        if int(msg.target_system) != me.sysid or int(msg.target_component) not in (me.compid, 0):
            return False
        return int(getattr(msg, "mission_type", 0)) == self._mission_type

    async def _next(self, kinds: tuple[str, ...], timeout: float) -> Message | None:
        """The next message of ``kinds``; None on timeout."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                msg = await asyncio.wait_for(self._queue.get(), left)
            except TimeoutError:
                return None
            if msg.get_type() in kinds:
                return msg

    def _drain(self) -> None:
        """Forget replies of an earlier transfer before starting a new one."""
        while not self._queue.empty():
            self._queue.get_nowait()

    def _send(self, msg: Message) -> None:
        self.link.send(msg, self.sysid)

    # --- upload ---------------------------------------------------------------------------

    async def upload(self, items: Sequence[MissionItemInt]) -> UploadReport:
        """Upload ``items`` (seq 0..n-1); raises MissionTimeout or MissionRejected."""
        self._mission_type = MAV_MISSION_TYPE_MISSION
        self._drain()
        timing = self.timing  # one transfer, one link's settings, even if the vehicle moves
        started = time.monotonic()
        count = len(items)
        count_msg = mavlink2.MAVLink_mission_count_message(
            self.sysid, self.compid, count, MAV_MISSION_TYPE_MISSION
        )
        self._send(count_msg)
        retries = invalid_sequence = silent = 0
        requested: set[int] = set()
        last_sent: int | None = None
        while True:
            msg = await self._next(
                ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"),
                timing.mission_timeout_s,
            )
            if msg is None:
                silent += 1
                if silent > timing.retries:
                    raise MissionTimeout(
                        f"sysid {self.sysid}: upload of {count} items: no answer after "
                        f"{timing.retries} retries (last item sent: {last_sent})"
                    )
                retries += 1
                if not requested:
                    self._send(count_msg)  # our COUNT (or its first request) was lost
                elif last_sent == count - 1:
                    self._send(items[last_sent].message(self.sysid, self.compid))  # ACK lost
                continue
            silent = 0
            if msg.get_type() == "MISSION_ACK":
                result = int(msg.type)
                if result == mavlink2.MAV_MISSION_INVALID_SEQUENCE:
                    invalid_sequence += 1  # ArduPilot: not terminal, it re-requests
                    continue
                if result != mavlink2.MAV_MISSION_ACCEPTED:
                    raise MissionRejected(result, f"sysid {self.sysid}: upload")
                if last_sent != count - 1 and count > 0:
                    continue  # a stale ACCEPTED from an earlier transfer
                return UploadReport(
                    result, count, retries, invalid_sequence,
                    (time.monotonic() - started) * 1000.0, int(getattr(msg, "opaque_id", 0)),
                )  # fmt: skip
            seq = int(msg.seq)
            if not 0 <= seq < count:
                continue  # a request for an item we do not have: the vehicle will time out
            if seq in requested:
                retries += 1
            requested.add(seq)
            self._send(items[seq].message(self.sysid, self.compid))
            last_sent = seq

    # --- download -------------------------------------------------------------------------

    async def download(
        self, mission_type: int = MAV_MISSION_TYPE_MISSION, max_count: int = 65535
    ) -> list[MissionItemInt]:
        """The mission (or fence) the vehicle holds, as it reports it (ArduPilot's mission: home
        at seq 0). A MISSION_COUNT above ``max_count`` is refused (MissionError) unread."""
        self._mission_type = mission_type
        self._drain()
        timing = self.timing
        count_msg = await self._ask(
            mavlink2.MAVLink_mission_request_list_message(self.sysid, self.compid, mission_type),
            "MISSION_COUNT",
            lambda m: True,
            timing.mission_timeout_s,
            timing.retries,
        )
        if int(count_msg.count) > max_count:
            raise MissionError(
                f"sysid {self.sysid}: MISSION_COUNT {int(count_msg.count)} (more than {max_count})"
            )
        items = []
        for seq in range(int(count_msg.count)):
            msg = await self._ask(
                mavlink2.MAVLink_mission_request_int_message(
                    self.sysid, self.compid, seq, mission_type
                ),
                "MISSION_ITEM_INT",
                _seq_is(seq),
                timing.item_timeout_s,
                timing.retries,
            )
            items.append(MissionItemInt.of(msg))
        self._send(
            mavlink2.MAVLink_mission_ack_message(
                self.sysid, self.compid, mavlink2.MAV_MISSION_ACCEPTED, mission_type
            )
        )
        return items

    async def download_fence(self) -> list[MissionItemInt]:
        """The geofence the vehicle holds (MAV_MISSION_TYPE_FENCE items, seq 0..)."""
        return await self.download(MAV_MISSION_TYPE_FENCE, MAX_FENCE_ITEMS)

    async def _ask(
        self,
        request: Message,
        kind: str,
        match: Callable[[Message], bool],
        timeout: float,
        retries: int,
    ) -> Message:
        for _ in range(retries + 1):
            self._send(request)
            deadline = time.monotonic() + timeout
            while (left := deadline - time.monotonic()) > 0:
                msg = await self._next((kind, "MISSION_ACK"), left)
                if msg is None:
                    break
                if msg.get_type() == "MISSION_ACK":
                    if int(msg.type) != mavlink2.MAV_MISSION_ACCEPTED:
                        raise MissionRejected(int(msg.type), f"sysid {self.sysid}: download")
                    continue
                if match(msg):
                    return msg
        raise MissionTimeout(f"sysid {self.sysid}: no {kind} after {retries} retries")

    # --- set current ----------------------------------------------------------------------

    async def set_current(self, seq: int) -> None:
        """Make ``seq`` current; confirmed when MISSION_CURRENT reports it."""
        self._drain()
        timing = self.timing
        command = mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT
        use_command = True
        for _ in range(timing.retries + 1):
            if use_command:
                self._send(
                    mavlink2.MAVLink_command_long_message(
                        self.sysid, self.compid, command, 0, float(seq), 0, 0, 0, 0, 0, 0
                    )
                )
            else:
                self._send(
                    mavlink2.MAVLink_mission_set_current_message(self.sysid, self.compid, seq)
                )
            deadline = time.monotonic() + timing.mission_timeout_s
            while (left := deadline - time.monotonic()) > 0:
                msg = await self._next(("COMMAND_ACK", "MISSION_CURRENT"), left)
                if msg is None:
                    break
                if msg.get_type() == "MISSION_CURRENT":
                    if int(msg.seq) == seq:
                        return
                    continue
                if int(msg.command) != command:
                    continue
                result = int(msg.result)
                if result in (mavlink2.MAV_RESULT_UNSUPPORTED, mavlink2.MAV_RESULT_DENIED):
                    use_command = False  # an older autopilot: the superseded message
                    break
                if result == mavlink2.MAV_RESULT_FAILED:
                    raise SetCurrentFailed(f"sysid {self.sysid}: set current {seq}: FAILED")
        raise SetCurrentFailed(f"sysid {self.sysid}: MISSION_CURRENT never reported seq {seq}")


def _seq_is(seq: int) -> Callable[[Message], bool]:
    return lambda m: int(m.seq) == seq
