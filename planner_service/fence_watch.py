"""Each vehicle's geofence, read from it with the mission protocol (MAV_MISSION_TYPE_FENCE).

A ``FenceWatch`` per vehicle reads the fence when the vehicle is first heard and again every
``fence.refresh_s`` (and at once when ``poke`` says the vehicle may have lost or changed it: a
reboot), since no change signal we can decode exists: PX4 puts the fence's CRC32 in
MISSION_CURRENT.fence_id, an extension field pymavlink 2.4.50's common.xml lacks, and ArduPilot
sends none. Each read is MISSION_REQUEST_LIST(FENCE) .. MISSION_ACK through the vehicle's
MissionClient, under the vehicle's transfer lock, so a fence read never interleaves with a mission
upload to the same vehicle.

Safety rules: every wait has a deadline (the link's mission timeouts and retries); a read that
times out, is refused or returns a fence that does not parse (swarm_common.fence.FenceError) is
counted, logged, and retried after ``retry_min_s`` doubling to ``retry_max_s``, and the last
good fence is kept. A vehicle whose fence has never been read is ``unknown``: the service does not
command it (no uploads; planned around like a vehicle the operator holds) until it is read, since
nothing is safe by default and a plan made without its fence could lead it through a zone.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from planner_service.config import FenceConfig
from planner_service.mavlink.mission_client import (
    MissionClient,
    MissionError,
    MissionItemInt,
    MissionRejected,
    MissionTimeout,
)
from swarm_common import fence as fences
from swarm_common.mavlink import mavlink2
from swarm_common.scenario import GeoOrigin
from swarm_common.zones import Airspace

log = logging.getLogger(__name__)

HEARD_POLL_S = 0.05
YIELD_POLL_S = 0.02  # how often a fence read looks for a mission upload waiting
MAX_YIELDS_IN_ROW = 3
"""Then a read keeps the lock to its end: uploads back to back must not starve the re-reads."""

UNKNOWN, NONE, ZONES = "unknown", "none", "zones"
_COUNTER = {"timeout": "timeouts", "rejected": "rejected", "invalid": "invalid", "error": "errors"}


@dataclass
class FenceCounters:
    reads: int = 0  # successful reads
    changes: int = 0  # reads whose fence differed from the one held
    timeouts: int = 0
    rejected: int = 0  # the vehicle answered an error ACK
    unsupported: int = 0  # it answered MAV_MISSION_UNSUPPORTED: it holds no fence
    invalid: int = 0  # the fence did not parse (swarm_common.fence.FenceError)
    errors: int = 0  # any other transfer failure
    yielded: int = 0  # reads abandoned for a mission upload waiting for the vehicle


@dataclass
class FenceWatch:
    uav_id: str
    client: MissionClient
    lock: asyncio.Lock  # the vehicle's transfer lock, shared with its uploader
    origin: GeoOrigin
    settings: FenceConfig
    heard: Callable[[], bool]  # the vehicle has been heard (a udpin link can answer it)
    autopilot: Callable[[], int | None]  # HEARTBEAT.autopilot, for the inclusion rule
    # A mission upload waits for this vehicle's transfer lock: a fence read in progress gives
    # way (a read of a vehicle that does not answer would hold the plans back for its whole
    # timeout and retries); abandoning a download leaves nothing half done on the vehicle.
    upload_waiting: Callable[[], bool] = lambda: False
    fence: fences.Fence | None = None  # None: never read
    read_at_unix: float | None = None
    read_at: float | None = None  # monotonic
    last_error: str = ""
    counters: FenceCounters = field(default_factory=FenceCounters)
    _failures_in_row: int = 0
    _yields_in_row: int = 0
    _next_in_s: float = 0.0
    _poke: asyncio.Event = field(default_factory=asyncio.Event)
    _task: asyncio.Task[None] | None = None

    @property
    def state(self) -> str:
        if self.fence is None:
            return UNKNOWN
        return ZONES if self.fence.zone_count else NONE

    @property
    def known(self) -> bool:
        return self.fence is not None

    def airspaces(self) -> tuple[Airspace, ...]:
        """What the fence holds the vehicle to (its autopilot's inclusion rule); () if none or
        not known (the service does not command a vehicle whose fence is not known)."""
        if self.fence is None:
            return ()
        rule = fences.inclusion_rule_for(self.autopilot())
        return fences.held_to(self.fence.airspace, rule)

    def poke(self) -> None:
        """Read again now (the vehicle may have rebooted or been given a new fence)."""
        self._poke.set()

    def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name=f"fence-{self.uav_id}")

    async def stop(self) -> None:
        task, self._task = self._task, None
        while task is not None and not task.done():  # as VehicleUploader.stop, and why
            task.cancel()
            await asyncio.wait({task}, timeout=0.1)

    async def _run(self) -> None:
        while not self.heard():
            await asyncio.sleep(HEARD_POLL_S)
        while True:
            await self.read_once()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._poke.wait(), self._next_in_s)
            self._poke.clear()

    async def read_once(self) -> bool:
        """One read under the vehicle's transfer lock; True if it succeeded."""
        try:
            async with self.lock:
                items = await self._download()
            if items is None:
                self.counters.yielded += 1
                self._yields_in_row += 1
                self._next_in_s = self.settings.retry_min_s
                return False
            self._yields_in_row = 0
            new = fences.parse_fence(items, self.origin, self.settings.max_distance_km)
        except MissionTimeout as exc:
            return self._failed("timeout", str(exc))
        except MissionRejected as exc:
            if exc.result != mavlink2.MAV_MISSION_UNSUPPORTED:
                return self._failed("rejected", str(exc))
            # A vehicle without fence support enforces no zone: known, none (counted).
            self.counters.unsupported += 1
            new = fences.parse_fence([], self.origin, self.settings.max_distance_km)
        except fences.FenceError as exc:
            return self._failed("invalid", str(exc))
        except MissionError as exc:
            return self._failed("error", str(exc))
        self._taken(new)
        return True

    async def _download(self) -> list[MissionItemInt] | None:
        """The fence items; None if abandoned because an upload is waiting."""
        task = asyncio.create_task(self.client.download_fence(), name=f"fence-read-{self.uav_id}")
        try:
            while not task.done():
                await asyncio.wait({task}, timeout=YIELD_POLL_S)
                may_yield = self._yields_in_row < MAX_YIELDS_IN_ROW
                if not task.done() and may_yield and self.upload_waiting():
                    await _cancelled(task)
                    return None
            return task.result()
        finally:
            await _cancelled(task)  # this coroutine cancelled (stop): the read goes too

    def _taken(self, new: fences.Fence) -> None:
        c = self.counters
        c.reads += 1
        if self.fence is None or new != self.fence:
            if self.fence is not None:
                c.changes += 1
            log.info("%s: geofence read: %s", self.uav_id, _describe(new))
        self.fence = new
        self.read_at, self.read_at_unix = time.monotonic(), time.time()
        self._failures_in_row = 0
        self._next_in_s = self.settings.refresh_s

    def _failed(self, kind: str, detail: str) -> bool:
        name = _COUNTER[kind]
        setattr(self.counters, name, getattr(self.counters, name) + 1)
        self.last_error = f"{kind}: {detail}"
        s = self.settings
        self._next_in_s = min(s.retry_max_s, s.retry_min_s * 2.0**self._failures_in_row)
        self._failures_in_row += 1
        kept = "none read yet" if self.fence is None else "keeping the last one read"
        log.warning("%s: geofence read failed (%s): %s; %s, retry in %.1f s",
                    self.uav_id, kind, detail, kept, self._next_in_s)  # fmt: skip
        return False

    def status(self, now: float) -> dict[str, Any]:
        f = self.fence
        return {
            "state": UNKNOWN if f is None else f"{f.zone_count} zones" if f.zone_count else NONE,
            "zones": None if f is None else f.zone_count,
            "inclusions": None if f is None else len(f.airspace.inclusions),
            "exclusions": None if f is None else len(f.airspace.exclusions),
            "inclusion_rule": fences.inclusion_rule_for(self.autopilot()),
            "read_at_unix": None if self.read_at_unix is None else round(self.read_at_unix, 3),
            "age_s": None if self.read_at is None else round(now - self.read_at, 1),
            "failures_in_row": self._failures_in_row,
            "last_error": self.last_error,
            **vars(self.counters),
        }


async def _cancelled(task: asyncio.Task[list[MissionItemInt]]) -> None:
    """Cancel ``task`` and wait for its end (again until it ends: see VehicleUploader.stop)."""
    while not task.done():
        task.cancel()
        await asyncio.wait({task}, timeout=0.1)


def _describe(f: fences.Fence) -> str:
    if not f.zone_count:
        return "no zones"
    return f"{len(f.airspace.inclusions)} inclusion, {len(f.airspace.exclusions)} exclusion zones"
