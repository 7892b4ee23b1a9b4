"""Vehicle side of the MAVLink mission protocol, per autopilot profile.

Implements mavlink-devguide services/mission.md for mission_type MISSION:
- upload: MISSION_COUNT -> MISSION_REQUEST_INT (or MISSION_REQUEST) per seq -> MISSION_ITEM_INT ->
  MISSION_ACK; the vehicle pulls, re-requests on its timer and cancels on timeout;
- download: MISSION_REQUEST_LIST -> MISSION_COUNT, then MISSION_ITEM_INT for each request;
- MISSION_CLEAR_ALL -> MISSION_ACK;
- set current: MAV_CMD_DO_SET_MISSION_CURRENT (handled by the vehicle's command dispatch, which
  calls `set_current`) and the superseded MISSION_SET_CURRENT; success shows in MISSION_CURRENT.

One transfer at a time: a second partner that sends MISSION_COUNT or MISSION_REQUEST_LIST while an
upload is in progress gets MISSION_ACK DENIED ("not accepting any mission commands from this
communication partner", as ArduPilot does). The final ACK is never skipped: it is sent when the last
item arrives, and sent again if the partner repeats the last item because the ACK was lost.

Fences (mission_type 1) are stored and served by the same state machine (one transfer at a time,
whatever its type): upload, download, MISSION_CLEAR_ALL with mission_type FENCE or ALL, and
MISSION_COUNT 0. A fence is always swapped in whole on completion, as both autopilots do (ArduPilot
buffers it in ``_new_items``, PX4 in the inactive dataman slot), and never touches the stored
mission. What each profile accepts and answers: sim/profiles.py. Rally points (mission_type 2) are
not modelled: downloads report zero items, uploads are answered MAV_MISSION_UNSUPPORTED.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

from sim.mission_items import MissionItem
from sim.profiles import CurrentAfterUpload, OutOfSequence, Profile
from swarm_common import fence as fences
from swarm_common.mavlink import (
    MAV_COMP_ID_ALL,
    MAV_MISSION_TYPE_ALL,
    MAV_MISSION_TYPE_MISSION,
    Message,
    mavlink2,
    mission_result_name,
)
from swarm_common.scenario import GeoOrigin

MAV_MISSION_TYPE_FENCE = int(mavlink2.MAV_MISSION_TYPE_FENCE)  # swarm_common.mavlink has it too
STORED_TYPES = frozenset({MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_FENCE})

log = logging.getLogger(__name__)

MAX_ITEMS = 1000
REACK_WINDOW_S = 10.0
"""How long a repeated last item (our final ACK was lost) is answered with that ACK again."""


@dataclass(frozen=True)
class Partner:
    """The other end of a transfer: its MAVLink ids and where its packets came from."""

    sysid: int
    compid: int
    route: object  # opaque reply route (the link and address), compared for equality only

    @classmethod
    def of(cls, msg: Message, route: object) -> Partner:
        return cls(int(msg.get_srcSystem()), int(msg.get_srcComponent()), route)

    def same_ids(self, other: Partner) -> bool:
        return (self.sysid, self.compid) == (other.sysid, other.compid)


@dataclass
class Upload:
    partner: Partner
    count: int
    next_seq: int = 0
    received: list[MissionItem] = field(default_factory=list)
    last_heard: float = 0.0  # wall-clock seconds
    last_request: float = 0.0
    retries: int = 0
    mission_type: int = MAV_MISSION_TYPE_MISSION

    @property
    def fence(self) -> bool:
        return self.mission_type == MAV_MISSION_TYPE_FENCE


@dataclass(frozen=True)
class FinishedUpload:
    partner: Partner
    count: int
    result: int
    at: float
    mission_type: int = MAV_MISSION_TYPE_MISSION


@dataclass(frozen=True)
class MissionResult:
    """Outcome of an upload, for the truth log."""

    accepted: bool
    result: str  # MAV_MISSION_RESULT name
    count: int
    partner_sysid: int
    partner_compid: int
    items: tuple[MissionItem, ...] = ()  # accepted: the mission now held (home excluded)


class MissionTarget(Protocol):
    """What the mission server drives: the vehicle that flies the stored mission."""

    def fly(self, waypoints: Sequence[MissionItem], index: int, keep_active_leg: bool) -> None:
        """Fly the flyable items (home excluded) from ``index``; with ``keep_active_leg`` finish
        the leg in progress first (ArduPilot's in-RAM current command)."""

    def current_index(self) -> int:
        """Index of the item being flown (the last one once complete); -1 without a mission."""


Send = Callable[[Message, Partner | None], None]
"""Send a message to one partner, or to everyone (None)."""


class MissionServer:
    def __init__(
        self,
        profile: Profile,
        sysid: int,
        compid: int,
        home: MissionItem,
        target: MissionTarget,
        send: Send,
        clock: Callable[[], float],
        on_result: Callable[[MissionResult], None],
        origin: GeoOrigin | None = None,
        on_fence: Callable[[], None] | None = None,
    ) -> None:
        self.profile = profile
        self.sysid = sysid
        self.compid = compid
        self._home = home
        self._target = target
        self._send = send
        self._clock = clock
        self._on_result = on_result
        self.items: list[MissionItem] = []  # the stored mission, as a download returns it
        self.fence: list[MissionItem] = []  # the stored fence (seq 0.., no home)
        self.fence_changes = 0  # accepted fence uploads and clears (the sim's change counter)
        self._origin = origin  # to read a fence whole before it is taken; None: no such check
        self._on_fence = on_fence  # told after every change of the stored fence
        self._upload: Upload | None = None
        self._finished: FinishedUpload | None = None

    # --- what the rest of the vehicle reads ------------------------------------------------

    @property
    def first_seq(self) -> int:
        """Seq of the first flyable item: 1 where seq 0 is home (ArduPilot), else 0."""
        return 1 if self.profile.home_at_seq0 else 0

    @property
    def total(self) -> int:
        """Flyable items, as MISSION_CURRENT.total counts them (home excluded)."""
        return max(0, len(self.items) - self.first_seq)

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    def current_seq(self) -> int:
        """MISSION_CURRENT.seq: the flown item's seq (home counted); -1 without a mission."""
        index = self._target.current_index()
        return index + self.first_seq if index >= 0 else -1

    def download_items(self) -> list[MissionItem]:
        """The list a download returns; ArduPilot always reports its home at seq 0."""
        if not self.profile.home_at_seq0:
            return list(self.items)
        rest = self.items[1:]
        return [self._home, *rest]

    # --- dispatch ---------------------------------------------------------------------------

    def handle(self, msg: Message, route: object) -> bool:
        """Handle a mission-protocol message addressed to this vehicle; False if not one."""
        kind = msg.get_type()
        handler = self._handlers().get(kind)
        if handler is None:
            return False
        if int(msg.target_component) not in (self.compid, MAV_COMP_ID_ALL):
            return True  # for another component of this system
        handler(msg, Partner.of(msg, route))
        return True

    def _handlers(self) -> dict[str, Callable[[Message, Partner], None]]:
        return {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current_msg,
            "MISSION_ACK": self._on_ack,
        }

    # --- upload -----------------------------------------------------------------------------

    def _on_count(self, msg: Message, partner: Partner) -> None:
        mission_type = int(msg.mission_type)
        count = int(msg.count)
        if mission_type not in STORED_TYPES:
            self._ack(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        up = self._upload
        if up is not None:
            if up.partner.same_ids(partner) and up.mission_type != mission_type:
                # One transfer at a time: the partner's other transfer is still running (PX4's
                # "busy"); it goes on and times out or completes.
                self._ack(partner, mavlink2.MAV_MISSION_ERROR, mission_type)
                return
            if not up.partner.same_ids(partner):
                log.info(
                    "sysid %d: MISSION_COUNT from %d/%d while uploading from %d/%d: DENIED",
                    self.sysid,
                    partner.sysid,
                    partner.compid,
                    up.partner.sysid,
                    up.partner.compid,
                )
                self._ack(partner, mavlink2.MAV_MISSION_DENIED, mission_type)
                return
            if self.profile.name == "px4" and up.next_seq > 0:
                # PX4: a repeated count mid-transfer is "busy"; the transfer carries on.
                self._ack(partner, mavlink2.MAV_MISSION_ERROR, mission_type)
                return
            if self.profile.name == "px4" and count == up.count:
                self._request(up, self._clock())  # the count was repeated: our request was lost
                return
        fence = mission_type == MAV_MISSION_TYPE_FENCE
        limit = self.profile.fence_max_items if fence else MAX_ITEMS
        if count > limit:
            self._ack(partner, mavlink2.MAV_MISSION_NO_SPACE, mission_type)
            if mission_type == MAV_MISSION_TYPE_MISSION:
                self._report(False, mavlink2.MAV_MISSION_NO_SPACE, count, partner)
            return
        self._upload = None
        self._finished = None
        if count == 0:  # "count=0 has the same effect as clearing the mission"
            if fence:
                self._clear_fence()
            else:
                self._clear()
            cleared = Upload(partner, 0, mission_type=mission_type)
            self._finish(cleared, mavlink2.MAV_MISSION_ACCEPTED)
            return
        now = self._clock()
        up = Upload(partner, count, last_heard=now, mission_type=mission_type)
        self._upload = up
        if not self.profile.atomic and not up.fence:
            # ArduPilot truncates the stored mission as soon as the count arrives.
            self.items = self.items[:count]
            self._fly_in_place()
        self._request(up, now)

    def _on_item(self, msg: Message, partner: Partner) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        if mission_type not in STORED_TYPES:
            return
        seq = int(msg.seq)
        up = self._upload
        if up is None:
            self._maybe_reack(seq, partner, mission_type)
            return
        if not up.partner.same_ids(partner) or up.mission_type != mission_type:
            return  # not our transfer partner (DENIED at its MISSION_COUNT), or not this transfer
        now = self._clock()
        if seq != up.next_seq:
            self._out_of_sequence(up, seq, now)
            return
        up.last_heard = now
        up.retries = 0
        item = MissionItem.from_message(msg)
        if up.fence:
            result = self._fence_item_check(item)
        else:
            is_home = self.profile.home_at_seq0 and seq == 0
            result = mavlink2.MAV_MISSION_ACCEPTED if is_home else item.check()
        if result != mavlink2.MAV_MISSION_ACCEPTED:
            log.info("sysid %d: item %d rejected: %s", self.sysid, seq, mission_result_name(result))
            self._finish(up, result)  # atomic profiles keep the old mission untouched
            return
        self._store(up, item)
        if up.next_seq == up.count:
            result = self._commit(up)
            self._finish(up, result)
        else:
            self._request(up, now)

    def _fence_item_check(self, item: MissionItem) -> int:
        """MAV_MISSION_RESULT for one fence item, as the profile's autopilot checks it."""
        prof = self.profile
        if item.frame not in prof.fence_frames:
            return int(mavlink2.MAV_MISSION_UNSUPPORTED_FRAME)
        if item.command not in fences.FENCE_COMMANDS:
            return int(mavlink2.MAV_MISSION_UNSUPPORTED)
        if prof.fence_param1_result is not None:
            polygon = item.command in (fences.POLYGON_INCLUSION, fences.POLYGON_EXCLUSION)
            circle = item.command in (fences.CIRCLE_INCLUSION, fences.CIRCLE_EXCLUSION)
            # PX4 checks only the vertex count here ("Fence: too few vertices").
            bad_radius = circle and not item.param1 > 0 and prof.name != "px4"
            if (polygon and item.param1 < 3) or bad_radius:
                return prof.fence_param1_result
        return int(mavlink2.MAV_MISSION_ACCEPTED)

    def _out_of_sequence(self, up: Upload, seq: int, now: float) -> None:
        rule = self.profile.out_of_sequence
        log.debug(
            "sysid %d: item %d out of sequence (want %d): %s",
            self.sysid,
            seq,
            up.next_seq,
            rule.value,
        )
        up.last_heard = now
        if rule is OutOfSequence.REREQUEST:
            self._request(up, now)
        elif rule is OutOfSequence.NACK:
            self._ack(up.partner, mavlink2.MAV_MISSION_INVALID_SEQUENCE)

    def _store(self, up: Upload, item: MissionItem) -> None:
        up.received.append(item)
        up.next_seq += 1
        if not self.profile.atomic and not up.fence:
            if item.seq < len(self.items):
                self.items[item.seq] = item
            else:
                self.items.append(item)
            self._fly_in_place()

    def _commit(self, up: Upload) -> int:
        """Take the completed upload; the MAV_MISSION_RESULT of the final ACK."""
        if up.fence:
            return self._commit_fence(up)
        if self.profile.atomic:
            old_seq = self.current_seq()
            self.items = list(up.received)
            self._fly(self._current_after_upload(old_seq), keep_active_leg=False)
        else:
            self._fly_in_place()
        return int(mavlink2.MAV_MISSION_ACCEPTED)

    def _commit_fence(self, up: Upload) -> int:
        """Validate the whole fence (ArduPilot's validate_fence), then swap it in."""
        if self._origin is not None:
            try:
                fences.parse_fence(up.received, self._origin)
            except fences.FenceError as exc:
                log.info("sysid %d: fence refused: %s", self.sysid, exc)
                self._statustext("Fence validation failed")
                return int(mavlink2.MAV_MISSION_ERROR)
        keep_p2 = self.profile.fence_keeps_param2
        self.fence = [it if keep_p2 else replace(it, param2=0.0) for it in up.received]
        log.info("sysid %d: fence of %d items stored", self.sysid, len(self.fence))
        self._fence_changed()
        return int(mavlink2.MAV_MISSION_ACCEPTED)

    def _clear_fence(self) -> None:
        self.fence = []
        self._fence_changed()

    def _fence_changed(self) -> None:
        self.fence_changes += 1
        if self._on_fence is not None:
            self._on_fence()

    def _current_after_upload(self, old_seq: int) -> int:
        flagged = [it.seq for it in self.items if it.current == 1]
        rule = self.profile.current_after_upload
        if flagged and rule is not CurrentAfterUpload.KEEP:
            return flagged[0]
        if rule is CurrentAfterUpload.FLAGGED_OR_KEEP and old_seq >= 0:
            return min(max(old_seq, 0), len(self.items) - 1)
        return self.first_seq

    def _fly_in_place(self) -> None:
        """ArduPilot: the store changed under a running AUTO; the in-RAM command goes on."""
        seq = self.current_seq()
        if seq < self.first_seq:
            seq = self.first_seq  # nothing was running: the mission starts at its first item
        self._fly(seq, keep_active_leg=True)

    def _fly(self, seq: int, keep_active_leg: bool) -> None:
        self._target.fly(
            self.items[self.first_seq :] if self.items else [],
            seq - self.first_seq,
            keep_active_leg,
        )

    def _finish(self, up: Upload, result: int) -> None:
        self._upload = None
        now = self._clock()
        self._finished = FinishedUpload(up.partner, up.count, result, now, up.mission_type)
        self._ack(up.partner, result, up.mission_type)
        if not up.fence:  # the truth log's mission results are missions
            self._report(result == mavlink2.MAV_MISSION_ACCEPTED, result, up.count, up.partner)

    def _maybe_reack(self, seq: int, partner: Partner, mission_type: int) -> None:
        """The partner repeats the last item: our final ACK was lost, so send it again."""
        f = self._finished
        if (
            f is not None
            and f.partner.same_ids(partner)
            and f.mission_type == mission_type
            and seq == f.count - 1
            and self._clock() - f.at <= REACK_WINDOW_S
        ):
            self._ack(partner, f.result, mission_type)

    def _report(self, accepted: bool, result: int, count: int, partner: Partner) -> None:
        held = tuple(self.items[self.first_seq :]) if accepted else ()
        self._on_result(
            MissionResult(
                accepted, mission_result_name(result), count, partner.sysid, partner.compid, held
            )
        )

    def _request(self, up: Upload, now: float) -> None:
        up.last_request = now
        p = up.partner
        if self.profile.request_int:
            msg = mavlink2.MAVLink_mission_request_int_message(
                p.sysid, p.compid, up.next_seq, up.mission_type
            )
        else:
            msg = mavlink2.MAVLink_mission_request_message(
                p.sysid, p.compid, up.next_seq, up.mission_type
            )
        self._send(msg, p)

    def poll(self) -> None:
        """Timers: re-request the awaited item, give up on a silent partner."""
        up = self._upload
        if up is None:
            return
        now = self._clock()
        prof = self.profile
        too_many = prof.max_retries is not None and up.retries >= prof.max_retries
        silent = now - up.last_heard >= prof.timeout_s
        if silent or (too_many and now - up.last_request >= prof.retry_s):
            log.info(
                "sysid %d: upload from %d/%d timed out at item %d of %d",
                self.sysid,
                up.partner.sysid,
                up.partner.compid,
                up.next_seq,
                up.count,
            )
            self._upload = None
            self._statustext("Fence upload timeout" if up.fence else "Mission upload timeout")
            if prof.ack_on_timeout:
                self._ack(up.partner, mavlink2.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            if not up.fence:
                self._report(False, mavlink2.MAV_MISSION_OPERATION_CANCELLED, up.count, up.partner)
            return
        if now - up.last_request >= prof.retry_s:
            up.retries += 1
            self._request(up, now)

    # --- download, clear, set current --------------------------------------------------------

    def _busy_for(self, partner: Partner) -> bool:
        return self._upload is not None and not self._upload.partner.same_ids(partner)

    def _on_request_list(self, msg: Message, partner: Partner) -> None:
        mission_type = int(msg.mission_type)
        if self._busy_for(partner):
            self._ack(partner, mavlink2.MAV_MISSION_DENIED, mission_type)
            return
        count = len(self._served(mission_type))
        self._send(
            mavlink2.MAVLink_mission_count_message(
                partner.sysid, partner.compid, count, mission_type
            ),
            partner,
        )

    def _on_request(self, msg: Message, partner: Partner) -> None:
        mission_type = int(msg.mission_type)
        if self._busy_for(partner):
            self._ack(partner, mavlink2.MAV_MISSION_DENIED, mission_type)
            return
        items = self._served(mission_type)
        seq = int(msg.seq)
        if not 0 <= seq < len(items):
            self._ack(partner, mavlink2.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        current_seq = self.current_seq() if mission_type == MAV_MISSION_TYPE_MISSION else -1
        item = items[seq].with_seq(seq, 1 if seq == current_seq else 0)
        if msg.get_type() == "MISSION_REQUEST_INT":
            self._send(item.to_item_int(partner.sysid, partner.compid), partner)
        else:
            self._send(item.to_item_float(partner.sysid, partner.compid), partner)

    def _served(self, mission_type: int) -> list[MissionItem]:
        """What a download of ``mission_type`` returns."""
        if mission_type == MAV_MISSION_TYPE_MISSION:
            return self.download_items()
        if mission_type == MAV_MISSION_TYPE_FENCE:
            frame = self.profile.fence_download_frame
            if frame is None:
                return list(self.fence)
            z = 0.0 if self.profile.name == "ardupilot" else None  # ArduPilot serves z 0
            return [replace(it, frame=frame, z=it.z if z is None else z) for it in self.fence]
        return []

    def _on_ack(self, msg: Message, partner: Partner) -> None:
        """The partner ends a download (ACCEPTED) or cancels our upload request loop."""
        up = self._upload
        if up is not None and up.partner.same_ids(partner) and int(msg.type) != 0:
            log.info(
                "sysid %d: partner cancelled the upload: %s",
                self.sysid,
                mission_result_name(int(msg.type)),
            )
            self._upload = None
            if not up.fence:
                self._report(False, int(msg.type), up.count, partner)

    def _on_clear_all(self, msg: Message, partner: Partner) -> None:
        mission_type = int(msg.mission_type)
        if self._upload is not None:
            self._ack(partner, mavlink2.MAV_MISSION_ERROR, mission_type)
            return
        if mission_type in (MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_ALL):
            self._clear()
        if mission_type in (MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_ALL):
            self._clear_fence()  # ALL: PX4 clears mission, fence and rally points
        self._ack(partner, mavlink2.MAV_MISSION_ACCEPTED, mission_type)

    def _clear(self) -> None:
        self.items = []
        self._target.fly([], 0, keep_active_leg=False)

    def _on_set_current_msg(self, msg: Message, partner: Partner) -> None:
        """MISSION_SET_CURRENT (superseded, still what MAVSDK and MAVProxy send): no ACK exists,
        success shows as MISSION_CURRENT, failure as STATUSTEXT."""
        self.set_current(int(msg.seq))

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` current and fly to it directly ("skipping any intermediate items").

        -1 keeps the current item. ArduPilot's seq 0 is home: it starts the mission at 1.
        """
        if seq == -1:
            return True
        if self.profile.home_at_seq0 and seq == 0:
            seq = 1
        if not self.first_seq <= seq < len(self.items):
            self._statustext(f"Set current {seq} rejected: mission has {self.total} items")
            return False
        self._fly(seq, keep_active_leg=False)
        return True

    # --- replies ---------------------------------------------------------------------------

    def _ack(
        self, partner: Partner, result: int, mission_type: int = MAV_MISSION_TYPE_MISSION
    ) -> None:
        self._send(
            mavlink2.MAVLink_mission_ack_message(
                partner.sysid, partner.compid, result, mission_type
            ),
            partner,
        )

    def _statustext(self, text: str) -> None:
        self._send(
            mavlink2.MAVLink_statustext_message(mavlink2.MAV_SEVERITY_WARNING, text.encode()[:50]),
            None,
        )
