"""Fly a scenario corpus offline on dask.distributed: ``python -m bench.corpus DIR``.

Every ``*.yaml`` in DIR (``bench.scenarios`` writes them) is flown by ``run_engagement`` for
seeds 1..K, one task per (file, seed), on a ``LocalCluster`` of this machine or on an existing
scheduler given by ``--scheduler tcp://127.0.0.1:PORT``. The task takes and returns plain data
(a path string and a seed in, a JSON-able dict out), so a run's record is the same whichever
worker flies it: only ``wall_s`` and ``plan_time_ms`` depend on the machine (``VOLATILE_KEYS``).

Besides the referee's verdict each record says what the planner knew: for every threat or
separation episode on the flown tracks, whether the plan in force when it began already broke
that tier, and whether the same cycle posed again with ten times the optimiser's budget
(``simulate.recheck``) finds a feasible plan, i.e. whether the planner missed one that exists.
The corpus passes (exit 0) when no UAV was lost, no separation or no-fly episode (a UAV in a
no-fly zone, ``bench.scenarios --no-fly``) happened and every
threat episode was known to the planner and unresolvable by the 10x check.

Schedulers are reached on loopback only: the protocol has no authentication here, and a
worker runs whatever a client submits, so nothing of it may listen beyond this machine.
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import json
import logging
import math
import os
import statistics
import sys
import time
import uuid
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from distributed import Client, Future, LocalCluster, as_completed

from bench.engagements import strike_lower_bound
from planner_service.planning.cost import PlanBreakdown
from planner_service.runtime import tune_for_planning
from planner_service.simulate import CycleRecord, EngagementResult, recheck, run_engagement
from swarm_common.scenario import Scenario, load_scenario
from swarm_common.yamlfields import ConfigError

CHECKED_KINDS = ("threat", "separation")
"""Episode kinds whose cycle is rechecked (the planner's own constraint tiers)."""
RECHECK_FACTOR = 10
VOLATILE_KEYS = ("wall_s", "plan_time_ms")
"""Keys of a run record that depend on the machine and load, not on the planner's decisions."""
EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2
CONNECT_TIMEOUT_S = 10.0
LOOPBACK_ANY_PORT = "127.0.0.1:0"


class UsageError(Exception):
    """A command line that cannot be run at all (exit 2): bad DIR, non-loopback scheduler."""


@dataclass(frozen=True)
class Job:
    """One task: a scenario file (absolute, so any worker on this machine finds it) and a seed."""

    path: str
    seed: int

    @property
    def file(self) -> str:
        return Path(self.path).name


@dataclass(frozen=True)
class BadFile:
    """A scenario file that did not load: reported, and the rest of the corpus still runs."""

    file: str
    error: str


@dataclass(frozen=True)
class Corpus:
    jobs: tuple[Job, ...]
    bad_files: tuple[BadFile, ...]


@dataclass
class RunRecord:
    """One flown (file, seed), as plain JSON-able data; ``outcome == "error"`` carries ``error``."""

    file: str
    seed: int
    scenario: str | None = None
    n_own: int | None = None
    n_enemies: int | None = None
    outcome: str = "error"
    error: str | None = None
    engagement_time_s: float | None = None
    lower_bound_s: float | None = None
    ratio: float | None = None  # engagement time over the lower bound, successes only
    lost: list[str] = field(default_factory=list)
    violations: dict[str, int] = field(default_factory=dict)
    episode_counts: dict[str, int] = field(default_factory=dict)
    episodes: list[dict[str, Any]] = field(default_factory=list)
    min_threat_distance_km: float | None = None
    min_separation_km: float | None = None
    tracking_error_m: dict[str, float] = field(default_factory=dict)
    plan_time_ms: dict[str, float] = field(default_factory=dict)
    infeasible: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float | None = None
    # With no-fly zones: the flown tracks' least clearance from each (negative: entered).
    min_zone_km: float | None = None
    zone_clearance_km: dict[str, float] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunRecord:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})

    def checked_episodes(self, kind: str | None = None) -> list[dict[str, Any]]:
        kinds = CHECKED_KINDS if kind is None else (kind,)
        return [e for e in self.episodes if e["kind"] in kinds]


