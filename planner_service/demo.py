"""``planner-service demo``: the daemon against the bundled SITL, end to end, judged from the truth.

1. ``uav-sim`` starts as a subprocess with the scenario, sending to a free loopback port, at
   ``--speed`` X, writing its truth log;
2. the daemon (``Service``, in this process, exactly as ``run`` builds it) binds that port with a
   configuration derived from the scenario (``time_scale`` = X so that Δt is vehicle time);
3. it plans and uploads until the sim's referee writes its ``end`` event (or the scenario's
   ``max_time_s`` has surely passed), printing one progress line per cycle;
4. both stop, and ``sim.truth_judge`` recomputes the verdict from the truth log alone.

Only the demo starts the sim, and only as a process: the daemon never imports ``sim``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import socket
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from planner_service.config import (
    Config,
    Endpoint,
    EnemyConfig,
    Identity,
    LinkConfig,
    OwnUavConfig,
    PlannerConfig,
    RecordsConfig,
    TrackLimits,
    WebConfig,
)
from planner_service.service import CycleMetrics, Service
from planner_service.web.server import LiveMapServer
from swarm_common.scenario import Scenario, load_scenario
from swarm_common.signing import Signing, write_key

SIM_COMMAND = [sys.executable, "-c", "import sys; from sim.cli import main; sys.exit(main())"]
READY_TIMEOUT_S = 20.0
FLAVOUR_OF_PROFILE = {"px4": "px4", "ardupilot": "ardupilot", "spec": "generic"}


@dataclass(frozen=True)
class DemoOptions:
    scenario: Path
    speed: float = 4.0
    algorithm: str | None = None
    seed: int = 1
    profile: str = "px4"
    truth: Path | None = None
    plot: Path | None = None
    quiet: bool = False
    # Faults handed to uav-sim (each direction): loss and duplicate probability, delay, jitter.
    loss: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    dup: float = 0.0
    dropouts: tuple[str, ...] = ()  # uav-sim --dropout SYSID:START_S:DURATION_S
    kills: tuple[str, ...] = ()  # uav-sim --kill SYSID:T
    signing: bool = False  # a fresh key (mode 0600) for both sides, signing required
    records: Path | None = None  # keep the flight records (tlog, planner log) in this dir
    web_port: int | None = None  # serve the live map on 127.0.0.1:PORT (0: a free one)

    @property
    def faulty(self) -> bool:
        return any((self.loss, self.delay_ms, self.jitter_ms, self.dup))

    def sim_fault_args(self) -> list[str]:
        args = ["--loss", str(self.loss), "--delay-ms", str(self.delay_ms)]
        args += ["--jitter-ms", str(self.jitter_ms), "--dup", str(self.dup)]
        for d in self.dropouts:
            args += ["--dropout", d]
        for k in self.kills:
            args += ["--kill", k]
        return args


def radio_link(link: LinkConfig, options: DemoOptions) -> LinkConfig:
    """Mission-protocol timing for the faulty link: wait about two worst round trips, not the
    spec's 1.5 s. Timeouts are wall clock while the SITL runs ``speed`` times faster, so a lost
    MISSION_COUNT or final ACK waited out for 1.5 s would cost 1.5 * speed s of flight."""
    worst_rtt_s = 2.0 * (options.delay_ms + options.jitter_ms) / 1000.0
    return replace(link, mission_timeout_s=max(0.3, 2.0 * worst_rtt_s), retries=8)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def config_for(
    scenario: Scenario,
    port: int,
    control_socket: Path,
    *,
    speed: float,
    profile: str,
    seed: int,
    algorithm: str | None = None,
) -> Config:
    """The service configuration that flies ``scenario`` against a SITL sending to ``port``."""
    params = scenario.planner
    if algorithm is not None:
        params = replace(params, algorithm=algorithm)
    return Config(
        path="<demo>",
        identity=Identity(),
        links=(LinkConfig(Endpoint("udpin", "127.0.0.1", port)),),
        autopilot_flavour=FLAVOUR_OF_PROFILE[profile],
        origin=scenario.origin,
        own=tuple(OwnUavConfig(o.id, o.sysid, o.target) for o in scenario.own),
        enemies=tuple(EnemyConfig(e.id, e.sysid, e.icao) for e in scenario.enemies),
        planner=PlannerConfig(
            scenario.rules,
            params,
            scenario.speed_mps,
            scenario.area_half_width_km,
            scenario.altitude_m,
            seed=seed,
            pins=tuple((o.id, o.target) for o in scenario.own if o.target),
            no_fly=scenario.no_fly,
        ),
        dt_s=params.dt_s,
        # Aircraft of the scenario fly at speed_mps: a report twice as fast is a wild value.
        tracks=TrackLimits(max_speed_mps=2.0 * scenario.speed_mps),
        control_socket=control_socket,
        log_level="WARNING",
        time_scale=speed,
    )


@dataclass
class SitlProcess:
    proc: asyncio.subprocess.Process
    ready: dict[str, Any]

    @classmethod
    async def start(
        cls,
        scenario: Path,
        ports: list[int],
        speed: float,
        profile: str,
        truth: Path,
        seed: int,
        extra: Sequence[str] = (),
    ) -> SitlProcess:
        """``extra``: more uav-sim arguments (faults, --dropout, --signing-key)."""
        outs = [arg for p in ports for arg in ("--out", f"udp:127.0.0.1:{p}")]
        proc = await asyncio.create_subprocess_exec(
            *SIM_COMMAND, "--scenario", str(scenario), *outs, "--speed", str(speed),
            "--profile", profile, "--truth", str(truth), "--seed", str(seed), *extra,
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.DEVNULL,
        )  # fmt: skip
        try:
            assert proc.stdout is not None
            line = await asyncio.wait_for(proc.stdout.readline(), READY_TIMEOUT_S)
            if not line.startswith(b"ready "):
                raise RuntimeError(f"uav-sim did not start: {line!r}")
        except BaseException:
            await cls(proc, {}).stop()
            raise
        return cls(proc, json.loads(line[len(b"ready ") :]))

    async def stop(self) -> None:
        if self.proc.returncode is None:
            self.proc.terminate()
            try:
                await asyncio.wait_for(self.proc.wait(), 10.0)
            except TimeoutError:
                self.proc.kill()
                await self.proc.wait()


class TruthTail:
    """Follows the truth log as the sim writes it: strikes so far, and the referee's end."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0
        self._partial = b""
        self.strikes: list[str] = []
        self.end: str | None = None
        self.t = 0.0

    def poll(self) -> None:
        try:
            with open(self.path, "rb") as f:
                f.seek(self._offset)
                data = f.read()
        except FileNotFoundError:
            return
        self._offset += len(data)
        lines = (self._partial + data).split(b"\n")
        self._partial = lines.pop()
        for line in lines:
            if b'"event"' in line:
                rec = json.loads(line)
                if rec.get("event") == "strike":
                    self.strikes.append(rec["id"])
                elif rec.get("event") == "end":
                    self.end = rec.get("outcome")
            elif line.startswith(b'{"type":"state"'):
                self.t = float(json.loads(line)["t"])


