"""Flight records: every MAVLink packet to a .tlog, every cycle to the planner log.

Per run, in ``records.dir``::

    planner-YYYYmmddTHHMMSSZ.tlog            every packet received and sent (mavlink/tlog.py)
    planner-YYYYmmddTHHMMSSZ.part2.tlog ...  the tlog goes on here once a file reaches max_mb
    planner-YYYYmmddTHHMMSSZ.planner.jsonl   header, one record per cycle (planner_log.py)

Opening a new tlog file deletes the oldest tlog files beyond ``keep`` (and the planner logs of
runs none of whose tlogs is left).

The event loop never waits for the disk: packets and log lines are appended to memory on the
loop (``Link.tap``, ``Service.observers``) and handed every FLUSH_S to one writer thread, which
does all the file I/O. What cannot be written (disk full, I/O error) is counted
(``RecordStats``), logged (the first failure and every LOG_EVERY-th), and dropped whole: the file
is cut back to its last complete entry, so a tlog never holds a torn packet, and the daemon flies
on. More than MAX_BACKLOG_BYTES waiting for a slow disk is dropped and counted the same way. A
records dir that cannot be created or written at start is a ``RecordsError`` (an OSError:
``planner-service run`` says "cannot start" and exits 1).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import queue
import shutil
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner_service import planner_log
from planner_service.config import Config, RecordsConfig
from planner_service.mavlink.tlog import TlogClock, entry
from planner_service.plan_worker import PlannerProcess
from planner_service.service import CycleRecord

log = logging.getLogger(__name__)

FLUSH_S = 0.2
MAX_BACKLOG_BYTES = 32 * 1024 * 1024
LOG_EVERY = 100
MIN_FREE_BYTES = 1024 * 1024
STOP_TIMEOUT_S = 10.0
PREFIX = "planner-"


class RecordsError(OSError):
    """The records dir cannot be used at start."""


@dataclass
class RecordStats:
    packets: int = 0  # recorded (offered to the tlog), in and out
    bytes_written: int = 0
    write_failures: int = 0
    lost_packets: int = 0  # not in the tlog because a write failed or the backlog overflowed
    lost_log_lines: int = 0
    files: int = 0  # tlog files opened this run
    current: str = ""  # the tlog file being written


@dataclass(frozen=True)
class _Chunk:
    tlog: bool  # else the planner log
    data: bytes
    packets: int  # tlog entries (or log lines) in it


@dataclass(frozen=True)
class _Lines:
    """Planner log records (type, record), encoded by the writer: JSON encoding a cycle takes
    about 3 ms, which the loop does not wait for. The records are frozen; nothing changes them."""

    records: tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class _Rotate:
    path: Path


@dataclass(frozen=True)
class _Drain:
    """Set once everything queued before it is written."""

    done: threading.Event


_Op = _Chunk | _Lines | _Rotate | _Drain


class _Writer:
    """The thread that does every write, rotation and deletion."""

    def __init__(self, stats: RecordStats, tlog: Path, planner_log_file: Path, keep: int) -> None:
        self.stats = stats
        self.keep = keep
        self.ops: queue.SimpleQueue[_Op | None] = queue.SimpleQueue()
        self.backlog = 0  # bytes queued and not written yet (read on the loop)
        self._lock = threading.Lock()
        self._tlog = open(tlog, "xb", buffering=0)  # noqa: SIM115 - held open for the run
        self._log = open(planner_log_file, "ab", buffering=0)  # noqa: SIM115
        self._current = tlog
        self._thread = threading.Thread(target=self._serve, name="records", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def put(self, op: _Op) -> None:
        if isinstance(op, _Chunk):
            with self._lock:
                self.backlog += len(op.data)
        self.ops.put(op)

    def stop(self) -> None:
        self.ops.put(None)
        self._thread.join(STOP_TIMEOUT_S)

    def _serve(self) -> None:
        while True:
            op = self.ops.get()
            if op is None:
                break
            if isinstance(op, _Rotate):
                self._rotate(op.path)
                continue
            if isinstance(op, _Drain):
                op.done.set()
                continue
            if isinstance(op, _Lines):
                self._lines(op)
                continue
            self._write(op)
            with self._lock:
                self.backlog -= len(op.data)
        for f in (self._tlog, self._log):
            with contextlib.suppress(OSError):
                f.close()

    def _lines(self, op: _Lines) -> None:
        try:
            data = b"".join(planner_log.line(kind, rec) for kind, rec in op.records)
        except Exception:  # a record our encoder cannot write is our bug: counted, not fatal
            log.exception("records: cannot encode a planner log record")
            self.stats.lost_log_lines += len(op.records)
            return
        self._write(_Chunk(False, data, len(op.records)))

    def _write(self, chunk: _Chunk) -> None:
        f = self._tlog if chunk.tlog else self._log
        try:
            good = f.tell()
        except OSError:
            good = None
        try:
            view = memoryview(chunk.data)
            while view:
                n = f.write(view)
                view = view[n or 0 :]
            self.stats.bytes_written += len(chunk.data)
        except OSError as exc:
            self._failed(chunk, exc, f, good)

    def _failed(self, chunk: _Chunk, exc: OSError, f: object, good: int | None) -> None:
        self.stats.write_failures += 1
        if chunk.tlog:
            self.stats.lost_packets += chunk.packets
        else:
            self.stats.lost_log_lines += chunk.packets
        if good is not None:  # cut back to the last whole entry (may fail too: best effort)
            with contextlib.suppress(OSError):
                f.truncate(good)  # type: ignore[attr-defined]
                f.seek(good)  # type: ignore[attr-defined]
        n = self.stats.write_failures
        if n == 1 or n % LOG_EVERY == 0:
            log.warning("records: write failed (%d so far, %d packets lost): %s; flying on",
                        n, self.stats.lost_packets, exc)  # fmt: skip

    def _rotate(self, path: Path) -> None:
        try:
            new = open(path, "xb", buffering=0)  # noqa: SIM115
        except OSError as exc:
            log.warning("records: cannot open %s (%s): the tlog goes on in %s",
                        path, exc, self._current)  # fmt: skip
            return
        with contextlib.suppress(OSError):
            self._tlog.close()
        self._tlog, self._current = new, path
        self.stats.files += 1
        self.stats.current = str(path)
        self._prune(path.parent)

    def _prune(self, directory: Path) -> None:
        """Keep the newest ``keep`` tlogs; drop planner logs whose run has no tlog left."""
        try:
            tlogs = sorted(directory.glob(f"{PREFIX}*.tlog"), key=_age_key)
            for old in tlogs[: max(0, len(tlogs) - self.keep)]:
                if old != self._current:
                    old.unlink(missing_ok=True)
            runs = {run_stem(p) for p in directory.glob(f"{PREFIX}*.tlog")}
            for plog in directory.glob(f"{PREFIX}*{planner_log.LOG_SUFFIX}"):
                if plog.name[: -len(planner_log.LOG_SUFFIX)] not in runs:
                    plog.unlink(missing_ok=True)
        except OSError as exc:
            log.warning("records: pruning %s failed: %s", directory, exc)


def _age_key(p: Path) -> tuple[int, str]:
    try:
        return p.stat().st_mtime_ns, p.name
    except OSError:
        return 0, p.name


def run_stem(tlog: Path) -> str:
    """``planner-X.tlog`` and ``planner-X.partN.tlog`` -> ``planner-X``."""
    stem = tlog.name.removesuffix(".tlog")
    head, dot, part = stem.rpartition(".")
    return head if dot and part.startswith("part") and part[4:].isdigit() else stem


def segment_name(stem: str, n: int) -> str:
    return f"{stem}.tlog" if n == 1 else f"{stem}.part{n}.tlog"


class Recorder:
    """One run's records; its ``on_packet``, ``mark_snapshot`` and ``on_cycle`` run on the
    event loop and only append to memory."""

    def __init__(
        self,
        settings: RecordsConfig,
        clock: TlogClock,
        writer: _Writer,
        stem: str,
        planner: PlannerProcess | None,
        strikes_seen: dict[str, float],
        stats: RecordStats,
    ) -> None:
        self.settings = settings
        self.clock = clock
        self.stats = stats
        self.stem = stem
        self._writer = writer
        self._planner = planner
        self._strikes = strikes_seen
        self._tlog: list[bytes] = []
        self._tlog_packets = 0
        self._log: list[tuple[str, Any]] = []
        self._segment = 1
        self._segment_bytes = 0
        self._max_bytes = int(settings.max_mb * 1024 * 1024)
        self._mark: tuple[float, int] = (clock.anchor_mono, 0)

    @classmethod
    def open(
        cls,
        settings: RecordsConfig,
        config: Config,
        clock: TlogClock,
        planner: PlannerProcess | None = None,
        strikes_seen: dict[str, float] | None = None,
    ) -> Recorder:
        """Create the run's files and write the header; RecordsError if the dir will not do."""
        directory = settings.dir
        what = f"records.dir {directory}"
        try:
            directory.mkdir(parents=True, exist_ok=True)
            free = shutil.disk_usage(directory).free
        except OSError as exc:
            raise RecordsError(f"{what}: cannot create it: {exc.strerror or exc}") from None
        if not os.access(directory, os.W_OK | os.X_OK):
            raise RecordsError(f"{what}: not writable by this user")
        if free < MIN_FREE_BYTES:
            raise RecordsError(f"{what}: disk full ({free} bytes free)")
        started = time.time()
        stem = _free_stem(directory, started)
        tlog = directory / segment_name(stem, 1)
        stats = RecordStats(files=1, current=str(tlog))
        try:
            writer = _Writer(stats, tlog, directory / f"{stem}{planner_log.LOG_SUFFIX}",
                             settings.keep)  # fmt: skip
            head = planner_log.line("header", planner_log.header(config, clock, started, tlog.name))
            writer._log.write(head)  # before the thread starts: an error here is a start error
        except OSError as exc:
            raise RecordsError(f"{what}: cannot write: {exc.strerror or exc}") from None
        writer.start()
        log.info("records: %s and %s%s", tlog, stem, planner_log.LOG_SUFFIX)
        return cls(settings, clock, writer, stem, planner, strikes_seen or {}, stats)

    # --- on the loop --------------------------------------------------------------------------

    def on_packet(self, t_us: int, packet: bytes, outbound: bool) -> None:
        """``Link.tap``: one packet, in or out."""
        data = entry(t_us, packet)
        self._tlog.append(data)
        self._tlog_packets += 1
        self.stats.packets += 1
        self._segment_bytes += len(data)
        if self._segment_bytes >= self._max_bytes:
            self._next_segment()

    def mark_snapshot(self, mono: float) -> None:
        """The snapshot instant, and how many packets the tlog holds at it."""
        self._mark = (mono, self.stats.packets)

    def on_cycle(self, record: CycleRecord) -> None:
        """``Service.observers``: the cycle's record for the planner log."""
        planner = self._planner
        rec = planner_log.cycle_log(
            record,
            self._mark,
            self.clock,
            None if planner is None else planner.pid,
            0 if planner is None else planner.stats.errors,
            self._strikes,
            self.stats.lost_packets,
        )
        self._log.append(("cycle", rec))

    def _next_segment(self) -> None:
        self._flush()  # the old file gets everything before the rotation
        self._segment += 1
        self._segment_bytes = 0
        path = self.settings.dir / segment_name(self.stem, self._segment)
        self._writer.put(_Rotate(path))
        seg = planner_log.SegmentLog(path.name, self.stats.packets)
        self._log.append(("segment", seg))

    def _flush(self) -> None:
        if self._log:
            self._writer.put(_Lines(tuple(self._log)))
            self._log.clear()
        if not self._tlog:
            return
        data = b"".join(self._tlog)
        count, self._tlog_packets = self._tlog_packets, 0
        self._tlog.clear()
        if self._writer.backlog + len(data) > MAX_BACKLOG_BYTES:
            self.stats.write_failures += 1
            self.stats.lost_packets += count
            log.warning("records: the disk is not keeping up: %d packets dropped", count)
        else:
            self._writer.put(_Chunk(True, data, count))

    async def run(self) -> None:
        """Hand what accumulated to the writer every FLUSH_S (a task of the service)."""
        while True:
            await asyncio.sleep(FLUSH_S)
            self._flush()

    async def aclose(self) -> None:
        """Write everything, then the end record (what became of it all), and stop the writer;
        the waits run off the loop."""
        loop = asyncio.get_running_loop()
        self._flush()
        drained = threading.Event()
        self._writer.put(_Drain(drained))
        await loop.run_in_executor(None, drained.wait, STOP_TIMEOUT_S)
        s = self.stats
        end = planner_log.EndLog(s.packets, s.lost_packets, s.write_failures)
        self._log.append(("end", end))
        self._flush()
        await loop.run_in_executor(None, self._writer.stop)


def _free_stem(directory: Path, started: float) -> str:
    base = PREFIX + time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(started))
    stem, n = base, 1
    while (directory / segment_name(stem, 1)).exists() or (
        directory / f"{stem}{planner_log.LOG_SUFFIX}"
    ).exists():
        n += 1
        stem = f"{base}-{n}"
    return stem
