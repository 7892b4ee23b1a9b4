"""A fault matrix: one fault injected into each of a set of real engagements of the paper scenario.

    python -m bench.faults [--quick] [--only NAME ...] [--json PATH] [--markdown] [--keep DIR]

Every row is one engagement of config/scenario-paper.yaml (4 v 4, seed 1): ``uav-sim`` as a
process, the daemon over real UDP on loopback through ``bench.udp_proxy`` (which injects the
network faults and reads the sim time off the position reports), judged afterwards from the
sim's truth log alone by ``sim.truth_judge``. Faults are timed in sim seconds, before the first
strikes (about 54 s). The daemon's status is polled throughout (``Service.status()`` in
process, the control socket for a daemon process), for the counters each fault is about and
for the strikes it saw.

A *false strike* is a UAV the daemon marked done (status ``strikes_seen``: UAV -> the daemon's
vehicle time) when the truth log has no strike by that UAV at that time: the daemon's time is
put in sim time through the cycle that saw it (its wall-clock start, mapped by the proxy's
``SimClock``), and it must not come before the truth's strike by more than
STRIKE_TOLERANCE_S (the tracks the daemon sees are one report period old, and it flies them on).

Rows (``--quick``: 1, 5, 8; ``--only`` takes a row's key, number or name):

1. enemy-gap: ``--enemy-feed sysid``; the proxy drops every datagram from ENEMY0 (sysid 101)
   for 8 s from t = 30 s.
2. adsb-loss: ``--enemy-feed adsb``; the proxy drops 30 % of ADSB_VEHICLE (246), seeded.
3. own-dropout: ``uav-sim --dropout 2:20:15``: UAV1 silent both ways for 15 s from t = 20 s.
4. reorder: the proxy delays every datagram both ways by U[0, 80] ms (wall, seeded): reordered.
5. planner-stop: SIGSTOP of the daemon's serving planning process at t = 30 s, SIGCONT after
   5 s of wall clock if it is still there (the daemon should have killed and replaced it after
   ``planner.cycle_timeout_s``).
6. daemon-kill: ``planner-service run`` as a process, SIGKILLed from the proxy the moment it
   sends a mission item past the first from t = 30 s (a transfer in flight), started again at
   once on the same port.
7. reboot-signed: both sides signed (a fresh 0600 key); UAV2 (sysid 3) "reboots" at t = 30 s:
   the SITL has no reboot, so it is emulated as a 5 s link silence (``--dropout 3:30:5``) after
   which a signed ground station wipes its mission (MISSION_CLEAR_ALL, as a reboot without a
   stored mission would); it must get a mission again.
8. operator-loiter: ArduPilot profile; a ground station (255/190) sends DO_SET_MODE LOITER to
   UAV1 (sysid 2) at t = 25 s and AUTO at t = 45 s: no upload to it may start during the hold
   (after its first 2 s), and it must get a mission soon after AUTO.
9. lossy: SITL speed 2; the proxy loses 20 % both ways, delays 40 ms + U[0, 80] ms (reorders)
   and duplicates 2 %; the daemon's mission timing for a radio (``demo.radio_link``).

Exit status 1 if any row lost a UAV, saw a false strike, or could not be run.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import os
import shutil
import signal
import struct
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from itertools import pairwise
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from bench.udp_proxy import (
    ADSB_VEHICLE_ID,
    Copies,
    Delay,
    Drop,
    RandomDuplicate,
    RandomLoss,
    SilenceSource,
    SimClock,
    Tap,
    UdpProxy,
    UniformDelay,
    any_of,
    mavlink_source,
)
from planner_service.config import Config
from planner_service.control import ControlError, request
from planner_service.demo import (
    DemoOptions,
    SitlProcess,
    TruthTail,
    config_for,
    free_udp_port,
    radio_link,
)
from planner_service.service import Service
from sim.truth_judge import VIOLATION_KINDS, Judgement, judge_truth
from swarm_common import flight_modes
from swarm_common.scenario import load_scenario
from swarm_common.signing import Signing, write_key

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "config" / "scenario-paper.yaml"
PLANNER_YAML = ROOT / "config" / "planner.yaml"
CLI = [sys.executable, "-c", "import sys; from planner_service.cli import main; sys.exit(main())"]
SEED = 1
SPEED = 4.0
STATUS_POLL_S = 0.25  # wall; Δt is 0.25 s at speed 4 and status keeps the last 20 cycles
STRIKE_TOLERANCE_S = 0.5
MARGIN_S = 30.0  # wall clock past max_time_s / speed before a row is a timeout
DAEMON_READY_S = 90.0  # a cold numba cache compiles for about 40 s before the planner is up
GCS_IDS = (255, 190)
OURS = (245, 190)  # the daemon's identity (config/planner.yaml, config_for)
MISSION_ITEM_INT_ID = 73
DO_SET_MODE = 176
HOLD_GRACE_S = 2.0  # a transfer under way when the operator took over may still finish
QUICK = ("enemy-gap", "planner-stop", "operator-loiter")

log = logging.getLogger("bench.faults")


# --- a ground station ------------------------------------------------------------------------


@dataclass(frozen=True)
class GcsStep:
    """At sim time ``at_s``: DO_SET_MODE into ``mode`` ("mode"), or MISSION_CLEAR_ALL ("clear")."""

    at_s: float
    command: str
    mode: str = ""


@dataclass(frozen=True)
class GcsAck:
    step: GcsStep
    t_s: float  # sim time of the acknowledgement (the vehicle's GLOBAL_POSITION_INT)
    result: int  # MAV_RESULT (mode) or MAV_MISSION_RESULT (clear); 0 is success


async def ground_station(
    port: int,
    sysid: int,
    steps: Sequence[GcsStep],
    timeout_s: float,
    *,
    autopilot: int = flight_modes.ARDUPILOT,
    key: bytes | None = None,
    answers: list[GcsAck] | None = None,
) -> list[GcsAck]:
    """A GCS (255/190, pymavlink; signed with ``key``) on a SITL ``--out`` port, doing each step
    to vehicle ``sysid`` once the vehicle's sim time (its GLOBAL_POSITION_INT: heard, so not in a
    dropout) reaches it. A step is resent after 1 s of sim time without an answer; a clear
    answered "busy" (an upload in progress) is tried again, a mode answer is final. Returns the
    acknowledgements, in order; ``answers`` gets every answer, the refusals too."""
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=GCS_IDS[0], source_component=GCS_IDS[1]
    )
    if key is not None:
        # pymavlink replaces conn.mav by a MAVLink 2 codec at the first MAVLink 2 packet it
        # reads, and the signing set up before is lost with it: wait for that packet first.
        await _first_packet(conn, timeout_s)
        conn.setup_signing(key, sign_outgoing=True)
    acks: list[GcsAck] = []
    todo = list(steps)
    sent_at, now_s = -1.0, 0.0
    deadline = time.monotonic() + timeout_s
    try:
        while todo and time.monotonic() < deadline:
            msg = conn.recv_match(blocking=False)
            if msg is None:
                await asyncio.sleep(0.01)
                continue
            if msg.get_srcSystem() != sysid:
                continue
            answer = _gcs_answer(msg, todo[0])
            if msg.get_type() == "GLOBAL_POSITION_INT":
                now_s = msg.time_boot_ms / 1000.0
            elif answer is not None:
                if answers is not None:
                    answers.append(GcsAck(todo[0], now_s, answer))
                sent_at = -1.0
                if answer == 0 or todo[0].command == "mode":
                    acks.append(GcsAck(todo.pop(0), now_s, answer))
                    continue
                sent_at = now_s  # busy: again in 1 s
            if todo and now_s >= todo[0].at_s and now_s - sent_at >= 1.0:
                _gcs_send(conn, sysid, todo[0], autopilot)
                sent_at = now_s
    finally:
        conn.close()
    return acks


async def _first_packet(conn: Any, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while conn.recv_match(blocking=False) is None:
        if time.monotonic() > deadline:
            raise TimeoutError("the ground station heard nothing")
        await asyncio.sleep(0.01)


def _gcs_answer(msg: Any, step: GcsStep) -> int | None:
    """The result in ``msg`` if it answers ``step`` (addressed to us), else None."""
    kind = msg.get_type()
    if getattr(msg, "target_system", GCS_IDS[0]) != GCS_IDS[0]:
        return None
    if step.command == "mode" and kind == "COMMAND_ACK" and msg.command == DO_SET_MODE:
        return int(msg.result)
    if step.command == "clear" and kind == "MISSION_ACK" and msg.mission_type == 0:
        return int(msg.type)
    return None


def _gcs_send(conn: Any, sysid: int, step: GcsStep, autopilot: int) -> None:
    if step.command == "mode":
        base, custom = flight_modes.encode(autopilot, step.mode)
        conn.mav.command_long_send(sysid, 1, DO_SET_MODE, 0, base, custom, 0, 0, 0, 0, 0)
    else:
        conn.mav.mission_clear_all_send(sysid, 1, 0)


# --- the daemon, in process or as a process ------------------------------------------------


class InProcessDaemon:
    """``Service`` in this process, as the demo runs it (control socket off)."""

    generation = 0  # a restart would make it 1; this one is never restarted

    def __init__(self, config: Config) -> None:
        self.service = Service(config, control=False)
        self._stop = asyncio.Event()
        self._runner: asyncio.Task[None] | None = None

    async def start(self) -> None:
        await self.service.start()
        self._runner = asyncio.create_task(self.service.run(self._stop), name="daemon")

    @property
    def failed(self) -> str | None:
        if self._runner is None or not self._runner.done():
            return None
        exc = None if self._runner.cancelled() else self._runner.exception()
        return f"daemon stopped: {exc!r}"

    async def status(self) -> dict[str, Any] | None:
        return self.service.status()

    async def stop(self) -> None:
        self._stop.set()
        if self._runner is not None:
            await asyncio.gather(self._runner, return_exceptions=True)
        await self.service.stop()


class ProcessDaemon:
    """``planner-service run --config FILE`` as a process, logging to ``log_file``; killed and
    started again on the same port by the restart row."""

    def __init__(self, config_file: Path, control: Path, log_file: Path) -> None:
        self.config_file, self.control, self.log_file = config_file, control, log_file
        self.generation = -1
        self.proc: asyncio.subprocess.Process | None = None
        self.killed = False  # by us: not a failure
        self.planner_pids: set[int] = set()  # the planning processes each daemon started

    async def start(self) -> None:
        """Start it and wait until its planner serves (RuntimeError if it exits first)."""
        self.generation += 1
        self.killed = False
        with open(self.log_file, "ab") as err:
            self.proc = await asyncio.create_subprocess_exec(
                *CLI, "run", "--config", str(self.config_file),
                stdin=asyncio.subprocess.DEVNULL, stdout=asyncio.subprocess.DEVNULL, stderr=err,
            )  # fmt: skip
        deadline = time.monotonic() + DAEMON_READY_S
        while time.monotonic() < deadline:
            if self.proc.returncode is not None:
                raise RuntimeError(f"planner-service exited {self.proc.returncode} at start")
            s = await self.status()
            if s is not None and s["planner"]["state"] == "running":
                return
            await asyncio.sleep(0.1)
        raise RuntimeError(f"planner-service not ready in {DAEMON_READY_S:g} s")

    def kill(self) -> None:
        """SIGKILL, now (called from a proxy tap, in the middle of a transfer)."""
        if self.proc is not None and self.proc.returncode is None:
            self.killed = True
            self.proc.send_signal(signal.SIGKILL)

    async def restart(self) -> None:
        if self.proc is not None:
            await self.proc.wait()
        await self.start()

    @property
    def failed(self) -> str | None:
        if self.proc is None or self.proc.returncode is None or self.killed:
            return None
        return f"planner-service exited {self.proc.returncode}"

    async def status(self) -> dict[str, Any] | None:
        try:
            s: dict[str, Any] = await asyncio.to_thread(request, self.control, "status", 1.0)
        except ControlError:
            return None
        planner = s.get("planner", {})
        self.planner_pids.update(p for p in (planner.get("pid"), planner.get("spare_pid")) if p)
        return s

    async def stop(self) -> None:
        if self.proc is not None and self.proc.returncode is None:
            self.proc.terminate()
            try:
                await asyncio.wait_for(self.proc.wait(), 15.0)
            except TimeoutError:
                self.proc.kill()
                await self.proc.wait()
        await asyncio.sleep(0.5)  # a killed daemon's planners see EOF on their pipe and exit
        for pid in self.planner_pids:
            if _is_planner_process(pid):  # left behind by the SIGKILLed daemon
                log.warning("planning process %d outlived its daemon: killed", pid)
                os.kill(pid, signal.SIGKILL)


def daemon_yaml(work: Path, control: Path, port: int, speed: float, key_file: Path | None) -> Path:
    """config/planner.yaml for this engagement: the paper scenario, this port and control
    socket, time scale = the SITL's speed, and the demo's report speed limit (2 x 200 m/s)."""
    text = PLANNER_YAML.read_text()
    edits = {
        "scenario: scenario-paper.yaml": f"scenario: {PAPER}",
        "/run/planner-service/control.sock": str(control),
        "udpin:127.0.0.1:14550": f"udpin:127.0.0.1:{port}",
        "time_scale: 1.0": f"time_scale: {speed:g}",
        "max_speed_mps: 1000.0": "max_speed_mps: 400.0",
        "dir: /var/log/planner-service": f"dir: {work / 'records'}",
    }
    for old, new in edits.items():
        if text.count(old) != 1:
            raise RuntimeError(f"{PLANNER_YAML}: expected one {old!r}")
        text = text.replace(old, new)
    if key_file is not None:
        text += f"\nsigning: {{key_file: {key_file}, require: true}}\n"
    path = work / "planner.yaml"
    path.write_text(text)
    return path


def _proc_stat(pid: int) -> list[str] | None:
    """The fields of /proc/PID/stat after the command name, or None if there is no such pid."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def is_our_child(pid: int) -> bool:
    """``pid`` lives and is a child of this process: never signal a pid the OS gave away."""
    fields = _proc_stat(pid)
    return fields is not None and fields[0] != "Z" and int(fields[1]) == os.getpid()


