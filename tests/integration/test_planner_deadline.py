"""A hung planner is noticed: the cycle deadline replaces it, the watchdog follows progress.

The daemon (in-process ``Service``, exactly as ``run`` builds it) flies the paper scenario against
the bundled SITL as a process at speed 4: Δt = 1 s of vehicle time = 0.25 s wall; the default cycle
deadline, 3 Δt = 0.75 s wall, is raised to the 3 s floor for compute time. The planner's real child
process is SIGSTOPped, which is what a deadlock or a BLAS hang looks like from outside: a process
that holds the snapshot and never answers.
"""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import struct
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

import pytest

from planner_service.config import MIN_CYCLE_TIMEOUT_WALL_S, load_config
from planner_service.control import request
from planner_service.demo import TruthTail
from planner_service.plan_worker import RESTART_TIMEOUT_S
from sim.truth_judge import judge_truth
from swarm_common.yamlfields import ConfigError
from tests.integration.conftest import CLI, sitl_and_daemon
from tests.integration.test_daemon_process import BASE, write_config

# Timing bounds (deadlines, timeouts) that another test's CPU load beside it could break: run
# alone, after the parallel part of the suite (Makefile, test).
pytestmark = pytest.mark.serial

SPEED = 4.0
PERIOD_S = 1.0 / SPEED  # the paper's Δt = 1 s of vehicle time, in wall seconds
SLACK_S = 2.0
"""On top of any deadline: the machine has 2 shared cores running the SITL, the daemon, its planner
and other people's work; events come late by up to ~0.5 s there, never by this much."""
WATCHDOG_USEC = 1_000_000  # WATCHDOG=1 every 0.5 s while fed
SO_TIMESTAMP = getattr(socket, "SO_TIMESTAMP", 29)  # Linux's value; Python does not export it


async def until(cond: Callable[[], bool], timeout: float, what: str) -> float:
    """Wait for ``cond``; the time it took."""
    t = time.monotonic()
    while not cond():
        assert time.monotonic() - t < timeout, f"{what}: not within {timeout:g} s"
        await asyncio.sleep(0.01)
    return time.monotonic() - t


async def status_until(
    control: Path, cond: Callable[[dict[str, Any]], bool], timeout: float, what: str
) -> dict[str, Any]:
    """Poll ``planner-service status`` over the control socket (as the CLI does)."""
    t = time.monotonic()
    while True:
        s: dict[str, Any] = await asyncio.to_thread(request, control, "status", 2.0)
        if cond(s):
            return s
        assert time.monotonic() - t < timeout, f"{what}: not within {timeout:g} s"
        await asyncio.sleep(0.02)


