"""Signed daemon and signed SITL started 90 s apart still fly together (the field defect).

With ``signing.require`` a ``uav-sim --signing-key`` started 85 s after the daemon got no mission:
pymavlink's signing timestamps only counted packets, so the side that had run longer signed more
than a minute "in the past" for the side that had just started, which refuses such a new stream.
Both orders run here at once, real processes on free loopback ports, in real time (``--speed 1``):

(a) the in-process daemon (``Service``) first, the ``uav-sim`` process ``LATE_S`` later;
(b) the ``uav-sim`` process first, the daemon ``LATE_S`` later.

Each own UAV must hold a mission from the daemon within two cycles of the daemon first hearing it
(the daemon's upload counters and mission records, and the sim's truth log). The scenario is the
paper's with slow aircraft, so that nobody is lost or strikes during the wait without missions,
and a small planner budget, since what is under test is the link.
"""

from __future__ import annotations

import asyncio
import json
import socket
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import pytest

from planner_service.demo import SitlProcess, config_for, free_udp_port
from planner_service.service import Service
from swarm_common.scenario import load_scenario
from swarm_common.signing import Signing, write_key

pytestmark = pytest.mark.slow  # 90 s of real-time wait: started first under pytest-xdist

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"
LATE_S = 90.0  # beyond the one-minute window the spec gives a new stream
JOIN_CYCLES = 2
JOIN_WAIT_S = 20.0  # wall seconds after the second start before the test gives up
POLL_S = 0.01
DRAIN_S = 0.2
SLOW = {
    "speed_mps: 200.0": "speed_mps: 20.0",  # 2 km in 100 s: no loss, no strike while waiting
    "  population: 100 ": "  population: 20 ",
    "  iterations: 100 ": "  iterations: 20 ",
}


def slow_scenario(work: Path) -> Path:
    text = PAPER.read_text()
    for old, new in SLOW.items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = work / "scenario-slow.yaml"
    path.write_text(text)
    return path


@dataclass
class Join:
    """What one daemon/sim pair saw after the late start, per own UAV id."""

    heard_at_cycle: dict[str, int] = field(default_factory=dict)  # cycles run when first heard
    accepted_at_cycle: dict[str, int] = field(default_factory=dict)  # cycles run when it held one
    mission_of_cycle: dict[str, int] = field(default_factory=dict)  # the cycle that planned it
    heard_to_all_accepted_s: float | None = None
    stale_streams: int = 0
    signed_ok: int = 0
    sim_accepted: dict[str, int] = field(default_factory=dict)  # truth log, from 245/190
    placeholder_datagrams: int = 0  # (b): what the sim sent while the daemon was not up


async def watch(daemon: Daemon) -> Join:
    """Follow the daemon until every own UAV holds a mission or JOIN_WAIT_S pass."""
    join = Join()
    service = daemon.service
    own = service.config.own
    deadline = time.monotonic() + JOIN_WAIT_S
    first_heard: float | None = None
    while time.monotonic() < deadline and len(join.accepted_at_cycle) < len(own):
        if daemon.failed:
            break
        for u in own:
            if u.id not in join.heard_at_cycle and u.sysid in service.link.systems:
                join.heard_at_cycle[u.id] = service.cycle_count
                first_heard = first_heard or time.monotonic()
            held = service.uploaders[u.id].held
            if u.id not in join.accepted_at_cycle and held is not None:
                join.accepted_at_cycle[u.id] = service.cycle_count
                join.mission_of_cycle[u.id] = held.cycle
        await asyncio.sleep(POLL_S)
    if first_heard is not None and len(join.accepted_at_cycle) == len(own):
        join.heard_to_all_accepted_s = round(time.monotonic() - first_heard, 2)
    for i in range(len(service.config.links)):
        stats = service.link.signing_stats(i)
        assert stats is not None
        join.stale_streams += stats.stale_stream
        join.signed_ok += stats.signed_ok
    return join


