"""Real ground-control software against `uav-sim` with the paper scenario.

MAVSDK-Python (ctypes-based, MAVSDK 4.x): mission_raw upload / download / set current / clear and
telemetry position, each UAV selected by its sysid among the 8 systems it discovers.
"""

from __future__ import annotations

import asyncio
import json
import math
import socket
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

# MAVSDK and MAVProxy are dev dependencies: a missing one is a broken install, not a skip.
import mavsdk.asyncio as mavsdk
import pytest
from conftest import PAPER
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission_raw import MissionItem, MissionRawResult

from swarm_common import geo
from swarm_common.scenario import load_scenario
from tests.mavproxy import MavProxy, start_mavproxy

SIM = [sys.executable, "-c", "import sys; from sim.cli import main; sys.exit(main())"]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@asynccontextmanager
async def uav_sim(profile: str, port: int, truth: Path) -> AsyncIterator[None]:
    proc = await asyncio.create_subprocess_exec(
        *SIM, "--scenario", str(PAPER), "--out", f"udp:127.0.0.1:{port}", "--profile", profile,
        "--truth", str(truth), stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.DEVNULL,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        line = await asyncio.wait_for(proc.stdout.readline(), 10)
        assert line.startswith(b"ready ")
        yield
    finally:
        proc.terminate()
        await proc.wait()


def items(lat0: float) -> list[MissionItem]:
    return [
        MissionItem(
            i,
            6,
            16,
            int(i == 0),
            1,
            0.0,
            0.0,
            0.0,
            0.0,
            round((lat0 + 0.01 * i) * 1e7),
            85500000,
            1000.0,
            0,
        )
        for i in range(4)
    ]


@pytest.mark.parametrize("profile", ["spec", "px4"])
async def test_mavsdk_mission_raw_and_position(profile: str, tmp_path: Path) -> None:
    port = free_udp_port()
    truth = tmp_path / "truth.jsonl"
    config = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    async with uav_sim(profile, port, truth), mavsdk.Mavsdk(config) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        systems: dict[int, object] = {}
        for _ in range(50):
            await asyncio.sleep(0.1)
            systems = {await s.get_system_id(): s for s in await m.get_systems()}
            if {1, 2, 3, 4} <= set(systems):
                break
        for sysid in (1, 3):  # each UAV selected by sysid
            system = systems[sysid]
            mission = MissionRawAsync(system)
            up = items(47.40 + sysid / 100)
            assert await mission.upload_mission(up) == MissionRawResult.SUCCESS
            down = await mission.download_mission()
            assert [(d.seq, d.x, d.y, d.command) for d in down] == [
                (u.seq, u.x, u.y, u.command) for u in up
            ]
            await mission.set_current_mission_item(2)
            progress = await anext(mission.subscribe_mission_progress())
            assert progress.current == 2 and progress.total == 4
            tel = TelemetryAsync(system)
            pos = await anext(tel.subscribe_position())
            await mission.clear_mission()
            assert await mission.download_mission() == []
            await _matches_truth(pos, f"UAV{sysid - 1}", truth)


async def _matches_truth(pos: object, uav_id: str, truth: Path) -> None:
    s = load_scenario(PAPER)
    p = geo.to_local(
        geo.GeoPoint(pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m),  # type: ignore[attr-defined]
        s.origin,
    )
    track = [
        a for line in truth.read_text().splitlines() if '"state"' in line
        for a in json.loads(line)["aircraft"] if a["id"] == uav_id
    ]  # fmt: skip
    err_m = min(1000 * math.hypot(p.x_km - a["x_km"], p.y_km - a["y_km"]) for a in track)
    assert err_m < 1.0


WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t16\t0\t0\t0\t0\t47.40\t8.55\t1000.0\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.41\t8.55\t1000.0\t1
3\t0\t3\t16\t0\t0\t0\t0\t47.42\t8.55\t1000.0\t1
"""


@pytest.mark.parametrize("profile", ["spec", "px4", "ardupilot"])
async def test_mavproxy_wp_list_set_clear(profile: str, tmp_path: Path) -> None:
    import MAVProxy  # noqa: F401  (the mavproxy.py script below comes with it)

    port = free_udp_port()
    wpl = tmp_path / "mission.txt"
    wpl.write_text(WPL)
    async with uav_sim(profile, port, tmp_path / "truth.jsonl"):
        proc = await start_mavproxy(port, 2, tmp_path)
        mp = MavProxy(proc)
        try:
            await mp.wait_for("ARMED", 20)
            await mp.command(f"wp load {wpl}")
            await mp.wait_for("Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
            await mp.command("wp list")
            first = await mp.wait_for("Requesting ")
            assert "Requesting 4 waypoints" in first
            await mp.wait_for("Saved 4 waypoints")
            listed = [x for x in mp.seen if x.startswith("16 ")]
            assert "47.4200000" in listed[-1] or "47.4199999" in listed[-1]
            await mp.command("wp set 2")
            ack = await mp.wait_for("DO_SET_MISSION_CURRENT")
            assert "ACCEPTED" in ack
            await mp.command("wp clear")
            await mp.wait_for("Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
            await mp.command("wp list")
            remaining = 1 if profile == "ardupilot" else 0  # ArduPilot keeps its home
            await mp.wait_for(f"Requesting {remaining} waypoints")
        finally:
            proc.kill()
            await proc.wait()