def _is_planner_process(pid: int) -> bool:
    """A multiprocessing child (the daemon's planners) still alive under ``pid``."""
    fields = _proc_stat(pid)
    if fields is None or fields[0] == "Z":
        return False
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False
    return b"multiprocessing" in cmdline


# --- what one engagement records -------------------------------------------------------------


@dataclass
class History:
    """The daemon's status as polled: every cycle (by daemon generation and cycle number),
    the strikes it saw, and the last status of each generation."""

    cycles: dict[tuple[int, int], dict[str, Any]] = field(default_factory=dict)
    strikes_seen: dict[int, dict[str, float]] = field(default_factory=dict)
    last: dict[int, dict[str, Any]] = field(default_factory=dict)

    def record(self, generation: int, status: dict[str, Any], clock: SimClock) -> None:
        for c in status["last_cycles"]:
            key = (generation, int(c["cycle"]))
            if key not in self.cycles:
                self.cycles[key] = {**c, "sim_s": clock.at(float(c["started_unix"]))}
        seen = self.strikes_seen.setdefault(generation, {})
        for uav, t in status["strikes_seen"].items():
            seen.setdefault(uav, float(t))
        self.last[generation] = status

    def ordered(self) -> list[dict[str, Any]]:
        return [self.cycles[k] for k in sorted(self.cycles)]

    def sim_time_of(self, generation: int, t_s: float) -> float | None:
        """A daemon time (vehicle s since its first cycle) in sim time, through the cycle of
        that generation closest to it (its wall-clock start as the proxy's clock saw it)."""
        mine = [c for (g, _), c in self.cycles.items() if g == generation and c["sim_s"]]
        if not mine:
            return None
        c = min(mine, key=lambda c: abs(float(c["t_s"]) - t_s))
        return float(c["sim_s"]) + t_s - float(c["t_s"])

    def cycles_with(self, key: str, prefix: str) -> list[dict[str, Any]]:
        """The cycles whose list ``key`` (silent, coasting, lost, operator) names ``prefix``."""
        return [c for c in self.ordered() if any(x.startswith(prefix) for x in c[key])]

    def max_gap_s(self) -> float | None:
        """The longest sim time between two completed cycles (over restarts too)."""
        times = sorted(c["sim_s"] for c in self.cycles.values() if c["sim_s"] is not None)
        gaps = [b - a for a, b in pairwise(times)]
        return round(max(gaps), 2) if gaps else None

    def final(self) -> dict[str, Any]:
        return self.last[max(self.last)] if self.last else {}


