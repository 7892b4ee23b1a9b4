"""One vehicle's uploads: at most one transfer in flight, a newer plan supersedes a queued one.

Nothing goes up to a vehicle the planner does not command: ``may_upload`` (the vehicle is in its
mission mode, not held by the operator) is asked again when each transfer is about to start,
since a plan made while the vehicle was ours may be submitted after the operator took it over.

Each job is MISSION_COUNT .. MISSION_ACK through the vehicle's MissionClient, then the first new
waypoint made current. What the vehicle accepted is kept as the vehicle's ``MissionRecord`` (what
``planner-service missions`` shows); a plan whose waypoints all moved less than the tolerance since
the last one sent is not uploaded again, because on a 57600-baud radio a re-upload is not free.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from planner_service.config import OwnUavConfig
from planner_service.mavlink.mission_client import (
    MissionClient,
    MissionError,
    MissionItemInt,
    MissionRejected,
    MissionTimeout,
)

log = logging.getLogger(__name__)

STOP_RETRY_S = 0.1
"""How long ``stop`` waits for the uploader after each cancellation before cancelling again."""

Waypoints = tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class MissionRecord:
    """The mission a vehicle accepted from us."""

    uav_id: str
    sysid: int
    cycle: int
    items: tuple[MissionItemInt, ...]
    waypoints_km: Waypoints
    planned_at_unix: float
    uploaded_at_unix: float
    ack: str  # MAV_MISSION_RESULT name
    current_set: bool
    opaque_id: int


@dataclass(frozen=True)
class UploadOutcome:
    uav_id: str
    status: str  # accepted | rejected | timeout | superseded | error
    detail: str = ""
    upload_ms: float = 0.0  # the transfer itself, MISSION_COUNT -> MISSION_ACK
    retries: int = 0
    latency_ms: float = 0.0  # from the submit (queue wait included) to MISSION_ACK


@dataclass
class UploadCounters:
    accepted: int = 0
    rejected: int = 0
    timeouts: int = 0
    superseded: int = 0
    skipped_unchanged: int = 0
    set_current_failed: int = 0
    retries: int = 0
    no_mission_reported: int = 0  # the vehicle said it holds nothing (rebooted): re-upload
    withheld: int = 0  # plans not sent: the vehicle was the operator's by then


@dataclass
class UploadJob:
    cycle: int
    waypoints: Waypoints
    items: tuple[MissionItemInt, ...]
    first_seq: int
    planned_at_unix: float
    done: asyncio.Future[UploadOutcome]
    submitted: float = field(default_factory=time.monotonic)


@dataclass
class VehicleUploader:
    uav: OwnUavConfig
    client: MissionClient
    tolerance_km: float
    counters: UploadCounters = field(default_factory=UploadCounters)
    may_upload: Callable[[], bool] = lambda: True
    held: MissionRecord | None = None
    last_error: str = ""
    _sent: Waypoints | None = None  # last waypoints submitted and not failed
    _queued: UploadJob | None = None
    _wake: asyncio.Event = field(default_factory=asyncio.Event)
    _task: asyncio.Task[None] | None = None
    busy: bool = False
    # One transfer at a time with this vehicle, whatever its kind: the fence reads
    # (fence_watch.py) take the same lock, so they never interleave with an upload.
    lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    waiting_for_lock: bool = False  # an upload is ready and waits: a fence read gives way

    def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name=f"uploader-{self.uav.id}")

    async def stop(self) -> None:
        """Cancel the uploader and wait for its end. Cancelled again until it ends: Python
        3.11's ``asyncio.wait_for`` (MissionClient's waits) swallows a cancellation that comes
        as the awaited message does, and the task then went on to wait for the next job, so
        ``Service.stop`` hung for good. ``asyncio.wait`` neither raises our task's
        cancellation nor swallows a cancellation of this coroutine itself."""
        task, self._task = self._task, None
        while task is not None and not task.done():
            task.cancel()
            await asyncio.wait({task}, timeout=STOP_RETRY_S)
        if task is not None and not task.cancelled() and task.exception() is not None:
            log.error("%s: uploader failed: %r", self.uav.id, task.exception())
        if self._queued is not None and not self._queued.done.done():
            self._queued.done.cancel()

    def unchanged(self, waypoints: Waypoints) -> bool:
        old = self._sent
        if old is None or len(old) != len(waypoints):
            return False
        return all(
            math.hypot(a[0] - b[0], a[1] - b[1]) <= self.tolerance_km
            for a, b in zip(old, waypoints, strict=True)
        )

    def vehicle_has_no_mission(self) -> bool:
        """MISSION_CURRENT says total 0 / NO_MISSION: a reboot or a clear lost what we sent,
        so the next plan goes up even if it did not change. Ignored while a transfer runs (a
        vehicle may report an empty list mid-upload). True when it was taken as such."""
        if self._sent is None or self.busy or self._queued is not None:
            return False
        self.counters.no_mission_reported += 1
        self._sent = None
        self.held = None
        log.warning("%s: vehicle reports no mission; it will be uploaded again", self.uav.id)
        return True

    def resume(self) -> None:
        """Back under our command (mission mode again): the next plan goes up even if it did
        not change, since the operator may have changed what the vehicle holds."""
        self._sent = None

    def submit(self, job: UploadJob) -> None:
        if self._queued is not None:
            self.counters.superseded += 1
            self._queued.done.set_result(UploadOutcome(self.uav.id, "superseded"))
        self._queued = job
        self._sent = job.waypoints
        self._wake.set()

    async def _run(self) -> None:
        while True:
            await self._wake.wait()
            self._wake.clear()
            job, self._queued = self._queued, None
            if job is None:
                continue
            if not self.may_upload():
                self.counters.withheld += 1
                self._sent = None
                job.done.set_result(UploadOutcome(self.uav.id, "withheld", "operator's mode"))
                continue
            self.waiting_for_lock = True
            try:
                await self.lock.acquire()
            finally:
                self.waiting_for_lock = False
            try:
                self.busy = True
                outcome = await self._upload(job)
            finally:
                self.busy = False
                self.lock.release()
            if not job.done.done():
                job.done.set_result(outcome)

    async def _upload(self, job: UploadJob) -> UploadOutcome:
        uid = self.uav.id
        try:
            report = await self.client.upload(job.items)
        except MissionRejected as exc:
            return self._failed(job, "rejected", str(exc))
        except MissionTimeout as exc:
            return self._failed(job, "timeout", str(exc))
        except MissionError as exc:
            return self._failed(job, "error", str(exc))
        acked = time.monotonic()
        self.counters.accepted += 1
        self.counters.retries += report.retries
        current_set = True
        try:
            await self.client.set_current(job.first_seq)
        except MissionError as exc:
            current_set = False
            self.counters.set_current_failed += 1
            self.last_error = str(exc)
            log.warning("%s: %s", uid, exc)
        self.held = MissionRecord(
            uid, self.uav.sysid, job.cycle, job.items, job.waypoints, job.planned_at_unix,
            time.time(), report.result_name, current_set, report.opaque_id,
        )  # fmt: skip
        return UploadOutcome(
            uid, "accepted", report.result_name, report.elapsed_ms, report.retries,
            (acked - job.submitted) * 1000.0,
        )  # fmt: skip

    def _failed(self, job: UploadJob, status: str, detail: str) -> UploadOutcome:
        if status == "timeout":
            self.counters.timeouts += 1
        else:
            self.counters.rejected += 1
        self._sent = None  # whatever the vehicle holds now, the next plan must go up
        self.last_error = detail
        log.warning("%s: cycle %d upload %s: %s", self.uav.id, job.cycle, status, detail)
        return UploadOutcome(self.uav.id, status, detail)
