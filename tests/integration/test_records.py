"""Flight records of a real run (daemon + SITL over loopback UDP), read by MAVLink tools, and
replayed: the re-planned cycles must be the missions the run uploaded.

One recording (about 40 cycles at speed 4, tlog files of 100 kB so that the run spans several)
serves every test of the module."""

from __future__ import annotations

import asyncio
import itertools
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from planner_service.config import RecordsConfig
from planner_service.demo import free_udp_port
from planner_service.mavlink.tlog import read_tlog
from planner_service.planner_log import LOG_SUFFIX
from planner_service.replay import ReplayOptions, replay_file
from tests.integration.conftest import CLI, sitl_and_daemon
from tests.mavproxy import MavProxy

# One worker flies the recording that every test here reads, and runs them all.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("records")]

BIN = Path(sys.executable).parent
CYCLES = 40
OWN, ENEMIES, GCS = {1, 2, 3, 4}, {101, 102, 103, 104}, 245


async def _record(work: Path) -> Path:
    records = RecordsConfig(work / "records", keep=100, max_mb=0.1)
    async with sitl_and_daemon(work, "px4", 4.0, records=records) as (_, service, _, stop):
        deadline = time.monotonic() + 90.0
        while service.cycle_count < CYCLES and time.monotonic() < deadline:
            await asyncio.sleep(0.1)
        stop.set()
        assert service.cycle_count >= CYCLES, "the daemon did not plan"
        while any(up.busy for up in service.uploaders.values()):
            await asyncio.sleep(0.02)
        assert service.recorder is not None
        stats = service.recorder.stats
    assert stats.write_failures == 0 and stats.lost_packets == 0
    return records.dir


@pytest.fixture(scope="module")
def recording() -> Iterator[Path]:
    """The records dir of one short run (its own event loop: module scope)."""
    with tempfile.TemporaryDirectory(prefix="ps-rec-") as d:
        yield asyncio.run(_record(Path(d)))


def _tlogs(records: Path) -> list[Path]:
    """The run's tlog files in order (the first, then .part2, .part3, ...)."""
    files = sorted(records.glob("*.tlog"), key=lambda p: (p.name.count(".part"), len(p.name), p))
    assert files, "no tlog written"
    return files


def test_records_files(recording: Path) -> None:
    tlogs = _tlogs(recording)
    assert len(tlogs) >= 2, "100 kB files: the run goes on in a second one"
    logs = list(recording.glob(f"*{LOG_SUFFIX}"))
    assert len(logs) == 1
    kinds = [json.loads(line)["type"] for line in logs[0].read_text().splitlines()]
    assert kinds[0] == "header" and kinds[-1] == "end"
    assert kinds.count("cycle") >= CYCLES and kinds.count("segment") == len(tlogs) - 1
    # Our own reader agrees with the file layout: whole entries, nothing left over.
    assert (
        sum(1 for t in tlogs for _ in read_tlog(t))
        == json.loads(logs[0].read_text().splitlines()[-1])["packets"]
    )


def test_mavlogdump_reads_every_vehicle_and_every_upload(recording: Path) -> None:
    positions: set[int] = set()
    items_to: set[int] = set()
    stamps: list[float] = []
    for tlog in _tlogs(recording):
        out = subprocess.run(
            [sys.executable, str(BIN / "mavlogdump.py"), "--format", "json", "--show-source",
             "--no-bad-data", str(tlog)],
            capture_output=True, text=True, timeout=120, check=True,
        ).stdout  # fmt: skip
        for line in out.splitlines():
            m = json.loads(line)
            meta, data = m["meta"], m["data"]
            stamps.append(meta["timestamp"])
            if meta["type"] == "GLOBAL_POSITION_INT":
                positions.add(meta["srcSystem"])
            elif meta["type"] == "MISSION_ITEM_INT" and meta["srcSystem"] == GCS:
                items_to.add(data["target_system"])
    assert positions == OWN | ENEMIES
    assert items_to == OWN
    assert len(stamps) > 1000
    assert all(a <= b for a, b in itertools.pairwise(stamps)), "timestamps go back"
    assert stamps[0] > 1.7e9  # microseconds since the epoch, read as seconds