# --- the task (runs on a worker) -----------------------------------------------------------


def fly_one(path: str, seed: int) -> dict[str, Any]:
    """Fly one (scenario file, seed) and return its record as a plain dict.

    Module-level and plain-data in and out, so that any worker process can run it and its
    result does not depend on which one did. Any exception becomes an ``"error"`` record: one
    broken run must not take the corpus down with it.
    """
    started = time.perf_counter()
    try:
        record = _fly(path, seed)
    except Exception as exc:
        record = RunRecord(file=Path(path).name, seed=seed, error=f"{type(exc).__name__}: {exc}")
    record.wall_s = round(time.perf_counter() - started, 2)
    return plain(asdict(record))


def _fly(path: str, seed: int) -> RunRecord:
    tune_for_planning()  # process-wide; cached, so cheap for every task after the first
    scenario = load_scenario(path)
    with quiet_planner():  # its infeasible warnings are in the record instead
        result = run_engagement(scenario, seed=seed, keep_snapshots=True)
        episodes = checked_episodes(scenario, result)
    summary = result.summary()
    infeasible = infeasible_cycles(result)
    del result  # the snapshots and warm starts of every cycle: not needed past here
    bound = strike_lower_bound(scenario, seed)
    time_s = float(summary["engagement_time_s"])  # type: ignore[arg-type]
    success = summary["outcome"] == "success"
    return RunRecord(
        file=Path(path).name,
        seed=seed,
        scenario=scenario.name,
        n_own=len(scenario.own),
        n_enemies=len(scenario.enemies),
        outcome=str(summary["outcome"]),
        engagement_time_s=time_s,
        lower_bound_s=bound,
        ratio=round(time_s / bound, 4) if success and bound else None,
        lost=list(summary["lost"]),  # type: ignore[call-overload]
        violations=dict(summary["violations"]),  # type: ignore[call-overload]
        episode_counts=dict(Counter(str(e["kind"]) for e in episodes)),
        episodes=episodes,
        min_threat_distance_km=summary["min_threat_distance_km"],  # type: ignore[arg-type]
        min_separation_km=summary["min_separation_km"],  # type: ignore[arg-type]
        tracking_error_m=dict(summary["tracking_error_m"]),  # type: ignore[call-overload]
        plan_time_ms=dict(summary["plan_time_ms"]),  # type: ignore[call-overload]
        infeasible=infeasible,
        min_zone_km=summary.get("min_zone_km"),  # type: ignore[arg-type]
        zone_clearance_km=dict(summary.get("zone_clearance_km", {})),  # type: ignore[call-overload]
    )


@contextlib.contextmanager
def quiet_planner() -> Iterator[None]:
    """Silence the planner's warnings for a while (restored after, in case this is the
    caller's own process): hundreds of runs each logging every infeasible cycle would bury the
    progress lines, and the record keeps them."""
    logger = logging.getLogger("planner_service")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def checked_episodes(scenario: Scenario, result: EngagementResult) -> list[dict[str, Any]]:
    """Every referee episode; threat and separation ones with the 10x recheck of the cycle in
    force when they began (``recheck_feasible``: a feasible plan existed that was missed)."""
    rechecked: dict[float, PlanBreakdown | None] = {}  # episodes of one cycle share its recheck
    out = []
    for episode in result.episodes():
        cycle = result.cycle_at(float(episode["t_start"]))  # type: ignore[arg-type]
        if episode["kind"] in CHECKED_KINDS and cycle is not None:
            if cycle.t_s not in rechecked:
                rechecked[cycle.t_s] = recheck(scenario, cycle, RECHECK_FACTOR)
            episode.update(recheck_fields(cycle, rechecked[cycle.t_s]))
        out.append(episode)
    return out


