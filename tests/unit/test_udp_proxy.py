"""bench.udp_proxy's filters on real loopback UDP sockets: seeded loss at its rate, delays that
reorder, duplicates, silence of one source by sim time, and the sim clock read off the
position reports. Real MAVLink 2 packets (pymavlink), one per datagram as the SITL sends them."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from dataclasses import dataclass
from itertools import pairwise
from typing import cast

from bench.udp_proxy import (
    ADSB_VEHICLE_ID,
    RandomDuplicate,
    RandomLoss,
    SilenceSource,
    SimClock,
    UdpProxy,
    UniformDelay,
    any_of,
    mavlink_source,
    position_time_ms,
)
from swarm_common.mavlink import Encoder, mavlink2

PACE_EVERY = 20  # datagrams sent before waiting for the proxy to take them
DRAIN_TIMEOUT_S = 3.0


class _Peer(asyncio.DatagramProtocol):
    """One end: what it received, in order, and who sent the last one."""

    def __init__(self) -> None:
        self.got: list[bytes] = []
        self.last_from: tuple[str, int] | None = None
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str | object, ...]) -> None:
        self.got.append(data)
        self.last_from = (str(addr[0]), int(str(addr[1])))


@dataclass
class Rig:
    proxy: UdpProxy
    sitl: _Peer  # sends "up" to the proxy
    daemon: _Peer  # the proxy's target; answers "down"
    sent: int = 0

    async def up(self, datagrams: list[bytes], spacing_s: float = 0.0) -> None:
        assert self.sitl.transport is not None
        await self._send(self.sitl.transport, ("127.0.0.1", self.proxy.listen_port), datagrams,
                         spacing_s)  # fmt: skip

    async def down(self, datagrams: list[bytes], spacing_s: float = 0.0) -> None:
        assert self.daemon.transport is not None and self.daemon.last_from is not None
        await self._send(self.daemon.transport, self.daemon.last_from, datagrams, spacing_s)

    async def _send(
        self,
        transport: asyncio.DatagramTransport,
        to: tuple[str, int],
        datagrams: list[bytes],
        spacing_s: float,
    ) -> None:
        """Paced: every PACE_EVERY datagrams (or each one, ``spacing_s`` apart) wait until the
        proxy has taken all sent so far. Loopback drops what overflows a socket's buffer, and
        on a loaded machine a burst of a thousand would: a loss of ours, not the proxy's."""
        for i, d in enumerate(datagrams):
            transport.sendto(d, to)
            self.sent += 1
            if spacing_s:
                await asyncio.sleep(spacing_s)
            elif i % PACE_EVERY == PACE_EVERY - 1:
                await self._until(lambda: self.proxy.stats.received >= self.sent)
        await self._until(self._settled)

    def _settled(self) -> bool:
        stats = self.proxy.stats
        got = len(self.sitl.got) + len(self.daemon.got)
        return stats.received >= self.sent and self.proxy.held == 0 and got >= stats.forwarded

    @staticmethod
    async def _until(cond: Callable[[], bool]) -> None:
        deadline = asyncio.get_running_loop().time() + DRAIN_TIMEOUT_S
        while not cond():
            assert asyncio.get_running_loop().time() < deadline, "datagrams lost on loopback"
            await asyncio.sleep(0.0005)


@asynccontextmanager
async def rig(proxy: UdpProxy) -> AsyncIterator[Rig]:
    loop = asyncio.get_running_loop()
    t_daemon, daemon = await loop.create_datagram_endpoint(_Peer, local_addr=("127.0.0.1", 0))
    t_sitl, sitl = await loop.create_datagram_endpoint(_Peer, local_addr=("127.0.0.1", 0))
    proxy.target = ("127.0.0.1", int(t_daemon.get_extra_info("sockname")[1]))
    await proxy.start()
    try:
        yield Rig(proxy, sitl, daemon)
    finally:
        proxy.close()
        t_daemon.close()
        t_sitl.close()


def positions(sysid: int, times_ms: list[int]) -> list[bytes]:
    """GLOBAL_POSITION_INT from ``sysid`` at each time_boot_ms: distinct bytes each."""
    enc = Encoder(sysid, 1)
    return [
        enc.encode(mavlink2.MAVLink_global_position_int_message(t, 0, 0, 0, 0, 0, 0, 0, 0))
        for t in times_ms
    ]


def adsb(n: int, sysid: int = 1) -> list[bytes]:
    """ADSB_VEHICLE reports (from the ADS-B receiver component), ICAO 1..n."""
    enc = Encoder(sysid, 156)
    return [
        enc.encode(mavlink2.MAVLink_adsb_vehicle_message(i, 0, 0, 0, 0, 0, 0, 0, b"X", 0, 1, 0, 0))
        for i in range(1, n + 1)
    ]


def inversions(order: list[int]) -> int:
    """Neighbours out of order."""
    return sum(1 for a, b in pairwise(order) if b < a)


def late(order: list[int]) -> int:
    """Arrivals after one sent later (what the proxy counts as reordered)."""
    latest, n = -1, 0
    for i in order:
        n += i < latest
        latest = max(latest, i)
    return n


def sysid(datagram: bytes) -> int:
    source = mavlink_source(datagram)
    assert source is not None
    return source[0]


def test_header_readers() -> None:
    (pos,) = positions(7, [123_456])
    assert mavlink_source(pos) == (7, 1, 33)
    assert position_time_ms(pos) == 123_456
    (report,) = adsb(1)
    assert mavlink_source(report) == (1, 156, ADSB_VEHICLE_ID)
    assert position_time_ms(report) is None
    assert mavlink_source(b"\xfe" + bytes(20)) is None  # MAVLink 1: not read
    (zero,) = positions(7, [0])  # payload trimmed to 1 byte: the field is 0
    assert zero[1] < 4 and position_time_ms(zero) == 0


