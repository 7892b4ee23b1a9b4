"""UDP links of the SITL, one per ``--out``, with seeded fault injection per direction.

Like ArduPilot SITL's outputs: each link has its own socket on loopback, sends the streams to its
``--out`` address and to every peer that has recently sent to it, and answers a request to
whoever sent it. MAVLink over UDP carries whole packets per datagram, so each datagram is decoded on
its own (swarm_common.mavlink.Decoder) and a malformed one is dropped and counted.

Faults (loss, delay, jitter, duplicates) apply independently to each direction of each link, each
with its own seeded generator, so a run is repeatable. Jitter reorders datagrams. Delays are wall
clock, like the protocol timeouts they interact with.
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

from swarm_common.mavlink import Decoder, Message
from swarm_common.signing import Signing

log = logging.getLogger(__name__)

PEER_TIMEOUT_S = 10.0
"""A peer that has sent nothing for this long (wall clock) stops receiving the streams."""

Address = tuple[str, int]


@dataclass(frozen=True)
class OutAddress:
    host: str
    port: int

    def __str__(self) -> str:
        return f"udp:{self.host}:{self.port}"


def parse_out(text: str) -> OutAddress:
    """``udp:HOST:PORT`` with a loopback HOST; raises ValueError saying what is wrong."""
    scheme, sep, rest = text.partition(":")
    host, sep2, port_text = rest.rpartition(":")
    if scheme != "udp" or not sep or not sep2 or not host:
        raise ValueError(f"{text!r}: expected udp:HOST:PORT, e.g. udp:127.0.0.1:14550")
    host = host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"{text!r}: port {port_text!r} is not a number") from None
    if not 1 <= port <= 65535:
        raise ValueError(f"{text!r}: port must be 1..65535")
    if host == "localhost":
        host = "127.0.0.1"
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(f"{text!r}: {host!r} is not an IP address (or localhost)") from None
    if not ip.is_loopback:
        raise ValueError(f"{text!r}: only loopback addresses are allowed (127.0.0.0/8, ::1)")
    return OutAddress(str(ip), port)


@dataclass(frozen=True)
class Faults:
    loss: float = 0.0  # probability a datagram is dropped
    delay_s: float = 0.0  # fixed one-way delay
    jitter_s: float = 0.0  # extra delay, uniform in [0, jitter_s]; reorders datagrams
    dup: float = 0.0  # probability a datagram is delivered twice

    @property
    def active(self) -> bool:
        return any((self.loss, self.delay_s, self.jitter_s, self.dup))


@dataclass
class PipeStats:
    passed: int = 0
    dropped: int = 0
    duplicated: int = 0


class FaultyPipe:
    """One direction of one link: decides per datagram whether, when and how often it passes."""

    def __init__(
        self,
        faults: Faults,
        rng: random.Random,
        loop: asyncio.AbstractEventLoop,
        deliver: Callable[[bytes, Address], None],
    ) -> None:
        self._faults = faults
        self._rng = rng
        self._loop = loop
        self._deliver = deliver
        self._pending: set[asyncio.TimerHandle] = set()
        self.stats = PipeStats()

    def submit(self, data: bytes, addr: Address) -> None:
        f = self._faults
        if not f.active:
            self.stats.passed += 1
            self._deliver(data, addr)
            return
        if self._rng.random() < f.loss:
            self.stats.dropped += 1
            return
        copies = 2 if self._rng.random() < f.dup else 1
        self.stats.duplicated += copies - 1
        for _ in range(copies):
            self.stats.passed += 1
            delay = f.delay_s + self._rng.uniform(0.0, f.jitter_s)
            if delay <= 0.0:
                self._deliver(data, addr)
            else:
                self._later(delay, data, addr)

    def _later(self, delay: float, data: bytes, addr: Address) -> None:
        def fire() -> None:
            self._pending.discard(handle)
            self._deliver(data, addr)

        handle = self._loop.call_later(delay, fire)
        self._pending.add(handle)

    def close(self) -> None:
        for handle in self._pending:
            handle.cancel()
        self._pending.clear()


@dataclass(frozen=True)
class Route:
    """Where a message came from, so that the answer goes back there."""

    link: int
    addr: Address


OnMessage = Callable[[Message, Route], None]


@dataclass
class LinkStats:
    sent: int = 0
    send_errors: int = 0
    received: int = 0
    malformed: int = 0
    signature_rejected: int = 0
    handler_errors: int = 0  # messages that raised in a handler (a bug; should stay 0)


class UdpLink(asyncio.DatagramProtocol):
    def __init__(
        self,
        index: int,
        out: OutAddress,
        faults: Faults,
        seed: int,
        on_message: OnMessage,
        signing: Signing | None = None,
    ) -> None:
        self.index = index
        self.out = out
        self._faults = faults
        self._seed = seed
        self._on_message = on_message
        self._decoder = Decoder(signing)  # with signing: refuses unsigned, forged, replayed
        self._peers: dict[Address, float] = {}
        self._transport: asyncio.DatagramTransport | None = None
        self._inbound: FaultyPipe | None = None
        self._outbound: FaultyPipe | None = None
        self.stats = LinkStats()

    async def open(self) -> Address:
        """Bind a socket on loopback (any free port); returns the local address."""
        loop = asyncio.get_running_loop()
        # One generator per direction, derived from the run seed and the link index.
        self._inbound = FaultyPipe(
            self._faults, random.Random(self._seed * 1000 + self.index * 2), loop, self._deliver_in
        )
        self._outbound = FaultyPipe(
            self._faults, random.Random(self._seed * 1000 + self.index * 2 + 1), loop, self._sendto
        )
        bind = "::1" if ":" in self.out.host else "127.0.0.1"
        await loop.create_datagram_endpoint(lambda: self, local_addr=(bind, 0))
        return self.local_address

    @property
    def local_address(self) -> Address:
        assert self._transport is not None, "link not open"
        sockname = self._transport.get_extra_info("sockname")
        return str(sockname[0]), int(sockname[1])

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str | object, ...]) -> None:
        assert self._inbound is not None
        self._inbound.submit(data, (str(addr[0]), int(str(addr[1]))))

    def error_received(self, exc: Exception) -> None:
        # On loopback a closed peer port comes back as ECONNREFUSED: normal when a client quits.
        self.stats.send_errors += 1
        log.debug("link %s: %s", self.out, exc)

    def _deliver_in(self, data: bytes, addr: Address) -> None:
        self.stats.received += 1
        stats = self._decoder.stats
        before = stats.malformed, stats.signature_rejected
        messages = self._decoder.decode(data)
        if stats.malformed != before[0]:
            self.stats.malformed += 1
            log.debug("link %s: malformed datagram from %s dropped", self.out, addr)
        if stats.signature_rejected != before[1]:
            self.stats.signature_rejected += 1
            log.debug("link %s: unsigned/forged/replayed packet from %s dropped", self.out, addr)
        if messages:  # only a sender we can understand (and, signing, trust) gets the streams
            self._peers[addr] = time.monotonic()
        route = Route(self.index, addr)
        for msg in messages:
            try:
                self._on_message(msg, route)
            except Exception:  # hostile input must not stop the sim; counted and logged
                self.stats.handler_errors += 1
                log.exception("link %s: %s from %s not handled", self.out, msg.get_type(), addr)

    def _sendto(self, data: bytes, addr: Address) -> None:
        if self._transport is None or self._transport.is_closing():
            return
        self.stats.sent += 1
        self._transport.sendto(data, addr)

    def destinations(self) -> list[Address]:
        now = time.monotonic()
        stale = [a for a, seen in self._peers.items() if now - seen > PEER_TIMEOUT_S]
        for a in stale:
            del self._peers[a]
        out = (self.out.host, self.out.port)
        return [out, *(a for a in self._peers if a != out)]

    def broadcast(self, data: bytes) -> None:
        assert self._outbound is not None
        for addr in self.destinations():
            self._outbound.submit(data, addr)

    def send_to(self, data: bytes, addr: Address) -> None:
        assert self._outbound is not None
        self._outbound.submit(data, addr)

    def close(self) -> None:
        for pipe in (self._inbound, self._outbound):
            if pipe is not None:
                pipe.close()
        if self._transport is not None:
            self._transport.close()
            self._transport = None


class LinkSet:
    """All links of the sim: broadcast to every one, answer on the one a request came in on."""

    def __init__(self, links: list[UdpLink]) -> None:
        self.links = links

    def broadcast(self, data: bytes) -> None:
        for link in self.links:
            link.broadcast(data)

    def reply(self, data: bytes, route: Route) -> None:
        self.links[route.link].send_to(data, route.addr)

    def close(self) -> None:
        for link in self.links:
            link.close()