async def test_mavproxy_sees_every_vehicle_in_the_played_back_tlog(
    recording: Path, short_dir: Path
) -> None:
    """MAVProxy's way of reading a tlog (mavplayback: stream it to MAVProxy over UDP), played
    back headless at 20 times the recorded pace, pymavlink reading the files: MAVProxy detects
    every vehicle, shows their positions, and sees the vehicles accept our missions."""
    from pymavlink import mavutil

    port = free_udp_port()
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{port}",
        "--target-system=1", "--target-component=1", "--source-system=250",
        f"--state-basedir={short_dir}", stdin=asyncio.subprocess.PIPE,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
    )  # fmt: skip
    lines: list[str] = []

    async def read() -> None:
        assert proc.stdout is not None
        while line := await proc.stdout.readline():
            lines.append(line.decode(errors="replace").rstrip())

    reader = asyncio.create_task(read())
    sender = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}")
    try:
        # What is sent before MAVProxy binds its port is lost: wait for it (on a loaded CI
        # machine it took more than the 2 s once slept here).
        bound = time.monotonic() + 30.0
        while not any("Waiting for heartbeat" in x for x in lines):
            assert time.monotonic() < bound, lines[-20:]
            await asyncio.sleep(0.05)
        first: float | None = None
        started = time.monotonic()
        for tlog in _tlogs(recording):
            log = mavutil.mavlink_connection(str(tlog))
            while (m := log.recv_msg()) is not None:
                first = m._timestamp if first is None else first
                ahead = (m._timestamp - first) / 20.0 - (time.monotonic() - started)
                if ahead > 0:
                    await asyncio.sleep(ahead)
                sender.write(m.get_msgbuf())
            log.close()
        mp = MavProxy(proc)
        await mp.command("status GLOBAL_POSITION_INT")
        deadline = time.monotonic() + 10.0
        while not any("GLOBAL_POSITION_INT {" in x for x in lines):
            assert time.monotonic() < deadline, lines[-20:]
            await asyncio.sleep(0.1)
    finally:
        sender.close()
        proc.kill()
        await proc.wait()
        await reader
    seen = {int(x.split("Detected vehicle ")[1].split(":")[0]) for x in lines
            if "Detected vehicle " in x}  # fmt: skip
    assert seen >= OWN | ENEMIES, lines[-20:]
    assert any("MISSION_ACK: TYPE_MISSION: ACCEPTED" in x for x in lines)


def test_replay_reproduces_the_uploaded_missions(recording: Path) -> None:
    result = replay_file(_tlogs(recording)[-1], ReplayOptions(tolerance_m=1.0))
    assert result.matched, result.text()
    assert result.cycles_replayed >= CYCLES
    assert all(c.snapshot.same for c in result.cycles), "snapshots rebuilt bit for bit"
    assert result.uploads_compared >= 4 * 3 and not result.unmatched_uploads
    assert result.uploads_compared == sum(1 for _ in _complete_uploads(result))
    assert result.max_upload_m <= 1.0 and result.max_plan_m <= 1.0


def _complete_uploads(result: object) -> Iterator[None]:
    for c in result.cycles:  # type: ignore[attr-defined]
        for u in c.uavs:
            if u.upload_m is not None:
                yield None


