"""``planner-service replay``: a flight record planned again offline, compared with what flew.

For every cycle of the planner log, in order:
1. the tlog's packets up to the cycle's snapshot (the first ``packets`` of the run) go through a
   fresh ``TrackStore`` built from the recorded configuration, each filed at the monotonic
   instant its stamp stands for (``TlogClock.mono``, bit for bit the daemon's);
2. the snapshot is taken at the logged instant (``snapshot_mono``) with the logged done set;
   a silent UAV's position and predicted path are the logged ones (the daemon flies it on along
   the mission it held, which is no telemetry);
3. it is planned by one ``RhcPlanner`` built from the recorded configuration and seed, kept
   from cycle to cycle as the daemon's planning process kept its own (warm start, random
   stream), and built afresh where the log shows a new planning process;
4. the plan is compared with the plan the daemon logged and with the mission uploaded from it
   (the MISSION_ITEM_INT in the tlog, ``recorded_missions``), waypoint by waypoint, in metres
   after the same degE7 rounding the upload had.

What is rebuilt from telemetry: every track (positions, headings, velocities, turn rates, ages,
fresh/coasting/lost states, flight modes and so the operator's holds and loiter circles), hence
the snapshot, and the uploaded missions. What is read from the log: the configuration and seed,
the snapshot instants and packet counts, the done set, silent UAVs' predictions, the planner
process changes; the logged snapshot and plan only serve as the comparison's reference.

A plan depends on every plan before it (warm start, random stream), so cycles before ``--from``
are planned too, only not compared.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from planner_service import typed_json
from planner_service.config import Config
from planner_service.mavlink.mission_client import MissionItemInt
from planner_service.mavlink.mission_items import mission_items, waypoints_km
from planner_service.mavlink.tlog import TlogEntry
from planner_service.mavlink.tracks import TrackStore
from planner_service.plan_worker import PlannerSpec
from planner_service.planner_log import CycleLog
from planner_service.planning.rhc import CyclePlan, RhcPlanner
from planner_service.planning.snapshot import Snapshot
from planner_service.recorded_missions import RecordedUpload, UploadTracker
from planner_service.recorded_run import RecordedRun, RunError, load_run
from planner_service.runtime import tune_for_planning
from swarm_common.mavlink import Decoder, mission_result_name
from swarm_common.scenario import PlannerParams

MATCH_SEARCH_CYCLES = 200
"""An upload is matched to the latest logged plan it equals within this many cycles before it."""


class ReplayError(Exception):
    """A file that cannot be replayed (missing, not a record, damaged): says which and why."""


@dataclass(frozen=True)
class ReplayOptions:
    from_s: float | None = None
    to_s: float | None = None
    tolerance_m: float = 1.0
    overrides: tuple[str, ...] = ()  # KEY=VALUE of planner parameters (or seed)
    progress: bool = False
    progress_every_s: float = 2.0


@dataclass(frozen=True)
class SnapshotDiff:
    same: bool  # bit for bit
    max_position_m: float
    detail: str  # the first difference; "" when the same


@dataclass(frozen=True)
class UavDiff:
    uav: str
    plan_m: float | None  # replayed vs logged plan; inf: one of them has none or fewer points
    upload_m: float | None  # replayed vs the mission uploaded from this cycle; None: none was
    upload_result: str | None
    same: bool


@dataclass(frozen=True)
class CycleDiff:
    cycle: int
    t_s: float
    snapshot: SnapshotDiff
    planner_reset: bool  # a new planning process served this cycle: planner built afresh
    replan_ms: float
    uavs: tuple[UavDiff, ...]
    cause: str | None  # why it differs (None: it does not)

    @property
    def same(self) -> bool:
        return all(u.same for u in self.uavs)


@dataclass(frozen=True)
class ReplayResult:
    tlog: str
    planner_log: str
    cycles_logged: int
    cycles_replayed: int
    cycles_compared: int
    uploads_recorded: int  # complete: every item went out
    uploads_incomplete: int  # abandoned or superseded before every item went out: not compared
    uploads_compared: int
    unmatched_uploads: tuple[str, ...]  # uploads no logged plan accounts for
    tolerance_m: float
    max_upload_m: float
    max_plan_m: float
    first_differing_cycle: int | None
    first_cause: str | None
    overrides: tuple[str, ...]
    notes: tuple[str, ...]
    elapsed_s: float
    replan_ms_median: float
    cycles: tuple[CycleDiff, ...]  # the compared cycles

    @property
    def matched(self) -> bool:
        return self.first_differing_cycle is None and not self.unmatched_uploads

    def to_json(self) -> Any:
        return {"matched": self.matched, **typed_json.to_json(self)}

    def text(self) -> str:
        lines = [
            f"replay {self.tlog}: {self.cycles_replayed} cycles re-planned "
            f"({self.cycles_compared} compared) in {self.elapsed_s:.1f} s, "
            f"median {self.replan_ms_median:.0f} ms a plan",
            f"uploads: {self.uploads_compared} of {self.uploads_recorded} recorded compared "
            f"({self.uploads_incomplete} left incomplete, not compared); "
            f"largest waypoint difference {_m(self.max_upload_m)} (uploads), "
            f"{_m(self.max_plan_m)} (logged plans); tolerance {self.tolerance_m:g} m",
        ]
        lines += [f"note: {n}" for n in self.notes]
        if self.matched:
            lines.append("MATCH: the replayed plans are the missions the run uploaded")
            return "\n".join(lines)
        lines.append(f"DIFFERENT: first at cycle {self.first_differing_cycle}: {self.first_cause}")
        lines += [f"  unmatched upload: {u}" for u in self.unmatched_uploads]
        shown = [c for c in self.cycles if not c.same]
        for c in shown[:20]:
            worst = ", ".join(
                f"{u.uav} {_m(u.upload_m if u.upload_m is not None else u.plan_m)}"
                for u in c.uavs
                if not u.same
            )
            lines.append(f"  cycle {c.cycle} t={c.t_s:.1f}s: {worst}")
        if len(shown) > 20:
            lines.append(f"  ... {len(shown) - 20} more differing cycles (--json has them all)")
        return "\n".join(lines)


def _m(value: float | None) -> str:
    if value is None:
        return "-"
    return "missing" if math.isinf(value) else f"{value:.3f} m"


# --- the replay ------------------------------------------------------------------------------


def replay_file(tlog: Path, options: ReplayOptions = ReplayOptions()) -> ReplayResult:
    try:
        run = load_run(tlog)
        return replay_run(run, options, tlog)
    except RunError as exc:
        raise ReplayError(str(exc)) from None


def replay_run(run: RecordedRun, options: ReplayOptions, tlog: Path) -> ReplayResult:
    started = time.monotonic()
    config = apply_overrides(run.header.config, options.overrides)
    tune_for_planning()  # as the planning process did: the same BLAS threading
    feed = _Feed(run, config)
    spec = PlannerSpec.of(config.planner)
    planner: RhcPlanner | None = None
    last_pid: int | None = None
    todo = [c for c in run.cycles if options.to_s is None or c.t_s <= options.to_s]
    progress = _Progress(len(todo), options) if options.progress else None
    replayed: list[tuple[CycleLog, CyclePlan, SnapshotDiff, bool, float]] = []
    for c in todo:
        feed.until(c.packets)
        snap, _ = feed.store.snapshot(c.snapshot_mono, c.t_s, set(c.done))
        snap = with_logged_predictions(snap, c.snapshot)
        reset = planner is None or c.planner_pid != last_pid
        if reset or planner is None:
            planner = spec.build()
        last_pid = c.planner_pid
        t = time.perf_counter()
        # A cycle cut short by the deadline is reproduced by running each search as far.
        plan = planner.step(snap, caps=c.metrics.searches if c.metrics.cut_short else None)
        ms = (time.perf_counter() - t) * 1000.0
        replayed.append((c, plan, snapshot_difference(snap, c.snapshot), reset, ms))
        if progress is not None:
            progress.step(c)
    feed.until(None)  # the rest of the run: the answers to the last uploads
    uploads = feed.uploads.uploads()
    matched, unmatched = _match_uploads(uploads, replayed, config)
    return _result(run, tlog, options, config, replayed, uploads, matched, unmatched,
                   time.monotonic() - started)  # fmt: skip


class _Feed:
    """The run's packets in order, into the track store and the upload tracker."""

    def __init__(self, run: RecordedRun, config: Config) -> None:
        self.store = TrackStore(config)
        self.uploads = UploadTracker({u.sysid for u in config.own}, config.identity.sysid)
        self._clock = run.header.clock
        self._ours = (config.identity.sysid, config.identity.compid)
        self._decoder = Decoder()  # no signing check: the daemon checked, and recorded only
        self._packets: Iterator[tuple[int, TlogEntry]] = run.packets()  # what it accepted
        self._next = next(self._packets, None)

    def until(self, packets: int | None) -> None:
        """Every packet numbered below ``packets`` (None: all)."""
        while self._next is not None and (packets is None or self._next[0] < packets):
            index, e = self._next
            mono = self._clock.mono(e.t_us)
            for msg in self._decoder.decode(e.packet):
                ours = (int(msg.get_srcSystem()), int(msg.get_srcComponent())) == self._ours
                if not ours:
                    self.store.on_message(msg, mono)
                self.uploads.feed(index, e.t_us, msg, ours)
            self._next = next(self._packets, None)


