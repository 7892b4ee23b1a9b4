"""A UDP proxy on loopback between the SITL and the daemon that injects faults the project's own
fault knobs do not: a fault from outside, as an operator's network would inject it.

The SITL sends to ``listen_port``; the proxy forwards each datagram to the daemon at
``target`` from a socket of its own, and the daemon's replies back to whoever sent to it.
Direction "up" is SITL -> daemon, "down" is back. Per datagram, in this order:

1. every ``tap`` sees it (clocks, triggers: they decide nothing);
2. ``drop(datagram, direction)`` may drop it (counted);
3. ``copies`` says how many times it goes on (2: a duplicate);
4. ``delay`` gives each copy's delay in wall-clock seconds; random delays reorder, and the
   datagrams delivered after one that arrived later are counted as reordered.

MAVLink over UDP carries whole packets per datagram, so a filter can read the header of the
packet it holds (``mavlink_source``) and, for GLOBAL_POSITION_INT, its ``time_boot_ms``
(``position_time_ms``): how the SITL's sim time is known without a clock (``SimClock``).
The filters here are seeded (``RandomLoss``, ``UniformDelay``, ``RandomDuplicate``) or keyed to
sim time (``SilenceSource``); the proxy knows MAVLink framing only, nothing of the planner.
"""

from __future__ import annotations

import asyncio
import bisect
import random
import struct
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from itertools import pairwise
from typing import cast

Address = tuple[str, int]
Drop = Callable[[bytes, str], bool]
Delay = Callable[[bytes, str], float]
Copies = Callable[[bytes, str], int]
Tap = Callable[[bytes, str], None]
DIRECTIONS = ("up", "down")
MAVLINK2_STX = 0xFD
GLOBAL_POSITION_INT_ID = 33
ADSB_VEHICLE_ID = 246


def mavlink_source(datagram: bytes) -> tuple[int, int, int] | None:
    """(sysid, compid, message id) of the MAVLink 2 packet a datagram starts with."""
    if len(datagram) < 10 or datagram[0] != MAVLINK2_STX:
        return None
    msgid = datagram[7] | datagram[8] << 8 | datagram[9] << 16
    return datagram[5], datagram[6], msgid


def position_time_ms(datagram: bytes) -> int | None:
    """time_boot_ms of a GLOBAL_POSITION_INT (its first field), else None. MAVLink 2 trims
    trailing zero bytes off a payload, so the field is read within the payload's length."""
    source = mavlink_source(datagram)
    if source is None or source[2] != GLOBAL_POSITION_INT_ID:
        return None
    payload = datagram[10 : 10 + datagram[1]]
    return int(struct.unpack("<I", payload[:4].ljust(4, b"\0"))[0])


@dataclass
class ProxyStats:
    received: int = 0  # datagrams in, both directions
    forwarded: int = 0  # datagrams sent on (each copy of a duplicate counts)
    dropped: int = 0
    duplicated: int = 0  # extra copies sent
    delayed: int = 0  # copies held back before sending
    reordered: int = 0  # copies delivered after a datagram that arrived later (same direction)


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


def _never(datagram: bytes, direction: str) -> bool:
    return False


@dataclass
class UdpProxy:
    target: Address
    drop: Drop = _never
    delay: Delay | None = None
    copies: Copies | None = None
    taps: list[Tap] = field(default_factory=list)
    stats: ProxyStats = field(default_factory=ProxyStats)
    listen_port: int = 0
    _upstream: _Side | None = None
    _downstream: _Side | None = None
    _client: Address | None = None
    _arrived: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DIRECTIONS, 0))
    _delivered: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DIRECTIONS, 0))
    _pending: dict[int, asyncio.TimerHandle] = field(default_factory=dict)
    _tokens: int = 0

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
        self._forward(data, "up")

    def _from_target(self, data: bytes, addr: Address) -> None:
        self._forward(data, "down")

    @property
    def held(self) -> int:
        """Copies waiting out their delay."""
        return len(self._pending)

    def _forward(self, data: bytes, direction: str) -> None:
        self.stats.received += 1
        for tap in self.taps:
            tap(data, direction)
        if (direction == "down" and self._client is None) or self.drop(data, direction):
            self.stats.dropped += 1
            return
        self._arrived[direction] += 1
        order = self._arrived[direction]
        n = 1 if self.copies is None else max(0, self.copies(data, direction))
        self.stats.duplicated += max(0, n - 1)
        for _ in range(n):
            wait = 0.0 if self.delay is None else self.delay(data, direction)
            if wait <= 0.0:
                self._deliver(data, direction, order)
                continue
            self.stats.delayed += 1
            self._tokens += 1
            self._pending[self._tokens] = asyncio.get_running_loop().call_later(
                wait, self._deliver_later, self._tokens, data, direction, order
            )

    def _deliver_later(self, token: int, data: bytes, direction: str, order: int) -> None:
        self._pending.pop(token, None)
        self._deliver(data, direction, order)

    def _deliver(self, data: bytes, direction: str, order: int) -> None:
        if order < self._delivered[direction]:
            self.stats.reordered += 1
        else:
            self._delivered[direction] = order
        side = self._downstream if direction == "up" else self._upstream
        to = self.target if direction == "up" else self._client
        if side is None or side.transport is None or to is None or side.transport.is_closing():
            return
        self.stats.forwarded += 1
        side.transport.sendto(data, to)

    def close(self) -> None:
        """Close both sockets; datagrams still held back are dropped."""
        for handle in self._pending.values():
            handle.cancel()
        self._pending.clear()
        for side in (self._upstream, self._downstream):
            if side is not None and side.transport is not None:
                side.transport.close()


