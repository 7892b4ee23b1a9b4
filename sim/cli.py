"""``uav-sim``: the bundled SITL (point-mass UAVs and enemy patrols speaking MAVLink 2 over UDP)."""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import signal
import sys
from pathlib import Path

from sim.dropout import Dropout, parse_dropout
from sim.enemies import EnemyFeed
from sim.kill import Kill, check_kills, parse_kill
from sim.link import Faults, OutAddress, parse_out
from sim.profiles import PROFILES
from sim.runner import LinkInfo, Sim, SimConfig
from swarm_common.scenario import load_scenario
from swarm_common.signing import KeyFileError, Signing, load_key
from swarm_common.yamlfields import ConfigError

log = logging.getLogger("uav-sim")

MAX_SPEED = 1000.0


def _out(text: str) -> OutAddress:
    try:
        return parse_out(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _dropout(text: str) -> Dropout:
    try:
        return parse_dropout(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _kill(text: str) -> Kill:
    try:
        return parse_kill(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _number(lo: float, hi: float, lo_open: bool = False) -> type[float]:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (lo < value if lo_open else lo <= value) or value > hi or value != value:
            bracket = "(" if lo_open else "["
            raise argparse.ArgumentTypeError(f"{text} is outside {bracket}{lo:g}, {hi:g}]")
        return value

    return parse  # type: ignore[return-value]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uav-sim",
        description="Bundled SITL: the scenario's own UAVs as MAVLink 2 vehicles (sysid from the "
        "scenario, compid 1) and its enemies as MAVLink systems and/or ADS-B reports, over UDP "
        "on loopback. The sim is the referee and writes the ground truth.",
    )
    p.add_argument(
        "--scenario",
        required=True,
        type=Path,
        metavar="PATH",
        help="scenario YAML (e.g. config/scenario-paper.yaml)",
    )
    p.add_argument(
        "--out",
        required=True,
        action="append",
        type=_out,
        metavar="udp:HOST:PORT",
        help="send the streams to this loopback address from a socket of our own and "
        "answer whoever sends to that socket; repeat for several outputs",
    )
    p.add_argument(
        "--speed",
        type=_number(0.0, MAX_SPEED, lo_open=True),
        default=1.0,
        metavar="X",
        help="sim time runs X times faster than wall time; all stream "
        "rates are in sim time (default 1)",
    )
    p.add_argument(
        "--profile",
        choices=sorted(PROFILES),
        default="spec",
        help="vehicle-side mission protocol behaviour: the MAVLink spec, PX4 or "
        "ArduPilot (default spec)",
    )
    p.add_argument(
        "--enemy-feed",
        choices=[f.value for f in EnemyFeed],
        default="both",
        help="enemies as GLOBAL_POSITION_INT from their sysids, ADSB_VEHICLE reports, "
        "or both (default both)",
    )
    p.add_argument(
        "--truth",
        type=Path,
        metavar="PATH.jsonl",
        help="write the ground-truth log (JSON lines) here",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the patrols and the fault injection (default 0)",
    )
    p.add_argument(
        "--duration",
        type=_number(0.0, 1e9, lo_open=True),
        metavar="S",
        help="stop after S seconds of sim time (default: run until SIGINT/SIGTERM)",
    )
    p.add_argument(
        "--loss",
        type=_number(0.0, 1.0),
        default=0.0,
        metavar="P",
        help="drop each datagram with probability P, in each direction",
    )
    p.add_argument(
        "--delay-ms",
        type=_number(0.0, 60000.0),
        default=0.0,
        metavar="D",
        help="one-way delay in wall-clock ms, in each direction",
    )
    p.add_argument(
        "--jitter-ms",
        type=_number(0.0, 60000.0),
        default=0.0,
        metavar="J",
        help="extra uniform delay in [0, J] wall-clock ms; reorders datagrams",
    )
    p.add_argument(
        "--dup",
        type=_number(0.0, 1.0),
        default=0.0,
        metavar="P",
        help="deliver each datagram twice with probability P, in each direction",
    )
    p.add_argument(
        "--dropout",
        action="append",
        type=_dropout,
        default=[],
        metavar="SYSID:START_S:DURATION_S",
        help="silence this own UAV's link (both directions) from START_S for DURATION_S of sim "
        "time; it flies on. Repeat for several",
    )
    p.add_argument(
        "--kill",
        action="append",
        type=_kill,
        default=[],
        metavar="SYSID:T",
        help="shoot this own UAV down at T s of sim time: it stops flying and reporting for "
        "good, and the truth log records it lost (by kill); the engagement goes on. Repeat for "
        "several",
    )
    p.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing: sign everything with this 32-byte key (64 hex digits, mode "
        "0600) and drop unsigned, badly signed and replayed packets",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log protocol details")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s uav-sim %(levelname)s %(message)s",
        stream=sys.stderr,
    )
    try:
        scenario = load_scenario(args.scenario)
    except ConfigError as exc:
        print(f"uav-sim: error: {exc}", file=sys.stderr)
        return 2
    try:
        check_kills(args.kill, [o.sysid for o in scenario.own])
    except ValueError as exc:
        print(f"uav-sim: error: {exc}", file=sys.stderr)
        return 2
    signing = None
    if args.signing_key is not None:
        try:
            signing = Signing(load_key(args.signing_key), require=True)
        except KeyFileError as exc:
            print(f"uav-sim: error: {exc}", file=sys.stderr)
            return 2
    config = SimConfig(
        scenario=scenario,
        outs=tuple(args.out),
        profile=PROFILES[args.profile],
        speed=args.speed,
        enemy_feed=EnemyFeed(args.enemy_feed),
        truth_path=args.truth,
        seed=args.seed,
        duration_s=args.duration,
        faults=Faults(args.loss, args.delay_ms / 1000.0, args.jitter_ms / 1000.0, args.dup),
        signing=signing,
        dropouts=tuple(args.dropout),
        kills=tuple(args.kill),
    )
    try:
        sim = Sim(config)
    except OSError as exc:
        print(
            f"uav-sim: error: cannot write the truth log {args.truth}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return 2
    try:
        return asyncio.run(_serve(sim))
    except OSError as exc:
        print(f"uav-sim: error: {exc}", file=sys.stderr)
        return 2


def ready_line(sim: Sim, links: list[LinkInfo]) -> str:
    c = sim.config
    return "ready " + json.dumps(
        {
            "profile": c.profile.name,
            "speed": c.speed,
            "enemy_feed": c.enemy_feed.value,
            "links": [vars(i) for i in links],
            "own": {o.id: o.sysid for o in c.scenario.own},
            "enemies": {e.id: e.sysid for e in c.scenario.enemies},
            "signing": c.signing is not None,
            "dropouts": [vars(d) for d in c.dropouts],
            "kills": [vars(k) for k in c.kills],
        }
    )


async def _serve(sim: Sim) -> int:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        links = await sim.start()
        print(ready_line(sim, links), flush=True)
        await sim.run(stop)
    finally:
        sim.close()
    v = sim.referee.verdict()
    log.info(
        "stopped at t=%.1f s: outcome %s, %d malformed datagrams and %d unsigned/forged/"
        "replayed dropped",
        sim.world.t,
        v.outcome,
        sim.malformed_datagrams(),
        sim.signature_rejected(),
    )
    return 0