def _on_signals(*signals: int) -> asyncio.Event:
    """An event set by any of ``signals`` (the running loop's handlers)."""
    event = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in signals:
        loop.add_signal_handler(sig, event.set)
    return event


async def run_demo(options: DemoOptions) -> dict[str, Any]:
    scenario = load_scenario(options.scenario)
    with tempfile.TemporaryDirectory(prefix="planner-demo-") as tmp:
        truth = options.truth or Path(tmp) / "truth.jsonl"
        port = free_udp_port()
        config = config_for(
            scenario,
            port,
            Path(tmp) / "control.sock",
            speed=options.speed,
            profile=options.profile,
            seed=options.seed,
            algorithm=options.algorithm,
        )
        tail = TruthTail(truth)
        algo = config.planner.params.algorithm
        if not options.quiet:
            print(
                f"demo {scenario.name}: uav-sim --profile {options.profile} --speed "
                f"{options.speed:g} on udp:127.0.0.1:{port}, algorithm {algo}, seed "
                f"{options.seed}",
                flush=True,
            )
        cycles: list[CycleMetrics] = []

        def progress(m: CycleMetrics) -> None:
            cycles.append(m)
            tail.poll()
            if options.quiet:
                return
            up = "   -  " if m.upload_ms is None else f"{m.upload_ms:6.1f}"
            print(
                f"t={tail.t:6.1f}s  plan={m.plan_ms:6.1f}ms  upload={up}ms  "
                f"uploaded={m.uploaded}/{m.planned}  retries={m.retries}  "
                f"strikes={len(tail.strikes)}/{len(scenario.own)}",
                flush=True,
            )

        extra = options.sim_fault_args()
        if options.faulty:
            config = replace(config, links=(radio_link(config.links[0], options),))
        if options.signing:
            key_file = Path(tmp) / "signing.key"
            config = replace(config, signing=Signing(write_key(key_file), require=True))
            extra += ["--signing-key", str(key_file)]
        if options.records is not None:
            config = replace(config, records=RecordsConfig(options.records))
        # Ctrl-C or SIGTERM ends the run like the referee would: the SITL is stopped and the
        # summary printed. Installed here, not inherited: a shell starts background jobs with
        # SIGINT ignored, and a demo that then runs on leaves its SITL behind when killed.
        interrupted = _on_signals(signal.SIGINT, signal.SIGTERM)
        # The daemon first: its planner processes take seconds to start and warm up, and the
        # vehicles would fly on without a mission (at the sim's speed-up) meanwhile.
        service = Service(config, on_cycle=progress)
        await service.start()
        sitl: SitlProcess | None = None
        live_map: LiveMapServer | None = None
        stopped_by = "referee"
        try:
            if options.web_port is not None:
                live_map = LiveMapServer(service, WebConfig(port=options.web_port))
                print(f"live map: {await live_map.start()}", flush=True)
            sitl = await SitlProcess.start(
                options.scenario, [port], options.speed, options.profile, truth, options.seed,
                extra,
            )  # fmt: skip
            stop = asyncio.Event()
            runner = asyncio.create_task(service.run(stop))
            limit = time.monotonic() + scenario.max_time_s / options.speed + 30.0
            while tail.end is None:
                await asyncio.sleep(0.2)
                tail.poll()
                if interrupted.is_set():
                    stopped_by = "interrupted"
                    break
                if sitl.proc.returncode is not None or runner.done():
                    stopped_by = "sim exited" if sitl.proc.returncode is not None else "daemon"
                    break
                if time.monotonic() > limit:
                    stopped_by = "wall-clock limit"
                    break
            stop.set()
            with contextlib.suppress(Exception):
                await runner
            loop_block = service.probe.max_block_ms
            link_status = service.status()
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                asyncio.get_running_loop().remove_signal_handler(sig)
            try:
                if live_map is not None:
                    await live_map.stop()
                await service.stop()
            finally:
                if sitl is not None:
                    await sitl.stop()
        summary = _summary(options, scenario, truth, cycles, loop_block, stopped_by, algo)
        summary.update(_reliability(options, link_status))
        if link_status.get("records") is not None:
            summary["records"] = link_status["records"]
            if not options.quiet:
                print(f"flight records in {options.records}: planner-service replay "
                      f"{link_status['records']['current']}")  # fmt: skip
        return summary


