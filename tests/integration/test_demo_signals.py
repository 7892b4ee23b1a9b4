"""``planner-service demo`` stops on SIGINT and SIGTERM even when started with SIGINT ignored (as
a shell starts a background job): it stops its SITL, writes its summary and leaves no process
behind. Before, such a demo flew on to the end, and a caller that then killed it left the SITL
running."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from bench.browser import DEMO, _read_url

STOP_WITHIN_S = 20.0  # the engagement itself lasts about 50 s at --speed 2


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _first_cycle(proc: subprocess.Popen[str]) -> None:
    assert proc.stdout is not None
    while not (line := proc.stdout.readline()).startswith("t="):
        assert line, "the demo exited before its first cycle"


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_the_demo_stops_on_a_signal_with_its_sitl(sig: int, tmp_path: Path) -> None:
    summary = tmp_path / "summary.json"
    proc = subprocess.Popen(
        [*DEMO, "demo", "--web", "0", "--speed", "2", "--json", str(summary)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_ignore_sigint,
    )  # fmt: skip
    pgid = proc.pid  # its own session and group: the SITL it starts is in it too
    try:
        _read_url(proc)  # the daemon is up
        _first_cycle(proc)  # and the SITL: the engagement is under way
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=STOP_WITHIN_S)
        assert proc.returncode == 1, err[-2000:]  # it exited (not killed), cut short
        written = json.loads(summary.read_text())
        assert written["stopped_by"] == "interrupted" and written["outcome"] == "running"
        deadline = time.monotonic() + 5.0
        while _group_alive(pgid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _group_alive(pgid), "the demo left a process behind (its SITL)"
    finally:
        if _group_alive(pgid):
            os.killpg(pgid, signal.SIGKILL)
        proc.wait()
