"""`planner-service run` as a process: systemd notify, clean stop on signals, config errors."""

from __future__ import annotations

import os
import signal
import socket
import stat
import subprocess
import time
from pathlib import Path

import pytest

from planner_service.demo import free_udp_port
from tests.integration.conftest import CLI, ROOT

BASE = (ROOT / "config" / "planner.yaml").read_text()


def write_config(work: Path, text: str = BASE) -> Path:
    text = text.replace(
        "scenario: scenario-paper.yaml", f"scenario: {ROOT}/config/scenario-paper.yaml"
    )
    text = text.replace("/run/planner-service/control.sock", str(work / "control.sock"))
    text = text.replace("udpin:127.0.0.1:14550", f"udpin:127.0.0.1:{free_udp_port()}")
    text = text.replace("/var/log/planner-service", str(work / "records"))
    path = work / "planner.yaml"
    path.write_text(text)
    return path


def receive(sock: socket.socket, want: str, timeout: float = 10.0) -> list[str]:
    seen: list[str] = []
    deadline = time.monotonic() + timeout
    while want not in seen:
        sock.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            seen += sock.recv(4096).decode().splitlines()
        except TimeoutError:
            raise AssertionError(f"no {want} from the daemon; got {seen}") from None
    return seen


@pytest.mark.serial
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_notify_watchdog_and_clean_stop(short_dir: Path, sig: signal.Signals) -> None:
    config = write_config(short_dir)
    notify_path = short_dir / "notify.sock"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as notify:
        notify.bind(str(notify_path))
        env = {**os.environ, "NOTIFY_SOCKET": str(notify_path), "WATCHDOG_USEC": "200000"}
        proc = subprocess.Popen(
            [*CLI, "run", "--config", str(config)], env=env, stderr=subprocess.PIPE, text=True
        )
        try:
            receive(notify, "READY=1", timeout=60.0)  # a cold kernel cache compiles first
            control = short_dir / "control.sock"
            mode = stat.S_IMODE(control.stat().st_mode)
            assert mode == 0o600, oct(mode)
            receive(notify, "WATCHDOG=1", timeout=2.0)
            receive(notify, "WATCHDOG=1", timeout=0.5)  # pinged at half of WATCHDOG_USEC
            status = subprocess.run(
                [*CLI, "status", "--control", str(control)], capture_output=True, text=True
            )
            assert status.returncode == 0 and "never heard" in status.stdout
            proc.send_signal(sig)
            receive(notify, "STOPPING=1")
            _, err = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert not control.exists()


def test_second_daemon_on_the_same_socket_refuses(short_dir: Path) -> None:
    config = write_config(short_dir)
    first = subprocess.Popen([*CLI, "run", "--config", str(config)], stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 10
        while not (short_dir / "control.sock").exists():
            assert time.monotonic() < deadline
            time.sleep(0.05)
        # Another port, the same control socket: the live socket must not be stolen.
        second = subprocess.run(
            [*CLI, "run", "--config", str(write_config(short_dir))], capture_output=True, text=True
        )
        assert second.returncode == 1 and "another planner-service" in second.stderr
    finally:
        first.terminate()
        first.wait(10)


@pytest.mark.parametrize(
    ("edit", "key", "reason"),
    [
        (("udpin:127.0.0.1:14550", "udpin:10.0.0.1:14550"), "links[0].url", "not a loopback"),
        (("udpin:127.0.0.1:14550", "tcp:127.0.0.1:5760"), "links[0].url", "expected udpin"),
        (("sysid: 245", "sysid: 0"), "identity.sysid", "must be >= 1"),
        (("target: ENEMY3}", "target: ENEMY9}"), "own[3].target", "no enemy has id"),
        (("autopilot_flavour: px4", "autopilot_flavour: inav"), "autopilot_flavour", "one of"),
        (("dt_s: 1.0", "dt_s: -1"), "dt_s", "must be >="),
        (("retries: 5", "retries: five"), "links[0].retries", "whole number"),
        (("log_level: INFO", "log_levle: INFO"), "log_levle", "unknown key"),
        (("{id: ENEMY3, sysid: 104, icao: 0xE0A004}", "{id: ENEMY3}"), "enemies[3].id", "needs a"),
    ],
)
def test_bad_config_exits_2_naming_file_key_reason(
    short_dir: Path, edit: tuple[str, str], key: str, reason: str
) -> None:
    assert edit[0] in BASE
    # The link edits must survive write_config's port substitution: apply them after it.
    path = write_config(short_dir)
    text = path.read_text()
    if edit[0].startswith("udpin:127.0.0.1:14550"):
        text = text.replace(text.split("url: ")[1].split()[0], edit[1])
    else:
        text = text.replace(edit[0], edit[1])
    path.write_text(text)
    r = subprocess.run([*CLI, "run", "--config", str(path)], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert f"{path}: {key}: " in r.stderr and reason in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_missing_config_and_bad_scenario_exit_2(short_dir: Path) -> None:
    r = subprocess.run(
        [*CLI, "run", "--config", str(short_dir / "nope.yaml")], capture_output=True, text=True
    )
    assert r.returncode == 2 and "nope.yaml" in r.stderr
    path = write_config(short_dir)
    bad = short_dir / "bad-scenario.yaml"
    bad.write_text("name: x\n")
    path.write_text(path.read_text().replace(f"{ROOT}/config/scenario-paper.yaml", str(bad)))
    r = subprocess.run([*CLI, "run", "--config", str(path)], capture_output=True, text=True)
    assert r.returncode == 2 and "bad-scenario.yaml" in r.stderr and "Traceback" not in r.stderr
