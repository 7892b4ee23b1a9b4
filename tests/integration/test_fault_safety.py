"""Faults from outside the daemon, end to end over real UDP: an enemy that goes silent (a proxy
between the SITL and the daemon drops its reports) and an operator who takes a UAV into LOITER
and gives it back (DO_SET_MODE from a ground station on the SITL's second port).

Safety rules under test: a silent track is unknown, not gone (no strike is counted on it and
the others keep clear of where it may be); the operator's mode wins (no upload to a UAV the
operator holds, and the planner never changes a mode).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import random
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path

import pytest

from bench.faults import GcsStep, ground_station
from bench.udp_proxy import SilenceSource, UdpProxy
from planner_service.demo import SitlProcess, TruthTail, config_for, free_udp_port
from planner_service.service import CycleMetrics, Service
from sim.truth_judge import judge_truth
from swarm_common.flight_modes import ARDUPILOT
from swarm_common.scenario import load_scenario
from tests.integration.conftest import PAPER

# Real-time bounds: a strike seen by a cycle before the engagement ends, coasting within 3.7 s,
# an upload within 4 s of AUTO. Beside another test's CPU load the cycles ran late and the
# strike was seen by none (seed 3): run alone, after the parallel part (Makefile, test).
pytestmark = [pytest.mark.slow, pytest.mark.serial]

SPEED = 4.0
ENGAGEMENT_S = 300.0  # the scenario's limit; the paper's engagement ends well before


@contextlib.asynccontextmanager
async def _flying(
    work: Path,
    sim_args: tuple[str, ...] = (),
    proxy: UdpProxy | None = None,
    on_cycle: Callable[[CycleMetrics], None] = lambda c: None,
    gcs_port: int | None = None,
) -> AsyncIterator[Service]:
    """The daemon, then the ArduPilot SITL sending to it (through ``proxy`` if given, and to
    ``gcs_port`` too); everything stopped on exit."""
    daemon_port = free_udp_port()
    config = config_for(
        load_scenario(PAPER), daemon_port, work / "control.sock", speed=SPEED,
        profile="ardupilot", seed=1,
    )  # fmt: skip
    service = Service(config, on_cycle=on_cycle, control=False)
    await service.start()
    stop = asyncio.Event()
    runner = asyncio.create_task(service.run(stop))
    sitl: SitlProcess | None = None
    try:
        outs = [daemon_port]
        if proxy is not None:
            proxy.target = ("127.0.0.1", daemon_port)
            outs = [await proxy.start()]
        outs += [] if gcs_port is None else [gcs_port]
        sitl = await SitlProcess.start(
            PAPER, outs, SPEED, "ardupilot", work / "truth.jsonl", 1, sim_args
        )
        yield service
    finally:
        stop.set()
        await asyncio.gather(runner, return_exceptions=True)
        await service.stop()
        if sitl is not None:
            await sitl.stop()
        if proxy is not None:
            proxy.close()


async def _fly(
    work: Path,
    sim_args: tuple[str, ...] = (),
    proxy: UdpProxy | None = None,
    on_cycle: Callable[[CycleMetrics], None] = lambda c: None,
    gcs_port: int | None = None,
) -> Service:
    """``_flying`` until the sim's referee ends the engagement."""
    async with _flying(work, sim_args, proxy, on_cycle, gcs_port) as service:
        tail = TruthTail(work / "truth.jsonl")
        deadline = time.monotonic() + ENGAGEMENT_S / SPEED + 30.0
        while tail.end is None and time.monotonic() < deadline:
            await asyncio.sleep(0.2)
            tail.poll()
        assert tail.end is not None, "the engagement did not end"
    return service