def recheck_fields(cycle: CycleRecord, breakdown: PlanBreakdown | None) -> dict[str, Any]:
    """The recheck's verdict, and both plans' violations per tier (most severe first), since a
    recheck that is still infeasible may yet have found a lexicographically better plan."""
    return {
        "recheck_feasible": breakdown is not None and breakdown.feasible,
        "recheck_worst": worst_of(breakdown),
        "plan_tiers": [round(x, 4) for x in cycle.tiers],
        "recheck_tiers": None if breakdown is None else [round(x, 4) for x in breakdown.tiers],
    }


def infeasible_cycles(result: EngagementResult) -> list[dict[str, Any]]:
    """Each cycle whose chosen plan broke a constraint, with the most severe one broken."""
    out = []
    for cycle in result.cycles:
        if cycle.violation:
            worst = worst_of(cycle.breakdown)
            out.append({
                "t_s": cycle.t_s,
                "constraint": None if worst is None else worst[0],
                "amount": None if worst is None else worst[1],
            })  # fmt: skip
    return out


def worst_of(breakdown: PlanBreakdown | None) -> list[Any] | None:
    worst = None if breakdown is None else breakdown.worst
    return None if worst is None else [worst[0], round(float(worst[1]), 4)]


def plain(value: Any) -> Any:
    """JSON-able builtins only: numpy scalars become Python numbers, tuples lists, and a
    non-finite float None (strict JSON has no infinity; an engagement with one own UAV has no
    separation distance)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str | bytes):
        value = value.item()  # numpy scalar
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# --- the client: corpus, cluster, results --------------------------------------------------


def discover(directory: Path, seeds: int) -> Corpus:
    """The jobs of a directory: every ``*.yaml`` (sorted) that loads, times seeds 1..K.

    Loading here, before anything is submitted, names a broken file at once and keeps it out
    of the cluster; the worker loads the file again itself (it is given a path, not a pickle).
    """
    if not directory.is_dir():
        raise UsageError(f"{directory}: no such directory")
    paths = sorted(directory.glob("*.yaml"))
    if not paths:
        raise UsageError(f"{directory}: no *.yaml scenario files in it")
    jobs: list[Job] = []
    bad: list[BadFile] = []
    for path in paths:
        try:
            load_scenario(path)
        except (ConfigError, OSError) as exc:
            bad.append(BadFile(path.name, str(exc)))
            continue
        jobs.extend(Job(str(path.resolve()), seed) for seed in range(1, seeds + 1))
    return Corpus(tuple(jobs), tuple(bad))


def loopback_address(address: str) -> str:
    """``address`` if its host is loopback (127.0.0.0/8, ::1, localhost), else UsageError.

    A name other than ``localhost`` is refused rather than resolved: what it resolves to can
    change between this check and the connection.
    """
    url = urlsplit(address if "://" in address else f"tcp://{address}")
    if url.scheme not in ("tcp", "tls"):
        raise UsageError(f"--scheduler {address}: only tcp:// or tls:// addresses")
    try:
        host, port = url.hostname, url.port
    except ValueError as exc:
        raise UsageError(f"--scheduler {address}: {exc}") from None
    if not host:
        raise UsageError(f"--scheduler {address}: no host")
    if host != "localhost" and not _is_loopback_ip(host):
        raise UsageError(
            f"--scheduler {address}: {host} is not a loopback address; only 127.0.0.0/8, ::1 "
            "and localhost are allowed (the scheduler runs whatever a client submits)"
        )
    shown = f"[{host}]" if ":" in host else host
    return f"{url.scheme}://{shown}" + ("" if port is None else f":{port}")


def _is_loopback_ip(host: str) -> bool:
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        return False
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        return ip.ipv4_mapped.is_loopback
    return ip.is_loopback


@contextlib.contextmanager
def connect(scheduler: str | None, workers: int | None) -> Iterator[Client]:
    """A client of a fresh LocalCluster (loopback, one thread per worker process, no
    dashboard), or of the loopback scheduler given; closed (and the cluster stopped) after.

    The workers' HTTP servers bind to their own listening host (127.0.0.1) on a free port.
    """
    if scheduler is not None:
        with Client(loopback_address(scheduler), timeout=CONNECT_TIMEOUT_S) as client:
            yield client
        return
    with (
        LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,  # the optimiser is single-threaded (one BLAS thread)
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,  # no dashboard; yet the scheduler's HTTP routes (health,
            # metrics) always listen, by default on port 8787: keep them on a free loopback port
            scheduler_kwargs={"dashboard_address": LOOPBACK_ANY_PORT},
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


Progress = Callable[[int, int, RunRecord], None]


def fly_corpus(
    client: Client, jobs: Sequence[Job], progress: Progress | None = None
) -> list[RunRecord]:
    """Submit every job, collect them as they finish, return them sorted by (file, seed)."""
    token = uuid.uuid4().hex[:8]  # fresh keys: never a cached result of an earlier corpus
    futures = {
        client.submit(fly_one, job.path, job.seed, key=f"fly-{job.file}-{job.seed}-{token}"): job
        for job in jobs
    }
    records = []
    for done, future in enumerate(as_completed(futures), start=1):
        record = _collect(future, futures[future])
        records.append(record)
        if progress is not None:
            progress(done, len(futures), record)
    return sorted(records, key=lambda r: (r.file, r.seed))


def _collect(future: Future, job: Job) -> RunRecord:
    """The task's record, or an error record when the task never returned (a worker died)."""
    try:
        return RunRecord.from_dict(future.result())
    except Exception as exc:
        return RunRecord(file=job.file, seed=job.seed, error=f"{type(exc).__name__}: {exc}")


