"""The planner in its child process: it answers like the planner in this one, within a deadline.

Every wait in ``PlannerProcess`` has a deadline and every failure a counter: a child that does not
answer in time is SIGKILLed (which works on a SIGSTOPped one) and the spare started beside it
serves the next step; a dead child likewise; and no ``step`` ever waits for a child to start.
Where a test needs a child not to be ready yet it SIGSTOPs it, rather than trusting its imports
to be slow.
"""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import os
import signal
import socket
import threading
import time

import numpy as np
import pytest

from planner_service.plan_worker import (
    RESTART_TIMEOUT_S,
    PlannerCrashed,
    PlannerFailed,
    PlannerProcess,
    PlannerRestarting,
    PlannerSpec,
    PlannerTimeout,
    _exchange,
)
from planner_service.planning.rhc import RhcPlanner

# Timing bounds (deadlines, timeouts) that another test's CPU load beside it could break: run
# alone, after the parallel part of the suite (Makefile, test).
pytestmark = pytest.mark.serial

SLACK_S = 2.0
"""On top of a deadline: the kill and reap take ms; the shared 2-core machine is often busy."""
READY_WITHIN_S = 60.0
"""A spawned child imports the planner and plans a warm-up: 7-10 s measured here at load 3-4; the
generous bound only stops a broken test from hanging."""


def spec_of(paper) -> PlannerSpec:  # type: ignore[no-untyped-def]
    return PlannerSpec(paper.rules, paper.planner, paper.speed_mps, paper.area_half_width_km, 7)