@pytest.mark.slow
async def test_a_sigstopped_planner_is_replaced_within_its_deadline_and_the_engagement_succeeds(
    short_dir: Path,
) -> None:
    control = short_dir / "control.sock"
    async with sitl_and_daemon(short_dir, "px4", SPEED) as (_sitl, service, _, _):
        tail = TruthTail(short_dir / "truth.jsonl")
        timeout_s = service.planner.timeout_s
        # The default, 3 Δt of vehicle time, is 0.75 s here: below the floor for compute time.
        assert timeout_s == MIN_CYCLE_TIMEOUT_WALL_S > 3 * PERIOD_S
        await until(lambda: service.cycle_count >= 5, 60.0, "planning")
        pid, spare = service.planner.pid, service.planner.spare_pid
        assert pid is not None and spare is not None and service.planner.spare_ready
        os.kill(pid, signal.SIGSTOP)
        stopped_at = time.monotonic()
        s = await status_until(
            control, lambda s: s["planner"]["timeouts"] >= 1, 10.0, "the stopped planner noticed"
        )
        noticed_s = time.monotonic() - stopped_at
        # The stop can land just after a plan came back: the next snapshot goes out within Δt,
        # then the deadline runs.
        assert noticed_s <= PERIOD_S + timeout_s + SLACK_S, noticed_s
        p = s["planner"]
        assert (p["timeouts"], p["crashes"], p["restarts"]) == (1, 0, 1)
        r = p["last_restart"]
        assert r["reason"] == "timeout" and r["old_pid"] == pid
        assert r["old_exitcode"] == -signal.SIGKILL
        assert timeout_s <= r["waited_s"] < timeout_s + SLACK_S
        k = r["cycle"]
        # The cycle that timed out uploaded nothing: it has no metrics, and every vehicle holds
        # a whole mission of another cycle.
        assert k not in [c["cycle"] for c in s["last_cycles"]]
        held = [up.held for up in service.uploaders.values()]
        assert all(h is not None and h.cycle != k for h in held), [h and h.cycle for h in held]
        # The spare serves the next cycle: no start to wait for.
        assert r["new_pid"] == spare and r["ready_after_s"] < SLACK_S
        # Planning resumes with it, and its missions reach the vehicles.
        s = await status_until(
            control,
            lambda s: any(c["cycle"] > k and c["planned"] > 0 for c in s["last_cycles"]),
            PERIOD_S + timeout_s + SLACK_S,  # the next cycle, its plan within the deadline
            "planning with the spare",
        )
        await until(
            lambda: any(
                up.held is not None and up.held.cycle > k for up in service.uploaders.values()
            ),
            10.0,
            "a mission of the new process accepted",
        )
        assert s["planner"]["pid"] == spare and s["planner"]["state"] == "running"
        text = await asyncio.to_thread(
            subprocess.run,
            [*CLI, "status", "--control", str(control)],
            capture_output=True,
            text=True,
        )
        assert text.returncode == 0, text.stderr
        assert f"planner process: pid {spare}, running" in text.stdout
        assert "1 restarts (1 timeouts, 0 crashes" in text.stdout, text.stdout
        assert f"last restart: cycle {k}, timeout after" in text.stdout
        assert "watchdog: off (no WATCHDOG_USEC)" in text.stdout
        deadline = time.monotonic() + 300.0 / SPEED + 30.0
        while tail.end is None and time.monotonic() < deadline:
            await asyncio.sleep(0.2)
            tail.poll()
        assert service.planner.stats.timeouts == 1  # no further (false) timeouts
        assert service.planner.spare_ready  # a new spare came up behind the old one
        infeasible = service.infeasible_cycles
    judgement = judge_truth(short_dir / "truth.jsonl")
    assert tail.end == "success"
    assert judgement.outcome == "success" and judgement.agrees_with_sim, judgement.summary()
    v = judgement.violations
    assert not judgement.lost and v["threat"] == v["separation"] == v["boundary"] == 0, v
    # As in test_daemon_sitl: a plan breaking eq. 1-2 only from a cycle logged infeasible.
    assert v["yaw"] <= 4 * infeasible, (v, infeasible)


