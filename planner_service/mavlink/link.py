"""MAVLink 2 over UDP on asyncio datagram endpoints, with pymavlink's codec.

Transport only: one socket per configured endpoint, datagrams decoded one by one
(``swarm_common.mavlink.Decoder``; MAVLink over UDP carries whole packets per datagram), messages
handed to listeners, and messages out routed by target sysid to the endpoint and address the system
was last heard on (as mavlink-router does), or to every endpoint while it has not been heard yet.
HEARTBEAT goes out at 1 Hz as MAV_TYPE_GCS so that vehicles see their ground station alive.

``udpin:HOST:PORT`` binds the address and sends to every peer heard in the last PEER_TIMEOUT_S;
``udpout:HOST:PORT`` binds an ephemeral port and sends to that address.

MAVLink 2 signing (``signing``): everything sent is signed and every packet received is checked
by pymavlink (``swarm_common.signing``); refused packets never reach a listener and are counted
per endpoint. ``Link.inbound`` and ``Link.outbound`` are byte filters (datagram -> datagram or
None to drop) for fault injection.

``Link.tap`` (flight records) sees every packet received (after the inbound filter and the signing
check: what the daemon acted on) and every packet sent (once per packet, before the outbound
filter and routing), with its ``TlogClock`` stamp. Listeners read the stamp's monotonic instant
in ``Link.rx_mono``: the track store files each report at that instant, so a replay that turns
the tlog stamps back into instants (``TlogClock.mono``) files them at exactly the same one.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

from planner_service.config import Endpoint, Identity
from planner_service.mavlink.tlog import TlogClock
from swarm_common.mavlink import Decoder, Encoder, Message, mavlink2
from swarm_common.signing import Signing, SigningStats

log = logging.getLogger(__name__)

HEARTBEAT_PERIOD_S = 1.0
PEER_TIMEOUT_S = 10.0
RECEIVE_BUFFER_BYTES = 4 << 20
"""SO_RCVBUF asked for each socket (the kernel caps it at net.core.rmem_max). A 64 v 64 SITL
sends about 165 datagrams every 0.1 s tick in one burst, and on loopback each small datagram is
charged about 1 kB of buffer: Linux's default 208 kB holds about one tick, so one busy moment
of the event loop would cost reports. 4 MB holds a few seconds of that stream."""
Address = tuple[str, int]
ByteFilter = Callable[[bytes, Address], bytes | None]
Listener = Callable[[Message], None]
PacketTap = Callable[[int, bytes, bool], None]
"""(tlog timestamp in µs, the packet's bytes, outbound) -> None; must return at once."""


@dataclass
class EndpointStats:
    datagrams_in: int = 0
    bytes_in: int = 0
    messages_in: int = 0
    malformed: int = 0
    filtered_in: int = 0  # dropped by the inbound hook (injected loss)
    signature_rejected: int = 0  # datagrams with a packet the signing policy refused
    datagrams_out: int = 0
    bytes_out: int = 0
    send_errors: int = 0
    receive_buffer: int = 0  # SO_RCVBUF the kernel granted (bytes, its own doubled figure)
    receive_overruns: int = 0  # datagrams the kernel dropped: the buffer was full (Linux)


@dataclass
class SystemLink:
    """What we know of one remote MAVLink system's connection."""

    sysid: int
    endpoint: int  # index of the endpoint it was last heard on
    address: Address
    last_heard: float  # monotonic seconds
    last_heartbeat: float | None = None
    mav_type: int | None = None
    autopilot: int | None = None
    messages: int = 0

    def age_s(self, now: float) -> float:
        return now - self.last_heard


@dataclass
class UdpEndpoint(asyncio.DatagramProtocol):
    index: int
    endpoint: Endpoint
    on_datagram: Callable[[UdpEndpoint, bytes, Address], None]
    stats: EndpointStats = field(default_factory=EndpointStats)
    transport: asyncio.DatagramTransport | None = None
    peers: dict[Address, float] = field(default_factory=dict)
    _inode: int = 0

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        e = self.endpoint
        if e.mode == "udpin":
            await loop.create_datagram_endpoint(lambda: self, local_addr=(e.host, e.port))
        else:
            bind = "::1" if ":" in e.host else "127.0.0.1"
            await loop.create_datagram_endpoint(lambda: self, local_addr=(bind, 0))

    @property
    def local_port(self) -> int:
        assert self.transport is not None
        return int(self.transport.get_extra_info("sockname")[1])

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)
        sock = self.transport.get_extra_info("socket")
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        except OSError as exc:  # not fatal: the default buffer still works at small swarms
            log.warning("%s: cannot enlarge the receive buffer: %s", self.endpoint, exc)
        self.stats.receive_buffer = int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))
        self._inode = os.fstat(sock.fileno()).st_ino

    def update_overruns(self) -> int:
        """The kernel's count of datagrams dropped for this socket because its receive buffer
        was full (``drops`` in /proc/net/udp{,6}): reports the daemon had no time to read.
        Read on demand (once a cycle), since the kernel keeps it and asyncio cannot see it."""
        if self.transport is not None and self._inode:
            drops = udp_socket_drops(self._inode)
            if drops is not None:
                self.stats.receive_overruns = drops
        return self.stats.receive_overruns

    def datagram_received(self, data: bytes, addr: tuple[str | object, ...]) -> None:
        self.stats.bytes_in += len(data)
        self.on_datagram(self, data, (str(addr[0]), int(str(addr[1]))))

    def error_received(self, exc: Exception) -> None:
        # ECONNREFUSED from a peer that went away: normal on loopback, counted.
        self.stats.send_errors += 1
        log.debug("%s: %s", self.endpoint, exc)

    def destinations(self) -> list[Address]:
        if self.endpoint.mode == "udpout":
            return [(self.endpoint.host, self.endpoint.port)]
        now = time.monotonic()
        return [a for a, seen in self.peers.items() if now - seen <= PEER_TIMEOUT_S]

    def sendto(self, data: bytes, addr: Address) -> None:
        if self.transport is None or self.transport.is_closing():
            return
        self.stats.datagrams_out += 1
        self.stats.bytes_out += len(data)
        self.transport.sendto(data, addr)

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
            self.transport = None