@pytest.mark.parametrize(("seed", "uav", "enemy", "sysid", "silent_s"), [
    (3, "UAV3", "ENEMY3", 104, 8.0),  # struck first, at about 54 s: silent on its approach
    (11, "UAV0", "ENEMY0", 101, 8.0),  # struck last
    (5, "UAV3", "ENEMY3", 104, 24.0),  # beyond enemy_coast_s: lost, then heard again
])  # fmt: skip
async def test_a_silent_enemy_is_coasted_not_struck(
    short_dir: Path, seed: int, uav: str, enemy: str, sysid: int, silent_s: float
) -> None:
    """An enemy silent for ``silent_s`` from a seeded-random time of the approach of the UAV
    hunting it. The daemon must coast it (uncertain, still a threat), see the strike only on fresh
    reports (never before the referee, never from the silence), and the engagement must
    succeed without a loss or an entry into any missile range."""
    # Silent from 15 s on, and over by 53 s (the unfaulted first strike is at about 54 s).
    gap_s = random.Random(seed).uniform(15.0, 53.0 - silent_s)
    silence = SilenceSource(sysid=sysid, start_s=gap_s, duration_s=silent_s)
    coasted: list[float] = []  # sim time of each cycle that held the enemy as coasting or lost
    strike_seen: list[float] = []  # sim time of the first cycle with the UAV done

    def on_cycle(c: CycleMetrics) -> None:
        if enemy in c.coasting or enemy in c.lost:
            coasted.append(silence.sim_time_s)
        if uav in c.done and not strike_seen:
            strike_seen.append(silence.sim_time_s)

    proxy = UdpProxy(("127.0.0.1", 0), drop=silence)
    await _fly(short_dir, ("--enemy-feed", "sysid"), proxy, on_cycle)
    judged = judge_truth(short_dir / "truth.jsonl")
    assert silence.first_dropped_s is not None and silence.last_dropped_s is not None
    assert silence.last_dropped_s - silence.first_dropped_s > silent_s - 1.0  # it did happen
    assert judged.outcome == "success", judged
    assert not judged.lost and judged.violations["threat"] == 0, judged.violations
    truth = judged.strike_time_s[uav]
    assert truth is not None
    gap = (silence.first_dropped_s, silence.last_dropped_s)
    if truth < judged.engagement_time_s:  # (the last strike ends it before another cycle)
        assert strike_seen, "the strike was never seen"
        # Sim time as the proxy last read it: at most one report period (0.2 s) behind.
        assert strike_seen[0] >= truth - 0.3, (strike_seen, truth)
        if gap[0] <= truth <= gap[1]:  # struck in the silence: seen once the enemy is heard
            assert strike_seen[0] >= gap[1], (strike_seen, gap)
    if truth > gap[0] + 2.0:  # silent beyond enemy_fresh_s before the strike
        # Coasting from enemy_fresh_s (1.5 s) after the last report; the next cycle's snapshot
        # sees it within Δt (1 s), and on_cycle runs at that cycle's end, up to Δt later, with
        # the proxy's sim time up to one report period (0.2 s) behind: 3.7 s at most.
        assert coasted and min(coasted) <= gap[0] + 1.5 + 2 * 1.0 + 0.2, (coasted, gap)


async def test_operator_loiter_is_respected_and_released(short_dir: Path) -> None:
    """UAV1 (sysid 2) put into LOITER by a ground station at sim t = 25 s and given back in
    AUTO at t = 45 s. While it loiters the daemon uploads nothing to it and the others keep
    clear of it; once it is back a new mission is uploaded within a few seconds; no mode change
    ever comes from the daemon."""
    gcs_port = free_udp_port()
    operator_seen: list[float] = []

    def on_cycle(c: CycleMetrics) -> None:
        if any(held.startswith("UAV1:") for held in c.operator):
            operator_seen.append(c.t_s)

    fly = asyncio.create_task(_fly(short_dir, on_cycle=on_cycle, gcs_port=gcs_port))
    steps = [GcsStep(25.0, "mode", "LOITER"), GcsStep(45.0, "mode", "AUTO")]
    acked = await ground_station(gcs_port, 2, steps, ENGAGEMENT_S / SPEED, autopilot=ARDUPILOT)
    await fly
    assert [a.result for a in acked] == [0, 0], acked
    records = [json.loads(line) for line in (short_dir / "truth.jsonl").read_text().splitlines()]
    events = [r for r in records if r.get("type") == "event"]
    modes = [e for e in events if e["event"] == "mode"]
    assert [(e["id"], e["mode"]) for e in modes] == [("UAV1", "LOITER"), ("UAV1", "AUTO")]
    assert all(e["by_sysid"] == 255 for e in modes)  # never the daemon
    held_from, held_to = modes[0]["t"], modes[1]["t"]
    uploads = [e["t"] for e in events if e["event"] == "mission_accepted" and e["id"] == "UAV1"]
    # A transfer already under way when the mode changed may finish; none may start after.
    assert not [t for t in uploads if held_from + 2.0 < t < held_to], (uploads, modes)
    after = [t for t in uploads if t >= held_to]
    assert after and after[0] - held_to < 4.0, (after, held_to)
    assert len(operator_seen) >= 10  # about 20 s held, Δt = 1 s
    judged = judge_truth(short_dir / "truth.jsonl")
    assert judged.outcome == "success", judged
    assert not judged.lost and judged.violations["separation"] == 0, judged.violations


async def test_a_daemon_started_after_an_enemy_fell_silent_still_plans(short_dir: Path) -> None:
    """ENEMY3 (sysid 104) is never heard, as when the daemon (re)starts after that enemy was
    struck and stopped reporting. After ``tracks.first_reports_wait_s`` the daemon plans with
    what it has: every UAV gets a mission (UAV3, whose target was never heard, one to a holding
    point), and nothing is struck on the silence."""
    silence = SilenceSource(sysid=104, start_s=0.0, duration_s=1e9)
    async with _flying(short_dir, proxy=UdpProxy(("127.0.0.1", 0), drop=silence)) as service:
        wait_wall_s = service.config.tracks.first_reports_wait_s / SPEED
        deadline = time.monotonic() + wait_wall_s + 20.0
        while service.cycle_count < 5 and time.monotonic() < deadline:
            await asyncio.sleep(0.1)
        status = service.status()
    assert silence.dropped > 0
    assert service.cycle_count >= 5, "the daemon never planned"
    uploads = status["uploads"]
    assert all(uploads[u]["accepted"] > 0 for u in ("UAV0", "UAV1", "UAV2", "UAV3")), uploads
    assert "UAV3" not in status["done"] and not status["strikes_seen"]