class _Progress:
    def __init__(self, total: int, options: ReplayOptions) -> None:
        self.total, self.done = total, 0
        self.every = options.progress_every_s
        self.started = self.last = time.monotonic()

    def step(self, c: CycleLog) -> None:
        self.done += 1
        now = time.monotonic()
        if now - self.last >= self.every or self.done == self.total:
            self.last = now
            left = (now - self.started) / self.done * (self.total - self.done)
            print(f"replay: cycle {c.cycle} (t={c.t_s:.0f} s), {self.done}/{self.total} "
                  f"({100 * self.done // max(self.total, 1)} %), ~{left:.0f} s left",
                  file=sys.stderr, flush=True)  # fmt: skip


def with_logged_predictions(rebuilt: Snapshot, logged: Snapshot) -> Snapshot:
    """Silent UAVs at the position, and with the path, the daemon predicted for them."""
    by_id = {u.id: u for u in logged.own}
    own = []
    for u in rebuilt.own:
        lu = by_id.get(u.id)
        if not u.heard and lu is not None and lu.predicted_path is not None:
            u = replace(u, x_km=lu.x_km, y_km=lu.y_km, predicted_path=lu.predicted_path)
        own.append(u)
    return replace(rebuilt, own=tuple(own))


def snapshot_difference(rebuilt: Snapshot, logged: Snapshot) -> SnapshotDiff:
    if rebuilt == logged:
        return SnapshotDiff(True, 0.0, "")
    worst, first = 0.0, ""
    pairs: list[tuple[Any, Any]] = []
    for mine, theirs in ((rebuilt.own, logged.own), (rebuilt.enemies, logged.enemies)):
        ids = {a.id for a in mine} | {b.id for b in theirs}
        a_by, b_by = {a.id: a for a in mine}, {b.id: b for b in theirs}
        for i in sorted(ids):
            if i not in a_by or i not in b_by:
                first = first or f"{i} {'missing' if i not in a_by else 'extra'} in the rebuilt one"
                continue
            pairs.append((a_by[i], b_by[i]))
    for a, b in pairs:
        d = math.hypot(a.x_km - b.x_km, a.y_km - b.y_km) * 1000.0
        worst = max(worst, d)
        if not first:
            for f in fields(a):
                va, vb = getattr(a, f.name), getattr(b, f.name)
                if va != vb:
                    first = f"{a.id}.{f.name}: {_short(va)} rebuilt, {_short(vb)} logged"
                    break
    if not first and rebuilt.t_s != logged.t_s:
        first = f"t_s {rebuilt.t_s} rebuilt, {logged.t_s} logged"
    return SnapshotDiff(False, worst, first)


