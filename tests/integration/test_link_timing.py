"""Mission-protocol timing per link: a vehicle gets the timeouts of the link it is heard on.

The daemon (``Service``, in-process) has two ``udpin`` links with very different timing, a fast
first one and a slow second one (``links[i].mission_timeout_s`` / ``retries`` of planner.yaml).
A fake autopilot heard only on the second link never answers MISSION_COUNT; the daemon's re-sends
of MISSION_COUNT and the time to give up must follow the second link's settings, and the first
link's once the vehicle is heard there. A vehicle never heard (no HEARTBEAT, so not known to fly
its mission) is not uploaded to at all. Real UDP on loopback, real MAVLink bytes; the
uploads go through the daemon's own uploaders (the planner is not needed for this).
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import replace
from itertools import pairwise
from pathlib import Path
from typing import cast

import pytest

from planner_service.config import Endpoint, LinkConfig
from planner_service.demo import config_for, free_udp_port
from planner_service.mavlink.mission_items import first_seq, mission_items
from planner_service.service import Service
from planner_service.uploader import UploadJob
from swarm_common import flight_modes
from swarm_common.mavlink import Decoder, Encoder, Message, mavlink2
from swarm_common.scenario import load_scenario

# Timing bounds (deadlines, timeouts) that another test's CPU load beside it could break: run
# alone, after the parallel part of the suite (Makefile, test).
pytestmark = pytest.mark.serial

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"
# (mission_timeout_s, item_timeout_s, retries): the first link fast, the second slow.
FAST = (0.2, 0.1, 6)
SLOW = (2.0, 1.0, 2)
HEARD = "UAV0"  # heard on the second link only
UNHEARD = "UAV1"  # never heard: not commanded, nothing sent
SLACK_S = 0.5  # asyncio and a loaded machine may wake a timer late, never early
EARLY_S = 0.05  # but a datagram read late makes the next interval look short
WAYPOINTS = ((-9.0, -9.0), (-8.0, -8.0), (-7.0, -7.0), (0.0, 0.0))


class Radio(asyncio.DatagramProtocol):
    """The far side of the second link: one socket, an autopilot that never answers uploads.
    It answers fence reads as one holding no fence does (MISSION_COUNT 0), since the daemon
    commands no vehicle whose fence it has not read."""

    def __init__(self) -> None:
        self.decoder = Decoder()
        self.counts: dict[int, list[float]] = {}  # target sysid -> MISSION_COUNT arrival times
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str | object, ...]) -> None:
        now = time.monotonic()
        for m in self.decoder.decode(data):
            if m.get_type() == "MISSION_COUNT":
                self.counts.setdefault(int(m.target_system), []).append(now)
            fence = int(getattr(m, "mission_type", 0)) == mavlink2.MAV_MISSION_TYPE_FENCE
            if m.get_type() == "MISSION_REQUEST_LIST" and fence and isinstance(addr[1], int):
                count = mavlink2.MAVLink_mission_count_message(
                    m.get_srcSystem(), m.get_srcComponent(), 0, mavlink2.MAV_MISSION_TYPE_FENCE
                )
                self.send(Encoder(int(m.target_system), int(m.target_component)), count, addr[1])

    def send(self, encoder: Encoder, msg: Message, port: int) -> None:
        assert self.transport is not None
        self.transport.sendto(encoder.encode(msg), ("127.0.0.1", port))


def heartbeat() -> Message:
    """A PX4 in MISSION mode: a vehicle the daemon commands (it withholds uploads otherwise)."""
    base_mode, custom_mode = flight_modes.encode(flight_modes.PX4, "MISSION")
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_FIXED_WING, flight_modes.PX4, base_mode, custom_mode,
        mavlink2.MAV_STATE_ACTIVE, 3,
    )  # fmt: skip


def intervals(times: list[float]) -> list[float]:
    return [round(b - a, 3) for a, b in pairwise(times)]


def link(port: int, timing: tuple[float, float, int]) -> LinkConfig:
    mission_timeout_s, item_timeout_s, retries = timing
    return LinkConfig(Endpoint("udpin", "127.0.0.1", port), mission_timeout_s, item_timeout_s,
                      retries)  # fmt: skip


def upload_timeout_s(timing: LinkConfig) -> float:
    """MISSION_COUNT, then ``retries`` re-sends, each after a silent ``mission_timeout_s``."""
    return (timing.retries + 1) * timing.mission_timeout_s


async def unanswered_upload(service: Service, uid: str, expect: str = "timeout") -> float:
    """Submit one upload through the daemon's uploader; seconds until it gives up."""
    c = service.config
    items = mission_items(WAYPOINTS, c.origin, c.planner.altitude_m, c.home_at_seq0)
    job = UploadJob(
        0, WAYPOINTS, items, first_seq(c.home_at_seq0), time.time(),
        asyncio.get_running_loop().create_future(),
    )  # fmt: skip
    started = time.monotonic()
    service.uploaders[uid].submit(job)
    outcome = await asyncio.wait_for(job.done, 30.0)
    assert outcome.status == expect, outcome
    return time.monotonic() - started