@dataclass
class SimClock:
    """A tap: the sim time as the position reports passing by tell it (the newest
    ``time_boot_ms`` seen), and the wall clock (Unix s) at which each newer time was seen, so
    that another process's wall-clock stamps can be put in sim time (``at``)."""

    now_s: float = 0.0
    wall: Callable[[], float] = time.time
    walls: list[float] = field(default_factory=list, repr=False)  # Unix s of each newer time
    sims: list[float] = field(default_factory=list, repr=False)

    def __call__(self, datagram: bytes, direction: str) -> None:
        t_ms = position_time_ms(datagram)
        if t_ms is not None:
            self.advance(t_ms / 1000.0)

    def advance(self, sim_s: float) -> None:
        if sim_s > self.now_s or not self.sims:
            self.now_s = max(self.now_s, sim_s)
            self.walls.append(self.wall())
            self.sims.append(self.now_s)

    def speed(self, window_s: float = 1.0) -> tuple[float | None, float | None, float]:
        """The sim's speed-up as seen here: overall, the lowest over any ``window_s`` of wall
        clock, and the longest wall-clock stall (s) without a newer time."""
        w, t = self.walls, self.sims
        if len(w) < 2 or w[-1] <= w[0]:
            return None, None, 0.0
        overall = (t[-1] - t[0]) / (w[-1] - w[0])
        lowest: float | None = None
        j = 0
        for i in range(len(w)):
            while j < len(w) and w[j] < w[i] + window_s:
                j += 1
            if j == len(w):
                break
            rate = (t[j] - t[i]) / (w[j] - w[i])
            lowest = rate if lowest is None else min(lowest, rate)
        stall = max(b - a for a, b in pairwise(w))
        return overall, lowest, stall

    def at(self, unix_s: float) -> float | None:
        """The sim time at wall-clock ``unix_s`` (linear between the times seen; None before
        the first, the newest after the last)."""
        i = bisect.bisect_right(self.walls, unix_s)
        if i == 0:
            return None
        if i == len(self.walls):
            return self.sims[-1]
        w0, w1, s0, s1 = self.walls[i - 1], self.walls[i], self.sims[i - 1], self.sims[i]
        return s0 + (s1 - s0) * (unix_s - w0) / (w1 - w0) if w1 > w0 else s0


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
    dropped: int = 0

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
            self.dropped += 1
        return silent


@dataclass
class RandomLoss:
    """A drop filter: each datagram whose first packet is one of ``msgids`` (None: any
    datagram), in one of ``directions``, is lost with probability ``rate``, drawn from a
    stream of its own seeded with ``seed`` (the same arrivals lose the same datagrams)."""

    rate: float
    seed: int = 1
    msgids: Collection[int] | None = None
    directions: Collection[str] = DIRECTIONS
    seen: int = 0  # datagrams the filter applied to
    dropped: int = 0
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def __call__(self, datagram: bytes, direction: str) -> bool:
        if direction not in self.directions:
            return False
        if self.msgids is not None:
            source = mavlink_source(datagram)
            if source is None or source[2] not in self.msgids:
                return False
        self.seen += 1
        lost = self._rng.random() < self.rate
        self.dropped += lost
        return lost


@dataclass
class UniformDelay:
    """A delay: ``base_s`` plus uniform in [0, ``jitter_s``] per copy, seeded. Any jitter
    reorders datagrams that arrive closer together than it."""

    base_s: float
    jitter_s: float
    seed: int = 1
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def __call__(self, datagram: bytes, direction: str) -> float:
        return self.base_s + self._rng.uniform(0.0, self.jitter_s)


@dataclass
class RandomDuplicate:
    """Copies: each datagram goes on twice with probability ``rate``, seeded."""

    rate: float
    seed: int = 1
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def __call__(self, datagram: bytes, direction: str) -> int:
        return 2 if self._rng.random() < self.rate else 1


def any_of(*drops: Drop) -> Drop:
    """A drop filter that drops what any of ``drops`` drops. Every one is asked about every
    datagram (no short cut), since a filter may keep a clock off the datagrams it sees."""

    def drop(datagram: bytes, direction: str) -> bool:
        verdicts = [d(datagram, direction) for d in drops]
        return any(verdicts)

    return drop
