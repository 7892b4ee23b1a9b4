"""The planner log: one JSON object per line, next to the run's .tlog (``records.py``).

Records, each with ``"type"``:

- ``header`` (first line): the configuration (the signing key left out), the planner seed, the
  tlog clock's anchor (``TlogClock``), the run's first tlog file, the package version;
- ``segment``: the tlog went on in a new file, whose first packet is the run's packet number
  ``first_packet`` (packets are numbered from 0 over the whole run, in tlog order);
- ``cycle``: one completed planning cycle (``CycleLog``);
- ``end``: the run stopped cleanly (packets recorded, write failures).

A cycle record holds what the cycle planned on and decided, and what a replay cannot rebuild
from the telemetry alone: the snapshot instant (``snapshot_mono``, the daemon's monotonic clock;
``snapshot_us``, the same instant in the tlog's base) and how many packets the tlog held then
(``packets``); the done set the snapshot was taken with; the planner process that planned it
(``planner_pid``: a new one starts with a fresh random stream and no warm start) and its error
count (a failed step inside the same process moves its random stream, unlogged); the snapshot
itself (for comparison, and for the silent UAVs' predicted positions, which come from the
missions the daemon held); the plan, its margins, the uploads that finished within the cycle,
and the cycle's metrics. Floats are written as Python's repr: they read back bit for bit.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from typing import Any

from planner_service import typed_json
from planner_service.config import Config
from planner_service.mavlink.tlog import TlogClock
from planner_service.mavlink.tracks import SnapshotReport
from planner_service.planning.cost import PlanBreakdown
from planner_service.planning.rhc import CyclePlan
from planner_service.planning.snapshot import Snapshot
from planner_service.service import CycleMetrics, CycleRecord
from planner_service.uploader import UploadOutcome

LOG_VERSION = 1
LOG_SUFFIX = ".planner.jsonl"


@dataclass(frozen=True)
class LogHeader:
    version: int
    package_version: str
    started_unix: float
    clock: TlogClock
    config: Config  # signing None: the key never goes to disk here
    signing: bool  # the run signed its packets (a replay does not check them)
    seed: int  # the planner's random stream (config.planner.seed)
    tlog: str  # the run's first tlog file (name, in the same directory)


@dataclass(frozen=True)
class SegmentLog:
    file: str
    first_packet: int


@dataclass(frozen=True)
class PlanLog:
    id: str
    waypoints: tuple[tuple[float, float], ...]  # km, P_1..P_m, T: what was uploaded (if it was)
    holding: bool


@dataclass(frozen=True)
class CycleLog:
    cycle: int
    t_s: float  # vehicle seconds since the first cycle (the snapshot's)
    snapshot_mono: float
    snapshot_us: int
    packets: int
    done: tuple[str, ...]
    strikes_seen: dict[str, float]
    planner_pid: int | None
    planner_errors: int
    lost_packets: int  # packets the recorder failed to write so far in the run
    snapshot: Snapshot
    report: SnapshotReport
    plan: tuple[PlanLog, ...]
    margins: PlanBreakdown | None
    metrics: CycleMetrics
    uploads: tuple[UploadOutcome, ...]


@dataclass(frozen=True)
class EndLog:
    packets: int
    lost_packets: int
    write_failures: int


def header(config: Config, clock: TlogClock, started_unix: float, tlog: str) -> LogHeader:
    from importlib.metadata import PackageNotFoundError, version

    try:
        package = version("swarm-planner")
    except PackageNotFoundError:
        package = "unknown"
    return LogHeader(LOG_VERSION, package, started_unix, clock,
                     replace(config, signing=None), config.signing is not None,
                     config.planner.seed, tlog)  # fmt: skip


def cycle_log(
    record: CycleRecord,
    mark: tuple[float, int],
    clock: TlogClock,
    planner_pid: int | None,
    planner_errors: int,
    strikes_seen: dict[str, float],
    lost_packets: int,
) -> CycleLog:
    mono, packets = mark
    return CycleLog(
        cycle=record.metrics.cycle,
        t_s=record.snapshot.t_s,
        snapshot_mono=mono,
        snapshot_us=clock.us(mono),
        packets=packets,
        done=record.metrics.done,
        strikes_seen=dict(strikes_seen),
        planner_pid=planner_pid,
        planner_errors=planner_errors,
        lost_packets=lost_packets,
        snapshot=record.snapshot,
        report=record.report,
        plan=plan_logs(record.plan),
        margins=record.plan.breakdown,
        metrics=record.metrics,
        uploads=record.outcomes,
    )


def plan_logs(plan: CyclePlan) -> tuple[PlanLog, ...]:
    return tuple(PlanLog(p.id, p.waypoints, p.holding) for p in plan.plans)


def line(kind: str, record: Any) -> bytes:
    """One log line: ``{"type": kind, ...fields}``."""
    return (json.dumps({"type": kind, **typed_json.to_json(record)}) + "\n").encode()


RECORD_TYPES: dict[str, type] = {
    "header": LogHeader,
    "segment": SegmentLog,
    "cycle": CycleLog,
    "end": EndLog,
}


def parse_line(text: str, where: str) -> tuple[str, Any]:
    """(type, record) of one log line; typed_json.DecodeError or ValueError says what is wrong."""
    data = json.loads(text)
    if not isinstance(data, dict) or data.get("type") not in RECORD_TYPES:
        raise ValueError(f"{where}: not a planner log record")
    kind = data.pop("type")
    return kind, typed_json.from_json(RECORD_TYPES[kind], data, where)