@dataclass(frozen=True)
class Summary:
    """The corpus in totals; ``failures`` says why it does not pass (empty: exit 0)."""

    runs: int
    success: int
    timeout: int
    errors: int
    files_not_loaded: int
    lost_uavs: int
    runs_lost: int
    runs_separation: int
    separation_episodes: int
    runs_threat: int
    threat_episodes: int
    threat_known: int  # episodes whose plan in force already broke the threat tier
    threat_unresolvable: int  # ... and the 10x recheck found no feasible plan either
    runs_threat_known_unresolvable: int  # runs whose every threat episode is both
    median_ratio: float | None
    median_plan_ms: float | None
    tracking_error_max_m: float | None
    failures: tuple[str, ...]
    runs_no_fly: int = 0  # runs that entered a no-fly zone (or left the inclusions)
    no_fly_episodes: int = 0


def summarise(runs: Sequence[RunRecord], bad_files: Sequence[BadFile]) -> Summary:
    threat = [e for r in runs for e in r.checked_episodes("threat")]
    flown = [r for r in runs if r.outcome != "error"]
    ratios = [r.ratio for r in runs if r.ratio is not None]
    plan_ms = [r.plan_time_ms["median"] for r in flown if r.plan_time_ms]
    tracking = [r.tracking_error_m["max"] for r in flown if r.tracking_error_m]
    s = Summary(
        runs=len(runs),
        success=sum(r.outcome == "success" for r in runs),
        timeout=sum(r.outcome == "timeout" for r in runs),
        errors=sum(r.outcome == "error" for r in runs),
        files_not_loaded=len(bad_files),
        lost_uavs=sum(len(r.lost) for r in runs),
        runs_lost=sum(bool(r.lost) for r in runs),
        runs_separation=sum(bool(r.checked_episodes("separation")) for r in runs),
        separation_episodes=sum(len(r.checked_episodes("separation")) for r in runs),
        runs_threat=sum(bool(r.checked_episodes("threat")) for r in runs),
        threat_episodes=len(threat),
        threat_known=sum(bool(e.get("planner_knew")) for e in threat),
        threat_unresolvable=sum(_known_unresolvable(e) for e in threat),
        runs_threat_known_unresolvable=sum(
            bool(eps) and all(_known_unresolvable(e) for e in eps)
            for eps in (r.checked_episodes("threat") for r in runs)
        ),
        median_ratio=round(statistics.median(ratios), 3) if ratios else None,
        median_plan_ms=round(statistics.median(plan_ms), 1) if plan_ms else None,
        tracking_error_max_m=max(tracking) if tracking else None,
        failures=(),
        runs_no_fly=sum(any(e["kind"] == "no_fly" for e in r.episodes) for r in runs),
        no_fly_episodes=sum(e["kind"] == "no_fly" for r in runs for e in r.episodes),
    )
    return _with_failures(s)


