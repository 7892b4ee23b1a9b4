"""The planner daemon: tracks -> one snapshot -> RHC plan -> mission uploads, every Δt.

Every Δt (wall clock ``dt_s / time_scale``) one cycle runs:
1. one consistent snapshot of all tracks at one instant (``TrackStore.snapshot``);
2. engagement bookkeeping: a UAV whose target is within strike range, or whose target stopped
   reporting, is done (``planning.rhc.is_done``, sticky, as the sim's referee keeps it);
3. the plan, computed in a child process (``plan_worker``) so that the event loop keeps serving
   the link and neither waits for the other's GIL; the loop itself awaits the answer on the pipe;
4. the missions uploaded to all vehicles concurrently (one transfer per vehicle at a time, a newer
   plan superseding a queued one; an unchanged plan is not sent again), each followed by making its
   first new waypoint current;
5. per-cycle metrics: plan ms, upload ms, retries, bytes sent.
A cycle that overruns Δt is logged and the next one starts at the next Δt boundary (the schedule is
absolute, so it never drifts). Planning starts once every configured aircraft has been heard, or
after ``tracks.first_reports_wait_s`` with what has been (an enemy struck before a restart never
reports again); those never heard are named in a warning whenever that set changes.

The control socket serves ``status`` and ``missions`` as JSON; systemd is told READY/WATCHDOG/
STOPPING when ``NOTIFY_SOCKET`` is set.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any

from planner_service.config import Config
from planner_service.control import ControlError, ControlServer
from planner_service.fence_watch import FenceWatch
from planner_service.mavlink.link import Link
from planner_service.mavlink.mission_client import MissionClient
from planner_service.mavlink.mission_items import first_seq, mission_items
from planner_service.mavlink.tracks import SnapshotReport, TrackStore
from planner_service.plan_worker import (
    PlannerError,
    PlannerProcess,
    PlannerRestarting,
    PlannerSpec,
)
from planner_service.planning.rhc import CyclePlan, is_done
from planner_service.planning.snapshot import OwnState, Snapshot
from planner_service.sdnotify import Notifier, ProgressWatchdog
from planner_service.silent_track import flown_on
from planner_service.uploader import UploadJob, UploadOutcome, VehicleUploader
from swarm_common.mavlink import Message, mavlink2

if TYPE_CHECKING:
    from planner_service.records import Recorder

log = logging.getLogger("planner-service")

FENCE_UNKNOWN = "FENCE_UNKNOWN"  # OwnState.operator_mode of a UAV whose fence was never read
UINT16_MAX_TOTAL = 65535  # MISSION_CURRENT.total "unknown" when the extension is absent
KEPT_CYCLES = 20
LOOP_PROBE_S = 0.005
LOOP_BLOCK_LIMIT_MS = 20.0
"""A wake-up later than this is counted: the longest the loop may hold the link unread (issue 13:
at 64 v 64 the SITL's burst of one tick fills a default receive buffer in about 0.1 s)."""
WAIT_LOG_EVERY_S = 5.0
UPLOAD_WAIT_MARGIN_S = 0.01
"""A cycle stops waiting for its uploads this long before Δt ends; they go on in the background."""


@dataclass(frozen=True)
class CycleMetrics:
    cycle: int
    t_s: float  # vehicle time since the first cycle
    started_unix: float
    plan_ms: float
    upload_ms: float | None  # until the last of this cycle's uploads was accepted
    planned: int
    uploaded: int
    unchanged: int
    pending: int  # uploads still running when the cycle ended
    failed: int
    retries: int
    bytes_sent: int  # everything the link sent during the cycle (heartbeats included)
    overrun_ms: float  # how far the cycle ran past Δt (0 when on time)
    feasible: bool
    cost: float | None
    violation: float | None
    done: tuple[str, ...]
    silent: tuple[str, ...]
    coasting: tuple[str, ...]  # enemies silent beyond enemy_fresh_s, flown on
    lost: tuple[str, ...]  # enemies silent beyond enemy_coast_s, held as no-go regions
    operator: tuple[str, ...]  # UAVs the operator holds in another mode: not commanded
    cut_short: bool = False  # the planning deadline stopped a search: the best plan by then
    subproblems: int = 1  # independent groups of UAVs planned apart (planning/decompose.py)
    # Cut short: the iterations each search ran, which replay runs to reproduce the plan.
    searches: tuple[int, ...] = ()
    # Added for large swarms (issue 13); defaults so that older planner logs still read.
    bytes_received: int = 0  # everything the link received during the cycle
    cycle_ms: float = 0.0  # snapshot taken -> uploads done or given up for this Δt
    upload_latency_ms: float | None = None  # the slowest accepted upload, submit -> MISSION_ACK
    # Since the previous cycle's metrics, so that nothing between cycles goes uncounted:
    loop_max_block_ms: float = 0.0  # the event loop's worst block
    receive_overruns: int = 0  # datagrams the kernel dropped: the daemon did not read in time


@dataclass(frozen=True)
class CycleRecord:
    """Everything one completed cycle saw and decided, for observers (live map, planner log):
    the snapshot planned on, the plan, what became of its uploads, and its metrics."""

    metrics: CycleMetrics
    snapshot: Snapshot
    plan: CyclePlan
    report: SnapshotReport
    outcomes: tuple[UploadOutcome, ...]


CycleObserver = Callable[[CycleRecord], None]


@dataclass
class LoopProbe:
    """How late the event loop wakes a 5 ms sleeper: the loop's worst blocking, over the whole
    run, since the last ``take_window``, and how often it exceeded LOOP_BLOCK_LIMIT_MS."""

    max_block_ms: float = 0.0
    samples: int = 0
    over_limit: int = 0
    window_max_ms: float = 0.0

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            before = loop.time()
            await asyncio.sleep(LOOP_PROBE_S)
            late = (loop.time() - before - LOOP_PROBE_S) * 1000.0
            self.samples += 1
            self.max_block_ms = max(self.max_block_ms, late)
            self.window_max_ms = max(self.window_max_ms, late)
            if late > LOOP_BLOCK_LIMIT_MS:
                self.over_limit += 1

    def take_window(self) -> float:
        """The worst block since the previous call, and a new window from now."""
        worst, self.window_max_ms = self.window_max_ms, 0.0
        return worst


@dataclass
class Service:
    config: Config
    on_cycle: Callable[[CycleMetrics], None] | None = None
    control: bool = True  # serve the control socket (the in-process demo also does)
    cycles: deque[CycleMetrics] = field(default_factory=lambda: deque(maxlen=KEPT_CYCLES))
    cycle_count: int = 0
    overruns: int = 0
    done: set[str] = field(default_factory=set)
    observers: list[CycleObserver] = field(default_factory=list)
    """Called after every completed cycle, on the event loop: each must return at once."""

    def __post_init__(self) -> None:
        c = self.config
        self.link = Link(tuple(lc.endpoint for lc in c.links), c.identity, signing=c.signing)
        self.tracks = TrackStore(c)
        p = c.planner
        period = c.dt_s / c.time_scale
        self.planner = PlannerProcess(
            PlannerSpec.of(p, budget_s=p.params.deadline_fraction * period),
            timeout_s=p.cycle_timeout_wall_s(c.dt_s, c.time_scale),
        )
        # Every link's mission timing: each transfer uses that of the link the vehicle is heard on
        # at its start (the first link's until it is heard), since radios want longer timeouts.
        self.uploaders = {
            u.id: VehicleUploader(
                u,
                MissionClient(self.link, u.sysid, u.compid, c.links),
                p.upload_tolerance_m / 1000.0,
                may_upload=functools.partial(self.commanded, u.id),
            )
            for u in c.own
        }
        # Each vehicle's geofence, read over the mission protocol under its uploader's transfer
        # lock (fence_watch.py); a vehicle whose fence is not known yet is not commanded.
        self.fences = {
            u.id: FenceWatch(
                u.id,
                self.uploaders[u.id].client,
                self.uploaders[u.id].lock,
                c.origin,
                c.fence,
                heard=functools.partial(self._heard, u.sysid),
                autopilot=functools.partial(self._autopilot, u.sysid),
                upload_waiting=functools.partial(_waiting_for_lock, self.uploaders[u.id]),
            )
            for u in c.own
        }
        self._operator_held: set[str] = set()
        self.infeasible_cycles = 0  # cycles whose best plan broke a constraint (still flown)
        self.cut_short_cycles = 0  # cycles whose search the planning deadline stopped
        self.strikes_seen: dict[str, float] = {}  # UAV -> t_s its strike was seen (evidence)
        # Who hunts whom now: the file's targets, then (auto) each plan's assignment; and every
        # strike seen, enemy -> the UAV that struck it. Under auto a UAV is never done: after its
        # strike it takes the next target, so strikes are kept per enemy (``struck``).
        self.auto = p.params.assignment == "auto"
        self.hunting: dict[str, str] = {u.id: u.target for u in c.own}
        self.struck_by: dict[str, str] = {}
        self.notifier = Notifier()
        # The longest gap between completed cycles around one planner fault: the last good cycle
        # began at most Δt before the faulty one, whose plan is cut off at the deadline T; the
        # spare serves the next cycle, within Δt, whose plan is back within T (or it is a fault
        # too) and whose uploads wait at most to its Δt: 2 T + 2 Δt, and one Δt for scheduling.
        # One fault is no reason for systemd to step in; two before a new spare is ready (a
        # cold start: seconds), or a planner that never answers, is.
        self.watchdog = ProgressWatchdog(self.notifier, 2 * self.planner.timeout_s + 3 * period)
        self.probe = LoopProbe()
        self._tasks: list[asyncio.Task[None]] = []
        self._control: ControlServer | None = None
        self._started = time.monotonic()
        self._t0: float | None = None
        self.last_plan: CyclePlan | None = None
        self._report = SnapshotReport((), (), (), ())
        self._own_by_ids = {(u.sysid, u.compid): u.id for u in c.own}
        self.mission_current: dict[str, tuple[int, int]] = {}  # id -> (seq, total) last heard
        self.recorder: Recorder | None = None  # flight records (config.records)
        self._overruns_seen = 0  # the kernel's drop count at the previous cycle's metrics

    # --- lifecycle ------------------------------------------------------------------------

    async def start(self) -> None:
        """Open the records, the link and the control socket; raises OSError / ControlError
        on failure (records.RecordsError, an OSError, for a records dir it cannot write)."""
        if self.config.records is not None:
            # Imported here: the planner log reads the record types this module defines.
            from planner_service.records import Recorder

            self.recorder = Recorder.open(
                self.config.records, self.config, self.link.clock, self.planner, self.strikes_seen
            )
            self.link.tap = self.recorder.on_packet
            self.observers.append(self.recorder.on_cycle)
        try:
            await self.link.open()
        except BaseException:
            await self._close_records()
            raise
        try:
            if self.control:
                self._control = ControlServer(
                    self.config.control_socket,
                    {"status": self.status, "missions": self.missions},
                )
                await self._control.start()
        except BaseException:
            await self.link.aclose()
            await self._close_records()
            raise
        try:
            await asyncio.to_thread(self.planner.start)
        except BaseException:
            await self._close_io()
            raise
        # At the instant its packet was stamped (Link.rx_mono), which replay rebuilds exactly.
        self.link.listen(lambda msg: self.tracks.on_message(msg, self.link.rx_mono))
        self.link.listen(self._on_mission_current)
        for up in self.uploaders.values():
            up.client.__enter__()
            up.start()
        for watch in self.fences.values():
            watch.start()
        self._tasks.append(asyncio.create_task(self.probe.run(), name="loop-probe"))
        if self.recorder is not None:
            self._tasks.append(asyncio.create_task(self.recorder.run(), name="records"))
        if self.notifier.watchdog_period_s is not None:
            self._tasks.append(asyncio.create_task(self._watchdog(), name="watchdog"))
        self.notifier.ready(f"links {', '.join(str(lc.endpoint) for lc in self.config.links)}")
        log.info(
            "ready: %s as %d/%d, %d UAVs, Δt %.3g s (time scale %g)",
            ", ".join(str(lc.endpoint) for lc in self.config.links),
            self.config.identity.sysid,
            self.config.identity.compid,
            len(self.config.own),
            self.config.dt_s,
            self.config.time_scale,
        )

    async def stop(self) -> None:
        self.notifier.stopping()
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._tasks.clear()
        for watch in self.fences.values():
            await watch.stop()
        for up in self.uploaders.values():
            await up.stop()
            up.client.__exit__()
        await self._close_io()
        log.info("stopped after %d cycles", self.cycle_count)

    async def _close_records(self) -> None:
        recorder, self.recorder = self.recorder, None
        if recorder is not None:
            self.link.tap = None
            await recorder.aclose()

    async def _close_io(self) -> None:
        await self.link.aclose()
        await self._close_records()
        if self._control is not None:
            await self._control.stop()
            self._control = None
        self.planner.stop()

    async def run(self, stop: asyncio.Event) -> None:
        """Plan every Δt until ``stop`` is set."""
        await self._wait_for_tracks(stop)
        loop = asyncio.get_running_loop()
        period = self.config.dt_s / self.config.time_scale
        t0 = loop.time()
        self._t0 = time.monotonic()
        k = 0
        while not stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), max(0.0, t0 + k * period - loop.time()))
            if stop.is_set():
                return
            await self._cycle(k, deadline=t0 + (k + 1) * period)
            late = loop.time() - (t0 + (k + 1) * period)
            if late > 0:
                self.overruns += 1
                log.warning("cycle %d overran Δt by %.0f ms", k, late * 1000.0)
                k = int((loop.time() - t0) / period) + 1
            else:
                k += 1

    async def _wait_for_tracks(self, stop: asyncio.Event) -> None:
        """Until every vehicle is heard, or ``tracks.first_reports_wait_s`` after the first own
        UAV was: then the first plan goes ahead without the missing ones. (Counted from the
        first report, not from the start: a daemon started long before its vehicles must
        still wait for the rest of them once the first is heard.)"""
        first_heard: float | None = None
        last_log = time.monotonic()
        wait_s = self.config.tracks.first_reports_wait_s / self.config.time_scale
        # Not for the fences: a vehicle whose fence is still unknown is planned around and not
        # commanded (FenceWatch), so the first plan need not wait on a read that may time out.
        while not stop.is_set() and not self.tracks.all_heard():
            now = time.monotonic()
            if first_heard is None and self.tracks.own:
                first_heard = now
            if first_heard is not None and now - first_heard >= wait_s:
                _, report = self._snapshot(now, 0.0)
                log.warning("planning without first reports from %s (waited %.0f s)",
                            ", ".join(report.never_heard), now - first_heard)  # fmt: skip
                return
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), 0.1)
            if time.monotonic() - last_log >= WAIT_LOG_EVERY_S:
                last_log = time.monotonic()
                _, report = self._snapshot(last_log, 0.0)
                log.info("waiting for first reports from %s", ", ".join(report.never_heard))

    async def _watchdog(self) -> None:
        """WATCHDOG=1 only while cycles complete (``sdnotify.ProgressWatchdog``)."""
        await self.watchdog.run()

    def _heard(self, sysid: int) -> bool:
        return sysid in self.link.systems

    def _autopilot(self, sysid: int) -> int | None:
        heard = self.link.systems.get(sysid)
        return None if heard is None else heard.autopilot

    def _on_mission_current(self, msg: Message) -> None:
        if msg.get_type() != "MISSION_CURRENT":
            return
        uid = self._own_by_ids.get((int(msg.get_srcSystem()), int(msg.get_srcComponent())))
        if uid is None:
            return
        total = int(getattr(msg, "total", UINT16_MAX_TOTAL))  # MAVLink 2 extension fields
        state = int(getattr(msg, "mission_state", 0))
        self.mission_current[uid] = (int(msg.seq), total)
        no_mission = total == 0 or state == mavlink2.MISSION_STATE_NO_MISSION
        if no_mission and self.uploaders[uid].vehicle_has_no_mission():
            self.fences[uid].poke()  # a reboot or a clear: its fence may be new too

    def _with_predictions(self, snap: Snapshot, now: float) -> Snapshot:
        """Silent UAVs flown on along the mission they hold (``silent_track``)."""
        c = self.config
        own = []
        for u in snap.own:
            held, track = self.uploaders[u.id].held, self.tracks.own.get(u.id)
            if u.heard or held is None or track is None:
                own.append(u)
                continue
            seq, _ = self.mission_current.get(u.id, (first_seq(c.home_at_seq0), 0))
            own.append(flown_on(
                u,
                (track.x_km, track.y_km),
                track.age_s(now) * c.time_scale,
                c.planner.speed_mps / 1000.0,
                held.waypoints_km,
                seq - first_seq(c.home_at_seq0),
            ))  # fmt: skip
        return replace(snap, own=tuple(own))

    # --- one cycle --------------------------------------------------------------------------

    def _note_infeasible(self, k: int, plan: CyclePlan) -> None:
        """Counted and logged: the plan is the least violating one found, and is flown."""
        self.infeasible_cycles += 1
        worst = None if plan.breakdown is None else plan.breakdown.worst
        if worst is not None:
            log.warning("cycle %d (t=%.1f s): no feasible plan found: %s violated by %.3f",
                        k, plan.t_s, worst[0], worst[1])  # fmt: skip

    def commanded(self, uav_id: str) -> bool:
        """Ours to upload to: its HEARTBEAT says it flies its mission (not the operator's), and
        its geofence is known (never read: nothing is safe by default, fence_watch.py)."""
        return self.tracks.own_mode(uav_id) is None and self.fences[uav_id].known

    def take_snapshot(self) -> Snapshot:
        """One instant of every track, with the engagement bookkeeping applied: a UAV is done
        when its target is within strike range on fresh tracks of both (rhc.is_done)."""
        now = time.monotonic()
        if self.recorder is not None:
            self.recorder.mark_snapshot(now)
        t_s = (now - (self._t0 or now)) * self.config.time_scale
        snap, report = self._snapshot(now, t_s)
        newly = self._strikes(snap)
        if newly:
            for uid, enemy in sorted(newly.items()):
                log.info("%s: strike seen on %s (within strike range) at t=%.1f s", uid, enemy, t_s)
                self.struck_by[enemy] = uid
                self.strikes_seen.setdefault(uid, round(t_s, 2))
            if not self.auto:
                self.done |= set(newly)
            snap, report = self._snapshot(now, t_s)
        self._note_operator(dict(report.operator), t_s)
        if report.never_heard != self._report.never_heard:
            log.warning("never heard: %s (planned without them; a UAV hunting one is held)",
                        ", ".join(report.never_heard) or "none now")  # fmt: skip
        self._report = report
        snap = self._with_fences(snap)
        return self._with_predictions(snap, now) if report.silent_own else snap

    def _with_fences(self, snap: Snapshot) -> Snapshot:
        """Each UAV held to the geofence its vehicle holds too, as one more airspace (after the
        scenario's no-fly zones); a UAV whose fence was never read is not commanded: planned
        around like one the operator holds (``FENCE_UNKNOWN``), never planned for."""
        own = []
        for u in snap.own:
            watch = self.fences[u.id]
            if watch.known:
                own.append(replace(u, airspaces=(*u.airspaces, *watch.airspaces())))
            else:
                own.append(replace(u, operator_mode=u.operator_mode or FENCE_UNKNOWN))
        return replace(snap, own=tuple(own))

    def _snapshot(self, now: float, t_s: float) -> tuple[Snapshot, SnapshotReport]:
        return self.tracks.snapshot(now, t_s, self.done, self.hunting, set(self.struck_by))

    def _strikes(self, snap: Snapshot) -> dict[str, str]:
        """UAV -> the live enemy it hunts that it has within strike range on fresh tracks of
        both (rhc.is_done), one UAV per enemy (two spares on one: the first)."""
        out: dict[str, str] = {}
        for u in snap.own:
            target = snap.enemy(u.target)
            if u.id in self.done or target is None or not target.alive:
                continue
            if target.id not in out.values() and is_done(u, snap, self.config.planner.rules):
                out[u.id] = target.id
        return out

    def _note_assignment(self, plan: CyclePlan) -> None:
        """Under auto, whom each UAV hunts from now on (the plan's assignment), logged when it
        changes. Only commanded UAVs are ever reassigned (planning/assignment.py)."""
        if plan.assignment is None:
            return
        new = dict(plan.assignment.targets)
        changed = {u: t for u, t in new.items() if self.hunting.get(u) != t}
        if changed:
            log.info("assignment (%s): %s", plan.assignment.reason,
                     ", ".join(f"{u} -> {t}" for u, t in sorted(changed.items())))  # fmt: skip
        self.hunting.update(new)

    def _note_operator(self, held: dict[str, str], t_s: float) -> None:
        """Log who the operator took and gave back; a vehicle given back gets a fresh mission."""
        for uid in sorted(set(held) - self._operator_held):
            log.warning(
                "%s: operator: %s at t=%.1f s: no uploads, planned around", uid, held[uid], t_s
            )
        for uid in sorted(self._operator_held - set(held)):
            log.warning("%s: back in its mission mode at t=%.1f s: planned again", uid, t_s)
            self.uploaders[uid].resume()
        self._operator_held = set(held)

    async def _cycle(self, k: int, deadline: float) -> None:
        loop = asyncio.get_running_loop()
        self.watchdog.arm(time.monotonic())  # from the first cycle on, progress is owed
        began = loop.time()
        bytes_before = self.link.bytes_sent()
        received_before = self.link.bytes_received()
        started_unix = time.time()
        snap = self.take_snapshot()
        report = self._report
        t_plan = time.perf_counter()
        # Nothing below is uploaded unless the plan comes back: on any failure the vehicles
        # keep the whole missions they hold. The step waits at most the cycle deadline, and
        # the loop goes on serving the link meanwhile.
        try:
            plan = await self.planner.step_async(snap, k)
        except PlannerRestarting as exc:  # counted as skipped by the planner
            log.info("%s: cycle skipped, the vehicles keep their missions", exc)
            return
        except PlannerError as exc:  # timeout, crash, planner error: counted by the planner
            log.warning("%s; nothing uploaded, the vehicles keep their missions", exc)
            return
        except Exception:  # a bug of ours must not stop the daemon; the vehicles fly on
            log.exception("cycle %d: planning failed", k)
            return
        plan_ms = (time.perf_counter() - t_plan) * 1000.0
        self.last_plan = plan
        self._note_assignment(plan)
        if not plan.feasible:
            self._note_infeasible(k, plan)
        if plan.cut_short:
            self.cut_short_cycles += 1
            log.info("cycle %d: cut short by the planning deadline (%.0f ms): the best plans "
                     "found by then", k, plan_ms)  # fmt: skip
        jobs, unchanged = self._submit(k, plan, started_unix)
        t_up = time.perf_counter()
        outcomes: list[UploadOutcome] = []
        if jobs:
            waiting = [j.done for j in jobs]
            budget = max(0.0, deadline - loop.time() - UPLOAD_WAIT_MARGIN_S)
            finished, _ = await asyncio.wait(waiting, timeout=budget)
            outcomes = [f.result() for f in finished if not f.cancelled()]
        accepted = [o for o in outcomes if o.status == "accepted"]
        upload_ms = (time.perf_counter() - t_up) * 1000.0 if accepted else None
        if accepted and len(accepted) == len(jobs):
            upload_ms = max(o.upload_ms for o in accepted)
        latency_ms = max((o.latency_ms for o in accepted), default=None)
        overruns = self.link.receive_overruns()
        new_overruns, self._overruns_seen = overruns - self._overruns_seen, overruns
        r = plan.result
        metrics = CycleMetrics(
            cycle=k,
            t_s=round(snap.t_s, 3),
            started_unix=round(started_unix, 3),
            plan_ms=round(plan_ms, 2),
            upload_ms=None if upload_ms is None else round(upload_ms, 2),
            planned=len(plan.plans),
            uploaded=len(accepted),
            unchanged=unchanged,
            pending=len(jobs) - len(outcomes),
            failed=sum(o.status in ("rejected", "timeout", "error") for o in outcomes),
            retries=sum(o.retries for o in outcomes),
            bytes_sent=self.link.bytes_sent() - bytes_before,
            overrun_ms=round(max(0.0, loop.time() - deadline) * 1000.0, 1),
            feasible=plan.feasible,
            cut_short=plan.cut_short,
            subproblems=len(plan.groups),
            searches=plan.searches if plan.cut_short else (),
            cost=None if r is None else round(float(r.cost), 5),
            violation=None if r is None else round(r.total_violation, 5),
            done=tuple(sorted(self.done)),
            silent=report.silent_own,
            coasting=report.coasting_enemies,
            lost=report.lost_enemies,
            operator=tuple(f"{u}:{m}" for u, m in report.operator),
            bytes_received=self.link.bytes_received() - received_before,
            cycle_ms=round((loop.time() - began) * 1000.0, 1),
            upload_latency_ms=None if latency_ms is None else round(latency_ms, 2),
            loop_max_block_ms=round(self.probe.take_window(), 2),
            receive_overruns=new_overruns,
        )
        self.cycles.append(metrics)
        self.cycle_count += 1
        self.watchdog.progress(time.monotonic())
        if report.silent_own:
            log.warning(
                "cycle %d: silent, left out of the plan: %s", k, ", ".join(report.silent_own)
            )
        if self.on_cycle is not None:
            self.on_cycle(metrics)
        if self.observers:
            record = CycleRecord(metrics, snap, plan, report, tuple(outcomes))
            for observe in self.observers:
                try:
                    observe(record)
                except Exception:  # an observer's bug must not stop the planning
                    log.exception("cycle %d: observer %r failed", k, observe)

    def _submit(self, k: int, plan: CyclePlan, planned_at: float) -> tuple[list[UploadJob], int]:
        c = self.config
        loop = asyncio.get_running_loop()
        jobs, unchanged = [], 0
        for p in plan.plans:
            up = self.uploaders[p.id]
            if not self.commanded(p.id):  # the operator took it while we planned
                up.counters.withheld += 1
                continue
            if up.unchanged(p.waypoints):
                up.counters.skipped_unchanged += 1
                unchanged += 1
                continue
            items = mission_items(p.waypoints, c.origin, c.planner.altitude_m, c.home_at_seq0)
            job = UploadJob(
                k, p.waypoints, items, first_seq(c.home_at_seq0), planned_at, loop.create_future()
            )
            up.submit(job)
            jobs.append(job)
        return jobs, unchanged

    # --- control socket ---------------------------------------------------------------------

    def status(self) -> dict[str, Any]:
        now = time.monotonic()
        overruns = self.link.receive_overruns()
        return {
            "identity": asdict(self.config.identity),
            "uptime_s": round(now - self._started, 1),
            "dt_s": self.config.dt_s,
            "time_scale": self.config.time_scale,
            "autopilot_flavour": self.config.autopilot_flavour,
            "cycles_run": self.cycle_count,
            "overruns": self.overruns,
            "infeasible_cycles": self.infeasible_cycles,
            "cut_short_cycles": self.cut_short_cycles,
            "loop_max_block_ms": round(self.probe.max_block_ms, 2),
            "loop_blocks_over_limit": self.probe.over_limit,  # wakes > LOOP_BLOCK_LIMIT_MS late
            "loop_block_limit_ms": LOOP_BLOCK_LIMIT_MS,
            "receive_overruns": overruns,  # datagrams dropped unread (a full receive buffer)
            "signing": None
            if self.config.signing is None
            else {"require": self.config.signing.require},
            "links": [
                {
                    "url": str(ep.endpoint),
                    "local_port": ep.local_port,
                    **asdict(ep.stats),
                    "signing": _asdict_or_none(self.link.signing_stats(ep.index)),
                }
                for ep in self.link.endpoints
                if ep.transport is not None
            ],
            "systems": [
                {
                    "sysid": s.sysid,
                    "link": str(self.link.endpoints[s.endpoint].endpoint),
                    "age_s": round(s.age_s(now), 3),
                    "heartbeat_age_s": None
                    if s.last_heartbeat is None
                    else round(now - s.last_heartbeat, 3),
                    "mav_type": s.mav_type,
                    "autopilot": s.autopilot,
                    "messages": s.messages,
                }
                for s in sorted(self.link.systems.values(), key=lambda s: s.sysid)
            ],
            "control": None
            if self._control is None
            else {"refused": self._control.refused, "malformed": self._control.malformed},
            "tracks": [asdict(a) for a in self.tracks.ages(now)],
            "tracks_accepted": self.tracks.accepted,
            "tracks_rejected": dict(self.tracks.rejected),
            "done": sorted(self.done),
            "strikes_seen": dict(self.strikes_seen),
            "assignment": self.assignment_status(),
            "vehicles": {
                u.id: {
                    "mode": None
                    if u.id not in self.tracks.modes
                    else self.tracks.modes[u.id].mode.name,
                    "operator": self.tracks.own_mode(u.id),  # None: ours to command
                }
                for u in self.config.own
            },
            "enemy_tracks": {
                "coasting": list(self._report.coasting_enemies),
                "lost": list(self._report.lost_enemies),
            },
            "last_cycles": [asdict(m) for m in self.cycles],
            "fences": {uid: w.status(now) for uid, w in self.fences.items()},
            "uploads": {
                uid: {**asdict(up.counters), "busy": up.busy, "last_error": up.last_error}
                for uid, up in self.uploaders.items()
            },
            "planner": {
                "pid": self.planner.pid,
                "state": self.planner.state,
                "spare_pid": self.planner.spare_pid,
                "spare_ready": self.planner.spare_ready,
                "cycle_timeout_s": round(self.planner.timeout_s, 3),  # wall clock
                **asdict(self.planner.stats),
            },
            "watchdog": self.watchdog.status(now),
            "records": None if self.recorder is None else asdict(self.recorder.stats),
        }

    def assignment_status(self) -> dict[str, Any]:
        """Who hunts whom now, who struck whom, and why the last plan's assignment is the one."""
        last = None if self.last_plan is None else self.last_plan.assignment
        return {
            "mode": self.config.planner.params.assignment,
            "targets": {u: t or None for u, t in self.hunting.items()},
            "pinned": [u for u, _ in self.config.planner.pins],
            "committed": [] if last is None else list(last.committed),
            "struck_by": dict(self.struck_by),
            "reason": None if last is None else last.reason,
            "bound_s": None if last is None or last.bound_s is None else round(last.bound_s, 2),
            "reassign_gain_s": self.config.planner.params.reassign_gain_s,
        }

    def missions(self) -> list[dict[str, Any]]:
        out = []
        for u in self.config.own:
            held = self.uploaders[u.id].held
            out.append(
                {
                    "id": u.id,
                    "sysid": u.sysid,
                    "target": self.hunting.get(u.id) or None,  # whom it hunts now
                    "mission": None if held is None else asdict(held),
                }
            )
        return out


def _waiting_for_lock(uploader: VehicleUploader) -> bool:
    return uploader.waiting_for_lock


def _asdict_or_none(stats: Any) -> dict[str, Any] | None:
    return None if stats is None else asdict(stats)


def _own(snap: Snapshot, uav_id: str) -> OwnState:
    return next(u for u in snap.own if u.id == uav_id)


async def run_daemon(config: Config) -> int:
    """``planner-service run``: serve until SIGTERM/SIGINT; 0 on a clean stop, 1 if it cannot
    start (a port or the control socket in use)."""
    service = Service(config)
    try:
        await service.start()
    except (OSError, ControlError) as exc:
        log.error("cannot start: %s", exc)
        return 1
    live_map = None
    if config.web is not None:
        # The adapter imports the service, never the reverse: imported only when configured.
        from planner_service.web.server import LiveMapServer

        live_map = LiveMapServer(service, config.web)
        try:
            await live_map.start()
        except OSError as exc:
            log.error("cannot start the live map on %s: %s", config.web.url, exc)
            await service.stop()
            return 1
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        await service.run(stop)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        if live_map is not None:
            await live_map.stop()
        await service.stop()
    return 0