@dataclass
class Run:
    """One engagement while it runs: what a fault's hooks reach."""

    fault: Fault
    work: Path
    clock: SimClock
    proxy: UdpProxy
    daemon: InProcessDaemon | ProcessDaemon
    gcs_port: int | None = None
    key: bytes | None = None
    timeout_s: float = 0.0
    history: History = field(default_factory=History)
    notes: dict[str, Any] = field(default_factory=dict)  # what the fault measured

    @property
    def truth(self) -> Path:
        return self.work / "truth.jsonl"


def truth_events(path: Path) -> list[dict[str, Any]]:
    """The event records of a truth log (a line cut off by the sim's stop is skipped)."""
    events = []
    with contextlib.suppress(FileNotFoundError), open(path, encoding="utf-8") as f:
        for line in f:
            if '"event"' in line:
                with contextlib.suppress(ValueError):
                    events.append(json.loads(line))
    return events


def accepted_at(events: list[dict[str, Any]], uav: str, by: tuple[int, int] = OURS) -> list[float]:
    """Sim times of the missions ``uav`` accepted from ``by``."""
    return [
        float(e["t"])
        for e in events
        if e["event"] == "mission_accepted"
        and e["id"] == uav
        and (e["partner_sysid"], e["partner_compid"]) == by
    ]


# --- the faults --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Filters:
    drop: Drop | None = None
    delay: Delay | None = None
    copies: Copies | None = None
    taps: tuple[Tap, ...] = ()


@dataclass
class Fault:
    """One row: how its engagement is set up, the fault, and what it reports. The hooks
    (``filters``, ``inject``, ``measure``, ``checks``, ``summary``) default to nothing."""

    number: int
    key: str
    name: str
    speed: float = SPEED
    profile: str = "px4"
    sim_args: tuple[str, ...] = ()
    signing: bool = False
    gcs: bool = False
    in_process: bool = True

    def filters(self, clock: SimClock) -> Filters:
        return Filters()

    def configure(self, config: Config) -> Config:
        return config

    async def inject(self, run: Run) -> None:
        """Runs beside the engagement; cancelled when it ends (clean up in a finally)."""

    def measure(self, run: Run, events: list[dict[str, Any]]) -> dict[str, Any]:
        return {}

    def checks(self, run: Run, judged: Judgement, events: list[dict[str, Any]]) -> list[str]:
        """The fault's own pass conditions that failed (beyond no loss, no false strike)."""
        return []

    def summary(self, m: dict[str, Any]) -> str:
        return ""


async def until_sim(run: Run, t_s: float) -> None:
    """Wait (polling the proxy's clock) until the sim reaches ``t_s``."""
    while run.clock.now_s < t_s:
        await asyncio.sleep(0.02)


@dataclass
class EnemyGap(Fault):
    sysid: int = 101
    enemy: str = "ENEMY0"
    start_s: float = 30.0
    duration_s: float = 8.0
    _silence: SilenceSource | None = None

    def filters(self, clock: SimClock) -> Filters:
        self._silence = SilenceSource(self.sysid, self.start_s, self.duration_s)
        return Filters(drop=self._silence)

    def measure(self, run: Run, events: list[dict[str, Any]]) -> dict[str, Any]:
        s = self._silence
        assert s is not None
        coasting = run.history.cycles_with("coasting", self.enemy)
        lost = run.history.cycles_with("lost", self.enemy)
        return {
            "datagrams_dropped": s.dropped,
            "silent_from_s": s.first_dropped_s,
            "silent_to_s": s.last_dropped_s,
            "cycles_coasting": len(coasting),
            "cycles_lost": len(lost),
            "first_coasting_s": _first_sim(coasting),
        }

    def checks(self, run: Run, judged: Judgement, events: list[dict[str, Any]]) -> list[str]:
        s = self._silence
        assert s is not None
        out = []
        if s.first_dropped_s is None or (s.last_dropped_s or 0) - s.first_dropped_s < 7.0:
            out.append("the gap did not happen")
        if not run.history.cycles_with("coasting", self.enemy):
            out.append(f"{self.enemy} never coasted")
        return out

    def summary(self, m: dict[str, Any]) -> str:
        return (
            f"dropped {m['datagrams_dropped']} ({_t(m['silent_from_s'])}-"
            f"{_t(m['silent_to_s'])} s); coasting {m['cycles_coasting']} cycles from "
            f"{_t(m['first_coasting_s'])} s, lost {m['cycles_lost']}"
        )