class NotifyReceiver:
    """systemd's side of sd_notify: an AF_UNIX datagram socket; each message with the kernel's
    send timestamp (SO_TIMESTAMP, wall clock), so that this thread's scheduling never matters."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.messages: list[tuple[float, str]] = []
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind(str(path))
        self._sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMP, 1)
        self._sock.settimeout(0.05)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="notify-receiver")

    def __enter__(self) -> NotifyReceiver:
        self._thread.start()
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._done.set()
        self._thread.join()
        self._sock.close()

    def _run(self) -> None:
        while True:
            try:
                data, anc, _, _ = self._sock.recvmsg(4096, socket.CMSG_SPACE(16))
            except TimeoutError:
                if self._done.is_set():
                    return  # and nothing left to read
                continue
            sent = time.time()
            for level, kind, raw in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMP:
                    sec, usec = struct.unpack("qq", raw[:16])
                    sent = sec + usec / 1e6
            for line in data.decode().splitlines():
                self.messages.append((sent, line))

    def pings(self, start: float, end: float) -> int:
        return sum(1 for t, m in list(self.messages) if m == "WATCHDOG=1" and start <= t <= end)


@pytest.mark.slow
async def test_watchdog_is_fed_only_while_cycles_complete(
    short_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    notify = short_dir / "notify.sock"
    monkeypatch.setenv("NOTIFY_SOCKET", str(notify))
    monkeypatch.setenv("WATCHDOG_USEC", str(WATCHDOG_USEC))
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    ping_s = WATCHDOG_USEC / 2e6
    with NotifyReceiver(notify) as rx:
        async with sitl_and_daemon(short_dir, "px4", SPEED) as (_sitl, service, _, _):
            bound = service.watchdog.bound_s
            # One fault: the cut-off plan and the spare's first, and the cycles around them.
            assert bound == pytest.approx(2 * service.planner.timeout_s + 3 * PERIOD_S)

            # 1. Cycles complete: fed.
            await until(lambda: service.cycle_count >= 3, 60.0, "planning")
            t = time.time()
            await asyncio.sleep(4 * ping_s)
            assert rx.pings(t, time.time()) >= 3
            assert service.status()["watchdog"]["fed"]

            # 2. The planner frozen for longer than the bound: the serving child, the spare, and
            # every child spawned after them SIGSTOPped (a new one needs seconds of imports and
            # warm-up before it could plan; this looks every 10 ms), so that the daemon's own
            # recovery cannot bring progress back.
            frozen: set[int] = set()
            freeze_at = time.time()
            count_at = service.cycle_count
            starved = None
            while time.time() < freeze_at + bound + 4.0:
                for pid in set(service.planner.pids) - frozen:
                    os.kill(pid, signal.SIGSTOP)
                    frozen.add(pid)
                if time.time() > freeze_at + bound + 1.0 and starved is None:
                    starved = service.status()["watchdog"]
                await asyncio.sleep(0.01)
            freeze_end = time.time()
            assert len(frozen) >= 3  # the serving child, the spare, at least one new child
            assert service.cycle_count <= count_at + 1  # one may complete as the freeze begins
            assert starved is not None and not starved["fed"] and starved["enabled"]
            # Fed within the bound (one fault is no reason for systemd to step in; half the
            # pings allows for a late loop) ...
            assert rx.pings(freeze_at, freeze_at + bound - 1.0) >= (bound - 1.0) / ping_s / 2
            # ... and silent beyond it.
            assert rx.pings(freeze_at + bound + 1.0, freeze_end) == 0

            # 3. Released: the stopped new child goes on with its start, cycles complete, fed.
            for pid in set(service.planner.pids) & frozen:
                os.kill(pid, signal.SIGCONT)
            await until(
                lambda: service.cycle_count >= count_at + 3,
                RESTART_TIMEOUT_S + 10.0,
                "planning after the freeze",
            )
            t = time.time()
            await asyncio.sleep(4 * ping_s)
            assert rx.pings(t, time.time()) >= 3
            assert service.status()["watchdog"]["fed"]

            # 4. The event loop blocked: nothing can ping, by construction.
            t = time.time()
            time.sleep(6 * ping_s)  # blocking the loop (and the daemon on it) is the point
            blocked_end = time.time()
            await asyncio.sleep(4 * ping_s)
            assert rx.pings(t + 0.01, blocked_end) == 0
            assert rx.pings(blocked_end, time.time()) >= 2
    assert rx.messages[0][1] == "READY=1" and rx.messages[-1][1] == "STOPPING=1"


def test_cycle_timeout_is_read_and_checked(short_dir: Path) -> None:
    path = write_config(short_dir)
    default = load_config(path).planner
    assert default.cycle_timeout_s is None  # not set: 3 Δt of vehicle time
    assert default.cycle_timeout_wall_s(1.0, 1.0) == pytest.approx(3.0)
    assert default.cycle_timeout_wall_s(2.0, 1.0) == pytest.approx(6.0)
    # 3 Δt at time scale 5 is 0.6 s of wall clock, but compute does not speed up: the floor.
    assert default.cycle_timeout_wall_s(1.0, 5.0) == MIN_CYCLE_TIMEOUT_WALL_S
    text = BASE.replace("seed: 1 ", "seed: 1\n  cycle_timeout_s: 20 ").replace(
        "time_scale: 1.0", "time_scale: 5.0"
    )
    c = load_config(write_config(short_dir, text))
    assert c.planner.cycle_timeout_s == 20.0  # vehicle seconds, like dt_s
    assert c.planner.cycle_timeout_wall_s(c.dt_s, c.time_scale) == pytest.approx(4.0)
    bad = write_config(short_dir, BASE.replace("seed: 1 ", "seed: 1\n  cycle_timeout_s: 0 "))
    with pytest.raises(ConfigError, match=r"planner\.cycle_timeout_s: must be >"):
        load_config(bad)
