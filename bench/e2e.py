"""End-to-end latency: position snapshot -> plan -> all four missions ACCEPTED, on loopback.

    python -m bench.e2e [--profile px4|ardupilot|spec] [--iterations N] [--json PATH]
                        [--web-client none|idle|sse|chromium [--alternate N]]

Starts ``uav-sim`` (the paper scenario, real time) as a subprocess and the daemon's ``Service``
in this process (control socket off), waits until every aircraft has been heard, then N times:
take one snapshot, plan it as ``Service._cycle`` does (``PlannerProcess.step_async``: the
planner's child process, whose answer the event loop awaits on the pipe while it goes on serving
the link), submit the four missions and wait for the four MISSION_ACKs. Wall clock with
``time.perf_counter``; the upload tolerance is 0 so that every iteration uploads. Figures (ms):

- ``e2e``: snapshot taken -> last of the 4 MISSION_ACK ACCEPTED (plan included);
- ``plan``: snapshot taken -> plan back on the event loop, what a cycle waits for; split
  (``plan_split_ms``, ``plan_worker.StepTiming``) into ``to_child`` (pickle, pipe, the child
  waking), ``child_step`` (``RhcPlanner.step`` inside the child), ``back`` (the answer's
  pickle, pipe, the loop waking, unpickle) and ``snapshot_and_loop`` (taking the snapshot,
  and the loop's turn from the answer to the awaiting cycle);
- ``upload``: plans ready -> last ACCEPTED (MISSION_COUNT .. MISSION_ACK for 4 vehicles at once);
- ``set_current``: ACCEPTED -> MISSION_CURRENT confirmed, not part of ``e2e``;
plus the event loop's worst blocking while this ran (and over the iterations alone).

The peer, on the same snapshots: a planner built from the same ``PlannerSpec`` in this process,
fed every iteration's snapshot in the same order, so that its state and its plans stay the
child's (``same_plans``). After the iteration and the same pause as before the child's plan, it
plans the snapshot on the loop's thread (``offline_step``), then a copy of it as it was plans
the same snapshot again at once (``offline_warm_step``: the same work back to back, as
``bench.planner`` times it). ``child_vs_offline`` gives ``plan`` and ``child_step`` against
``offline_step``: ratios of p50 and p95 and the median of the per-iteration ratios (paired, so
that the drift of a shared machine's load falls on both alike); ``cpu_ms`` the CPU time of both
steps (``time.thread_time``), so that a child that works more tells from one that waits longer
for a core. A step that fails (a timeout on a loaded machine) is listed in ``planner_errors``
and left out of the figures, and the peer starts afresh as the spare child does. Prints one
JSON document.

``--web-client idle|sse|chromium`` also serves the live map (``planner_service.web``) on a free
loopback port, with no page connected, or one (a separate process reading the event stream, or
headless Chromium rendering it), and hands each iteration's ``CycleRecord`` to the service's
observers as a cycle does, so that the figures include what a connected page costs the daemon.
With ``--alternate N`` the page is sent the state in N iterations, then not in N, and so on, in
one run: ``web.paired`` compares the iterations after each kind (a paired comparison that the
drift of a shared machine's load falls on alike).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import copy
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from bench.browser import headless_chromium
from planner_service.config import WebConfig
from planner_service.demo import SitlProcess, config_for, free_udp_port
from planner_service.plan_worker import PlannerError, PlannerSpec, warm_up
from planner_service.planning.rhc import CyclePlan, RhcPlanner
from planner_service.planning.snapshot import Snapshot
from planner_service.runtime import tune_for_planning
from planner_service.service import CycleMetrics, CycleRecord, LoopProbe, Service
from planner_service.uploader import UploadOutcome
from planner_service.web.server import LiveMapServer
from swarm_common.scenario import load_scenario

PAPER = Path(__file__).resolve().parent.parent / "config" / "scenario-paper.yaml"
PAUSE_S = 0.2
"""Idle before each plan, the child's and the offline one alike (a daemon idles Δt minus the
cycle: the plan always starts on caches the rest of the machine had meanwhile)."""
OFFLINE_SETTLE_S = 0.02


def _stats(xs: list[float]) -> dict[str, float]:
    a = np.array(xs)
    return {
        "p50": round(float(np.percentile(a, 50)), 2),
        "p95": round(float(np.percentile(a, 95)), 2),
        "max": round(float(a.max()), 2),
    }


WEB_CLIENTS = ("none", "idle", "sse", "chromium")


def _record(k: int, service: Service, snap: Snapshot, plan: CyclePlan, plan_ms: float,
            outcomes: list[UploadOutcome]) -> CycleRecord:  # fmt: skip
    """What ``Service._cycle`` hands its observers, for this iteration."""
    r = plan.result
    metrics = CycleMetrics(
        cycle=k, t_s=round(snap.t_s, 3), started_unix=round(time.time(), 3),
        plan_ms=round(plan_ms, 2), upload_ms=round(max(o.upload_ms for o in outcomes), 2),
        planned=len(plan.plans), uploaded=len(outcomes), unchanged=0, pending=0, failed=0,
        retries=sum(o.retries for o in outcomes), bytes_sent=0, overrun_ms=0.0,
        feasible=plan.feasible, cost=None if r is None else round(float(r.cost), 5),
        violation=None if r is None else round(r.total_violation, 5),
        done=tuple(sorted(service.done)), silent=(), coasting=(), lost=(), operator=(),
    )  # fmt: skip
    return CycleRecord(metrics, snap, plan, service._report, tuple(outcomes))


async def measure(
    profile: str, iterations: int, web_client: str = "none", alternate: int = 0
) -> dict[str, Any]:
    scenario = load_scenario(PAPER)
    with tempfile.TemporaryDirectory(prefix="e2e-") as tmp:
        port = free_udp_port()
        config = config_for(
            scenario, port, Path(tmp) / "c.sock", speed=1.0, profile=profile, seed=1
        )
        config = replace(config, planner=replace(config.planner, upload_tolerance_m=0.0))
        sitl = await SitlProcess.start(PAPER, [port], 1.0, profile, Path(tmp) / "t.jsonl", 1)
        service = Service(config, control=False)
        e2e, plan, upload, current, offline_ms, offline_warm_ms = [], [], [], [], [], []
        split: dict[str, list[float]] = {
            "to_child": [], "child_step": [], "back": [], "snapshot_and_loop": []
        }  # fmt: skip
        child_cpu: list[float] = []
        offline_cpu: list[float] = []
        same_plans = True
        planner_errors: list[str] = []  # timeouts on a loaded machine, left out of the figures
        # The peer: the same planner in this process, fed the same snapshots in the same order,
        # so that its state (warm start, random stream) and its plans stay the child's.
        spec = PlannerSpec.of(config.planner)
        tune_for_planning()
        warm_up(spec, strict=True)
        offline = spec.build()
        web: dict[str, Any] = {"client": web_client}
        page: WebPage | None = None
        try:
            await service.start()
            if web_client != "none":
                page = await WebPage.open(service, web_client)
                web["url"] = page.server.url
            while not service.tracks.all_heard():
                await asyncio.sleep(0.05)
            # The loop's worst blocking over the iterations alone, from the service's own probe
            # (a second probe would double the loop's wake-ups while the child plans); the start
            # (planner processes, a browser starting, on a busy machine) is kept apart.
            block_start = service.probe.max_block_ms
            service.probe.max_block_ms = 0.0
            groups: list[bool | None] = []  # did the page get the previous iteration's state
            updated: bool | None = None
            for k in range(iterations):
                t0 = time.perf_counter()
                snap = service.take_snapshot()
                try:
                    cycle = await service.planner.step_async(snap, k)  # as Service._cycle
                except PlannerError as exc:  # as a cycle would: nothing uploaded, go on
                    planner_errors.append(str(exc))
                    # A new child serves from here on, fresh from the spec, and so does the peer.
                    offline = spec.build()
                    await asyncio.sleep(2 * PAUSE_S)
                    continue
                t1 = time.perf_counter()
                timing = service.planner.last_timing
                assert timing is not None
                jobs, _ = service._submit(k, cycle, time.time())
                outcomes = await asyncio.gather(*(j.done for j in jobs))
                t2 = time.perf_counter()
                if any(o.status != "accepted" for o in outcomes) or len(outcomes) != 4:
                    raise RuntimeError(f"iteration {k}: {outcomes}")
                last_ack = max(o.upload_ms for o in outcomes)
                e2e.append((t1 - t0) * 1000.0 + last_ack)
                plan.append((t1 - t0) * 1000.0)
                split["child_step"].append(timing.child_step_ms)
                child_cpu.append(timing.child_step_cpu_ms)
                split["to_child"].append(timing.to_child_ms)
                split["back"].append(timing.back_ms)
                split["snapshot_and_loop"].append((t1 - t0) * 1000.0 - timing.total_ms)
                upload.append(last_ack)
                current.append((t2 - t1) * 1000.0 - last_ack)
                # What a page costs shows in the next iteration: the message is built, sent and
                # drawn after this one's uploads, in the pause (as between a daemon's cycles).
                groups.append(updated)
                updated = not alternate or (k // alternate) % 2 == 0
                if updated:
                    record = _record(k, service, snap, cycle, (t1 - t0) * 1000.0, outcomes)
                    for observe in service.observers:  # as at the end of a cycle
                        observe(record)
                await asyncio.sleep(PAUSE_S)
                ms, cpu_ms, warm_ms, same = await _offline_step(offline, snap, cycle, service.probe)
                offline_ms.append(ms)
                offline_cpu.append(cpu_ms)
                offline_warm_ms.append(warm_ms)
                same_plans = same_plans and same
                await asyncio.sleep(PAUSE_S - OFFLINE_SETTLE_S)
            block_iterations = service.probe.max_block_ms
            block = max(block_start, block_iterations)
        finally:
            if page is not None:
                web.update(await page.close())
            await service.stop()
            await sitl.stop()
    if alternate and web_client != "none":
        web["paired"] = _paired(e2e, groups)
    return {
        "profile": profile,
        "iterations": iterations,
        "e2e_ms": _stats(e2e),
        "plan_ms": _stats(plan),
        "plan_first_ms": round(plan[0], 2),  # the first plan after the child's warm-up
        "plan_split_ms": {part: _stats(xs) for part, xs in split.items()},
        "offline_step_ms": _stats(offline_ms),
        "cpu_ms": {
            "child_step": _stats(child_cpu),
            "offline_step": _stats(offline_cpu),
            "child_vs_offline_paired_median_ratio": _paired_ratio(child_cpu, offline_cpu),
        },
        "offline_warm_step_ms": _stats(offline_warm_ms),
        "offline_cold_vs_warm_paired_median_ratio": _paired_ratio(offline_ms, offline_warm_ms),
        "child_vs_offline": _ratios(plan, split["child_step"], offline_ms),
        "same_plans": same_plans,
        "planner_errors": planner_errors,
        "upload_ms": _stats(upload),
        "set_current_ms": _stats(current),
        "loop_max_block_ms": round(block, 2),
        "loop_max_block_iterations_ms": round(block_iterations, 2),
        "web": web,
    }


async def _offline_step(
    planner: RhcPlanner, snap: Snapshot, child_plan: CyclePlan, probe: LoopProbe
) -> tuple[float, float, float, bool]:
    """The offline step of ``snap`` in this process after the pause (ms; and its CPU ms), the
    same step again at
    once on a copy of the planner as it was (ms: what a back-to-back loop such as
    ``bench.planner`` times), and whether it planned what the child did. Both block the event
    loop, in the pause between iterations, so that nothing competes with them for the GIL; the
    loop probe is then told to forget that block, which is the bench's, not the daemon's."""
    before = probe.max_block_ms
    twin = copy.deepcopy(planner)
    t, cpu = time.perf_counter(), time.thread_time()
    mine = planner.step(snap)
    t1, cpu = time.perf_counter(), time.thread_time() - cpu
    again = twin.step(snap)
    t2 = time.perf_counter()
    await asyncio.sleep(OFFLINE_SETTLE_S)  # the probe's late wake-up after the block
    probe.max_block_ms = before
    if again.plans != mine.plans:
        raise RuntimeError("the copied planner planned otherwise: the warm figure is not paired")
    return (t1 - t) * 1000.0, cpu * 1000.0, (t2 - t1) * 1000.0, mine.plans == child_plan.plans


def _ratios(plan: list[float], child_step: list[float], offline: list[float]) -> dict[str, float]:
    """The plan as a cycle waits for it, and the step inside the child, each against the
    offline step of the same snapshot: ratios of the percentiles and the median of the
    per-iteration ratios (paired: the drift of a shared machine falls on both alike)."""
    out: dict[str, float] = {}
    for name, xs in (("plan", plan), ("child_step", child_step)):
        a, b = np.array(xs), np.array(offline)
        for q in (50, 95):
            out[f"{name}_p{q}_ratio"] = round(float(np.percentile(a, q) / np.percentile(b, q)), 3)
        out[f"{name}_paired_median_ratio"] = _paired_ratio(xs, offline)
    return out


def _paired_ratio(xs: list[float], ys: list[float]) -> float:
    return round(float(np.median(np.array(xs) / np.array(ys))), 3)


def _paired(e2e: list[float], groups: list[bool | None]) -> dict[str, Any]:
    """e2e of the iterations after one whose state went to the page, and of those after one
    whose did not: alternated in blocks within one run, so that a busy machine's drift (other
    work coming and going over minutes) falls on both alike."""
    on = [x for x, g in zip(e2e, groups, strict=True) if g is True]
    off = [x for x, g in zip(e2e, groups, strict=True) if g is False]
    out: dict[str, Any] = {"with_updates": _stats(on), "without_updates": _stats(off)}
    for q in ("p50", "p95"):
        out[f"{q}_ratio"] = round(out["with_updates"][q] / out["without_updates"][q], 3)
    return out


class WebPage:
    """The live map served from the bench's service, with one page reading it."""

    def __init__(self, server: LiveMapServer, kind: str) -> None:
        self.server = server
        self.kind = kind
        self._reader: asyncio.subprocess.Process | None = None
        self._browser: contextlib.ExitStack | None = None

    @classmethod
    async def open(cls, service: Service, kind: str) -> WebPage:
        page = cls(LiveMapServer(service, WebConfig(port=0)), kind)
        await page.server.start()
        if kind == "sse":
            page._reader = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "bench.sse_client", page.server.url,
                stdout=asyncio.subprocess.PIPE,
            )  # fmt: skip
        elif kind == "chromium":
            page._browser = await asyncio.to_thread(page._load_in_chromium)
        deadline = time.monotonic() + 30.0
        while kind != "idle" and not page.server.hub.clients:  # connected before iteration 0
            if time.monotonic() > deadline:
                raise RuntimeError(f"no {kind} page connected to {page.server.url}")
            await asyncio.sleep(0.05)
        return page

    def _load_in_chromium(self) -> contextlib.ExitStack:
        stack = contextlib.ExitStack()
        driver = stack.enter_context(headless_chromium())
        driver.get(self.server.url)
        return stack

    async def close(self) -> dict[str, Any]:
        hub = self.server.hub
        out: dict[str, Any] = {
            "messages_built": hub.built,
            "build_ms_mean": round(hub.build_ms_total / hub.built, 3) if hub.built else None,
            "build_ms_max": round(hub.build_ms_max, 3),
        }
        out["dropped"] = sum(c.dropped for c in self.server.hub.clients)
        if self._reader is not None:
            self._reader.terminate()
            stdout, _ = await self._reader.communicate()
            messages, size = (int(v) for v in stdout.split())
            out.update({"messages_received": messages, "bytes_received": size})
        if self._browser is not None:
            await asyncio.to_thread(self._browser.close)
        await self.server.stop()
        return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.e2e", description=__doc__.split("\n")[0])
    p.add_argument("--profile", choices=("px4", "ardupilot", "spec"), action="append")
    p.add_argument("--iterations", type=int, default=40)
    p.add_argument("--json", type=Path)
    p.add_argument(
        "--web-client",
        choices=WEB_CLIENTS,
        default="none",
        help="serve the live map with this page connected (default: no live map)",
    )
    p.add_argument(
        "--alternate",
        type=int,
        default=0,
        metavar="N",
        help="with --web-client: the page gets the state in N iterations, then not in N, and so "
        "on; prints e2e of both kinds and their ratio (a paired comparison on a busy machine)",
    )
    args = p.parse_args(argv)
    results = [
        asyncio.run(measure(prof, args.iterations, args.web_client, args.alternate))
        for prof in args.profile or ["px4"]
    ]
    doc = json.dumps(results if len(results) > 1 else results[0], indent=2)
    print(doc)
    if args.json is not None:
        args.json.write_text(doc + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
