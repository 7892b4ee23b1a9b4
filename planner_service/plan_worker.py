"""The RHC planner in a child process, so that planning and the MAVLink event loop never share
the GIL, and every wait on it has a deadline.

The optimiser is thousands of small numpy calls; in a thread each one takes the GIL back from
the event loop, so the loop's answers to mission requests wait and the plan itself slows down
(measured: 46 ms a cycle in a thread next to the loop, 30 ms alone). In a child process started
with ``spawn`` (no inherited threads or sockets) the plan runs on its own core; the parent only
sends the snapshot and receives the plan through a pipe. The child keeps the planner, and so the
warm start from the previous cycle, between calls. The event loop itself sends the snapshot and
awaits the answer on the pipe (``step_async``): a thread waiting for the child instead would
cost two more wake-ups per cycle, and after each it would wait for the GIL while the loop holds
it (up to the 5 ms switch interval each way).

Faults (each counted in ``PlannerStats``, each costing only the cycle it happens in):
- no answer within ``timeout_s`` (a deadlock, a BLAS hang, SIGSTOP): the child is SIGKILLed (which
  also ends a stopped process) and reaped, ``PlannerTimeout`` is raised;
- the child died (``PlannerCrashed``): reaped;
- the planner raised inside the child (``PlannerFailed``): the child lives on, nothing restarts.
A spawn start takes 1-3 s (imports), many Δt, so a spare child is started ahead and stands by:
after a timeout or a death it serves the next cycle, and a new spare starts in a background
thread. Should no spare be ready (two faults within a start's time), every ``step`` raises
``PlannerRestarting`` at once until a child is: a snapshot that waited for a start would be
planned seconds stale. A child not ready within ``restart_timeout_s`` is killed
(``restart_failures``) and the next ``step`` starts another.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing as mp
import os
import pickle
import socket
import struct
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any

from planner_service.config import PlannerConfig
from planner_service.planning.rhc import CyclePlan, RhcPlanner
from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot
from planner_service.runtime import tune_for_planning
from swarm_common.scenario import PlannerParams, Rules

log = logging.getLogger(__name__)

START_TIMEOUT_S = 180.0
"""The first start, before the daemon reports READY (systemd's TimeoutStartSec covers it). On a
cold kernel cache (a fresh install without ``planner-service compile``) the child compiles the
cost kernels first: about 40 s on the shared 2-core machine."""
RESTART_TIMEOUT_S = 30.0
"""A child started mid-engagement (spare or replacement) must say ready within this: imports and
the warm-up plan take seconds on a loaded 2-core machine (docs/performance.md); more than this
is a hang of its own. It loads the kernels its predecessor compiled."""
REAP_TIMEOUT_S = 5.0
"""Joining a SIGKILLed child: the kernel ends it at once (stopped or not), so this never runs out
in practice; it only keeps the wait bounded."""


@dataclass(frozen=True)
class PlannerSpec:
    """Everything needed to build the same RhcPlanner in another process."""

    rules: Rules
    params: PlannerParams
    speed_mps: float
    area_half_width_km: float
    seed: int
    turn_rate_dps: float | None = None  # the vehicles'; None: the rules' default
    pins: tuple[tuple[str, str], ...] = ()  # under auto: (UAV, enemy) named in the file
    # Wall seconds a plan may search from when the child receives the snapshot (anytime: the
    # best plan found by then); None: the full budget (offline, reproducible).
    budget_s: float | None = None

    @classmethod
    def of(cls, p: PlannerConfig, budget_s: float | None = None) -> PlannerSpec:
        return cls(p.rules, p.params, p.speed_mps, p.area_half_width_km, p.seed, p.turn_rate_dps,
                   p.pins, budget_s)  # fmt: skip

    def build(self) -> RhcPlanner:
        return RhcPlanner(
            self.rules, self.params, self.speed_mps, self.area_half_width_km, seed=self.seed,
            turn_rate_dps=self.turn_rate_dps, pins=dict(self.pins),
        )  # fmt: skip


class PlannerError(RuntimeError):
    """No plan this cycle; the vehicles keep the missions they hold."""


class PlannerCrashed(PlannerError):
    """The planning process died (or did not start)."""


class PlannerFailed(PlannerError):
    """The planner raised inside the child; the child lives on."""


class PlannerRestarting(PlannerError):
    """A fresh planning process is starting; this cycle is skipped rather than waiting for it."""


class PlannerTimeout(PlannerError):
    """No answer within the cycle deadline: the child was killed."""

    def __init__(self, message: str, waited_s: float) -> None:
        super().__init__(message)
        self.waited_s = waited_s


@dataclass
class PlannerRestart:
    """One replacement of the planning process, as ``status`` shows it."""

    cycle: int | None  # the cycle that found the fault
    reason: str  # timeout | crash | cancelled (a step abandoned) | down (a replacement failed)
    at_unix: float
    waited_s: float | None  # how long that cycle waited before the kill (timeouts)
    old_pid: int | None
    old_exitcode: int | None  # -9 when it was killed
    new_pid: int | None = None
    ready_after_s: float | None = None  # None while starting, or when it failed
    failed: str | None = None


@dataclass
class PlannerStats:
    timeouts: int = 0
    crashes: int = 0
    errors: int = 0
    restarts: int = 0  # replacements begun
    restart_failures: int = 0
    skipped: int = 0  # steps refused while a replacement was starting
    last_restart: PlannerRestart | None = None


def warm_up(spec: PlannerSpec, strict: bool = False) -> None:
    """One throwaway plan of a made-up 2 v 2: whatever a first plan pays once (lazy imports,
    loading or compiling the JIT kernels: 1.1-1.7 s from numba's cache, about 40 s without,
    against 150 ms for the second plan) is paid before a cycle deadline runs, not inside the
    first cycle's. A child does this before it says it is ready; ``planner-service compile``
    does it ahead of the first start. The real planner is built afterwards, so its warm start
    is untouched. ``strict``: raise what the plan raises (a child leaves that to the real
    plans, which report it)."""
    h = spec.area_half_width_km / 2.0
    own = tuple(OwnState(f"w{i}", -h, y, 0.0, f"e{i}") for i, y in enumerate((-h / 4, h / 4)))
    enemies = tuple(EnemyState(f"e{i}", h, y) for i, y in enumerate((-h / 4, h / 4)))
    try:
        spec.build().step(Snapshot(0.0, own, enemies))
    except Exception:
        if strict:
            raise


@dataclass(frozen=True)
class StepTiming:
    """Where one ``step``'s wall time went (ms). The child stamps with ``time.perf_counter``,
    which on Linux is CLOCK_MONOTONIC, one clock for every process, so the parent can subtract
    the child's stamps from its own."""

    total_ms: float  # the parent's send -> the plan unpickled in the parent
    to_child_ms: float  # pickle, pipe, the child waking, unpickle: until its step begins
    child_step_ms: float  # ``RhcPlanner.step`` inside the child (what an offline step times)
    child_step_cpu_ms: float  # the CPU time of that step; the rest it waited for a core
    back_ms: float  # the child's pickle and send, the parent waking, its unpickle


def _serve(spec: PlannerSpec, conn: Connection) -> None:
    """Child process: plan every snapshot received until the pipe closes. Each answer is
    ``(plan or PlannerFailed, step began, step ended, the step's CPU s)`` for ``StepTiming``."""
    tune_for_planning()
    warm_up(spec)
    planner = spec.build()
    conn.send("ready")
    while True:
        try:
            snapshot = conn.recv()
        except EOFError:
            return
        deadline = None if spec.budget_s is None else time.monotonic() + spec.budget_s
        began, cpu = time.perf_counter(), time.thread_time()
        answer: CyclePlan | PlannerFailed
        try:
            answer = planner.step(snapshot, deadline)
        except Exception as exc:  # the parent logs it; this cycle is lost, not the daemon
            answer = PlannerFailed(f"{type(exc).__name__}: {exc}")
        conn.send((answer, began, time.perf_counter(), time.thread_time() - cpu))


@dataclass
class _Child:
    proc: BaseProcess
    conn: Connection
    _sock: socket.socket | None = None

    @property
    def pid(self) -> int:
        assert self.proc.pid is not None  # set by start()
        return self.proc.pid

    def sock(self) -> socket.socket:
        """The pipe's parent end for the event loop, non-blocking. Made once the child serves:
        O_NONBLOCK is shared by every descriptor of the pipe's end, and the blocking reads of
        ``_wait_ready`` (in a starter thread) must not see it."""
        if self._sock is None:
            self._sock = socket.socket(fileno=os.dup(self.conn.fileno()))
            self._sock.setblocking(False)
        return self._sock

    def close_pipe(self) -> None:
        """Both descriptors of the parent's end: the child sees EOF once both are closed."""
        if self._sock is not None:
            self._sock.close()
        self.conn.close()

    def kill(self) -> int | None:
        """SIGKILL (which ends a stopped process too), reap, close the pipe: the exit code."""
        self.close_pipe()
        self.proc.kill()
        self.proc.join(REAP_TIMEOUT_S)
        return self.proc.exitcode


_HEADER = struct.Struct("!i")  # multiprocessing.Connection's framing, which the child reads


async def _exchange(sock: socket.socket, snapshot: Snapshot) -> Any:
    """Send one snapshot and read one answer, as ``Connection.send``/``recv`` frame them, on the
    event loop: it waits for the pipe to be readable and never blocks on a partial message."""
    loop = asyncio.get_running_loop()
    payload = pickle.dumps(snapshot, protocol=pickle.HIGHEST_PROTOCOL)
    await loop.sock_sendall(sock, _HEADER.pack(len(payload)) + payload)
    (size,) = _HEADER.unpack(await _read_exactly(loop, sock, _HEADER.size))
    if size < 0:  # the 8-byte length of a message over 2 GiB: never a plan
        raise OSError(f"unexpected frame from the planning process (size {size})")
    return pickle.loads(await _read_exactly(loop, sock, size))


async def _read_exactly(loop: asyncio.AbstractEventLoop, sock: socket.socket, n: int) -> bytearray:
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = await loop.sock_recv_into(sock, view[got:])
        if k == 0:
            raise EOFError("the planning process closed its pipe")
        got += k
    return buf


class PlannerProcess:
    """``await step_async(snapshot) -> CyclePlan`` answered by a child process within
    ``timeout_s``, from one event loop (``step``: the same, blocking, for callers without one).

    A second child, started, warmed up and idle, stands by (``spare_pid``): a replacement takes
    over the next cycle instead of seconds of imports and warm-up later, at the price of one
    idle process (measured 162 MB resident, 67 MB of it anonymous, with the JIT-compiled cost).
    """

    def __init__(
        self,
        spec: PlannerSpec,
        timeout_s: float = 30.0,
        restart_timeout_s: float = RESTART_TIMEOUT_S,
    ) -> None:
        self._spec = spec
        self.timeout_s = timeout_s
        self.restart_timeout_s = restart_timeout_s
        self._ctx = mp.get_context("spawn")
        # Guards the fields below; never held while waiting on a child.
        self._lock = threading.Lock()
        self._active: _Child | None = None  # serves step()
        self._spare: _Child | None = None  # ready and idle
        self._starting: _Child | None = None  # spawned, not ready yet; _starter waits for it
        self._starter: threading.Thread | None = None
        self._pending: PlannerRestart | None = None  # a replacement waiting for _starting
        self._pending_since = 0.0
        self._stopped = False
        self.stats = PlannerStats()
        self.last_timing: StepTiming | None = None  # of the last step that was answered

    # --- what status shows -----------------------------------------------------------------

    @property
    def pid(self) -> int | None:
        """The serving child's pid."""
        child = self._active
        return None if child is None else child.pid

    @property
    def spare_pid(self) -> int | None:
        """The standby child's pid, ready or still starting."""
        child = self._spare or (self._starting if self._active is not None else None)
        return None if child is None else child.pid

    @property
    def spare_ready(self) -> bool:
        return self._spare is not None

    @property
    def pids(self) -> tuple[int, ...]:
        """Every child alive or starting."""
        children = (self._active, self._spare, self._starting)
        return tuple(c.pid for c in children if c is not None)

    @property
    def state(self) -> str:
        if self._stopped:
            return "stopped"
        if self._active is not None:
            return "running"
        return "restarting" if self._starting is not None else "down"

    # --- lifecycle -------------------------------------------------------------------------

    def start(self) -> None:
        """Start the serving child, then the spare, and wait for each (up to START_TIMEOUT_S);
        PlannerCrashed if the serving one does not come up. One after the other: a first start
        on a cold kernel cache compiles for tens of seconds, and two children compiling at once
        on a small companion computer would each take twice as long; the spare then loads what
        the first compiled."""
        with self._lock:
            self._stopped = False
            active = self._spawn()
            self._starting = active  # so that stop() can end it
        error = self._wait_ready(active, START_TIMEOUT_S)  # (killed on error)
        if error is not None:
            with self._lock:
                self._starting = None
            raise PlannerCrashed(f"the planning process did not start: {error}")
        with self._lock:
            spare = self._spawn()
            self._starting = spare
        spare_error = self._wait_ready(spare, START_TIMEOUT_S)
        with self._lock:
            self._starting = None
            self._active = active
            if spare_error is None:
                self._spare = spare
        if spare_error is not None:  # not fatal: the next step starts another
            self.stats.restart_failures += 1
            log.error("spare planning process did not start: %s", spare_error)

    def stop(self) -> None:
        """End every child (bounded: no wait on a hung one)."""
        with self._lock:
            self._stopped = True
            starting, starter = self._starting, self._starter
            active, spare = self._active, self._spare
            self._active = self._spare = None
        if starting is not None:
            starting.proc.kill()  # the starter's wait returns at once and reaps it
        if starter is not None:
            starter.join(REAP_TIMEOUT_S)
        if spare is not None:
            spare.kill()
        if active is not None:
            active.close_pipe()  # a healthy child sees EOF and returns
            active.proc.join(timeout=1.0)
            if active.proc.is_alive():  # hung or stopped: it will not read the EOF
                active.kill()

    # --- one cycle -------------------------------------------------------------------------

    def step(self, snapshot: Snapshot, cycle: int | None = None) -> CyclePlan:
        """``step_async`` on an event loop of its own: for callers that have none."""
        return asyncio.run(self.step_async(snapshot, cycle))

    async def step_async(self, snapshot: Snapshot, cycle: int | None = None) -> CyclePlan:
        """The plan for ``snapshot``, or a PlannerError within ``timeout_s``."""
        label = "" if cycle is None else f"cycle {cycle}: "
        with self._lock:
            self._ensure_spare()  # after a start failed: one try per cycle
            child = self._active
            if child is None:
                self.stats.skipped += 1
                raise PlannerRestarting(f"{label}a new planning process is starting")
        # Only this loop uses the serving pipe; the lock stays free meanwhile.
        t = time.perf_counter()
        try:
            # The snapshot pickles to under 1 kB (4 v 4) against the pipe's buffer, and at most
            # one is ever unread, so the send does not wait on a child that stopped reading.
            reply = await asyncio.wait_for(_exchange(child.sock(), snapshot), self.timeout_s)
        except TimeoutError:
            waited = time.perf_counter() - t
            # Kill, reap and spawn take milliseconds, in a thread so that the loop serves on.
            await asyncio.to_thread(self._replace, child, cycle, "timeout", waited)
            raise PlannerTimeout(
                f"{label}no plan within {self.timeout_s:.3g} s (waited {waited:.3f} s): "
                f"planning process {child.pid} killed",
                waited,
            ) from None
        except (EOFError, OSError) as exc:
            await asyncio.to_thread(self._replace, child, cycle, "crash", None)
            raise PlannerCrashed(f"{label}the planning process died ({exc})") from exc
        except asyncio.CancelledError:
            # Its answer may still come and would be read as the next snapshot's: the pipe is
            # out of step, so this child is replaced like a hung one.
            self._replace(child, cycle, "cancelled", None)
            raise
        received = time.perf_counter()
        answer, began, ended, cpu_s = reply
        self.last_timing = StepTiming(
            total_ms=(received - t) * 1000.0,
            to_child_ms=(began - t) * 1000.0,
            child_step_ms=(ended - began) * 1000.0,
            child_step_cpu_ms=cpu_s * 1000.0,
            back_ms=(received - ended) * 1000.0,
        )
        if isinstance(answer, PlannerFailed):
            self.stats.errors += 1
            raise PlannerFailed(f"{label}{answer}")
        if not isinstance(answer, CyclePlan):
            self.stats.errors += 1
            raise PlannerFailed(f"{label}unexpected answer from the planning process: {answer!r}")
        return answer

    # --- replacement -----------------------------------------------------------------------

    def _replace(self, child: _Child, cycle: int | None, reason: str, waited: float | None) -> None:
        """Kill and reap the serving child, then serve with the spare (or, without one, with
        the next child that comes up)."""
        t = time.monotonic()
        exitcode = child.kill()
        with self._lock:
            if self._active is child:
                self._active = None
            if reason == "timeout":
                self.stats.timeouts += 1
            elif reason == "crash":
                self.stats.crashes += 1
            record = PlannerRestart(cycle, reason, time.time(), waited, child.pid, exitcode)
            self.stats.restarts += 1
            self.stats.last_restart = record
            if self._stopped:
                return
            spare, self._spare = self._spare, None
            if spare is not None and spare.proc.is_alive():
                self._active = spare
                record.new_pid = spare.pid
                record.ready_after_s = round(time.monotonic() - t, 3)
            else:
                if spare is not None:  # died while it waited
                    spare.kill()
                self._pending, self._pending_since = record, t
            self._ensure_spare()
        log.warning(
            "planning process %d killed after a %s (cycle %s, exit %s): %s",
            child.pid,
            reason,
            cycle,
            exitcode,
            "the spare serves"
            if record.new_pid is not None
            else "no spare ready, cycles are skipped until a new one starts",
        )

    def _ensure_spare(self) -> None:
        """With the lock held: start a child in the background unless one is ready or starting."""
        if self._stopped or self._spare is not None or self._starting is not None:
            return
        child = self._spawn()  # fork+exec only: milliseconds; the imports run in the child
        self._starting = child
        self._starter = threading.Thread(
            target=self._await_start, args=(child,), name="planner-start", daemon=True
        )
        self._starter.start()

    def _await_start(self, child: _Child) -> None:
        error = self._wait_ready(child, self.restart_timeout_s)  # kills and reaps on error
        unwanted = False
        with self._lock:
            self._starting = self._starter = None
            if self._stopped:
                unwanted = error is None
            elif error is not None:
                self.stats.restart_failures += 1
                if self._pending is not None:
                    self._pending.failed = error
            elif self._active is None:
                self._active = child
                if self._pending is not None:
                    self._pending.new_pid = child.pid
                    self._pending.ready_after_s = round(time.monotonic() - self._pending_since, 3)
                    self._pending = None
                self._ensure_spare()  # and a spare behind it
            else:
                self._spare = child
        if unwanted:  # stop() ran while it started
            child.kill()
        elif error is not None:
            log.error("new planning process %d did not start: %s", child.pid, error)

    def _spawn(self) -> _Child:
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(
            target=_serve, args=(self._spec, child), name="planner", daemon=True
        )
        proc.start()
        child.close()
        return _Child(proc, parent)

    @staticmethod
    def _wait_ready(child: _Child, timeout_s: float) -> str | None:
        """None once the child said "ready"; else why not (the child is then killed)."""
        try:
            if child.conn.poll(timeout_s):
                if child.conn.recv() == "ready":
                    return None
                error = "unexpected first message"
            else:
                error = f"not ready within {timeout_s:g} s"
        except (EOFError, OSError):
            error = "it exited"
        exitcode = child.kill()
        return f"{error} (exit {exitcode})"
