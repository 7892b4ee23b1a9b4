"""Hostile MAVLink datagrams, seeded: garbage, mutated packets, and well-framed wild packets.

    python -m bench.fuzz [--count N] [--seed S] [--json PATH]

Fires N datagrams (default 100 000) at the daemon's UDP port (``Service`` in this process, the
paper scenario, no signing so that every packet reaches the parsers) while honest vehicles keep
reporting and the daemon keeps planning, then N at the SITL's (``Sim`` in this process, px4
profile). Prints one JSON document: datagrams delivered, malformed, rejected reports, cycles run
during the burst, errors logged (must be 0).

Four kinds of datagram, in equal shares (``hostile_datagrams``):
- ``garbage``: random bytes, 0..300 long, sometimes starting with a MAVLink magic byte;
- ``mutated``: a valid packet with 1..4 random bytes changed (mostly fails the CRC);
- ``truncated``: a valid packet cut short, or two packets glued with junk between;
- ``framed``: a correctly framed MAVLink 2 packet (right length and CRC_EXTRA) of a message the
  peers handle (positions, ADS-B, mission protocol, commands) with a random payload, from a
  configured or random sysid: these pass the codec and exercise every bound check behind it.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import random
import socket
import struct
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from pymavlink.generator.mavcrc import x25crc

from swarm_common.mavlink import Encoder, mavlink2

PAPER = Path(__file__).resolve().parent.parent / "config" / "scenario-paper.yaml"
KINDS = ("garbage", "mutated", "truncated", "framed")
FRAMED_TYPES = (
    "HEARTBEAT", "GLOBAL_POSITION_INT", "ADSB_VEHICLE", "MISSION_COUNT", "MISSION_ITEM_INT",
    "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_CURRENT",
    "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "COMMAND_LONG",
    "COMMAND_INT", "COMMAND_ACK", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ",
)  # fmt: skip
BATCH = 100
CATCH_UP_S = 0.5


def _msg_classes() -> list[Any]:
    by_name = {cls.msgname: cls for cls in mavlink2.mavlink_map.values()}
    return [by_name[n] for n in FRAMED_TYPES]


def framed_packet(rng: random.Random, cls: Any, sysid: int, compid: int) -> bytes:
    """A MAVLink 2 packet of ``cls`` with a random payload, correct length and CRC."""
    length = _payload_length(cls)
    payload = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, length)))
    msgid = int(cls.id)
    header = struct.pack(
        "<BBBBBBBHB", 0xFD, len(payload), 0, 0, rng.getrandbits(8), sysid, compid,
        msgid & 0xFFFF, msgid >> 16,
    )  # fmt: skip
    crc = x25crc(header[1:] + payload)
    crc.accumulate(struct.pack("B", cls.crc_extra))
    return header + payload + struct.pack("<H", crc.crc)


def _payload_length(cls: Any) -> int:
    return int(cls.unpacker.size)


def hostile_datagrams(
    seed: int, count: int, templates: list[bytes], sysids: list[int]
) -> Iterator[tuple[str, bytes]]:
    """``count`` (kind, datagram) pairs from ``seed``; the same seed gives the same bytes."""
    rng = random.Random(seed)
    classes = _msg_classes()
    for i in range(count):
        kind = KINDS[i % len(KINDS)]
        if kind == "garbage":
            data = bytearray(rng.getrandbits(8) for _ in range(rng.randint(0, 300)))
            if data and rng.random() < 0.5:
                data[0] = rng.choice((0xFD, 0xFE))
        elif kind == "mutated":
            data = bytearray(rng.choice(templates))
            for _ in range(rng.randint(1, 4)):
                data[rng.randrange(len(data))] = rng.getrandbits(8)
        elif kind == "truncated":
            t = rng.choice(templates)
            if rng.random() < 0.5:
                data = bytearray(t[: rng.randrange(len(t))])
            else:
                junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 8)))
                data = bytearray(t + junk + rng.choice(templates))
        else:
            sysid = rng.choice(sysids) if rng.random() < 0.7 else rng.randint(0, 255)
            compid = rng.choice((1, 1, 156, 190, rng.randint(0, 255)))
            data = bytearray(framed_packet(rng, rng.choice(classes), sysid, compid))
        yield kind, bytes(data)


def templates_for(origin_lat: float, origin_lon: float) -> list[bytes]:
    """Valid packets to mutate: a position report, an ADS-B report, mission messages."""
    lat, lon = round(origin_lat * 1e7), round(origin_lon * 1e7)
    e = Encoder(1, 1)
    return [
        e.encode(mavlink2.MAVLink_global_position_int_message(1, lat, lon, 0, 0, 10, 10, 0, 9000)),
        e.encode(
            mavlink2.MAVLink_adsb_vehicle_message(
                0xE0A001, lat, lon, 1, 0, 9000, 100, 0, b"X", 14, 0, 0x1F, 0
            )
        ),
        e.encode(mavlink2.MAVLink_mission_count_message(1, 1, 3, 0)),
        e.encode(
            mavlink2.MAVLink_mission_item_int_message(
                1, 1, 0, 6, 16, 1, 1, 0, 0, 0, 0, lat, lon, 100.0, 0
            )
        ),
        e.encode(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)),
    ]


@dataclass
class BurstReport:
    sent: int = 0
    delivered: int = 0  # datagrams the target's socket handed to it
    lost: int = 0  # dropped by the kernel (socket buffer full while the loop was busy)
    seconds: float = 0.0
    by_kind: dict[str, int] | None = None


async def fire(
    port: int,
    datagrams: Iterator[tuple[str, bytes]],
    delivered: Callable[[], int],
    between_batches: Callable[[], None] | None = None,
) -> BurstReport:
    """Send in batches and let the target (in this process) catch up after each one, so that
    the kernel's socket buffer does not silently drop what was meant to be parsed."""
    report = BurstReport(by_kind=dict.fromkeys(KINDS, 0))
    assert report.by_kind is not None
    start_count = delivered()
    t0 = time.perf_counter()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        batch = 0
        for kind, data in datagrams:
            s.sendto(data, ("127.0.0.1", port))
            report.sent += 1
            report.by_kind[kind] += 1
            batch += 1
            if batch == BATCH:
                batch = 0
                await _catch_up(report.sent, start_count, delivered)
                if between_batches is not None:
                    between_batches()
        await _catch_up(report.sent, start_count, delivered)
    report.delivered = delivered() - start_count
    report.lost = report.sent - report.delivered
    report.seconds = round(time.perf_counter() - t0, 2)
    return report


