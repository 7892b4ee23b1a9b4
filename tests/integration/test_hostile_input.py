"""Hostile input: a seeded fuzz burst at both UDP ports, and wild values at the boundary.

The burst (``bench.fuzz``, 100 000 datagrams per target: garbage, mutated, truncated and
correctly framed packets with random payloads) must leave the daemon and the sim running, raise
their counters, log no error and let the daemon go on planning. Wild values for known ids must be
rejected by the track store, counted by reason, and never reach the snapshot the planner sees.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager
from pathlib import Path

import pytest

from bench.fuzz import ErrorCount, fuzz_service, fuzz_sim, hostile_datagrams, templates_for
from planner_service.demo import config_for, free_udp_port
from planner_service.service import Service
from swarm_common.mavlink import Decoder, Encoder, mavlink2
from swarm_common.scenario import load_scenario
from tests.integration.mavcraft import Sender, adsb, gpi

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"
COUNT = 100_000


@pytest.fixture
def errors() -> Iterator[ErrorCount]:
    handler = ErrorCount()
    logging.getLogger().addHandler(handler)
    yield handler
    logging.getLogger().removeHandler(handler)


def test_fuzz_is_seeded() -> None:
    t = templates_for(47.4, 8.5)
    a = list(hostile_datagrams(7, 400, t, [1, 2]))
    assert a == list(hostile_datagrams(7, 400, t, [1, 2]))
    assert a != list(hostile_datagrams(8, 400, t, [1, 2]))
    # The framed share really is well framed: the codec accepts it.
    d = Decoder()
    framed = [data for kind, data in a if kind == "framed"]
    assert sum(len(d.decode(x)) for x in framed) > 0.9 * len(framed)


@pytest.mark.slow
async def test_fuzz_burst_at_the_daemon(errors: ErrorCount) -> None:
    escaped: list[object] = []
    asyncio.get_running_loop().set_exception_handler(lambda _l, ctx: escaped.append(ctx))
    r = await fuzz_service(COUNT, seed=1)
    assert r["sent"] == COUNT
    assert r["delivered"] >= 0.99 * COUNT  # parsed, not lost in the kernel
    assert r["malformed"] > 0.4 * COUNT
    assert sum(r["tracks_rejected"].values()) > 100
    assert r["still_planning"]
    assert r["cycles_during_burst"] >= 2
    assert errors.count == 0
    assert not escaped


@pytest.mark.slow
async def test_fuzz_burst_at_the_sim(errors: ErrorCount) -> None:
    escaped: list[object] = []
    asyncio.get_running_loop().set_exception_handler(lambda _l, ctx: escaped.append(ctx))
    r = await fuzz_sim(COUNT, seed=1)
    assert r["sent"] == COUNT
    assert r["delivered"] >= 0.99 * COUNT
    assert r["malformed"] > 0.4 * COUNT
    assert r["handler_errors"] == 0
    assert r["still_running"] and r["ticks_during_burst"] > 0
    assert errors.count == 0
    assert not escaped


# --- wild values ---------------------------------------------------------------------------


@asynccontextmanager
async def service_on_port(work: Path) -> AsyncIterator[tuple[Service, int]]:
    port = free_udp_port()
    config = config_for(
        load_scenario(PAPER), port, work / "c.sock", speed=1.0, profile="px4", seed=1
    )
    service = Service(config, control=False)
    await service.start()
    try:
        yield service, port
    finally:
        await service.stop()


async def test_wild_values_never_reach_the_snapshot(short_dir: Path) -> None:
    async with service_on_port(short_dir) as (service, port):
        c = service.config
        o = c.origin
        icao = c.enemies[0].icao
        assert icao is not None
        s = Sender(port)
        uav0, adsb_relay = Encoder(1, 1), Encoder(1, 156)
        try:
            s.send_msg(uav0, gpi(o, 1.0, 2.0))
            s.send_msg(adsb_relay, adsb(o, icao, 5.0, 6.0))
            await asyncio.sleep(0.15)
            wild = [
                (uav0, gpi(o, 0, 0, lat_e7=910_000_000)),  # 91 deg N
                (uav0, gpi(o, 0, 0, lat_e7=-900_000_001)),  # beyond 90 deg S
                (uav0, gpi(o, 0, 0, hdg_cdeg=65535)),  # heading unknown
                (uav0, gpi(o, 0, 0, hdg_cdeg=36000)),  # not a heading
                (uav0, gpi(o, 0, 0, vx_cms=32767, vy_cms=32767)),  # 463 m/s, twice the limit
                (Encoder(77, 1), gpi(o, 0, 0)),  # sysid not configured
                (Encoder(2, 1), gpi(o, 0, 0, hdg_cdeg=65535)),  # UAV1, wild
                (Encoder(1, 191), gpi(o, 0, 0)),  # not the autopilot of UAV0
                (uav0, gpi(o, 900.0, 0.0)),  # hundreds of km outside the area
                (adsb_relay, adsb(o, icao, 0, 0, speed_cms=65535)),  # 655 m/s
                (adsb_relay, adsb(o, 0xABCDEF, 0, 0)),  # unknown ICAO
            ]
            for enc, msg in wild:
                s.send_msg(enc, msg)
            # ADS-B without the valid-coordinates flag.
            bad_flags = adsb(o, icao, 0, 0)
            bad_flags.flags = mavlink2.ADSB_FLAGS_VALID_HEADING
            s.send_msg(adsb_relay, bad_flags)
            await asyncio.sleep(0.2)
        finally:
            s.close()
        # In-process messages can carry what the wire cannot (NaN): still only a rejection.
        nan = gpi(o, 0, 0)
        nan.vx = float("nan")
        nan._header.srcSystem, nan._header.srcComponent = 1, 1
        service.tracks.on_message(nan, 0.0)

        rejected = service.tracks.rejected
        assert rejected["position_out_of_range"] == 2
        assert rejected["unknown_heading"] == 3
        assert rejected["speed_out_of_range"] == 2
        assert rejected["unknown_sysid"] == 1
        assert rejected["not_autopilot"] == 1
        assert rejected["far_outside_area"] == 1
        assert rejected["unknown_icao"] == 1
        assert rejected["adsb_fields_invalid"] == 1
        assert rejected["malformed_fields"] == 1
        assert service.tracks.accepted == 2
        own, enemy = service.tracks.own["UAV0"], service.tracks.enemies["ENEMY0"]
        assert (round(own.x_km, 3), round(own.y_km, 3), own.reports) == (1.0, 2.0, 1)
        assert (round(enemy.x_km, 3), round(enemy.y_km, 3), enemy.reports) == (5.0, 6.0, 1)
        assert "UAV1" not in service.tracks.own  # its only report was a wild one
        assert service.status()["tracks_rejected"] == dict(rejected)