def _short(v: Any) -> str:
    return f"{v:.9g}" if isinstance(v, float) else str(v)[:60]


def apply_overrides(config: Config, overrides: Sequence[str]) -> Config:
    """``KEY=VALUE`` for a field of ``planner.params`` (typed as the field is), or ``seed``."""
    params, seed = config.planner.params, config.planner.seed
    kinds = {f.name: type(getattr(params, f.name)) for f in fields(PlannerParams)}
    for text in overrides:
        key, sep, value = text.partition("=")
        if not sep or (key not in kinds and key != "seed"):
            known = ", ".join(["seed", *sorted(kinds)])
            raise ReplayError(f"--set {text!r}: expected KEY=VALUE with KEY one of {known}")
        try:
            if key == "seed":
                seed = int(value)
                continue
            kind = kinds[key]
            parsed: Any = (value.lower() in ("1", "true", "yes")) if kind is bool else kind(value)
        except ValueError:
            kind_name = kinds.get(key, int).__name__
            raise ReplayError(f"--set {text!r}: {value!r} is not a {kind_name}") from None
        params = replace(params, **{key: parsed})
    return replace(config, planner=replace(config.planner, params=params, seed=seed))


# --- comparison --------------------------------------------------------------------------------


def _items_of(waypoints: Sequence[tuple[float, float]], config: Config) -> tuple[Any, ...]:
    items = mission_items(waypoints, config.origin, config.planner.altitude_m, config.home_at_seq0)
    return tuple((it.seq, it.frame, it.x, it.y) for it in items)