async def hear_on(service: Service, radio: Radio, vehicle: Encoder, port: int, index: int) -> None:
    """Make the daemon hear ``vehicle`` on its link ``index`` (at ``port``)."""
    while (s := service.link.systems.get(vehicle.sysid)) is None or s.endpoint != index:
        radio.send(vehicle, heartbeat(), port)
        await asyncio.sleep(0.05)


async def fence_read(service: Service, uid: str, timeout_s: float = 10.0) -> None:
    """Until the daemon has read ``uid``'s fence (it commands no vehicle before that)."""
    async with asyncio.timeout(timeout_s):
        while not service.fences[uid].known:
            await asyncio.sleep(0.05)


def check(what: str, counts: list[float], gave_up_s: float, timing: LinkConfig) -> None:
    """MISSION_COUNT and ``retries`` re-sends ``mission_timeout_s`` apart, then the give-up."""
    print(f"{what}: MISSION_COUNT every {intervals(counts)} s, gave up after {gave_up_s:.3f} s")
    assert len(counts) == timing.retries + 1, (what, intervals(counts))
    for dt in intervals(counts):
        assert timing.mission_timeout_s - EARLY_S <= dt <= timing.mission_timeout_s + SLACK_S, what
    t = upload_timeout_s(timing)
    assert t - EARLY_S <= gave_up_s <= t + SLACK_S, what


@pytest.mark.slow
async def test_a_vehicle_uses_the_timing_of_the_link_it_is_heard_on(short_dir: Path) -> None:
    scenario = load_scenario(PAPER)
    ports = [free_udp_port(), free_udp_port()]
    base = config_for(scenario, ports[0], short_dir / "control.sock", speed=1.0, profile="px4",
                      seed=1)  # fmt: skip
    fast, slow = link(ports[0], FAST), link(ports[1], SLOW)
    service = Service(replace(base, links=(fast, slow)), control=False)
    loop = asyncio.get_running_loop()
    transport, radio = await loop.create_datagram_endpoint(Radio, local_addr=("127.0.0.1", 0))
    own = {u.id: u for u in service.config.own}
    heard, unheard = own[HEARD], own[UNHEARD]
    vehicle = Encoder(heard.sysid, heard.compid)
    await service.start()
    try:
        await hear_on(service, radio, vehicle, ports[1], 1)
        await fence_read(service, HEARD)
        slow_s, unheard_s = await asyncio.gather(
            unanswered_upload(service, HEARD), unanswered_upload(service, UNHEARD, "withheld")
        )
        on_slow = list(radio.counts.get(heard.sysid, []))
        # The vehicle moves to the first link: its next transfer follows it there.
        await hear_on(service, radio, vehicle, ports[0], 0)
        moved_s = await unanswered_upload(service, HEARD)
    finally:
        await service.stop()
        transport.close()
    print()
    check("heard on the second link", on_slow, slow_s, slow)
    assert unheard_s < SLACK_S and not radio.counts.get(unheard.sysid), "never heard: withheld"
    check("then heard on the first link", radio.counts[heard.sysid][len(on_slow) :], moved_s, fast)
