"""The daemon against the bundled SITL over real UDP on loopback."""

from __future__ import annotations

import asyncio
import json
import subprocess
import time
from pathlib import Path

import pytest

from planner_service.config import Endpoint
from planner_service.demo import TruthTail
from planner_service.mavlink.mission_items import first_seq
from planner_service.vehicle_missions import download_missions
from sim.truth_judge import judge_truth
from tests.integration.conftest import CLI, sitl_and_daemon

pytestmark = pytest.mark.slow


async def wait_cycles(service: object, n: int, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while service.cycle_count < n:
        assert time.monotonic() < deadline, "the daemon did not plan"
        await asyncio.sleep(0.05)


@pytest.mark.serial
async def test_engagement_completes_through_the_daemon(short_dir: Path) -> None:
    speed = 5.0
    async with sitl_and_daemon(short_dir, "px4", speed) as (_sitl, service, _, _):
        tail = TruthTail(short_dir / "truth.jsonl")
        deadline = time.monotonic() + 300.0 / speed + 20.0
        while tail.end is None and time.monotonic() < deadline:
            await asyncio.sleep(0.2)
            tail.poll()
        cycles = list(service.cycles)
        block_ms = service.probe.max_block_ms
        infeasible = service.infeasible_cycles
    judgement = judge_truth(short_dir / "truth.jsonl")
    assert tail.end == "success"
    assert judgement.outcome == "success" and judgement.agrees_with_sim
    v = judgement.violations
    assert v["threat"] == v["separation"] == v["boundary"] == 0 and not judgement.lost
    # Eq. 1-2 judged on every accepted mission: a plan breaking them may only come from a
    # cycle the planner logged and counted as infeasible (a turn it could not keep).
    assert v["yaw"] <= 4 * infeasible, (v, infeasible)
    assert all(c.failed == 0 for c in cycles)
    assert service.cycle_count >= 60  # ~100 s of engagement at Δt = 1 s of vehicle time
    assert block_ms < 100.0  # the plan runs off the loop (CI machines are noisy: loose bound)


@pytest.mark.parametrize("profile", ["spec", "px4", "ardupilot"])
async def test_vehicles_hold_what_the_service_planned(profile: str, short_dir: Path) -> None:
    async with sitl_and_daemon(short_dir, profile, 2.0, extra_outs=1) as (_, service, ports, stop):
        await wait_cycles(service, 3)
        stop.set()  # no new uploads while we look
        while any(up.busy for up in service.uploaders.values()):
            await asyncio.sleep(0.02)
        await asyncio.sleep(0.1)
        held = await download_missions(Endpoint("udpin", "127.0.0.1", ports[1]), [1, 2, 3, 4])
        control = short_dir / "control.sock"
        dump_service = await _cli("missions", "--control", str(control), "--format", "json")
        dump_vehicles = await _cli(
            "missions", "--from-vehicles", f"udpin:127.0.0.1:{ports[1]}", "--format", "json"
        )
        wpl = await _cli("missions", "--control", str(control), "--format", "wpl", "--sysid", "2")
        status = json.loads(await _cli("status", "--control", str(control), "--json"))
        records = {u.uav.sysid: up for u, up in ((u, u.held) for u in service.uploaders.values())}
    start = first_seq(profile == "ardupilot")
    for sysid, record in records.items():
        assert record is not None and record.ack == "MAV_MISSION_ACCEPTED" and record.current_set
        planned = [(it.seq, it.x, it.y, it.z, it.command, it.frame) for it in record.items]
        got = [(it.seq, it.x, it.y, it.z, it.command, it.frame) for it in held[sysid]]
        # ArduPilot reports its own home at seq 0, whatever was uploaded there.
        assert got[start:] == planned[start:]
        assert len(got) == len(planned)
    by_sysid = {m["sysid"]: m for m in json.loads(dump_service)}
    for m in json.loads(dump_vehicles):
        mine = by_sysid[m["sysid"]]
        assert _points(m["items"], start) == _points(mine["items"], start)
    lines = wpl.splitlines()
    assert lines[0] == "QGC WPL 110" and len(lines) == 1 + len(records[2].items)
    assert lines[1 + start].split("\t")[:4] == [str(start), "1", "6", "16"]
    assert status["tracks_rejected"] == {} or "unknown_sysid" not in status["tracks_rejected"]
    assert all(u["accepted"] >= 3 for u in status["uploads"].values())


async def _cli(*args: str) -> str:
    proc = await asyncio.create_subprocess_exec(
        *CLI, *args, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    out, err = await asyncio.wait_for(proc.communicate(), 30)
    assert proc.returncode == 0, err.decode()
    return out.decode()


def _points(items: list[dict[str, float]], start: int) -> list[tuple[float, ...]]:
    return [(i["seq"], i["lat_deg"], i["lon_deg"], i["alt_m"]) for i in items[start:]]