def test_replay_cli_reports_a_changed_planner_setting(recording: Path, tmp_path: Path) -> None:
    """The comparison can fail: planning for the target's current position (the paper's T(t_k))
    instead of the intercept point moves every path's end by kilometres."""
    report = tmp_path / "replay.json"
    plot = tmp_path / "replay.png"
    proc = subprocess.run(
        [*CLI, "replay", str(_tlogs(recording)[0]), "--set", "target_model=current", "--to",
         "5", "--json", str(report), "--plot", str(plot)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "DIFFERENT: first at cycle" in proc.stdout
    data = json.loads(report.read_text())
    assert data["matched"] is False
    assert data["first_differing_cycle"] == data["cycles"][0]["cycle"]
    assert "target_model=current" in data["first_cause"]
    assert data["max_upload_m"] > 100.0
    assert plot.stat().st_size > 10_000


def test_replay_cli_matches_and_shows_progress(recording: Path) -> None:
    proc = subprocess.run(
        [*CLI, "replay", str(_tlogs(recording)[0]), "--from", "3", "--to", "8"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "MATCH" in proc.stdout and "replay: cycle" in proc.stderr


def test_replay_cli_errors(tmp_path: Path) -> None:
    missing = subprocess.run([*CLI, "replay", str(tmp_path / "none.tlog")],
                             capture_output=True, text=True, timeout=60)  # fmt: skip
    assert missing.returncode == 2 and "no such file" in missing.stderr
    lone = tmp_path / "planner-x.tlog"
    lone.write_bytes(b"")
    alone = subprocess.run([*CLI, "replay", str(lone)], capture_output=True, text=True,
                           timeout=60)  # fmt: skip
    assert alone.returncode == 2 and "planner log" in alone.stderr


async def test_replay_follows_a_replaced_planning_process(short_dir: Path) -> None:
    """The planning process killed mid-run: its spare (a fresh planner: new random stream, no
    warm start) plans on, and the replay, told so by the logged pid, does the same."""
    records = RecordsConfig(short_dir / "records")
    async with sitl_and_daemon(short_dir, "px4", 4.0, records=records) as (_, service, _, stop):
        deadline = time.monotonic() + 90.0
        while service.cycle_count < 8 and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        old = service.planner.pid
        assert old is not None
        os.kill(old, signal.SIGKILL)
        while service.cycle_count < 20 and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        stop.set()
        assert service.planner.stats.crashes == 1 and service.planner.pid != old
    result = replay_file(_tlogs(records.dir)[0])
    assert result.matched, result.text()
    resets = [c.cycle for c in result.cycles if c.planner_reset]
    assert len(resets) == 2, resets  # the first cycle, and the spare's first
    assert result.uploads_compared > 0


def test_replay_names_a_snapshot_that_differs(recording: Path, tmp_path: Path) -> None:
    """ENEMY0's position reports spoiled (bad CRC) in a copy of the tlog from cycle 10 on: the
    rebuilt snapshots lose them, and the replay says so, at the first cycle that planned on one."""
    import shutil

    from planner_service.mavlink.tlog import entry
    from planner_service.recorded_run import load_run

    copy = tmp_path / "records"
    shutil.copytree(recording, copy)
    run = load_run(_tlogs(copy)[0])
    since = run.cycles[10].packets
    for seg in run.segments:
        path = copy / seg.file
        out = bytearray()
        for n, e in enumerate(read_tlog(path), seg.first_packet):
            p = bytearray(e.packet)
            # MAVLink 2: sysid at byte 5, msgid (24 bit, little-endian) at 7..9, CRC last two.
            if n >= since and p[5] == 101 and int.from_bytes(p[7:10], "little") == 33:
                p[-2] ^= 0xFF
            out += entry(e.t_us, bytes(p))
        path.write_bytes(bytes(out))
    result = replay_file(_tlogs(copy)[0])
    assert not result.matched
    first = result.first_differing_cycle
    assert first is not None and first >= run.cycles[10].cycle
    assert result.first_cause is not None and "snapshot differs (ENEMY0." in result.first_cause
    # Before the spoiled packets every snapshot is rebuilt bit for bit. Between them and the first
    # differing plan a snapshot may differ and still give the same plan: the firefly moves depend
    # on the order of the costs only, and a small change to one enemy's position can keep it.
    spoiled_from = run.cycles[10].cycle
    assert all(c.snapshot.same for c in result.cycles if c.cycle <= spoiled_from)
    assert not next(c for c in result.cycles if c.cycle == first).snapshot.same


async def test_replay_reproduces_cycles_cut_short_by_the_deadline(short_dir: Path) -> None:
    """A run whose searches the planning deadline stops part-way (5 ms of a cycle's search at
    speed 4): the planner log keeps how far each search ran, and the replay, running each as far,
    uploads the same missions."""
    records = RecordsConfig(short_dir / "records")
    cut = {"deadline_fraction": 0.02}
    async with sitl_and_daemon(short_dir, records=records, params=cut) as (_, service, _, stop):
        deadline = time.monotonic() + 90.0
        while service.cycle_count < 12 and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        stop.set()
        assert service.cut_short_cycles >= 10
    result = replay_file(_tlogs(records.dir)[0])
    assert result.matched, result.text()
    assert result.uploads_compared > 0
