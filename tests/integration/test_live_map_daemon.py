"""`planner-service run` with a ``web:`` section: the live map served by the daemon process."""

from __future__ import annotations

import re
import signal
import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

from tests.integration.conftest import CLI
from tests.integration.test_daemon_process import BASE, write_config

URL = re.compile(r"live map on (http://\S+)")


def _url_from_log(proc: subprocess.Popen[str], timeout_s: float = 90.0) -> str:
    assert proc.stderr is not None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        if m := URL.search(line):
            return m.group(1)
    raise AssertionError("the daemon logged no live map URL")


def test_daemon_serves_the_live_map_on_loopback(short_dir: Path) -> None:
    config = write_config(short_dir, BASE + '\nweb: {listen: "127.0.0.1:0"}\n')
    proc = subprocess.Popen(
        [*CLI, "run", "--config", str(config)], stderr=subprocess.PIPE, text=True
    )
    try:
        url = _url_from_log(proc)
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=5) as r:
            assert r.status == 200 and b"data-cycle" in r.read()
        with urllib.request.urlopen(url + "state", timeout=5) as r:
            assert r.read() == b'{"cycle": null}'  # no vehicle heard: nothing planned yet
        post = urllib.request.Request(url + "state", data=b"{}", method="POST")
        try:
            urllib.request.urlopen(post, timeout=5)
            raise AssertionError("a POST was accepted")
        except urllib.error.HTTPError as exc:
            assert exc.code == 405
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "Traceback" not in err


def test_a_non_loopback_listen_address_is_refused(short_dir: Path) -> None:
    config = write_config(short_dir, BASE + '\nweb: {listen: "0.0.0.0:8470"}\n')
    run = subprocess.run(
        [*CLI, "run", "--config", str(config)], capture_output=True, text=True, timeout=60
    )
    assert run.returncode == 2
    assert "web.listen" in run.stderr and "not a loopback address" in run.stderr
    assert "allow_remote" in run.stderr
