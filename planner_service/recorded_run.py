"""One recorded run read back: the planner log and the tlog files it names, packets numbered.

Given any tlog file of a run (``records.py`` names them), finds the run's planner log
(``<run>.planner.jsonl``) and every tlog file of the run, in order; packets are numbered from 0
over the whole run, as the planner log's ``packets`` and ``first_packet`` count them.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from planner_service import planner_log, typed_json
from planner_service.mavlink.tlog import TlogEntry, TlogError, read_tlog
from planner_service.planner_log import CycleLog, EndLog, LogHeader, SegmentLog
from planner_service.records import run_stem


class RunError(ValueError):
    """A missing or unreadable record: says which file and why."""


@dataclass(frozen=True)
class RecordedRun:
    directory: Path
    header: LogHeader
    segments: tuple[SegmentLog, ...]  # the first is the header's tlog, from packet 0
    cycles: tuple[CycleLog, ...]
    end: EndLog | None  # None: the run did not stop cleanly (crash, power cut, still running)
    log_path: Path

    def packets(self) -> Iterator[tuple[int, TlogEntry]]:
        """(run packet number, entry) over every tlog file of the run."""
        index = 0
        for seg in self.segments:
            if index != seg.first_packet:  # a file lost entries (write failures) or is short
                index = seg.first_packet
            try:
                for e in read_tlog(self.directory / seg.file):
                    yield index, e
                    index += 1
            except TlogError as exc:
                raise RunError(str(exc)) from None


def load_run(tlog: Path) -> RecordedRun:
    if not tlog.exists():
        raise RunError(f"{tlog}: no such file")
    if tlog.suffix != ".tlog":
        raise RunError(f"{tlog}: not a .tlog file")
    directory = tlog.parent
    log_path = directory / f"{run_stem(tlog)}{planner_log.LOG_SUFFIX}"
    if not log_path.exists():
        raise RunError(f"{tlog}: its planner log {log_path.name} is not next to it "
                       "(replay needs both: records keep them together)")  # fmt: skip
    header: LogHeader | None = None
    segments: list[SegmentLog] = []
    cycles: list[CycleLog] = []
    end: EndLog | None = None
    try:
        text = log_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RunError(f"{log_path}: cannot read: {exc}") from None
    lines = text.split("\n")
    for n, raw in enumerate(lines, 1):
        if not raw.strip():
            continue
        where = f"{log_path.name}:{n}"
        try:
            kind, rec = planner_log.parse_line(raw, where)
        except (ValueError, typed_json.DecodeError) as exc:
            if n >= len(lines) - 1 and not raw.endswith("}"):
                break  # the last line torn by a crash: everything before it stands
            raise RunError(f"{where}: {exc}") from None
        if kind == "header":
            header = rec
            segments.append(SegmentLog(rec.tlog, 0))
        elif header is None:
            raise RunError(f"{where}: a {kind} record before the header")
        elif kind == "segment":
            segments.append(rec)
        elif kind == "cycle":
            cycles.append(rec)
        else:
            end = rec
    if header is None:
        raise RunError(f"{log_path}: no header record (not a planner log?)")
    if header.version != planner_log.LOG_VERSION:
        raise RunError(f"{log_path}: planner log version {header.version}, this replay reads "
                       f"{planner_log.LOG_VERSION}")  # fmt: skip
    for seg in segments:
        if not (directory / seg.file).exists():
            raise RunError(f"{directory / seg.file}: a tlog file of this run is gone (deleted "
                           "by records.keep?): replay needs every file of the run")  # fmt: skip
    return RecordedRun(directory, header, tuple(segments), tuple(cycles), end, log_path)