@dataclass
class AdsbLoss(Fault):
    rate: float = 0.3
    _loss: RandomLoss | None = None

    def filters(self, clock: SimClock) -> Filters:
        self._loss = RandomLoss(self.rate, SEED, msgids={ADSB_VEHICLE_ID}, directions=("up",))
        return Filters(drop=self._loss)

    def measure(self, run: Run, events: list[dict[str, Any]]) -> dict[str, Any]:
        loss = self._loss
        assert loss is not None
        final = run.history.final()
        return {
            "adsb_seen": loss.seen,
            "adsb_dropped": loss.dropped,
            "cycles_any_enemy_coasting": len(run.history.cycles_with("coasting", "")),
            "cycles_any_enemy_lost": len(run.history.cycles_with("lost", "")),
            "tracks_rejected": final.get("tracks_rejected", {}),
        }

    def summary(self, m: dict[str, Any]) -> str:
        rate = m["adsb_dropped"] / max(1, m["adsb_seen"])
        return (
            f"ADS-B dropped {m['adsb_dropped']}/{m['adsb_seen']} ({rate:.0%}); cycles with an "
            f"enemy coasting {m['cycles_any_enemy_coasting']}, lost "
            f"{m['cycles_any_enemy_lost']}; rejected {_rejected(m['tracks_rejected'])}"
        )


@dataclass
class OwnDropout(Fault):
    uav: str = "UAV1"
    start_s: float = 20.0
    duration_s: float = 15.0

    def measure(self, run: Run, events: list[dict[str, Any]]) -> dict[str, Any]:
        silent = run.history.cycles_with("silent", self.uav)
        end = self.start_s + self.duration_s
        up = run.history.final().get("uploads", {}).get(self.uav, {})
        return {
            "cycles_silent": len(silent),
            "silent_from_s": _first_sim(silent),
            "silent_to_s": _last_sim(silent),
            "first_mission_after_s": _after(accepted_at(events, self.uav), end),
            "upload_timeouts": up.get("timeouts"),
            "upload_retries": up.get("retries"),
        }

    def checks(self, run: Run, judged: Judgement, events: list[dict[str, Any]]) -> list[str]:
        m = run.notes
        out = []
        if not m["cycles_silent"]:
            out.append(f"{self.uav} was never left out")
        end = self.start_s + self.duration_s
        if judged.engagement_time_s > end + 5.0 and m["first_mission_after_s"] is None:
            out.append(f"no mission to {self.uav} after the dropout")
        return out

    def summary(self, m: dict[str, Any]) -> str:
        return (
            f"left out {m['cycles_silent']} cycles ({_t(m['silent_from_s'])}-"
            f"{_t(m['silent_to_s'])} s), mission again {_dt(m['first_mission_after_s'])} after "
            f"it; its timeouts {m['upload_timeouts']}, retries {m['upload_retries']}"
        )


@dataclass
class Reordering(Fault):
    jitter_s: float = 0.080

    def filters(self, clock: SimClock) -> Filters:
        return Filters(delay=UniformDelay(0.0, self.jitter_s, SEED))

    def measure(self, run: Run, events: list[dict[str, Any]]) -> dict[str, Any]:
        final = run.history.final()
        return {
            "proxy_delayed": run.proxy.stats.delayed,
            "proxy_reordered": run.proxy.stats.reordered,
            "tracks_rejected": final.get("tracks_rejected", {}),
            **_upload_totals(final),
        }

    def checks(self, run: Run, judged: Judgement, events: list[dict[str, Any]]) -> list[str]:
        return [] if run.proxy.stats.reordered else ["nothing was reordered"]

    def summary(self, m: dict[str, Any]) -> str:
        out_of_order = m["tracks_rejected"].get("out_of_order", 0)
        return (
            f"reordered {m['proxy_reordered']}/{m['proxy_delayed']}; daemon dropped "
            f"{out_of_order} reports as out of order; uploads {_uploads(m)}"
        )


@dataclass
class PlannerStopped(Fault):
    at_s: float = 30.0
    stopped_wall_s: float = 5.0

    async def inject(self, run: Run) -> None:
        """SIGSTOP the serving planner at ``at_s``; SIGCONT it ``stopped_wall_s`` later if it is
        still there. Whatever was stopped and still exists at the end is continued and killed."""
        daemon = run.daemon
        assert isinstance(daemon, InProcessDaemon)
        await until_sim(run, self.at_s)
        pid = daemon.service.planner.pid
        if pid is None or not is_our_child(pid):
            run.notes["error"] = "no serving planning process to stop"
            return
        os.kill(pid, signal.SIGSTOP)
        run.notes.update(stopped_pid=pid, stopped_at_s=round(run.clock.now_s, 2))
        try:
            await asyncio.sleep(self.stopped_wall_s)
            run.notes["still_there_after_s"] = is_our_child(pid)
            if is_our_child(pid):
                os.kill(pid, signal.SIGCONT)
            run.notes["serving_pid_after"] = daemon.service.planner.pid
        finally:
            if is_our_child(pid):
                os.kill(pid, signal.SIGCONT)
                os.kill(pid, signal.SIGKILL)

    def measure(self, run: Run, events: list[dict[str, Any]]) -> dict[str, Any]:
        planner = run.history.final().get("planner", {})
        restart = planner.get("last_restart") or {}
        return {
            **{k: run.notes.get(k) for k in ("stopped_pid", "stopped_at_s", "still_there_after_s")},
            "serving_pid_after": run.notes.get("serving_pid_after"),
            "planner_timeouts": planner.get("timeouts"),
            "planner_restarts": planner.get("restarts"),
            "planner_skipped": planner.get("skipped"),
            "restart_reason": restart.get("reason"),
            "waited_s": restart.get("waited_s"),
            "old_exitcode": restart.get("old_exitcode"),
            "ready_after_s": restart.get("ready_after_s"),
            "max_cycle_gap_s": run.history.max_gap_s(),
        }

    def checks(self, run: Run, judged: Judgement, events: list[dict[str, Any]]) -> list[str]:
        m = run.notes
        out = [m["error"]] if "error" in m else []
        if not m.get("planner_restarts"):
            out.append("the stopped planner was not replaced")
        if m.get("still_there_after_s"):
            out.append(f"planning process {m.get('stopped_pid')} still there after 5 s")
        return out

    def summary(self, m: dict[str, Any]) -> str:
        return (
            f"stopped at {_t(m['stopped_at_s'])} s; timeouts {m['planner_timeouts']}, restarts "
            f"{m['planner_restarts']}, skipped {m['planner_skipped']}; killed after "
            f"{_t(m['waited_s'])} s (exit {m['old_exitcode']}); longest cycle gap "
            f"{_t(m['max_cycle_gap_s'])} s (sim)"
        )


@dataclass
class KillMidUpload:
    """A proxy tap: from ``after_s`` of sim time, the first mission item past the first of a
    transfer on its way to a vehicle kills the daemon (SIGKILL, there and then)."""

    clock: SimClock
    after_s: float
    kill: Any = None  # Callable[[], None], set once the daemon exists
    fired: asyncio.Event = field(default_factory=asyncio.Event)
    at_s: float | None = None
    sysid: int | None = None
    seq: int | None = None

    def __call__(self, datagram: bytes, direction: str) -> None:
        if self.fired.is_set() or direction != "down" or self.clock.now_s < self.after_s:
            return
        source = mavlink_source(datagram)
        if source is None or source[2] != MISSION_ITEM_INT_ID or self.kill is None:
            return
        payload = datagram[10 : 10 + datagram[1]].ljust(38, b"\0")
        seq, target = struct.unpack_from("<H", payload, 28)[0], payload[32]
        if seq < 1:
            return
        self.kill()
        self.at_s, self.sysid, self.seq = round(self.clock.now_s, 2), target, seq
        self.fired.set()


