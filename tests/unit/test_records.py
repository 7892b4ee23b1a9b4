"""Flight records without a flight: the tlog format and clock, the planner log's exact round trip,
the records section of planner.yaml, rotation and keep, and write failures on a real full device
(/dev/full) and an unusable dir."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from planner_service import typed_json
from planner_service.config import Config, RecordsConfig, load_config
from planner_service.demo import config_for
from planner_service.mavlink.tlog import TlogClock, TlogError, entry, read_tlog
from planner_service.planning.snapshot import EnemyState, Loiter, OwnState, Snapshot
from planner_service.records import Recorder, RecordsError, run_stem, segment_name
from swarm_common.mavlink import Encoder, mavlink2
from swarm_common.scenario import load_scenario
from swarm_common.yamlfields import ConfigError

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"


def _config(tmp: Path) -> Config:
    return config_for(load_scenario(PAPER), 14550, tmp / "c.sock", speed=4.0, profile="px4",
                      seed=3)  # fmt: skip


def _packet(i: int) -> bytes:
    msg = mavlink2.MAVLink_heartbeat_message(1, 2, 3, i, 5, 3)
    return Encoder(1, 1).encode(msg)


def test_clock_stamps_are_microseconds_and_map_back_exactly() -> None:
    clock = TlogClock.start()
    t_us, mono = clock.stamp()
    assert abs(t_us / 1e6 - __import__("time").time()) < 1.0
    assert clock.mono(t_us) == mono  # the same arithmetic on the same integers
    assert abs(clock.us(mono) - t_us) <= 1
    again = typed_json.from_json(TlogClock, json.loads(json.dumps(typed_json.to_json(clock))))
    assert again == clock and again.mono(t_us) == mono


def test_tlog_entries_and_damage(tmp_path: Path) -> None:
    path = tmp_path / "x.tlog"
    packets = [_packet(i) for i in range(3)]
    path.write_bytes(b"".join(entry(1_000_000 + i, p) for i, p in enumerate(packets)))
    got = list(read_tlog(path))
    assert [e.packet for e in got] == packets and [e.t_us for e in got] == [1e6, 1e6 + 1, 1e6 + 2]
    path.write_bytes(path.read_bytes()[:-3])
    with pytest.raises(TlogError, match="cut short"):
        list(read_tlog(path))
    path.write_bytes(b"\0" * 8 + b"garbage")
    with pytest.raises(TlogError, match="no MAVLink packet"):
        list(read_tlog(path))


def test_snapshot_and_config_read_back_bit_for_bit(tmp_path: Path) -> None:
    snap = Snapshot(
        12.000000000000002,
        (OwnState("UAV0", 0.1 + 0.2, -1 / 3, 2.5, "E0", heard=False,
                  predicted_path=((0.1, 0.2), (1 / 7, 2.0))),
         OwnState("UAV1", 1.0, 2.0, 0.0, "E1", operator_mode="HOLD", loiter=Loiter(1, 2, 0.9))),
        (EnemyState("E0", 3.0, 4.0, 1e-17, -0.2, True, 0.25, "coasting"),),
    )  # fmt: skip
    text = json.dumps(typed_json.to_json(snap))
    assert typed_json.from_json(Snapshot, json.loads(text)) == snap
    config = replace(_config(tmp_path), records=RecordsConfig(tmp_path / "r", 3, 0.5))
    back = typed_json.from_json(Config, json.loads(json.dumps(typed_json.to_json(config))))
    assert back == config
    with pytest.raises(typed_json.DecodeError, match="unknown field"):
        typed_json.from_json(Loiter, {"x_km": 1.0, "y_km": 2.0, "radius_km": 1.0, "r": 0})


def test_the_signing_key_never_reaches_the_log(tmp_path: Path) -> None:
    from planner_service import planner_log
    from swarm_common.signing import Signing

    key = bytes(range(32))
    config = replace(_config(tmp_path), signing=Signing(key))
    line = planner_log.line("header", planner_log.header(config, TlogClock.start(), 0.0, "x"))
    record = json.loads(line)
    assert record["signing"] is True and record["config"]["signing"] is None
    assert key.hex() not in line.decode() and str(list(key)) not in line.decode()


def _yaml(tmp_path: Path, records: str) -> Path:
    shutil.copy(PAPER, tmp_path / "scenario-paper.yaml")
    text = (ROOT / "config" / "planner.yaml").read_text()
    head, sep, _ = text.partition("records:")
    assert sep, "the shipped planner.yaml has a records: section"
    rest = text.split("records:", 1)[1].split("\n", 1)[1]
    while rest.startswith(" "):  # drop the shipped section's indented lines
        rest = rest.split("\n", 1)[1]
    path = tmp_path / "planner.yaml"
    path.write_text(head + records + "\n" + rest)
    return path


def test_records_section(tmp_path: Path) -> None:
    shipped = load_config(ROOT / "config" / "planner.yaml").records
    assert shipped is not None and shipped.dir == Path("/var/log/planner-service")
    c = load_config(_yaml(tmp_path, "records: {dir: recs, keep: 5, max_mb: 8}"))
    assert c.records == RecordsConfig(tmp_path / "recs", 5, 8.0)
    assert load_config(_yaml(tmp_path, "")).records is None
    for bad, key in (("records: {keep: 5}", "records.keep"),
                     ("records: {dir: r, keep: 0}", "records.keep"),
                     ("records: {dir: r, max_mb: 0}", "records.max_mb"),
                     ("records: {dir: r, kept: 3}", "records.kept")):  # fmt: skip
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            load_config(_yaml(tmp_path, bad))


def test_segment_names() -> None:
    assert segment_name("planner-X", 1) == "planner-X.tlog"
    assert segment_name("planner-X", 12) == "planner-X.part12.tlog"
    for n in (1, 2, 12):
        assert run_stem(Path(segment_name("planner-X-2", n))) == "planner-X-2"


async def test_rotation_keeps_the_newest_files(tmp_path: Path) -> None:
    settings = RecordsConfig(tmp_path / "r", keep=3, max_mb=1000 / (1024 * 1024))
    rec = Recorder.open(settings, _config(tmp_path), TlogClock.start())
    for i in range(200):  # 200 x 29 B: 6 files of 1000 B
        rec.on_packet(1_000_000 + i, _packet(i), False)
        if i % 50 == 0:
            rec._flush()
            await asyncio.sleep(0.01)  # the writer thread rotates and prunes meanwhile
    await rec.aclose()
    tlogs = sorted(settings.dir.glob("*.tlog"))
    assert len(tlogs) == 3 and rec.stats.files > 3
    lines = [json.loads(x) for x in (settings.dir / f"{rec.stem}.planner.jsonl").read_text()
             .splitlines()]  # fmt: skip
    segments = [x for x in lines if x["type"] == "segment"]
    assert len(segments) == rec.stats.files - 1
    last = segments[-1]
    n_last = sum(1 for _ in read_tlog(settings.dir / last["file"]))
    assert last["first_packet"] + n_last == 200 == lines[-1]["packets"]


async def test_a_full_disk_is_counted_and_the_run_goes_on(tmp_path: Path) -> None:
    rec = Recorder.open(RecordsConfig(tmp_path / "r"), _config(tmp_path), TlogClock.start())
    # The tlog's file swapped for a device that is always full (ENOSPC on every write).
    rec._writer._tlog.close()
    rec._writer._tlog = open("/dev/full", "wb", buffering=0)  # noqa: SIM115
    for i in range(10):
        rec.on_packet(1_000_000 + i, _packet(i), True)
    rec._flush()
    for i in range(5):
        rec.on_packet(2_000_000 + i, _packet(i), True)
    await rec.aclose()  # no exception
    assert rec.stats.write_failures == 2 and rec.stats.lost_packets == 15
    end = json.loads((tmp_path / "r" / f"{rec.stem}.planner.jsonl").read_text().splitlines()[-1])
    assert end == {"type": "end", "packets": 15, "lost_packets": 15, "write_failures": 2}


def test_unusable_dir_is_a_clear_start_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(RecordsError, match=r"records\.dir .*file/sub: cannot create it"):
        Recorder.open(RecordsConfig(blocker / "sub"), _config(tmp_path), TlogClock.start())
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(RecordsError, match="not writable"):
            Recorder.open(RecordsConfig(ro), _config(tmp_path), TlogClock.start())


def test_uploads_rebuilt_as_the_mission_client_runs_them() -> None:
    """COUNT re-sent, ArduPilot's INVALID_SEQUENCE and a stale ACCEPTED do not end an upload;
    an ACK to another GCS is not ours; a new COUNT abandons the open one."""
    from planner_service.recorded_missions import UploadTracker
    from swarm_common.mavlink import Decoder

    ours, vehicle, decoder = Encoder(245, 190), Encoder(2, 1), Decoder()
    tracker = UploadTracker({2}, 245)
    packets: list[tuple[bytes, bool]] = []

    def send(enc: Encoder, msg: object) -> None:
        packets.append((enc.encode(msg), enc is ours))

    count = mavlink2.MAVLink_mission_count_message(2, 1, 2, 0)
    item = [
        mavlink2.MAVLink_mission_item_int_message(2, 1, s, 6, 16, 0, 1, 0, 0, 0, 0, 470000000 + s,
                                                  85000000, 1000.0, 0)
        for s in range(2)
    ]  # fmt: skip
    ack = [mavlink2.MAVLink_mission_ack_message(t, 190, r, 0) for t, r in
           ((245, 0), (245, 13), (250, 0), (245, 0))]  # fmt: skip
    send(ours, count)
    send(ours, count)  # re-sent: same transfer
    send(vehicle, ack[0])  # stale ACCEPTED before the last item
    send(ours, item[0])
    send(vehicle, ack[1])  # INVALID_SEQUENCE: goes on
    send(ours, item[1])
    send(vehicle, ack[2])  # for another GCS
    send(vehicle, ack[3])  # ours: done
    send(ours, count)  # a new transfer, abandoned
    for i, (data, mine) in enumerate(packets):
        for msg in decoder.decode(data):
            tracker.feed(i, 1000 + i, msg, mine)
    done, abandoned = tracker.uploads()
    assert done.first_packet == 0 and done.complete and done.accepted
    assert [it.x for it in done.items] == [470000000, 470000001]
    assert abandoned.first_packet == 8 and not abandoned.complete and abandoned.result is None