class Link:
    """All endpoints of the service as one MAVLink network, seen from our identity."""

    def __init__(
        self,
        endpoints: tuple[Endpoint, ...],
        identity: Identity,
        heartbeat_type: int = mavlink2.MAV_TYPE_GCS,
        signing: Signing | None = None,
    ) -> None:
        self.identity = identity
        self.signing = signing
        # One signing stream (link id 0) for everything we send; one verifier per endpoint, so
        # each keeps the replay timestamps of the streams heard on it.
        self.encoder = Encoder(identity.sysid, identity.compid, signing)
        self._decoders = [Decoder(signing) for _ in endpoints]
        self.endpoints = [UdpEndpoint(i, e, self._on_datagram) for i, e in enumerate(endpoints)]
        self.systems: dict[int, SystemLink] = {}
        self._listeners: list[Listener] = []
        self._by_source: dict[int, list[Listener]] = {}
        self._heartbeat_type = heartbeat_type
        self._heartbeat_task: asyncio.Task[None] | None = None
        self.inbound: ByteFilter | None = None
        self.outbound: ByteFilter | None = None
        self.clock = TlogClock.start()
        self.tap: PacketTap | None = None
        self.rx_mono = self.clock.anchor_mono  # the instant of the datagram being dispatched

    async def open(self) -> None:
        try:
            for ep in self.endpoints:
                await ep.open()
        except OSError:
            self.close()
            raise
        self._heartbeat_task = asyncio.create_task(self._heartbeats(), name="heartbeat")

    def listen(self, listener: Listener, source: int | None = None) -> Callable[[], None]:
        """Call ``listener`` with every message received (from system ``source`` only, if
        given); returns the function that stops it. By source, because at 64 vehicles every
        message offered to every vehicle's mission client cost 64 calls per report."""
        listeners = self._listeners if source is None else self._by_source.setdefault(source, [])
        listeners.append(listener)
        return lambda: listeners.remove(listener)

    # --- in -------------------------------------------------------------------------------

    def _on_datagram(self, ep: UdpEndpoint, data: bytes, addr: Address) -> None:
        ep.stats.datagrams_in += 1
        if self.inbound is not None:
            filtered = self.inbound(data, addr)
            if filtered is None:
                ep.stats.filtered_in += 1
                return
            data = filtered
        decoder = self._decoders[ep.index]
        before = decoder.stats.malformed, decoder.stats.signature_rejected
        messages = decoder.decode(data)
        if decoder.stats.malformed != before[0]:
            ep.stats.malformed += 1
        if decoder.stats.signature_rejected != before[1]:
            ep.stats.signature_rejected += 1
        now = time.monotonic()
        if messages:  # garbage or refused packets do not make a peer we send to
            ep.peers[addr] = now
        t_us, self.rx_mono = self.clock.stamp()
        for msg in messages:
            ep.stats.messages_in += 1
            if self.tap is not None:
                self._tap(t_us, bytes(msg.get_msgbuf()), False)
            self._note_system(msg, ep.index, addr, now)
            for listener in [*self._listeners, *self._by_source.get(msg.get_srcSystem(), ())]:
                try:
                    listener(msg)
                except Exception:  # one bad consumer must not take the link down
                    log.exception("listener failed on %s", msg.get_type())

    def _tap(self, t_us: int, packet: bytes, outbound: bool) -> None:
        assert self.tap is not None
        try:
            self.tap(t_us, packet, outbound)
        except Exception:  # the records must never cost a packet
            log.exception("recording tap failed")

    def _note_system(self, msg: Message, endpoint: int, addr: Address, now: float) -> None:
        sysid = int(msg.get_srcSystem())
        if sysid == self.identity.sysid or sysid == 0:
            return
        s = self.systems.get(sysid)
        if s is None:
            s = self.systems[sysid] = SystemLink(sysid, endpoint, addr, now)
        s.endpoint, s.address, s.last_heard = endpoint, addr, now
        s.messages += 1
        if msg.get_type() == "HEARTBEAT":
            s.last_heartbeat = now
            s.mav_type, s.autopilot = int(msg.type), int(msg.autopilot)

    # --- out ------------------------------------------------------------------------------

    def send(self, msg: Message, target_sysid: int | None = None) -> int:
        """Encode once and send toward ``target_sysid`` (None: everyone); returns bytes sent."""
        data = self.encoder.encode(msg)
        if self.tap is not None:
            self._tap(self.clock.stamp()[0], data, True)
        route = self.systems.get(target_sysid) if target_sysid is not None else None
        sent = 0
        if route is not None:
            sent += self._sendto(self.endpoints[route.endpoint], data, route.address)
        else:
            for ep in self.endpoints:
                for addr in ep.destinations():
                    sent += self._sendto(ep, data, addr)
        return sent

    def _sendto(self, ep: UdpEndpoint, data: bytes, addr: Address) -> int:
        if self.outbound is not None:
            filtered = self.outbound(data, addr)
            if filtered is None:
                return 0
            data = filtered
        ep.sendto(data, addr)
        return len(data)

    def signing_stats(self, endpoint: int) -> SigningStats | None:
        return self._decoders[endpoint].signing_stats

    def bytes_sent(self) -> int:
        return sum(ep.stats.bytes_out for ep in self.endpoints)

    def bytes_received(self) -> int:
        return sum(ep.stats.bytes_in for ep in self.endpoints)

    def receive_overruns(self) -> int:
        """Datagrams the kernel dropped on every endpoint for a full receive buffer, so far."""
        return sum(ep.update_overruns() for ep in self.endpoints)

    async def _heartbeats(self) -> None:
        msg = mavlink2.MAVLink_heartbeat_message(
            self._heartbeat_type, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE, 3
        )
        while True:
            self.send(msg)
            await asyncio.sleep(HEARTBEAT_PERIOD_S)

    async def aclose(self) -> None:
        task, self._heartbeat_task = self._heartbeat_task, None
        if task is not None:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
        self.close()

    def close(self) -> None:
        for ep in self.endpoints:
            ep.close()


PROC_NET_UDP = ("/proc/net/udp", "/proc/net/udp6")


def udp_socket_drops(inode: int) -> int | None:
    """``drops`` of the UDP socket with this inode in /proc/net/udp{,6} (None: not found, or
    not Linux). Columns: sl local rem st tx:rx tr:when retrnsmt uid timeout inode ref ptr drops."""
    key = str(inode)
    for path in PROC_NET_UDP:
        try:
            with open(path) as f:
                next(f, None)
                for line in f:
                    fields = line.split()
                    if len(fields) >= 13 and fields[9] == key:
                        return int(fields[12])
        except OSError:
            continue
    return None