@dataclass
class DaemonKilled(Fault):
    after_s: float = 30.0
    give_up_s: float = 45.0  # no transfer by then: killed anyway, and the row says so
    _trigger: KillMidUpload | None = None

    def filters(self, clock: SimClock) -> Filters:
        self._trigger = KillMidUpload(clock, self.after_s)
        return Filters(taps=(self._trigger,))

    async def inject(self, run: Run) -> None:
        daemon, trigger = run.daemon, self._trigger
        assert isinstance(daemon, ProcessDaemon) and trigger is not None
        trigger.kill = daemon.kill
        waiting = asyncio.create_task(until_sim(run, self.give_up_s))
        fired = asyncio.create_task(trigger.fired.wait())
        try:
            await asyncio.wait((waiting, fired), return_when=asyncio.FIRST_COMPLETED)
        finally:
            waiting.cancel()
            fired.cancel()
        if not trigger.fired.is_set():
            daemon.kill()
            trigger.at_s = round(run.clock.now_s, 2)
            run.notes["mid_upload"] = False
        else:
            run.notes["mid_upload"] = True
        killed_wall = time.monotonic()
        await daemon.restart()
        run.notes["restart_ready_wall_s"] = round(time.monotonic() - killed_wall, 2)

    def measure(self, run: Run, events: list[dict[str, Any]]) -> dict[str, Any]:
        trigger = self._trigger
        assert trigger is not None
        kill = trigger.at_s
        back = {}
        for uav in ("UAV0", "UAV1", "UAV2", "UAV3"):
            first = _after(accepted_at(events, uav), kill) if kill is not None else None
            back[uav] = first
        restarted = [c for (g, _), c in run.history.cycles.items() if g >= 1]
        first_cycle = min((c["sim_s"] for c in restarted if c["sim_s"]), default=None)
        final = run.history.final()
        return {
            "killed_at_s": kill,
            "mid_upload": run.notes.get("mid_upload"),
            "transfer_to_sysid": trigger.sysid,
            "item_seq": trigger.seq,
            "restart_ready_wall_s": run.notes.get("restart_ready_wall_s"),
            "first_cycle_after_s": None if first_cycle is None or kill is None
            else round(first_cycle - kill, 2),
            "mission_again_after_s": back,
            "all_again_after_s": None if None in back.values()
            else max(v for v in back.values() if v is not None),
            "rejected_after_kill": sum(
                1 for e in events if e["event"] == "mission_rejected" and kill is not None
                and float(e["t"]) >= kill
            ),
            "second_daemon": _upload_totals(final),
        }  # fmt: skip

    def checks(self, run: Run, judged: Judgement, events: list[dict[str, Any]]) -> list[str]:
        m = run.notes
        out = [] if m.get("mid_upload") else ["not killed mid-upload"]
        if m.get("all_again_after_s") is None:
            out.append("not every vehicle got a mission from the restarted daemon")
        return out

    def summary(self, m: dict[str, Any]) -> str:
        return (
            f"killed at {_t(m['killed_at_s'])} s sending item {m['item_seq']} to sysid "
            f"{m['transfer_to_sysid']}; up again after {_t(m['restart_ready_wall_s'])} s wall, "
            f"first cycle +{_t(m['first_cycle_after_s'])} s, all 4 re-uploaded "
            f"+{_t(m['all_again_after_s'])} s (sim); {m['rejected_after_kill']} transfer(s) "
            f"failed on the vehicles"
        )


@dataclass
class RebootSigned(Fault):
    uav: str = "UAV2"
    sysid: int = 3
    at_s: float = 30.0
    silent_s: float = 5.0

    async def inject(self, run: Run) -> None:
        assert run.gcs_port is not None and run.key is not None
        answers: list[GcsAck] = []
        try:
            acks = await ground_station(
                run.gcs_port, self.sysid, [GcsStep(self.at_s + self.silent_s, "clear")],
                run.timeout_s, autopilot=flight_modes.PX4, key=run.key, answers=answers,
            )  # fmt: skip
            run.notes["cleared_at_s"] = acks[0].t_s if acks else None
        finally:
            run.notes["clear_answers"] = [(a.t_s, a.result) for a in answers]

    def measure(self, run: Run, events: list[dict[str, Any]]) -> dict[str, Any]:
        final = run.history.final()
        cleared = run.notes.get("cleared_at_s")
        again = None if cleared is None else _after(accepted_at(events, self.uav), cleared)
        signing = (final.get("links") or [{}])[0].get("signing") or {}
        return {
            "cleared_at_s": cleared,
            "mission_again_after_s": again,
            "no_mission_reported": final.get("uploads", {})
            .get(self.uav, {})
            .get("no_mission_reported"),
            "signing": signing,
        }

    def checks(self, run: Run, judged: Judgement, events: list[dict[str, Any]]) -> list[str]:
        m = run.notes
        if m.get("cleared_at_s") is None:
            return ["the mission was never wiped"]
        return [] if m.get("mission_again_after_s") is not None else [f"{self.uav} got no mission"]

    def summary(self, m: dict[str, Any]) -> str:
        s = m["signing"]
        return (
            f"wiped at {_t(m['cleared_at_s'])} s, mission again +"
            f"{_t(m['mission_again_after_s'])} s (no_mission_reported "
            f"{m['no_mission_reported']}); signed ok {s.get('signed_ok')}, bad "
            f"{s.get('bad_signature')}, replayed {s.get('replayed')}, stale "
            f"{s.get('stale_stream')}, unsigned {s.get('unsigned_rejected')}"
        )