async def test_seeded_loss_of_one_message_id_at_its_rate() -> None:
    """30 % of 2 000 ADS-B datagrams lost, and exactly those a replay of the seed loses; the
    position reports interleaved with them all pass."""
    reports, reps = adsb(2000), positions(2, list(range(2000)))
    loss = RandomLoss(0.3, seed=1, msgids={ADSB_VEHICLE_ID})
    async with rig(UdpProxy(("127.0.0.1", 0), drop=loss)) as r:
        await r.up([d for pair in zip(reports, reps, strict=True) for d in pair])
        got = set(r.daemon.got)
    replay = RandomLoss(0.3, seed=1)
    kept = {d for d in reports if not replay(d, "up")}
    assert got & set(reports) == kept
    assert set(reps) <= got
    assert loss.seen == 2000 and loss.dropped == 2000 - len(kept) == r.proxy.stats.dropped
    assert 0.26 <= loss.dropped / 2000 <= 0.34, loss.dropped


async def test_loss_in_one_direction_only() -> None:
    loss = RandomLoss(1.0, directions=("down",))
    async with rig(UdpProxy(("127.0.0.1", 0), drop=loss)) as r:
        await r.up(positions(1, [1, 2, 3]))
        await r.down(positions(245, [4, 5, 6]))
    assert len(r.daemon.got) == 3 and r.sitl.got == []
    assert loss.seen == loss.dropped == 3


async def test_random_delay_reorders_both_ways_and_loses_nothing() -> None:
    """0-80 ms uniform per datagram, sent 1 ms apart: all arrive, many out of order."""
    up, down = positions(1, list(range(300))), positions(245, list(range(300)))
    index = {d: i for i, d in enumerate(up + down)}
    async with rig(UdpProxy(("127.0.0.1", 0), delay=UniformDelay(0.0, 0.08, seed=1))) as r:
        await r.up(up, spacing_s=0.001)
        await r.down(down, spacing_s=0.001)
    for got, sent in ((r.daemon.got, up), (r.sitl.got, down)):
        assert sorted(got) == sorted(sent)  # each exactly once
        order = [index[d] for d in got]
        assert inversions(order) > 30, inversions(order)
    stats = r.proxy.stats
    assert stats.delayed == 600 and stats.forwarded == 600 and stats.dropped == 0
    late_up, late_down = (late([index[d] for d in got]) for got in (r.daemon.got, r.sitl.got))
    assert stats.reordered == late_up + late_down > 0


async def test_constant_delay_keeps_order() -> None:
    sent = positions(1, list(range(100)))
    async with rig(UdpProxy(("127.0.0.1", 0), delay=UniformDelay(0.02, 0.0))) as r:
        await r.up(sent, spacing_s=0.001)
    assert r.daemon.got == sent and r.proxy.stats.reordered == 0


async def test_duplicates_duplicate() -> None:
    sent = positions(1, list(range(1000)))
    dup = RandomDuplicate(0.2, seed=1)
    async with rig(UdpProxy(("127.0.0.1", 0), copies=dup)) as r:
        await r.up(sent)
    extra = r.proxy.stats.duplicated
    assert 150 <= extra <= 250, extra
    assert len(r.daemon.got) == 1000 + extra
    assert set(r.daemon.got) == set(sent)
    twice = [d for d in sent if r.daemon.got.count(d) == 2]
    assert len(twice) == extra
    always = RandomDuplicate(1.0)
    async with rig(UdpProxy(("127.0.0.1", 0), copies=always)) as r:
        await r.up(sent[:50])
    assert sorted(r.daemon.got) == sorted(sent[:50] * 2)


async def test_silence_by_sysid_and_sim_time() -> None:
    """Sysid 101 silent from 30 s to 38 s of the sim time that sysid 1's reports carry; the
    others, and everything down, pass."""
    times = list(range(0, 60_000, 250))
    own, enemy = positions(1, times), positions(101, times)
    silence = SilenceSource(sysid=101, start_s=30.0, duration_s=8.0)
    clock = SimClock()
    proxy = UdpProxy(("127.0.0.1", 0), drop=any_of(silence, RandomLoss(0.0)), taps=[clock])
    async with rig(proxy) as r:
        await r.up([d for pair in zip(own, enemy, strict=True) for d in pair])
        await r.down(positions(101, [1, 2]))
    got_enemy = [position_time_ms(d) for d in r.daemon.got if sysid(d) == 101]
    assert got_enemy == [t for t in times if not 30_000 <= t < 38_000]
    assert sum(sysid(d) == 1 for d in r.daemon.got) == len(times)
    assert silence.first_dropped_s == 30.0 and silence.last_dropped_s == 37.75
    assert silence.dropped == 32 == r.proxy.stats.dropped
    assert len(r.sitl.got) == 2  # down is never silenced
    assert clock.now_s == 59.75


def test_sim_clock_maps_wall_time() -> None:
    wall = iter([100.0, 101.0, 103.0])
    clock = SimClock(wall=lambda: next(wall))
    for t_ms in (0, 4_000, 2_000, 12_000):  # 2 000: reordered, older: ignored
        clock(positions(1, [t_ms])[0], "up")
    assert clock.now_s == 12.0
    assert clock.at(99.0) is None
    assert clock.at(100.5) == 2.0
    assert clock.at(102.0) == 8.0
    assert clock.at(200.0) == 12.0