def _key(items: Sequence[MissionItemInt]) -> tuple[Any, ...]:
    return tuple((it.seq, it.frame, it.x, it.y) for it in items)


def _match_uploads(
    uploads: list[RecordedUpload],
    replayed: list[tuple[CycleLog, CyclePlan, SnapshotDiff, bool, float]],
    config: Config,
) -> tuple[dict[tuple[int, str], RecordedUpload], list[str]]:
    """Each complete upload -> (cycle, UAV) of the latest logged plan, before its first packet,
    that it equals item for item; uploads of cycles not replayed (past --to) are left out."""
    uav_of = {u.sysid: u.id for u in config.own}
    last_packets = replayed[-1][0].packets if replayed else 0
    matched: dict[tuple[int, str], RecordedUpload] = {}
    unmatched: list[str] = []
    keys: dict[tuple[int, str], tuple[Any, ...]] = {}
    for c, *_ in replayed:
        for p in c.plan:
            keys[(c.cycle, p.id)] = _items_of(p.waypoints, config)
    for up in uploads:
        if not up.complete:
            continue  # abandoned before every item went out: nothing was flown from it
        uav = uav_of[up.sysid]
        before = [c for c, *_ in replayed if c.packets <= up.first_packet]
        hit = next(
            (c for c in reversed(before[-MATCH_SEARCH_CYCLES:])
             if keys.get((c.cycle, uav)) == _key(up.items)),
            None,
        )  # fmt: skip
        if hit is not None:
            matched[(hit.cycle, uav)] = up
        elif up.first_packet < last_packets or not replayed:
            unmatched.append(f"{uav} at t_us={up.t_us} ({up.count} items): no logged plan is it")
    return matched, unmatched


def _distance_m(
    a: Sequence[tuple[float, float]] | None, b: Sequence[tuple[float, float]] | None
) -> float | None:
    if a is None and b is None:
        return None
    if a is None or b is None or len(a) != len(b):
        return math.inf
    return max(
        (math.hypot(p[0] - q[0], p[1] - q[1]) * 1000.0 for p, q in zip(a, b, strict=True)),
        default=0.0,
    )