@dataclass
class OperatorLoiter(Fault):
    uav: str = "UAV1"
    sysid: int = 2
    loiter_s: float = 25.0
    auto_s: float = 45.0

    async def inject(self, run: Run) -> None:
        assert run.gcs_port is not None
        steps = [GcsStep(self.loiter_s, "mode", "LOITER"), GcsStep(self.auto_s, "mode", "AUTO")]
        acks = await ground_station(run.gcs_port, self.sysid, steps, run.timeout_s)
        run.notes["acks"] = [(a.step.mode, a.t_s, a.result) for a in acks]

    def measure(self, run: Run, events: list[dict[str, Any]]) -> dict[str, Any]:
        modes = [e for e in events if e["event"] == "mode" and e["id"] == self.uav]
        held = [e["t"] for e in modes if e["mode"] == "LOITER"]
        back = [e["t"] for e in modes if e["mode"] == "AUTO"]
        uploads = accepted_at(events, self.uav)
        held_from = float(held[0]) if held else None
        held_to = float(back[0]) if back else None
        during = [] if held_from is None or held_to is None else [
            t for t in uploads if held_from + HOLD_GRACE_S < t < held_to
        ]  # fmt: skip
        up = run.history.final().get("uploads", {}).get(self.uav, {})
        return {
            "acks": run.notes.get("acks", []),
            "held_from_s": held_from,
            "held_to_s": held_to,
            "mode_changes_not_by_gcs": sum(e["by_sysid"] != GCS_IDS[0] for e in modes),
            "uploads_during_hold": len(during),
            "uploads_during_hold_at_s": during,
            "mission_after_auto_s": None if held_to is None else _after(uploads, held_to),
            "operator_held_cycles": len(run.history.cycles_with("operator", f"{self.uav}:")),
            "withheld": up.get("withheld"),
        }

    def checks(self, run: Run, judged: Judgement, events: list[dict[str, Any]]) -> list[str]:
        m = run.notes
        out = []
        if len(m["acks"]) != 2 or any(a[2] != 0 for a in m["acks"]):
            out.append(f"mode commands not both accepted: {m['acks']}")
        if m["uploads_during_hold"]:
            out.append(f"{m['uploads_during_hold']} upload(s) during the hold")
        if m["mode_changes_not_by_gcs"]:
            out.append("a mode change not by the operator")
        after = m["mission_after_auto_s"]
        if (
            m["held_to_s"] is not None
            and judged.engagement_time_s > m["held_to_s"] + 4.0
            and (after is None or after > 4.0)
        ):
            out.append(f"no mission within 4 s of AUTO ({after})")
        return out

    def summary(self, m: dict[str, Any]) -> str:
        return (
            f"held {_t(m['held_from_s'])}-{_t(m['held_to_s'])} s: {m['operator_held_cycles']} "
            f"cycles held, {m['withheld']} plans withheld, {m['uploads_during_hold']} uploads "
            f"after {HOLD_GRACE_S:g} s; mission +{_t(m['mission_after_auto_s'])} s after AUTO"
        )


@dataclass
class LossyLink(Fault):
    loss: float = 0.2
    delay_s: float = 0.040
    jitter_s: float = 0.080
    dup: float = 0.02
    _loss: RandomLoss | None = None

    def filters(self, clock: SimClock) -> Filters:
        self._loss = RandomLoss(self.loss, SEED)
        return Filters(
            drop=any_of(self._loss),
            delay=UniformDelay(self.delay_s, self.jitter_s, SEED + 1),
            copies=RandomDuplicate(self.dup, SEED + 2),
        )

    def configure(self, config: Config) -> Config:
        """The demo's mission timing for a radio: about two worst round trips per wait."""
        radio = DemoOptions(PAPER, delay_ms=self.delay_s * 1e3, jitter_ms=self.jitter_s * 1e3)
        return replace(config, links=(radio_link(config.links[0], radio),))

    def measure(self, run: Run, events: list[dict[str, Any]]) -> dict[str, Any]:
        stats = run.proxy.stats
        final = run.history.final()
        return {
            "proxy": asdict(stats),
            "tracks_rejected": final.get("tracks_rejected", {}),
            **_upload_totals(final),
        }

    def summary(self, m: dict[str, Any]) -> str:
        p = m["proxy"]
        return (
            f"dropped {p['dropped']}, duplicated {p['duplicated']}, reordered {p['reordered']}; "
            f"out of order {m['tracks_rejected'].get('out_of_order', 0)}; uploads {_uploads(m)}"
        )


ROWS: tuple[Fault, ...] = (
    Fault(0, "baseline", "no fault (reference)"),
    EnemyGap(1, "enemy-gap", "enemy gap 8 s", sim_args=("--enemy-feed", "sysid")),
    AdsbLoss(2, "adsb-loss", "adsb only, 30 % loss", sim_args=("--enemy-feed", "adsb")),
    OwnDropout(3, "own-dropout", "own dropout 15 s", sim_args=("--dropout", "2:20:15")),
    Reordering(4, "reorder", "reordering link"),
    PlannerStopped(5, "planner-stop", "planner stopped 5 s"),
    DaemonKilled(6, "daemon-kill", "daemon SIGKILL mid-upload", in_process=False),
    RebootSigned(7, "reboot-signed", "vehicle reboot under signing", signing=True, gcs=True,
                 sim_args=("--dropout", "3:30:5")),
    OperatorLoiter(8, "operator-loiter", "operator LOITER 20 s", profile="ardupilot", gcs=True),
    LossyLink(9, "lossy", "lossy link (speed 2)", speed=2.0),
)  # fmt: skip


# --- running a row -----------------------------------------------------------------------------


@dataclass(frozen=True)
class StrikeCheck:
    uav: str
    daemon_s: float | None  # sim time at which the daemon marked it done
    truth_s: float | None
    false: bool


@dataclass
class RowResult:
    number: int
    key: str
    name: str
    outcome: str
    engagement_time_s: float
    lost: list[str]
    false_strikes: list[str]
    strikes: list[StrikeCheck]
    violations: dict[str, int]
    min_threat_distance_km: float
    min_separation_km: float
    measured: dict[str, Any]
    summary: str
    failed_checks: list[str]
    daemon: dict[str, Any]
    stopped_by: str
    judge_agrees: bool
    wall_s: float
    speed: float
    profile: str
    error: str | None = None
    work: str | None = None
    cycles: list[list[Any]] = field(default_factory=list)  # see CYCLE_FIELDS
    conditions: dict[str, Any] = field(default_factory=dict)  # load, the SITL's real speed-up

    @property
    def missed_strikes(self) -> list[str]:
        """Strikes in the truth the daemon never saw (not a safety fault: a struck enemy stops
        reporting, and the daemon only sees a strike on fresh tracks)."""
        return [s.uav for s in self.strikes if s.truth_s is not None and s.daemon_s is None]

    @property
    def failed(self) -> bool:
        """What makes the matrix fail: a loss, a false strike, a row that could not run."""
        return bool(self.lost or self.false_strikes or self.error)


async def run_row(fault: Fault, work: Path, sockets: Path) -> RowResult:
    """Fly one engagement with ``fault`` and judge it; every process and socket started here
    is stopped before it returns."""
    scenario = load_scenario(PAPER)
    started = time.monotonic()
    clock = SimClock()
    f = fault.filters(clock)
    proxy = UdpProxy(("127.0.0.1", 0), drop=f.drop or (lambda d, s: False), delay=f.delay,
                     copies=f.copies, taps=[clock, *f.taps])  # fmt: skip
    port = free_udp_port()
    key_file = work / "signing.key" if fault.signing else None
    key = write_key(key_file) if key_file is not None else None
    daemon = _daemon(fault, work, sockets, port, key_file, key)
    timeout_s = scenario.max_time_s / fault.speed + MARGIN_S
    run = Run(fault, work, clock, proxy, daemon, free_udp_port() if fault.gcs else None, key,
              timeout_s)  # fmt: skip
    sitl: SitlProcess | None = None
    injector: asyncio.Task[None] | None = None
    error: str | None = None
    stopped_by = "error"
    handler = _log_to(work / "daemon.log") if fault.in_process else None
    run.notes["load_at_start"] = round(os.getloadavg()[0], 2)
    try:
        await daemon.start()
        proxy.target = ("127.0.0.1", port)
        ports = [await proxy.start(), *([run.gcs_port] if run.gcs_port else [])]
        sim_args = fault.sim_args + (("--signing-key", str(key_file)) if key_file else ())
        sitl = await SitlProcess.start(
            PAPER, ports, fault.speed, fault.profile, run.truth, SEED, sim_args
        )
        injector = asyncio.create_task(fault.inject(run), name=f"fault {fault.key}")
        stopped_by = await _watch(run, sitl, time.monotonic() + timeout_s)
        if injector.done() and not injector.cancelled() and injector.exception() is not None:
            error = f"fault injection failed: {injector.exception()!r}"
    except Exception as exc:  # a row that cannot run is reported, the matrix goes on
        error = f"{type(exc).__name__}: {exc}"
    finally:
        if injector is not None:
            injector.cancel()
            await asyncio.gather(injector, return_exceptions=True)
        await daemon.stop()
        if sitl is not None:
            await sitl.stop()
        proxy.close()
        if handler is not None:
            logging.getLogger().removeHandler(handler)
            handler.close()
    return _result(run, stopped_by, error, time.monotonic() - started)


