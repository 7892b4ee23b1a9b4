"""The RHC planner in a child process, so that planning and the MAVLink event loop never share
the GIL.

The optimiser is thousands of small numpy calls; in a thread each one takes the GIL back from
the event loop, so the loop's answers to mission requests wait and the plan itself slows down
(measured: 46 ms a cycle in a thread next to the loop, 30 ms alone). In a child process started
with ``spawn`` (no inherited threads or sockets) the plan runs on its own core; the parent only
sends the snapshot and receives the plan through a pipe. The child keeps the planner, and so the
warm start from the previous cycle, between calls. If the child dies, the next call starts a
fresh one and the error is raised for this cycle only.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import threading
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess

from planner_service.planning.rhc import CyclePlan, RhcPlanner
from planner_service.planning.snapshot import Snapshot
from swarm_common.scenario import PlannerParams, Rules

log = logging.getLogger(__name__)

START_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class PlannerSpec:
    """Everything needed to build the same RhcPlanner in another process."""

    rules: Rules
    params: PlannerParams
    speed_mps: float
    area_half_width_km: float
    seed: int

    def build(self) -> RhcPlanner:
        return RhcPlanner(
            self.rules, self.params, self.speed_mps, self.area_half_width_km, seed=self.seed
        )


class PlannerCrashed(RuntimeError):
    """The planning process died or answered with an error."""


def _serve(spec: PlannerSpec, conn: Connection) -> None:
    """Child process: plan every snapshot received until the pipe closes."""
    planner = spec.build()
    conn.send("ready")
    while True:
        try:
            snapshot = conn.recv()
        except EOFError:
            return
        try:
            conn.send(planner.step(snapshot))
        except Exception as exc:  # the parent logs it; this cycle is lost, not the daemon
            conn.send(PlannerCrashed(f"{type(exc).__name__}: {exc}"))


class PlannerProcess:
    """``step(snapshot) -> CyclePlan`` answered by a child process (blocking; call it from a
    worker thread)."""

    def __init__(self, spec: PlannerSpec) -> None:
        self._spec = spec
        self._ctx = mp.get_context("spawn")
        self._lock = threading.Lock()
        self._proc: BaseProcess | None = None
        self._conn: Connection | None = None

    def start(self) -> None:
        with self._lock:
            self._start()

    def _start(self) -> None:
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(
            target=_serve, args=(self._spec, child), name="planner", daemon=True
        )
        proc.start()
        child.close()
        if not parent.poll(START_TIMEOUT_S) or parent.recv() != "ready":
            proc.kill()
            raise PlannerCrashed("the planning process did not start")
        self._proc, self._conn = proc, parent

    def step(self, snapshot: Snapshot) -> CyclePlan:
        with self._lock:
            if self._conn is None or self._proc is None or not self._proc.is_alive():
                log.warning("planning process not running: starting a new one")
                self._stop()
                self._start()
            assert self._conn is not None
            try:
                self._conn.send(snapshot)
                answer = self._conn.recv()
            except (EOFError, OSError) as exc:
                self._stop()
                raise PlannerCrashed(f"the planning process died: {exc}") from exc
        if isinstance(answer, PlannerCrashed):
            raise answer
        if not isinstance(answer, CyclePlan):
            raise PlannerCrashed(f"unexpected answer from the planning process: {answer!r}")
        return answer

    def stop(self) -> None:
        with self._lock:
            self._stop()

    def _stop(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._proc is not None:
            self._proc.join(timeout=5.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(timeout=5.0)
            self._proc = None
