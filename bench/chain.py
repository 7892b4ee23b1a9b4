"""The whole chain at swarm size: ``uav-sim`` and ``planner-service run`` as processes, N v N.

    python -m bench.chain [--uavs 64] [--seconds 30] [--population 20] [--iterations 10]
                          [--tolerance-m 0] [--profile px4] [--json PATH] [--keep DIR]

Writes an N v N scenario (``bench.layouts.tiled_scenario``: N / 4 tiles of the paper's 4 v 4,
own sysids 1..N, enemies 101..100 + N) and a daemon configuration for it, starts the daemon
(``planner-service run``, real time, Δt 1 s), then the SITL (real time, every enemy both as
GLOBAL_POSITION_INT from its sysid and as ADSB_VEHICLE: 20 N position reports a second, 2 N more
from ADS-B), both on loopback on a free port, and polls the daemon's ``status`` until
``--seconds`` of planning cycles have run. The first ``--warmup`` cycles (start-up, the first
full upload) are left out of the figures. Upload tolerance 0 m by default: every cycle uploads
a mission to every vehicle (the issue's 64 uploads a cycle), not only the plans that moved.

The planner budget is the scenario's ``planner:`` (``--population``/``--iterations``), small by
default: the planner runs in its own process and its time is the other work's (issue 13 item 5
measures the chain: SITL, link, ingest, uploads, event loop). Prints one JSON document:

- ``cycles``: how many ran, overruns (a cycle past Δt), cycle and plan time (ms);
- ``loop``: the daemon's event loop, worst block per cycle and blocks over 20 ms;
- ``uploads``: per cycle uploaded / unchanged / pending at the cycle's end / failed, and the
  latency submit -> MISSION_ACK of each cycle's slowest upload;
- ``link``: bytes and datagrams in and out of the daemon per cycle, position reports accepted
  a second, datagrams the kernel dropped unread (``receive_overruns``: the daemon had no time);
- ``cpu``: per process (sim, daemon, planner), % of one core over the measured cycles, from
  /proc/PID/stat;
- ``checks``: the issue's four, each true or false; ``load``: the load average before and after.

Exit status 1 when a check fails.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bench.faults import ProcessDaemon
from bench.layouts import tiled_scenario
from planner_service.demo import SitlProcess, free_udp_port
from swarm_common.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "config" / "scenario-paper.yaml"
POLL_S = 0.5
FIRST_PLAN_TIMEOUT_S = 60.0
LOOP_LIMIT_MS = 20.0
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def write_scenario(work: Path, n: int, population: int, iterations: int, escape_s: float) -> Path:
    doc = tiled_scenario(
        n,
        load_scenario(PAPER),
        {"population": population, "iterations": iterations, "escape_s": escape_s},
    )
    path = work / f"scenario-{n}v{n}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def write_daemon_config(
    work: Path, scenario_path: Path, port: int, control: Path, tolerance_m: float, profile: str
) -> Path:
    """``planner-service run``'s configuration for the scenario: every aircraft by sysid, the
    enemies by ICAO address too (both feeds), the report speed limit of the demo (2 x V)."""
    s = load_scenario(scenario_path)
    doc = {
        "links": [{"url": f"udpin:127.0.0.1:{port}"}],
        "autopilot_flavour": {"px4": "px4", "ardupilot": "ardupilot", "spec": "generic"}[profile],
        "origin": {"lat_deg": s.origin.lat_deg, "lon_deg": s.origin.lon_deg,
                   "alt_m": s.origin.alt_m},
        "own": [{"id": o.id, "sysid": o.sysid, "target": o.target} for o in s.own],
        "enemies": [{"id": e.id, "sysid": e.sysid, "icao": e.icao} for e in s.enemies],
        "planner": {
            "scenario": str(scenario_path),
            "seed": 1,
            "upload_tolerance_m": tolerance_m,
            # A first plan of 64 v 64 that is not feasible polishes UAV by UAV (rhc._polish,
            # about 10 s here); it must not be killed, or every cycle starts cold again.
            "cycle_timeout_s": FIRST_PLAN_TIMEOUT_S,
        },
        "dt_s": s.planner.dt_s,
        "tracks": {"max_speed_mps": 2.0 * s.speed_mps},
        "control_socket": str(control),
        "log_level": "WARNING",
        "time_scale": 1.0,
    }
    path = work / "planner.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def cpu_seconds(pid: int | None) -> float | None:
    """utime + stime of a process (its own threads, not its children), in seconds."""
    if pid is None:
        return None
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def _stats(xs: list[float]) -> dict[str, float] | None:
    if not xs:
        return None
    a = np.array(xs, dtype=float)
    return {
        "p50": round(float(np.percentile(a, 50)), 1),
        "p95": round(float(np.percentile(a, 95)), 1),
        "max": round(float(a.max()), 1),
    }


@dataclass
class Window:
    """Counters of the processes and the daemon at one instant."""

    t: float
    status: dict[str, Any]
    cpu: dict[str, float | None]


@dataclass
class Run:
    cycles: dict[int, dict[str, Any]] = field(default_factory=dict)
    first: Window | None = None
    last: Window | None = None
    after_cycle: int = -1  # the measured cycles are those numbered above this one

    def warmed_up(self, status: dict[str, Any], warmup: int) -> bool:
        """``warmup`` cycles done, the last of them planned within Δt (the first plans of a
        large swarm polish for seconds; the measurement starts once the planner keeps up)."""
        last = status["last_cycles"][-1] if status["last_cycles"] else None
        return (
            status["cycles_run"] >= warmup
            and last is not None
            and last["plan_ms"] < 1000.0 * status["dt_s"] / status["time_scale"]
        )


def _pids(daemon: ProcessDaemon, sim: SitlProcess, status: dict[str, Any]) -> dict[str, int | None]:
    assert daemon.proc is not None
    return {"sim": sim.proc.pid, "daemon": daemon.proc.pid, "planner": status["planner"]["pid"]}


def _window(daemon: ProcessDaemon, sim: SitlProcess, status: dict[str, Any]) -> Window:
    pids = _pids(daemon, sim, status)
    return Window(time.monotonic(), status, {k: cpu_seconds(p) for k, p in pids.items()})


def _link_totals(status: dict[str, Any]) -> dict[str, int]:
    keys = ("bytes_in", "bytes_out", "datagrams_in", "datagrams_out", "messages_in")
    return {k: sum(int(link[k]) for link in status["links"]) for k in keys}


async def measure(n: int, seconds: float, warmup: int, population: int, iterations: int,
                  tolerance_m: float, profile: str, work: Path,
                  escape_s: float) -> dict[str, Any]:  # fmt: skip
    load_before = os.getloadavg()
    scenario = write_scenario(work, n, population, iterations, escape_s)
    port = free_udp_port()
    control = work / "control.sock"
    config = write_daemon_config(work, scenario, port, control, tolerance_m, profile)
    daemon = ProcessDaemon(config, control, work / "daemon.log")
    run = Run()
    sim: SitlProcess | None = None
    await daemon.start()
    try:
        sim = await SitlProcess.start(scenario, [port], 1.0, profile, work / "truth.jsonl", 1)
        deadline = time.monotonic() + seconds + warmup + 180.0
        while time.monotonic() < deadline:
            await asyncio.sleep(POLL_S)
            if daemon.failed or sim.proc.returncode is not None:
                raise RuntimeError(daemon.failed or f"uav-sim exited {sim.proc.returncode}")
            status = await daemon.status()
            if status is None:
                continue
            for c in status["last_cycles"]:
                run.cycles[c["cycle"]] = c
            if run.first is None and run.warmed_up(status, warmup):
                run.first = _window(daemon, sim, status)
                run.after_cycle = max(run.cycles)
            if run.first is not None:
                run.last = _window(daemon, sim, status)
                if run.last.t - run.first.t >= seconds:
                    break
        else:
            raise RuntimeError("the daemon did not run its cycles in time")
    finally:
        if sim is not None:
            await sim.stop()
        await daemon.stop()
    assert run.first is not None and run.last is not None
    (work / "status.json").write_text(json.dumps(run.last.status, indent=1))
    result = report(n, run, warmup, population, iterations, tolerance_m, profile,
                    load_before, os.getloadavg())  # fmt: skip
    result["planner_budget"]["escape_s"] = escape_s
    return result


def report(n: int, run: Run, warmup: int, population: int, iterations: int, tolerance_m: float,
           profile: str, load_before: tuple[float, ...],
           load_after: tuple[float, ...]) -> dict[str, Any]:  # fmt: skip
    assert run.first is not None and run.last is not None
    first, last = run.first.status, run.last.status
    # The cycles completed between the two status reads, by number: a cycle that failed or
    # was skipped, or a Δt lost to an overrun, leaves a number out.
    numbers = sorted(k for k in run.cycles if k > run.after_cycle)
    cycles = [run.cycles[k] for k in numbers]
    span_s = run.last.t - run.first.t
    completed = last["cycles_run"] - first["cycles_run"]
    dt_s = float(last["dt_s"])
    link_a, link_b = _link_totals(first), _link_totals(last)
    per_cycle = {k: round((link_b[k] - link_a[k]) / max(completed, 1)) for k in link_a}
    overruns = last["overruns"] - first["overruns"]
    dropped = int(last.get("receive_overruns", 0)) - int(first.get("receive_overruns", 0))
    accepted = last["tracks_accepted"] - first["tracks_accepted"]
    loop_worst = max((c.get("loop_max_block_ms", 0.0) for c in cycles), default=0.0)
    over = last.get("loop_blocks_over_limit", 0) - first.get("loop_blocks_over_limit", 0)
    pending = sum(c["pending"] for c in cycles)
    failed = sum(c["failed"] for c in cycles)
    skipped = (numbers[-1] - run.after_cycle - len(numbers)) if numbers else 0
    cpu = {}
    for name in run.first.cpu:
        a, b = run.first.cpu[name], run.last.cpu[name]
        cpu[name] = None if a is None or b is None else round(100.0 * (b - a) / span_s, 1)
    checks = {
        "every_cycle_within_dt": overruns == 0 and skipped == 0 and len(cycles) > 0,
        "loop_worst_block_under_20ms": loop_worst < LOOP_LIMIT_MS,
        "every_changed_plan_uploaded_within_its_cycle": pending == 0 and failed == 0,
        "no_report_dropped": dropped == 0,
    }
    return {
        "uavs": n,
        "enemies": n,
        "profile": profile,
        "planner_budget": {"population": population, "iterations": iterations},
        "upload_tolerance_m": tolerance_m,
        "dt_s": dt_s,
        "measured_s": round(span_s, 1),
        "warmup_cycles": warmup,
        "cycles": {
            "completed": completed,
            "seen": len(cycles),
            "overruns": overruns,
            "missing": skipped,
            "cycle_ms": _stats([c.get("cycle_ms", 0.0) for c in cycles]),
            "plan_ms": _stats([c["plan_ms"] for c in cycles]),
            "upload_ms": _stats([c["upload_ms"] for c in cycles if c["upload_ms"] is not None]),
        },
        "loop": {
            "worst_block_ms": round(loop_worst, 1),
            "per_cycle_block_ms": _stats([c.get("loop_max_block_ms", 0.0) for c in cycles]),
            "blocks_over_20ms": over,
            "worst_block_whole_run_ms": last["loop_max_block_ms"],
        },
        "uploads": {
            "uploaded_per_cycle": _stats([c["uploaded"] for c in cycles]),
            "unchanged_total": sum(c["unchanged"] for c in cycles),
            "pending_at_cycle_end": pending,
            "failed": failed,
            "retries": sum(c["retries"] for c in cycles),
            "latency_submit_to_ack_ms": _stats(
                [c["upload_latency_ms"] for c in cycles if c.get("upload_latency_ms") is not None]
            ),
        },
        "link": {
            "per_cycle": per_cycle,
            "reports_accepted_per_s": round(accepted / span_s),
            "receive_overruns": dropped,
            "receive_buffer_bytes": [x.get("receive_buffer") for x in last["links"]],
            "tracks_rejected": last["tracks_rejected"],
        },
        "cpu_percent_of_one_core": cpu,
        "checks": checks,
        "load": {
            "before": [round(x, 2) for x in load_before],
            "after": [round(x, 2) for x in load_after],
        },
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.chain", description=__doc__.split("\n")[0])
    p.add_argument("--uavs", type=int, default=64, help="N of N v N, a multiple of 4 (default 64)")
    p.add_argument("--seconds", type=float, default=30.0, help="measured cycles' span")
    p.add_argument("--warmup", type=int, default=3, help="first cycles left out (default 3)")
    p.add_argument("--population", type=int, default=20)
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument(
        "--tolerance-m",
        type=float,
        default=0.0,
        help="upload tolerance; 0 (default): every cycle uploads to every vehicle",
    )
    p.add_argument("--profile", choices=("px4", "ardupilot", "spec"), default="px4")
    p.add_argument(
        "--escape-s",
        type=float,
        default=5.0,
        help="planner escape_s (default 15 s): at 15 s the tiled layout's first plan is not "
        "feasible and the planner polishes UAV by UAV for 10-30 s at 64 v 64 (the planner's "
        "cost, not the chain's); 5 s gives feasible plans within the small budget",
    )
    p.add_argument("--json", type=Path)
    p.add_argument("--keep", type=Path, help="keep the scenario, config, logs and truth here")
    args = p.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="chain-"))
    try:
        result = asyncio.run(
            measure(args.uavs, args.seconds, args.warmup, args.population, args.iterations,
                    args.tolerance_m, args.profile, work, args.escape_s)
        )  # fmt: skip
    finally:
        if args.keep is not None:
            shutil.copytree(work, args.keep, dirs_exist_ok=True)
        shutil.rmtree(work, ignore_errors=True)
    doc = json.dumps(result, indent=2)
    print(doc)
    if args.json is not None:
        args.json.write_text(doc + "\n")
    return 0 if all(result["checks"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