def _daemon(
    fault: Fault, work: Path, sockets: Path, port: int, key_file: Path | None, key: bytes | None
) -> InProcessDaemon | ProcessDaemon:
    control = sockets / f"{fault.number}.sock"
    if not fault.in_process:
        config_file = daemon_yaml(work, control, port, fault.speed, key_file)
        return ProcessDaemon(config_file, control, work / "daemon.log")
    config = config_for(
        load_scenario(PAPER), port, control, speed=fault.speed, profile=fault.profile, seed=SEED
    )
    if key is not None:
        config = replace(config, signing=Signing(key, require=True))
    return InProcessDaemon(fault.configure(config))


def _log_to(path: Path) -> logging.Handler:
    """The in-process daemon's log (INFO and up) to ``path``, as ``planner-service run`` logs."""
    handler = logging.FileHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    root = logging.getLogger()
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    return handler


async def _watch(run: Run, sitl: SitlProcess, deadline: float) -> str:
    """Follow the truth log until the referee ends the engagement, polling the daemon's
    status; returns what stopped it."""
    tail = TruthTail(run.truth)
    while True:
        tail.poll()
        status = await run.daemon.status()
        if status is not None:
            run.history.record(run.daemon.generation, status, run.clock)
        if tail.end is not None:
            return "referee"
        if sitl.proc.returncode is not None:
            return "sim exited"
        if run.daemon.failed is not None:
            return run.daemon.failed
        if time.monotonic() > deadline:
            return "timeout"
        await asyncio.sleep(STATUS_POLL_S)


def _result(run: Run, stopped_by: str, error: str | None, wall_s: float) -> RowResult:
    fault = run.fault
    try:
        judged = judge_truth(run.truth)
    except (OSError, ValueError) as exc:
        return _unjudged(run, stopped_by, error or f"no truth log: {exc}", wall_s)
    events = truth_events(run.truth)
    outcome = judged.outcome
    if stopped_by != "referee" and outcome == "running":
        outcome = "timeout" if stopped_by == "timeout" else "stopped"
    strikes = strike_checks(run.history, judged)
    conditions = _conditions(run)
    summary, failed_checks = "", []
    try:
        run.notes.update(fault.measure(run, events))
        summary = fault.summary(run.notes)
        failed_checks = fault.checks(run, judged, events)
    except Exception as exc:  # a report that cannot be made is an error of the row
        error = error or f"report failed: {type(exc).__name__}: {exc}"
    measured = dict(run.notes)
    final = run.history.final()
    return RowResult(
        number=fault.number,
        key=fault.key,
        name=fault.name,
        outcome=outcome,
        engagement_time_s=judged.engagement_time_s,
        lost=list(judged.lost),
        false_strikes=[s.uav for s in strikes if s.false],
        strikes=strikes,
        violations=dict(judged.violations),
        min_threat_distance_km=round(judged.min_threat_distance_km, 3),
        min_separation_km=round(judged.min_separation_km, 3),
        measured=measured,
        summary=summary,
        failed_checks=failed_checks,
        daemon=_daemon_counters(final, run.history),
        stopped_by=stopped_by,
        judge_agrees=judged.agrees_with_sim,
        wall_s=round(wall_s, 1),
        speed=fault.speed,
        profile=fault.profile,
        error=error,
        cycles=[[c.get(k) for k in CYCLE_FIELDS] for c in run.history.ordered()],
        conditions=conditions,
    )


def _conditions(run: Run) -> dict[str, Any]:
    """What the row ran under: the machine's load, and how fast the sim really went as the
    proxy saw it. A SITL short of CPU falls behind its --speed while the daemon's clock
    (``time_scale``) does not, and the daemon then flies its tracks on too far."""
    overall, lowest, stall = run.clock.speed()
    return {
        "load_1min": [run.notes.pop("load_at_start", None), round(os.getloadavg()[0], 2)],
        "sim_speed": None if overall is None else round(overall, 2),
        "sim_speed_lowest_1s": None if lowest is None else round(lowest, 2),
        "longest_stall_wall_s": round(stall, 3),
        "overruns": run.history.final().get("overruns"),
        "cycles_run": run.history.final().get("cycles_run"),
    }


CYCLE_FIELDS = ("sim_s", "started_unix", "cycle", "t_s", "plan_ms", "uploaded", "failed",
                "overrun_ms", "done", "silent", "coasting", "lost", "operator")  # fmt: skip
"""Each cycle the status showed, in the JSON (``cycles``): evidence for a failing row."""


def _unjudged(run: Run, stopped_by: str, error: str, wall_s: float) -> RowResult:
    f = run.fault
    return RowResult(
        f.number, f.key, f.name, "error", 0.0, [], [], [], dict.fromkeys(VIOLATION_KINDS, 0),
        0.0, 0.0, dict(run.notes), "", [], {}, stopped_by, False, round(wall_s, 1), f.speed,
        f.profile, error,
    )  # fmt: skip


def strike_checks(history: History, judged: Judgement) -> list[StrikeCheck]:
    """Each UAV's strike as the daemon saw it (in sim time) next to the truth's: false when
    the truth has none by that UAV, or a later one than the daemon's by STRIKE_TOLERANCE_S."""
    seen: dict[str, float | None] = {}
    for generation, strikes in sorted(history.strikes_seen.items()):
        for uav, t in strikes.items():
            sim_t = history.sim_time_of(generation, t)
            if uav not in seen or (sim_t is not None and (seen[uav] or 1e9) > sim_t):
                seen[uav] = None if sim_t is None else round(sim_t, 2)
    out = []
    for uav in sorted(set(seen) | {u for u, t in judged.strike_time_s.items() if t is not None}):
        truth, daemon = judged.strike_time_s.get(uav), seen.get(uav)
        false = uav in seen and (
            truth is None or daemon is None or daemon < truth - STRIKE_TOLERANCE_S
        )
        out.append(StrikeCheck(uav, daemon, truth, false))
    return out