def sim_accepted(truth: Path, identity: tuple[int, int]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for line in truth.read_text().splitlines():
        rec = json.loads(line)
        if rec.get("event") != "mission_accepted":
            continue
        if (rec["partner_sysid"], rec["partner_compid"]) == identity:
            counts[rec["id"]] = counts.get(rec["id"], 0) + 1
    return counts


class Daemon:
    """The in-process daemon with signing required, planning in a task."""

    def __init__(self, scenario: Path, port: int, work: Path, key: bytes) -> None:
        config = config_for(
            load_scenario(scenario), port, work / "control.sock", speed=1.0, profile="px4", seed=1
        )
        self.service = Service(replace(config, signing=Signing(key, require=True)), control=False)
        self._stop = asyncio.Event()
        self._runner: asyncio.Task[None] | None = None

    async def start(self) -> None:
        await self.service.start()
        self._runner = asyncio.create_task(self.service.run(self._stop))

    @property
    def failed(self) -> bool:
        return self._runner is not None and self._runner.done()

    async def stop(self) -> None:
        self._stop.set()
        if self._runner is None:
            return
        try:
            await self._runner  # re-raises whatever stopped the daemon early
        finally:
            await self.service.stop()


async def start_sim(scenario: Path, port: int, work: Path, key_file: Path) -> SitlProcess:
    return await SitlProcess.start(
        scenario, [port], 1.0, "px4", work / "truth.jsonl", 1, ["--signing-key", str(key_file)]
    )


async def daemon_first(scenario: Path, work: Path, key: bytes, key_file: Path) -> Join:
    port = free_udp_port()
    daemon = Daemon(scenario, port, work, key)
    sitl: SitlProcess | None = None
    try:
        await daemon.start()
        await asyncio.sleep(LATE_S)
        sitl = await start_sim(scenario, port, work, key_file)
        join = await watch(daemon)
    finally:
        await daemon.stop()
        if sitl is not None:
            await sitl.stop()
    identity = daemon.service.config.identity
    join.sim_accepted = sim_accepted(work / "truth.jsonl", (identity.sysid, identity.compid))
    return join


def drain(sock: socket.socket) -> int:
    n = 0
    while True:
        try:
            sock.recv(65536)
        except BlockingIOError:
            return n
        n += 1


async def sim_first(scenario: Path, work: Path, key: bytes, key_file: Path) -> Join:
    # Hold the daemon's port while it is not up, so no other process can take it meanwhile.
    placeholder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    placeholder.bind(("127.0.0.1", 0))
    placeholder.setblocking(False)
    port = int(placeholder.getsockname()[1])
    daemon: Daemon | None = None
    sitl: SitlProcess | None = None
    received = 0
    try:
        sitl = await start_sim(scenario, port, work, key_file)
        until = time.monotonic() + LATE_S
        while (left := until - time.monotonic()) > 0:
            await asyncio.sleep(min(DRAIN_S, left))
            received += drain(placeholder)  # often enough that the socket buffer never fills
        placeholder.close()
        # Built only now, as a daemon (re)started at this moment is: its verifiers are new.
        daemon = Daemon(scenario, port, work, key)
        await daemon.start()
        join = await watch(daemon)
    finally:
        placeholder.close()
        if daemon is not None:
            await daemon.stop()
        if sitl is not None:
            await sitl.stop()
    assert daemon is not None
    identity = daemon.service.config.identity
    join.sim_accepted = sim_accepted(work / "truth.jsonl", (identity.sysid, identity.compid))
    join.placeholder_datagrams = received
    return join


def check(join: Join, own_ids: list[str]) -> None:
    assert sorted(join.heard_at_cycle) == own_ids, join
    assert sorted(join.accepted_at_cycle) == own_ids, join
    for uid in own_ids:
        heard = join.heard_at_cycle[uid]
        # Planned by one of the first two cycles after being heard, and held before a third
        # cycle ended (a cycle ends as soon as its uploads are done).
        assert join.mission_of_cycle[uid] - heard < JOIN_CYCLES, (uid, join)
        assert join.accepted_at_cycle[uid] - heard <= JOIN_CYCLES, (uid, join)
        assert join.sim_accepted.get(uid, 0) >= 1, (uid, join)
    assert join.stale_streams == 0, join
    assert join.signed_ok > 0, join


@pytest.mark.slow
async def test_signed_daemon_and_sim_started_90_s_apart_fly_together(tmp_path: Path) -> None:
    key_file = tmp_path / "signing.key"
    key = write_key(key_file)
    scenario = slow_scenario(tmp_path)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    # One pair per order, at once; a failure in one cancels (and so stops) the other.
    async with asyncio.TaskGroup() as tg:
        a = tg.create_task(daemon_first(scenario, tmp_path / "a", key, key_file))
        b = tg.create_task(sim_first(scenario, tmp_path / "b", key, key_file))
    late_sim, late_daemon = a.result(), b.result()
    print(f"\nsim {LATE_S:g} s after the daemon: {late_sim}")
    print(f"daemon {LATE_S:g} s after the sim: {late_daemon}")
    own_ids = [u.id for u in load_scenario(scenario).own]
    check(late_sim, own_ids)
    check(late_daemon, own_ids)
    # The sim really was up and sending for the whole wait: 4 UAVs at 10 Hz and more.
    assert late_daemon.placeholder_datagrams >= 40 * LATE_S * 0.8, late_daemon