def _known_unresolvable(episode: dict[str, Any]) -> bool:
    return bool(episode.get("planner_knew")) and episode.get("recheck_feasible") is False


def _with_failures(s: Summary) -> Summary:
    unknown = s.threat_episodes - s.threat_known
    resolvable = s.threat_known - s.threat_unresolvable
    reasons = [
        (s.lost_uavs, f"{s.lost_uavs} UAV(s) lost in {s.runs_lost} run(s)"),
        (s.separation_episodes, f"{s.separation_episodes} separation episode(s)"),
        (s.no_fly_episodes, f"{s.no_fly_episodes} no-fly episode(s) in {s.runs_no_fly} run(s)"),
        (unknown, f"{unknown} threat episode(s) the planner did not know of"),
        (resolvable, f"{resolvable} known threat episode(s) the 10x recheck resolved"),
        (s.errors, f"{s.errors} run(s) raised"),
        (s.files_not_loaded, f"{s.files_not_loaded} scenario file(s) did not load"),
    ]
    return replace(s, failures=tuple(text for count, text in reasons if count))


@dataclass(frozen=True)
class CorpusReport:
    runs: list[RunRecord]
    bad_files: tuple[BadFile, ...]
    summary: Summary

    @property
    def exit_code(self) -> int:
        return EXIT_FAIL if self.summary.failures else EXIT_OK

    def to_json(self) -> dict[str, Any]:
        summary = asdict(self.summary)
        summary["bad_files"] = [asdict(b) for b in self.bad_files]
        return plain({"runs": [asdict(r) for r in self.runs], "summary": summary})


def run_corpus(
    directory: Path,
    seeds: int = 1,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
) -> CorpusReport:
    """The Python API of the command: fly DIR on a LocalCluster or on ``scheduler``."""
    if scheduler is not None:
        loopback_address(scheduler)  # refuse before anything else happens
    corpus = discover(directory, seeds)
    for bad in corpus.bad_files:
        print(f"bench.corpus: skipping {bad.file}: {bad.error}", file=sys.stderr)
    runs: list[RunRecord] = []
    if corpus.jobs:
        with connect(scheduler, workers) as client:
            runs = fly_corpus(client, corpus.jobs, progress)
    return CorpusReport(runs, corpus.bad_files, summarise(runs, corpus.bad_files))


# --- output --------------------------------------------------------------------------------


def progress_line(done: int, total: int, r: RunRecord) -> str:
    width = len(str(total))
    head = f"[{done:{width}d}/{total}] {r.scenario or r.file} seed {r.seed}"
    if r.outcome == "error":
        return f"{head}  error  {r.error}"
    ratio = "" if r.ratio is None else f"  (ratio {r.ratio:.2f})"
    return (
        f"{head}  {r.outcome} {r.engagement_time_s:.1f} s{ratio}  sep {_km(r.min_separation_km)}"
        f"  thr {_km(r.min_threat_distance_km)}  episodes {len(r.checked_episodes())}"
        + (f"  lost {','.join(r.lost)}" if r.lost else "")
    )


def _km(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f} km"


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return " ".join(_fmt(v) for v in value)
    return str(value)


