"""A minimal ground station for the tests: one UDP socket, real MAVLink 2 bytes, and the GCS side
of the mission protocol (it only answers the vehicle's requests, as the devguide says)."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

from swarm_common.mavlink import (
    MAV_COMP_ID_MISSIONPLANNER,
    Decoder,
    Encoder,
    Message,
    mavlink2,
)

Address = tuple[str, int]


class MissionError(Exception):
    def __init__(self, result: int | None, text: str) -> None:
        super().__init__(text)
        self.result = result


class Gcs(asyncio.DatagramProtocol):
    def __init__(self, sysid: int = 245, compid: int = MAV_COMP_ID_MISSIONPLANNER) -> None:
        self.encoder = Encoder(sysid, compid)
        self.sysid, self.compid = sysid, compid
        self._decoder = Decoder()
        self._queue: asyncio.Queue[tuple[Message, Address, float]] = asyncio.Queue()
        self.transport: asyncio.DatagramTransport | None = None
        self.sim_addr: Address | None = None
        self.drop_outgoing: Callable[[Message], bool] = lambda m: False

    async def open(self) -> int:
        loop = asyncio.get_running_loop()
        await loop.create_datagram_endpoint(lambda: self, local_addr=("127.0.0.1", 0))
        assert self.transport is not None
        return int(self.transport.get_extra_info("sockname")[1])

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str | object, ...]) -> None:
        a = (str(addr[0]), int(str(addr[1])))
        if self.sim_addr is None:
            self.sim_addr = a
        for m in self._decoder.decode(data):
            self._queue.put_nowait((m, a, time.monotonic()))

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()

    def send(self, msg: Message, addr: Address | None = None) -> None:
        assert self.transport is not None
        if self.drop_outgoing(msg):
            return
        to = addr or self.sim_addr
        assert to is not None, "the sim has not sent anything yet"
        self.transport.sendto(self.encoder.encode(msg), to)

    def send_raw(self, data: bytes) -> None:
        assert self.transport is not None and self.sim_addr is not None
        self.transport.sendto(data, self.sim_addr)

    def flush(self) -> None:
        while not self._queue.empty():
            self._queue.get_nowait()

    async def expect(
        self,
        kinds: str | Sequence[str],
        pred: Callable[[Message], bool] = lambda m: True,
        timeout: float = 2.0,
        src: int | None = None,
    ) -> Message:
        """The next message of one of ``kinds`` (from sysid ``src``) satisfying ``pred``."""
        kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no {kinds} within {timeout} s")
            try:
                m, _, _ = await asyncio.wait_for(self._queue.get(), left)
            except TimeoutError:
                raise TimeoutError(f"no {kinds} within {timeout} s") from None
            if m.get_type() not in kinds:
                continue
            if src is not None and m.get_srcSystem() != src:
                continue
            if pred(m):
                return m

    def _mine(self, m: Message) -> bool:
        return m.target_system == self.sysid and m.target_component in (self.compid, 0)

    # --- mission protocol, GCS side ----------------------------------------------------------

    async def upload(
        self,
        target: int,
        items: Sequence[Message],
        timeout: float = 1.5,
        retries: int = 5,
        ignore_invalid_sequence: bool = True,
        mission_type: int = 0,
    ) -> int:
        """Upload; returns the final MAV_MISSION_RESULT. Raises MissionError on a timeout."""
        count = mavlink2.MAVLink_mission_count_message(target, 1, len(items), mission_type)
        self.send(count)
        got_request = False
        tries = 0
        while True:
            try:
                m = await self.expect(
                    ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"),
                    self._mine,
                    timeout,
                    src=target,
                )
            except TimeoutError:
                tries += 1
                if tries > retries:
                    raise MissionError(None, "upload timed out") from None
                if not got_request:
                    self.send(count)
                continue
            tries = 0
            if m.get_type() == "MISSION_ACK":
                if m.type == mavlink2.MAV_MISSION_INVALID_SEQUENCE and ignore_invalid_sequence:
                    continue  # ArduPilot: not terminal
                return int(m.type)
            got_request = True
            self.send(items[m.seq])

    async def download(
        self, target: int, timeout: float = 1.0, retries: int = 5, mission_type: int = 0
    ) -> list[Message]:
        count_msg = await self._ask(
            lambda: self.send(
                mavlink2.MAVLink_mission_request_list_message(target, 1, mission_type)
            ),
            "MISSION_COUNT",
            lambda m: True,
            target,
            timeout,
            retries,
        )
        items = []
        for seq in range(count_msg.count):
            item = await self._ask(
                lambda s=seq: self.send(
                    mavlink2.MAVLink_mission_request_int_message(target, 1, s, mission_type)
                ),
                "MISSION_ITEM_INT",
                lambda m, s=seq: m.seq == s,
                target,
                timeout,
                retries,
            )
            items.append(item)
        self.send(mavlink2.MAVLink_mission_ack_message(target, 1, 0, mission_type))
        return items

    async def _ask(
        self,
        send: Callable[[], None],
        kind: str,
        pred: Callable[[Message], bool],
        target: int,
        timeout: float,
        retries: int,
    ) -> Message:
        for _ in range(retries + 1):
            send()
            try:
                return await self.expect(kind, lambda m: self._mine(m) and pred(m), timeout, target)
            except TimeoutError:
                continue
        raise MissionError(None, f"no {kind} after {retries} retries")

    async def clear(self, target: int, mission_type: int = 0) -> int:
        self.send(mavlink2.MAVLink_mission_clear_all_message(target, 1, mission_type))
        m = await self.expect("MISSION_ACK", self._mine, src=target)
        return int(m.type)

    async def command_long(
        self, target: int, command: int, *params: float, timeout: float = 2.0
    ) -> Message:
        p = [*params, *[0.0] * (7 - len(params))]
        self.send(mavlink2.MAVLink_command_long_message(target, 1, command, 0, *p))
        return await self.expect(
            "COMMAND_ACK", lambda m: m.command == command and self._mine(m), timeout, target
        )


@dataclass(frozen=True)
class Wp:
    lat: float
    lon: float
    alt: float = 1000.0


def waypoint(target: int, seq: int, wp: Wp, current: int = 0) -> Message:
    return mavlink2.MAVLink_mission_item_int_message(
        target, 1, seq, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink2.MAV_CMD_NAV_WAYPOINT,
        current, 1, 0.0, 0.0, 0.0, 0.0, round(wp.lat * 1e7), round(wp.lon * 1e7), wp.alt, 0,
    )  # fmt: skip
