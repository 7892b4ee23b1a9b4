"""`uav-sim` as a process: ready line, clean stops, user errors without tracebacks."""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import PAPER
from mavgcs import Gcs

SIM = [sys.executable, "-c", "import sys; from sim.cli import main; sys.exit(main())"]


def run_sim(*args: str, timeout: float = 20.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*SIM, *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
async def test_ready_line_then_clean_stop(tmp_path: Path, sig: signal.Signals) -> None:
    gcs = Gcs()
    port = await gcs.open()
    proc = await asyncio.create_subprocess_exec(
        *SIM, "--scenario", str(PAPER), "--out", f"udp:127.0.0.1:{port}", "--speed", "5",
        "--truth", str(tmp_path / "t.jsonl"), "--profile", "px4",
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        line = (await asyncio.wait_for(proc.stdout.readline(), 10)).decode()
        assert line.startswith("ready ")
        info = json.loads(line[len("ready ") :])
        assert info["profile"] == "px4" and info["own"]["UAV0"] == 1
        local_port = info["links"][0]["local_port"]
        hb = await gcs.expect("HEARTBEAT", timeout=5, src=1)
        assert gcs.sim_addr == ("127.0.0.1", local_port)  # the port announced on the ready line
        assert hb.autopilot == 12
        proc.send_signal(sig)
        _, err = await asyncio.wait_for(proc.communicate(), 10)
        assert proc.returncode == 0
        assert b"Traceback" not in err
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
        gcs.close()
    assert (tmp_path / "t.jsonl").read_text().splitlines()[-1].endswith("}")


def test_duration_stops_by_itself(tmp_path: Path) -> None:
    truth = tmp_path / "t.jsonl"
    r = run_sim("--scenario", str(PAPER), "--out", "udp:127.0.0.1:9", "--speed", "20",
                "--duration", "2", "--truth", str(truth))  # fmt: skip
    assert r.returncode == 0, r.stderr
    last = json.loads(truth.read_text().splitlines()[-1])
    assert last["type"] == "state" and last["t"] == 2.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--out", "udp:10.0.0.1:14550"], "only loopback"),
        (["--out", "udp:127.0.0.1:99999"], "port must be"),
        (["--out", "tcp:127.0.0.1:5760"], "expected udp:HOST:PORT"),
        (["--out", "udp:127.0.0.1:14550", "--speed", "0"], "outside"),
        (["--out", "udp:127.0.0.1:14550", "--loss", "1.5"], "outside"),
        (["--out", "udp:127.0.0.1:14550", "--profile", "inav"], "invalid choice"),
        ([], "--out"),
    ],
)
def test_bad_arguments_exit_2(args: list[str], message: str) -> None:
    r = run_sim("--scenario", str(PAPER), *args)
    assert r.returncode == 2
    assert message in r.stderr
    assert "Traceback" not in r.stderr


def test_bad_scenario_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\narea_half_width_km: -1\n")
    for path in (bad, tmp_path / "missing.yaml"):
        r = run_sim("--scenario", str(path), "--out", "udp:127.0.0.1:14550")
        assert r.returncode == 2
        assert str(path) in r.stderr and "Traceback" not in r.stderr


def test_unwritable_truth_exits_2(tmp_path: Path) -> None:
    r = run_sim("--scenario", str(PAPER), "--out", "udp:127.0.0.1:14550",
                "--truth", str(tmp_path / "no" / "such" / "dir.jsonl"))  # fmt: skip
    assert r.returncode == 2 and "truth log" in r.stderr and "Traceback" not in r.stderr