def _result(
    run: RecordedRun,
    tlog: Path,
    options: ReplayOptions,
    config: Config,
    replayed: list[tuple[CycleLog, CyclePlan, SnapshotDiff, bool, float]],
    uploads: list[RecordedUpload],
    matched: dict[tuple[int, str], RecordedUpload],
    unmatched: list[str],
    elapsed_s: float,
) -> ReplayResult:
    tol = options.tolerance_m
    diffs: list[CycleDiff] = []
    first: CycleDiff | None = None
    prev: CycleLog | None = None
    compared_uploads, max_up, max_plan = 0, 0.0, 0.0
    for c, plan, sdiff, reset, ms in replayed:
        mine = {p.id: p.waypoints for p in plan.plans}
        logged = {p.id: p.waypoints for p in c.plan}
        uavs = []
        for uid in sorted(set(mine) | set(logged)):
            plan_m = _distance_m(mine.get(uid), logged.get(uid))
            up = matched.get((c.cycle, uid))
            upload_m = None
            if up is not None:
                flown = waypoints_km(up.items, config.origin)
                redone = mine.get(uid)
                again = None if redone is None else waypoints_km(
                    mission_items(redone, config.origin, config.planner.altitude_m,
                                  config.home_at_seq0), config.origin)  # fmt: skip
                upload_m = _distance_m(again, flown)
            same = (plan_m is None or plan_m <= tol) and (upload_m is None or upload_m <= tol)
            result = None if up is None or up.result is None else mission_result_name(up.result)
            uavs.append(UavDiff(uid, plan_m, upload_m, result, same))
        in_window = options.from_s is None or c.t_s >= options.from_s
        cause = None
        if not all(u.same for u in uavs) or not sdiff.same:
            cause = _cause(c, prev, sdiff, reset, first, options.overrides)
        d = CycleDiff(c.cycle, c.t_s, sdiff, reset, round(ms, 2), tuple(uavs), cause)
        prev = c
        if not in_window:
            continue
        diffs.append(d)
        for u in uavs:
            if u.upload_m is not None:
                compared_uploads += 1
                max_up = max(max_up, u.upload_m)
            if u.plan_m is not None:
                max_plan = max(max_plan, u.plan_m)
        if first is None and not d.same:
            first = d
    notes = _notes(run, config, options)
    times = [ms for *_, ms in replayed]
    return ReplayResult(
        tlog=str(tlog),
        planner_log=str(run.log_path),
        cycles_logged=len(run.cycles),
        cycles_replayed=len(replayed),
        cycles_compared=len(diffs),
        uploads_recorded=sum(u.complete for u in uploads),
        uploads_incomplete=sum(not u.complete for u in uploads),
        uploads_compared=compared_uploads,
        unmatched_uploads=tuple(unmatched),
        tolerance_m=tol,
        max_upload_m=max_up,
        max_plan_m=max_plan,
        first_differing_cycle=None if first is None else first.cycle,
        first_cause=None if first is None else first.cause,
        overrides=options.overrides,
        notes=notes,
        elapsed_s=round(elapsed_s, 3),
        replan_ms_median=round(statistics.median(times), 2) if times else 0.0,
        cycles=tuple(diffs),
    )


def _cause(
    c: CycleLog,
    prev: CycleLog | None,
    sdiff: SnapshotDiff,
    reset: bool,
    first: CycleDiff | None,
    overrides: tuple[str, ...],
) -> str:
    """Why this cycle's plan differs, as far as the records tell."""
    reasons = []
    if overrides:
        reasons.append(f"planner settings changed for the replay ({', '.join(overrides)})")
    if not sdiff.same:
        reasons.append(f"snapshot differs ({sdiff.detail}; positions by up to "
                       f"{sdiff.max_position_m:.3f} m)")  # fmt: skip
    lost_before = 0 if prev is None else prev.lost_packets
    if c.lost_packets > lost_before:
        reasons.append(f"tlog incomplete: {c.lost_packets - lost_before} packets not written")
    if (prev is not None and not reset and c.planner_pid == prev.planner_pid
            and c.planner_errors > prev.planner_errors):  # fmt: skip
        reasons.append("a plan failed inside the planning process before this cycle "
                       "(its random stream moved, unlogged)")  # fmt: skip
    if first is not None:
        reasons.append(f"follows from cycle {first.cycle} (each plan starts from the previous "
                       "one's warm start and random stream)")  # fmt: skip
    if not reasons:
        reasons.append("plan differs on the same snapshot: the planner code, its numerics or "
                       "the platform changed")  # fmt: skip
    return "; ".join(reasons)


def _notes(run: RecordedRun, config: Config, options: ReplayOptions) -> tuple[str, ...]:
    from importlib.metadata import PackageNotFoundError, version

    notes = []
    try:
        here = version("swarm-planner")
    except PackageNotFoundError:
        here = "unknown"
    if run.header.package_version != here:
        notes.append(f"recorded by swarm-planner {run.header.package_version}, replayed by {here}")
    if run.end is None:
        notes.append("the run did not stop cleanly (no end record): its last cycles may be cut")
    elif run.end.lost_packets:
        notes.append(f"{run.end.lost_packets} packets were not written to the tlog")
    if run.header.signing:
        notes.append("the run was signed; replay reads the packets without checking signatures")
    if options.from_s is not None:
        notes.append(f"cycles before t={options.from_s:g} s were planned but not compared")
    return tuple(notes)