def _daemon_counters(final: dict[str, Any], history: History) -> dict[str, Any]:
    """The counters every row reports in JSON (from the last status of the last daemon)."""
    if not final:
        return {}
    link = (final.get("links") or [{}])[0]
    return {
        "cycles_run": final["cycles_run"],
        "overruns": final["overruns"],
        "max_cycle_gap_s": history.max_gap_s(),
        "planner": {k: final["planner"].get(k) for k in
                    ("timeouts", "crashes", "errors", "restarts", "restart_failures", "skipped")},
        "tracks_accepted": final["tracks_accepted"],
        "tracks_rejected": final["tracks_rejected"],
        "uploads": _upload_totals(final),
        "link": {k: link.get(k) for k in
                 ("datagrams_in", "malformed", "signature_rejected", "datagrams_out")},
        "signing": link.get("signing"),
        "strikes_seen": final["strikes_seen"],
    }  # fmt: skip


def _upload_totals(final: dict[str, Any]) -> dict[str, int]:
    ups = final.get("uploads", {}).values()
    keys = ("accepted", "timeouts", "retries", "rejected", "superseded", "withheld",
            "no_mission_reported")  # fmt: skip
    return {k: sum(int(u.get(k, 0)) for u in ups) for k in keys}


def _uploads(m: dict[str, Any]) -> str:
    return f"{m['accepted']} ok, {m['retries']} retries, {m['timeouts']} timeouts"


def _rejected(rejected: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(rejected.items())) or "none"


def _first_sim(cycles: list[dict[str, Any]]) -> float | None:
    times = [c["sim_s"] for c in cycles if c["sim_s"] is not None]
    return round(min(times), 2) if times else None


def _last_sim(cycles: list[dict[str, Any]]) -> float | None:
    times = [c["sim_s"] for c in cycles if c["sim_s"] is not None]
    return round(max(times), 2) if times else None


def _after(times: list[float], t0: float) -> float | None:
    """How long after ``t0`` the first of ``times`` at or after it came."""
    later = [t for t in times if t >= t0]
    return round(min(later) - t0, 2) if later else None


def _t(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


def _dt(x: float | None) -> str:
    return "never" if x is None else f"+{x:.1f} s"


# --- the matrix --------------------------------------------------------------------------------


def select(only: Sequence[str], quick: bool) -> list[Fault]:
    """The rows asked for: by key, number or name (``--only``), else quick's, else all."""
    if not only:
        return [r for r in ROWS if r.key in QUICK] if quick else list(ROWS)
    chosen = []
    for want in only:
        w = want.strip().lower()
        match = [r for r in ROWS if w in (r.key, str(r.number), r.name.lower())]
        if not match:
            names = ", ".join(r.key for r in ROWS)
            raise SystemExit(f"bench.faults: no row {want!r}; rows: {names}")
        chosen += [r for r in match if r not in chosen]
    return sorted(chosen, key=lambda r: r.number)


def table(rows: Sequence[RowResult], markdown: bool = False) -> str:
    head = ("#", "fault", "outcome", "time s", "lost", "false strikes", "thr/sep/yaw/bnd",
            "check", "daemon counters")  # fmt: skip
    body = []
    for r in rows:
        v = "/".join(str(r.violations[k]) for k in VIOLATION_KINDS)
        check = (
            "ok"
            if not (r.failed_checks or r.error)
            else "FAIL: " + "; ".join([*([r.error] if r.error else []), *r.failed_checks])
        )
        body.append((str(r.number), r.name, r.outcome, f"{r.engagement_time_s:.1f}",
                     str(len(r.lost)), _strikes(r), v, check, r.summary))  # fmt: skip
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        return "\n".join(lines + ["| " + " | ".join(b) + " |" for b in body])
    widths = [max(len(x[i]) for x in (head, *body)) for i in range(len(head) - 1)]
    return "\n".join(
        "  ".join(x.ljust(w) for x, w in zip(line[:-1], widths, strict=True)) + "  " + line[-1]
        for line in (head, *body)
    )


async def run_matrix(faults: Sequence[Fault], keep: Path | None) -> list[RowResult]:
    """Every row in turn (one engagement at a time: the machine has two cores)."""
    root = keep or Path(tempfile.mkdtemp(prefix="bench-faults-"))
    sockets = Path(tempfile.mkdtemp(prefix="bf-"))  # AF_UNIX paths stay short
    results = []
    try:
        for i, fault in enumerate(faults, 1):
            work = root / f"{fault.number}-{fault.key}"
            work.mkdir(parents=True, exist_ok=True)
            print(f"[{i}/{len(faults)}] {fault.name}: started", file=sys.stderr, flush=True)
            r = await run_row(fault, work, sockets)
            r.work = str(work)
            results.append(r)
            print(f"[{i}/{len(faults)}] {fault.name}: {_progress(r)}", file=sys.stderr,
                  flush=True)  # fmt: skip
    finally:
        shutil.rmtree(sockets, ignore_errors=True)
        if keep is None:
            if any(r.failed or r.failed_checks for r in results):
                print(f"logs of this run kept in {root}", file=sys.stderr)
            else:
                shutil.rmtree(root, ignore_errors=True)
    return results


def _strikes(r: RowResult) -> str:
    missed = len(r.missed_strikes)
    return f"{len(r.false_strikes)}" + (f" ({missed} missed)" if missed else "")


def _progress(r: RowResult) -> str:
    bad = [*([r.error] if r.error else []), *r.failed_checks]
    c = r.conditions
    return (
        f"{r.outcome} in {r.engagement_time_s:.1f} s (wall {r.wall_s:.0f} s; sim at "
        f"{c.get('sim_speed')}x, lowest {c.get('sim_speed_lowest_1s')}x over 1 s; load "
        f"{c.get('load_1min')}; {c.get('overruns')}/{c.get('cycles_run')} cycles overran), lost "
        f"{len(r.lost)}, false strikes {_strikes(r)}" + (f"; FAIL: {'; '.join(bad)}" if bad else "")
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m bench.faults",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--quick", action="store_true", help="rows 1, 5 and 8 only")
    p.add_argument("--only", action="append", default=[], metavar="NAME",
                   help="run this row (key, number or name); repeat for several")  # fmt: skip
    p.add_argument("--json", type=Path, metavar="PATH", help="also write every row as JSON")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument("--keep", type=Path, metavar="DIR",
                   help="keep each row's truth log and daemon log under DIR")  # fmt: skip
    args = p.parse_args(argv)
    faults = select(args.only, args.quick)
    t0 = time.monotonic()
    results = asyncio.run(run_matrix(faults, args.keep))
    took = time.monotonic() - t0
    print(
        f"fault matrix, paper scenario, seed {SEED}, speed {SPEED:g} (lossy: 2), "
        f"{len(results)} rows, {took:.0f} s"
    )
    print(table(results, args.markdown))
    if args.json is not None:
        rows = [{**asdict(r), "failed": r.failed, "missed_strikes": r.missed_strikes}
                for r in results]  # fmt: skip
        doc = {"wall_s": round(took, 1), "cycle_fields": CYCLE_FIELDS, "rows": rows}
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
    return 1 if any(r.failed for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