def report_text(report: CorpusReport) -> str:
    """The totals, then every run with a threat or separation episode or a loss, then errors."""
    s = report.summary
    totals = [
        ("runs", s.runs),
        ("success", s.success),
        ("timeout", s.timeout),
        ("lost UAVs", f"{s.lost_uavs} (in {s.runs_lost} runs)"),
        ("runs with separation episodes", f"{s.runs_separation} ({s.separation_episodes} ep.)"),
        ("runs with threat episodes", f"{s.runs_threat} ({s.threat_episodes} ep.)"),
        ("  of those known + 10x infeasible",
         f"{s.runs_threat_known_unresolvable} runs ({s.threat_known} ep. known, "
         f"{s.threat_unresolvable} of them 10x infeasible)"),
        ("runs with errors", s.errors),
        ("scenario files that did not load", s.files_not_loaded),
        ("median ratio to lower bound", s.median_ratio),
        ("median plan time ms", s.median_plan_ms),
        ("tracking error max m", s.tracking_error_max_m),
    ]  # fmt: skip
    lines = ["| total | value |", "|---|---|"]
    lines += [f"| {name} | {_fmt(value)} |" for name, value in totals]
    rows = episode_rows(report.runs)
    if rows:
        header = "| file | seed | kind | t_start s | worst | planner_knew | recheck_feasible |"
        lines += ["", header, "|---|---|---|---|---|---|---|"]
        lines += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in rows]
    for r in report.runs:
        if r.outcome == "error":
            lines.append(f"error: {r.file} seed {r.seed}: {r.error}")
    for bad in report.bad_files:
        lines.append(f"did not load: {bad.file}: {bad.error}")
    return "\n".join(lines)


def episode_rows(runs: Sequence[RunRecord]) -> list[tuple[Any, ...]]:
    """(file, seed, kind, t_start, worst, planner_knew, recheck_feasible) per episode or loss."""
    rows: list[tuple[Any, ...]] = []
    for r in runs:
        for e in r.checked_episodes():
            rows.append((r.file, r.seed, e["kind"], e["t_start"], e["worst"],
                         e.get("planner_knew"), e.get("recheck_feasible")))  # fmt: skip
        if r.lost:
            rows.append((r.file, r.seed, "lost", r.engagement_time_s, r.lost, None, None))
    return rows


def verdict_line(report: CorpusReport) -> str:
    if not report.summary.failures:
        return ("PASS: no UAV lost, no separation episode, every threat episode known to the "
                "planner and infeasible at 10x its budget")  # fmt: skip
    return "FAIL: " + "; ".join(report.summary.failures)


# --- command line --------------------------------------------------------------------------


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m bench.corpus",
        description="Fly every scenario file of DIR for seeds 1..K on dask.distributed.",
    )
    p.add_argument("directory", type=Path, metavar="DIR", help="directory of *.yaml scenarios")
    p.add_argument("--seeds", type=int, default=1, help="seeds 1..K per file (default 1)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing scheduler, tcp://127.0.0.1:PORT (loopback only); "
                        "default: a LocalCluster on this machine")  # fmt: skip
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: cores)")
    p.add_argument("--json", type=Path, metavar="PATH", help="write runs and summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress line per finished run")
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error("--seeds must be >= 1")
    if args.workers is not None and args.workers < 1:
        p.error("--workers must be >= 1")
    if args.scheduler is not None and args.workers is not None:
        p.error("--workers sizes the LocalCluster; it has no meaning with --scheduler")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)

    def show(done: int, total: int, record: RunRecord) -> None:
        print(progress_line(done, total, record), file=sys.stderr, flush=True)

    try:
        report = run_corpus(
            args.directory,
            args.seeds,
            scheduler=args.scheduler,
            workers=args.workers,
            progress=None if args.quiet else show,
        )
    except UsageError as exc:
        print(f"bench.corpus: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # no scheduler at the address given, or no ports for a cluster
        where = "a LocalCluster" if args.scheduler is None else f"the scheduler {args.scheduler}"
        print(f"bench.corpus: cannot start or reach {where}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.json is not None:
        args.json.write_text(json.dumps(report.to_json(), indent=1) + "\n", encoding="utf-8")
    print(report_text(report))
    print(verdict_line(report))
    return report.exit_code


if __name__ == "__main__":
    # Through the module's own name, so that the task pickles as ``bench.corpus.fly_one`` (a
    # reference any worker imports), not as a function of ``__main__`` shipped by value.
    from bench.corpus import main as _main

    raise SystemExit(_main())