def wait_for(cond, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + READY_WITHIN_S
    while not cond():
        assert time.monotonic() < deadline, what
        time.sleep(0.02)


def planner_children() -> list[mp.process.BaseProcess]:
    return [p for p in mp.active_children() if p.name == "planner"]


def test_child_process_plans_the_same_as_in_process(paper, snapshot0):  # type: ignore[no-untyped-def]
    here = RhcPlanner(paper.rules, paper.planner, paper.speed_mps, paper.area_half_width_km, 7)
    worker = PlannerProcess(spec_of(paper), timeout_s=30.0)
    worker.start()
    try:
        assert worker.state == "running" and worker.spare_ready
        assert worker.pid is not None and worker.spare_pid not in (None, worker.pid)
        assert worker.last_timing is None
        assert worker.step(snapshot0).plans == here.step(snapshot0).plans
        # The child keeps its state (the warm start) between calls, as the local one does.
        t = time.perf_counter()
        assert worker.step(snapshot0).plans == here.step(snapshot0).plans
        wall_ms = (time.perf_counter() - t) * 1000.0
        # The child's stamps are on the parent's clock: each leg is positive and they add up
        # to no more than the parent saw (which includes the local plan after it).
        timing = worker.last_timing
        assert timing is not None
        assert timing.to_child_ms > 0 and timing.child_step_ms > 0 and timing.back_ms > 0
        assert timing.total_ms < wall_ms
        # One thread's CPU time, at most its wall time: thread_time and perf_counter are two
        # clocks, read one after the other, so allow them 1 ms (CI saw CPU 4 us above wall).
        assert 0 < timing.child_step_cpu_ms <= timing.child_step_ms + 1.0
    finally:
        worker.stop()
    assert worker.pid is None and worker.state == "stopped"
    assert planner_children() == []


def test_a_step_past_its_deadline_raises_promptly_kills_the_child_and_the_next_plans(  # type: ignore[no-untyped-def]
    paper, snapshot0
):
    timeout_s = 3.0  # the daemon's floor; a warmed child plans this in 0.15-2 s here (load 0-11)
    worker = PlannerProcess(spec_of(paper), timeout_s=timeout_s)
    worker.start()
    try:
        first = worker.step(snapshot0)
        old, spare = worker.pid, worker.spare_pid
        assert old is not None and spare is not None and worker.spare_ready
        os.kill(old, signal.SIGSTOP)  # hung: it holds the snapshot and never answers
        t = time.monotonic()
        with pytest.raises(PlannerTimeout) as info:
            worker.step(snapshot0, cycle=7)
        waited = time.monotonic() - t
        assert timeout_s <= waited < timeout_s + SLACK_S
        assert info.value.waited_s >= timeout_s and "cycle 7" in str(info.value)
        st = worker.stats
        assert (st.timeouts, st.crashes, st.errors, st.restarts) == (1, 0, 0, 1)
        r = st.last_restart
        assert r is not None and r.cycle == 7 and r.reason == "timeout"
        assert r.old_pid == old and r.old_exitcode == -signal.SIGKILL  # SIGKILL ends a stopped one
        assert r.waited_s is not None and r.waited_s >= timeout_s
        # The spare serves at once: the very next step plans, and nothing was skipped.
        assert worker.state == "running" and worker.pid == spare == r.new_pid
        assert r.ready_after_s is not None and r.ready_after_s < SLACK_S
        # A fresh planner with the same seed: the same plan as the first child's first.
        assert worker.step(snapshot0, cycle=8).plans == first.plans
        assert st.skipped == 0
        # ... and a new spare stands by again.
        wait_for(lambda: worker.spare_ready, "a new spare")
        assert worker.spare_pid not in (None, old, spare)
        assert (st.timeouts, st.restarts, st.restart_failures) == (1, 1, 0)
    finally:
        worker.stop()
    assert planner_children() == []


def test_a_dead_child_is_counted_and_replaced_without_waiting(paper, snapshot0):  # type: ignore[no-untyped-def]
    worker = PlannerProcess(spec_of(paper), timeout_s=30.0)
    worker.start()
    try:
        first = worker.step(snapshot0)
        old, spare = worker.pid, worker.spare_pid
        assert old is not None
        os.kill(old, signal.SIGKILL)
        t = time.monotonic()
        with pytest.raises(PlannerCrashed):
            worker.step(snapshot0, cycle=3)
        # Found dead through the pipe, not by waiting out the 30 s deadline.
        assert time.monotonic() - t < SLACK_S
        st = worker.stats
        assert (st.crashes, st.timeouts, st.restarts) == (1, 0, 1)
        r = st.last_restart
        assert r is not None and r.cycle == 3 and r.reason == "crash"
        assert r.old_pid == old and r.old_exitcode == -signal.SIGKILL
        assert worker.pid == spare
        assert worker.step(snapshot0).plans == first.plans
    finally:
        worker.stop()
    assert planner_children() == []


def test_without_a_spare_ready_steps_are_skipped_until_a_child_starts(paper, snapshot0):  # type: ignore[no-untyped-def]
    worker = PlannerProcess(spec_of(paper), timeout_s=30.0)
    worker.start()
    try:
        first = worker.pid
        assert first is not None
        os.kill(first, signal.SIGKILL)
        with pytest.raises(PlannerCrashed):
            worker.step(snapshot0, cycle=1)
        second, starting = worker.pid, worker.spare_pid
        assert second is not None and starting is not None and not worker.spare_ready
        os.kill(starting, signal.SIGSTOP)  # the new spare cannot be ready before SIGCONT
        os.kill(second, signal.SIGKILL)  # a second fault before it is
        with pytest.raises(PlannerCrashed):
            worker.step(snapshot0, cycle=2)
        assert worker.state == "restarting" and worker.pid is None
        t = time.monotonic()
        with pytest.raises(PlannerRestarting):
            worker.step(snapshot0, cycle=3)
        assert time.monotonic() - t < 0.5  # refused at once, it does not wait for the start
        st = worker.stats
        assert (st.crashes, st.restarts, st.skipped) == (2, 2, 1)
        r = st.last_restart
        assert r is not None and r.cycle == 2 and r.new_pid is None and r.ready_after_s is None
        os.kill(starting, signal.SIGCONT)
        wait_for(lambda: worker.state == "running", "the replacement")
        assert worker.pid == starting == r.new_pid
        assert r.ready_after_s is not None and r.ready_after_s > 0
        assert worker.step(snapshot0, cycle=4).feasible
        wait_for(lambda: worker.spare_ready, "a spare behind it")
    finally:
        worker.stop()
    assert planner_children() == []


def test_a_planner_error_is_counted_and_the_child_lives_on(paper, snapshot0):  # type: ignore[no-untyped-def]
    worker = PlannerProcess(spec_of(paper), timeout_s=30.0)
    worker.start()
    try:
        pid = worker.pid
        with pytest.raises(PlannerFailed, match="AttributeError"):
            worker.step(None, cycle=1)  # type: ignore[arg-type]
        st = worker.stats
        assert (st.errors, st.crashes, st.timeouts, st.restarts) == (1, 0, 0, 0)
        assert worker.state == "running" and worker.pid == pid
        assert worker.step(snapshot0).feasible
    finally:
        worker.stop()


def test_a_child_that_does_not_come_up_is_killed_and_tried_again(paper, snapshot0):  # type: ignore[no-untyped-def]
    restart_timeout_s = 2.0
    worker = PlannerProcess(spec_of(paper), timeout_s=30.0, restart_timeout_s=restart_timeout_s)
    worker.start()
    try:
        old = worker.pid
        assert old is not None
        os.kill(old, signal.SIGKILL)
        with pytest.raises(PlannerCrashed):
            worker.step(snapshot0, cycle=1)
        starting = worker.spare_pid  # the new spare's pid is known as soon as it is spawned
        assert starting is not None and not worker.spare_ready
        os.kill(starting, signal.SIGSTOP)  # hung during its imports
        t = time.monotonic()
        while starting in worker.pids:
            assert time.monotonic() - t < restart_timeout_s + SLACK_S
            time.sleep(0.02)
        assert time.monotonic() - t >= restart_timeout_s - 0.1
        st = worker.stats
        assert st.restart_failures == 1 and worker.state == "running"
        assert [p.pid for p in planner_children()] == [worker.pid]  # killed and reaped
        # The serving child is unaffected; the next step also starts another spare, given the
        # usual time (its imports and warm-up take far longer than the 2 s above).
        worker.restart_timeout_s = RESTART_TIMEOUT_S
        assert worker.step(snapshot0, cycle=2).feasible
        wait_for(lambda: worker.spare_ready, "another spare")
        assert worker.spare_pid != starting and st.restart_failures == 1
    finally:
        worker.stop()
    assert planner_children() == []


def test_stop_during_a_start_ends_it_and_leaves_no_process(paper, snapshot0):  # type: ignore[no-untyped-def]
    worker = PlannerProcess(spec_of(paper), timeout_s=30.0)
    worker.start()
    pid = worker.pid
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    with pytest.raises(PlannerCrashed):
        worker.step(snapshot0)
    starting = worker.spare_pid
    assert starting is not None and not worker.spare_ready
    os.kill(starting, signal.SIGSTOP)  # it would otherwise make stop() wait for its start
    t = time.monotonic()
    worker.stop()
    assert time.monotonic() - t < SLACK_S
    assert worker.state == "stopped" and worker.pid is None and worker.pids == ()
    assert planner_children() == []


def test_a_step_abandoned_midway_replaces_the_child_so_no_stale_answer_is_read(paper, snapshot0):  # type: ignore[no-untyped-def]
    worker = PlannerProcess(spec_of(paper), timeout_s=30.0)
    worker.start()
    try:
        old = worker.pid
        assert old is not None
        os.kill(old, signal.SIGSTOP)  # it holds the snapshot; its answer would come later

        async def abandon() -> None:
            task = asyncio.create_task(worker.step_async(snapshot0, cycle=1))
            await asyncio.sleep(0.05)  # sent, and waiting for the answer
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task

        asyncio.run(abandon())
        st = worker.stats
        assert (st.restarts, st.timeouts, st.crashes) == (1, 0, 0)
        assert st.last_restart is not None and st.last_restart.reason == "cancelled"
        assert worker.pid not in (None, old) and old not in worker.pids
        # The spare answers this snapshot, as a fresh planner does (it never planned before).
        here = RhcPlanner(paper.rules, paper.planner, paper.speed_mps, paper.area_half_width_km, 7)
        assert worker.step(snapshot0, cycle=2).plans == here.step(snapshot0).plans
    finally:
        worker.stop()
    assert planner_children() == []


def test_the_loop_reads_a_child_answer_larger_than_the_pipe_holds_in_multiprocessing_framing(
    snapshot0,  # type: ignore[no-untyped-def]
):
    """The parent's non-blocking reader against the child's own ``Connection``: an answer far
    larger than the socket buffer arrives in many reads, and what the child sent is what the
    parent gets, after the snapshot went the other way intact."""
    parent, child = mp.Pipe()
    big = (np.arange(2_000_000, dtype=np.float64), 1.0, 2.0, 0.5)  # 16 MB

    def serve() -> None:
        got = child.recv()
        child.send((got, *big))

    server = threading.Thread(target=serve)
    server.start()
    sock = socket.socket(fileno=os.dup(parent.fileno()))
    sock.setblocking(False)
    try:
        echoed, array, *stamps = asyncio.run(_exchange(sock, snapshot0))
    finally:
        server.join()
        sock.close()
        parent.close()
        child.close()
    assert echoed == snapshot0
    assert np.array_equal(array, big[0]) and stamps == [1.0, 2.0, 0.5]
