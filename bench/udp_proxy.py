"""A UDP proxy on loopback between the SITL and the daemon that injects faults the project's own
fault knobs do not: a fault from outside, as an operator's network would inject it.

The SITL sends to ``listen_port``; the proxy forwards each datagram to the daemon at
``target`` from a socket of its own, and the daemon's replies back to whoever sent to it.
``drop(datagram, direction)`` decides per datagram ("up": SITL -> daemon, "down": back); a
drop is counted. MAVLink over UDP carries whole packets per datagram, so a filter can read the
header of the packet it holds (``mavlink_source``) and, for GLOBAL_POSITION_INT, its
``time_boot_ms`` (``position_time_ms``): how the SITL's sim time is known without a clock.
"""

from __future__ import annotations

import asyncio
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

Address = tuple[str, int]
Drop = Callable[[bytes, str], bool]
MAVLINK2_STX = 0xFD
GLOBAL_POSITION_INT_ID = 33


def mavlink_source(datagram: bytes) -> tuple[int, int, int] | None:
    """(sysid, compid, message id) of the MAVLink 2 packet a datagram starts with."""
    if len(datagram) < 10 or datagram[0] != MAVLINK2_STX:
        return None
    msgid = datagram[7] | datagram[8] << 8 | datagram[9] << 16
    return datagram[5], datagram[6], msgid


def position_time_ms(datagram: bytes) -> int | None:
    """time_boot_ms of a GLOBAL_POSITION_INT (its first field), else None."""
    source = mavlink_source(datagram)
    if source is None or source[2] != GLOBAL_POSITION_INT_ID or len(datagram) < 14:
        return None
    return int(struct.unpack_from("<I", datagram, 10)[0])


@dataclass
class ProxyStats:
    forwarded: int = 0
    dropped: int = 0


class _Side(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Callable[[bytes, Address], None]) -> None:
        self.on_datagram = on_datagram
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str | object, ...]) -> None:
        self.on_datagram(data, (str(addr[0]), int(str(addr[1]))))

    def error_received(self, exc: Exception) -> None:
        pass  # ECONNREFUSED from a peer not up yet, or gone: normal on loopback


@dataclass
class UdpProxy:
    target: Address
    drop: Drop = lambda datagram, direction: False
    stats: ProxyStats = field(default_factory=ProxyStats)
    listen_port: int = 0
    _upstream: _Side | None = None
    _downstream: _Side | None = None
    _client: Address | None = None

    async def start(self) -> int:
        """Bind the listening socket (a free port) and the forwarding one; returns the port."""
        loop = asyncio.get_running_loop()
        _, self._upstream = await loop.create_datagram_endpoint(
            lambda: _Side(self._from_client), local_addr=("127.0.0.1", 0)
        )
        _, self._downstream = await loop.create_datagram_endpoint(
            lambda: _Side(self._from_target), local_addr=("127.0.0.1", 0)
        )
        assert self._upstream.transport is not None
        self.listen_port = int(self._upstream.transport.get_extra_info("sockname")[1])
        return self.listen_port

    def _from_client(self, data: bytes, addr: Address) -> None:
        self._client = addr
        if self.drop(data, "up"):
            self.stats.dropped += 1
            return
        self.stats.forwarded += 1
        if self._downstream is not None and self._downstream.transport is not None:
            self._downstream.transport.sendto(data, self.target)

    def _from_target(self, data: bytes, addr: Address) -> None:
        if self._client is None or self.drop(data, "down"):
            self.stats.dropped += 1
            return
        self.stats.forwarded += 1
        if self._upstream is not None and self._upstream.transport is not None:
            self._upstream.transport.sendto(data, self._client)

    def close(self) -> None:
        for side in (self._upstream, self._downstream):
            if side is not None and side.transport is not None:
                side.transport.close()


@dataclass
class SilenceSource:
    """A drop filter: every datagram from ``sysid`` while the sim time (read off the position
    reports passing through) is within [start_s, start_s + duration_s)."""

    sysid: int
    start_s: float
    duration_s: float
    sim_time_s: float = 0.0
    first_dropped_s: float | None = None
    last_dropped_s: float | None = None

    def __call__(self, datagram: bytes, direction: str) -> bool:
        t_ms = position_time_ms(datagram)
        if t_ms is not None:
            self.sim_time_s = max(self.sim_time_s, t_ms / 1000.0)
        source = mavlink_source(datagram)
        if direction != "up" or source is None or source[0] != self.sysid:
            return False
        t = self.sim_time_s
        silent = self.start_s <= t < self.start_s + self.duration_s
        if silent:
            self.first_dropped_s = t if self.first_dropped_s is None else self.first_dropped_s
            self.last_dropped_s = t
        return silent