def _summary(
    options: DemoOptions,
    scenario: Scenario,
    truth: Path,
    cycles: list[CycleMetrics],
    loop_block_ms: float,
    stopped_by: str,
    algo: str,
) -> dict[str, Any]:
    from sim.truth_judge import judge_truth  # the independent judge reads only the truth log

    judgement = judge_truth(truth)
    summary = judgement.summary()
    plan = np.array([c.plan_ms for c in cycles if c.planned]) if cycles else np.zeros(0)
    upload = np.array([c.upload_ms for c in cycles if c.upload_ms is not None])
    summary.update(
        {
            "cycles": len(cycles),
            "plan_time_ms": _stats(plan),
            "upload_time_ms": _stats(upload),
            "uploads_accepted": sum(c.uploaded for c in cycles),
            "upload_failures": sum(c.failed for c in cycles),
            "upload_retries": sum(c.retries for c in cycles),
            "overruns": sum(c.overrun_ms > 0 for c in cycles),
            "bytes_sent": sum(c.bytes_sent for c in cycles),
            "loop_max_block_ms": round(loop_block_ms, 2),
            "referee_outcome": judgement.sim_outcome,
            "judge_agrees": judgement.agrees_with_sim,
            "stopped_by": stopped_by,
            "scenario": scenario.name,
            "algorithm": algo,
            "seed": options.seed,
            "profile": options.profile,
            "speed": options.speed,
        }
    )
    if options.truth is not None:
        summary["truth"] = str(options.truth)
    if options.plot is not None:
        _plot(scenario, judgement, options.plot)
    return summary


def _reliability(options: DemoOptions, status: dict[str, Any]) -> dict[str, Any]:
    """Fault settings and what the service counted: failed uploads, silences, signatures."""
    ups = status["uploads"].values()
    link = status["links"][0] if status["links"] else {}
    return {
        "faults": {
            "loss": options.loss,
            "delay_ms": options.delay_ms,
            "jitter_ms": options.jitter_ms,
            "dup": options.dup,
            "dropouts": list(options.dropouts),
            "kills": list(options.kills),
        },
        "uploads_accepted_total": sum(u["accepted"] for u in ups),
        "upload_retries_total": sum(u["retries"] for u in ups),
        "upload_timeouts": sum(u["timeouts"] for u in ups),
        "upload_rejected": sum(u["rejected"] for u in ups),
        "upload_superseded": sum(u["superseded"] for u in ups),
        "no_mission_reported": sum(u["no_mission_reported"] for u in ups),
        "malformed_in": link.get("malformed", 0),
        "signing": link.get("signing"),
    }


def _stats(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {"median": 0.0, "p95": 0.0, "max": 0.0}
    return {
        "median": round(float(np.median(x)), 2),
        "p95": round(float(np.percentile(x, 95)), 2),
        "max": round(float(np.max(x)), 2),
    }


def _plot(scenario: Scenario, judgement: Any, path: Path) -> None:  # pragma: no cover - drawing
    from planner_service import report
    from planner_service.simulate import EngagementResult
    from sim.referee import Verdict

    verdict = Verdict(
        judgement.outcome,
        judgement.engagement_time_s,
        judgement.strike_time_s,
        judgement.violations,
        judgement.min_threat_distance_km,
        judgement.min_separation_km,
        judgement.max_turn_deg,
        judgement.lost,
        zone_clearance_km=judgement.zone_clearance_km,
    )
    report.plot_engagement(scenario, EngagementResult(verdict, [], judgement.tracks), path)
    print(f"plot written to {path}")