async def _catch_up(sent: int, start: int, delivered: Callable[[], int]) -> None:
    deadline = time.monotonic() + CATCH_UP_S
    while delivered() - start < sent and time.monotonic() < deadline:
        await asyncio.sleep(0.001)


class ErrorCount(logging.Handler):
    """Counts ERROR records: an exception that escaped to a handler or the event loop."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.count = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.count += 1


async def fuzz_service(count: int, seed: int) -> dict[str, Any]:
    from planner_service.demo import config_for, free_udp_port
    from planner_service.service import Service
    from swarm_common.scenario import load_scenario

    scenario = load_scenario(PAPER)
    with tempfile.TemporaryDirectory(prefix="fuzz-") as tmp:
        port = free_udp_port()
        config = config_for(scenario, port, Path(tmp) / "c.sock", speed=1.0, profile="px4", seed=1)
        service = Service(replace(config, dt_s=1.0), control=False)
        honest = HonestReports(scenario, port)
        await service.start()
        stop = asyncio.Event()
        runner = asyncio.create_task(service.run(stop))
        try:
            honest.send()
            await asyncio.sleep(0.3)
            cycles_before = service.cycle_count
            ep = service.link.endpoints[0]
            sysids = [u.sysid for u in config.own] + [e.sysid for e in config.enemies if e.sysid]
            burst = await fire(
                port,
                hostile_datagrams(seed, count, templates_for(*_origin(scenario)), sysids),
                lambda: ep.stats.datagrams_in - honest.sent,
                honest.send,
            )
            honest.send()
            await asyncio.sleep(0.3)
            status = service.status()
            return {
                "target": "planner-service",
                **asdict(burst),
                "malformed": ep.stats.malformed,
                "messages_in": ep.stats.messages_in,
                "tracks_rejected": status["tracks_rejected"],
                "cycles_during_burst": service.cycle_count - cycles_before,
                "still_planning": not runner.done(),
            }
        finally:
            stop.set()
            await asyncio.gather(runner, return_exceptions=True)
            await service.stop()
            honest.close()


async def fuzz_sim(count: int, seed: int) -> dict[str, Any]:
    from sim.link import OutAddress
    from sim.profiles import PROFILES
    from sim.runner import Sim, SimConfig
    from swarm_common.scenario import load_scenario

    scenario = load_scenario(PAPER)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))  # the sim's --out: nobody reads it
        out = OutAddress("127.0.0.1", int(sink.getsockname()[1]))
        sim = Sim(SimConfig(scenario, (out,), PROFILES["px4"], speed=10.0))
        await sim.start()
        stop = asyncio.Event()
        runner = asyncio.create_task(sim.run(stop))
        try:
            link = sim.links.links[0]
            sysids = [o.sysid for o in scenario.own]
            ticks_before = sim.tick
            burst = await fire(
                link.local_address[1],
                hostile_datagrams(seed + 1, count, templates_for(*_origin(scenario)), sysids),
                lambda: link.stats.received,
            )
            return {
                "target": "uav-sim",
                **asdict(burst),
                "malformed": link.stats.malformed,
                "handler_errors": link.stats.handler_errors,
                "ticks_during_burst": sim.tick - ticks_before,
                "still_running": not runner.done(),
            }
        finally:
            stop.set()
            await asyncio.gather(runner, return_exceptions=True)
            sim.close()


def _origin(scenario: Any) -> tuple[float, float]:
    return float(scenario.origin.lat_deg), float(scenario.origin.lon_deg)


class HonestReports:
    """The real aircraft, reporting plausibly, so that the daemon has something to plan."""

    def __init__(self, scenario: Any, port: int) -> None:
        from swarm_common import geo

        self._port = port
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self.sent = 0
        aircraft = [(o.sysid, o.x_km, o.y_km) for o in scenario.own]
        aircraft += [(e.sysid, e.x_km, e.y_km) for e in scenario.enemies if e.sysid]
        self._encoders = {sysid: Encoder(sysid, 1) for sysid, _, _ in aircraft}
        self._reports = []
        for sysid, x, y in aircraft:
            g = geo.to_geodetic(geo.LocalPoint(x, y, 0.0), scenario.origin)
            self._reports.append(
                (
                    sysid,
                    mavlink2.MAVLink_global_position_int_message(
                        0, round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), 0, 0, 0, 0, 0, 9000
                    ),
                )
            )

    def send(self) -> None:
        for sysid, msg in self._reports:
            self._sock.sendto(self._encoders[sysid].encode(msg), ("127.0.0.1", self._port))
            self.sent += 1

    def close(self) -> None:
        self._sock.close()


async def run(count: int, seed: int) -> dict[str, Any]:
    errors = ErrorCount()
    logging.getLogger().addHandler(errors)
    loop = asyncio.get_running_loop()
    escaped: list[str] = []
    loop.set_exception_handler(lambda _l, ctx: escaped.append(str(ctx.get("message"))))
    try:
        service = await fuzz_service(count, seed)
        sim = await fuzz_sim(count, seed)
    finally:
        logging.getLogger().removeHandler(errors)
    return {
        "seed": seed,
        "service": service,
        "sim": sim,
        "errors_logged": errors.count,
        "loop_exceptions": escaped,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.fuzz", description=__doc__.split("\n")[0])
    p.add_argument("--count", type=int, default=100_000, help="datagrams per target")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", type=Path, help="also write the result here")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    for name in ("planner-service", "planner_service", "sim"):
        logging.getLogger(name).setLevel(logging.ERROR)  # upload timeouts are expected here
    result = asyncio.run(run(args.count, args.seed))
    text = json.dumps(result, indent=2)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")
    ok = result["errors_logged"] == 0 and not result["loop_exceptions"]
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
