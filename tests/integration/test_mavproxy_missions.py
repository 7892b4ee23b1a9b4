"""What the vehicles hold, as MAVProxy downloads it, equals `planner-service missions`."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from tests.integration.conftest import sitl_and_daemon
from tests.integration.test_daemon_sitl import _cli, wait_cycles
from tests.mavproxy import MavProxy, start_mavproxy


def wpl_items(text: str) -> list[tuple[int, int, int, float, float, float]]:
    """(seq, frame, command, lat, lon, alt) of every item of a QGC WPL 110 file."""
    lines = text.strip().splitlines()
    assert lines[0] == "QGC WPL 110"
    items = []
    for line in lines[1:]:
        f = line.split("\t")
        items.append((int(f[0]), int(f[2]), int(f[3]), float(f[8]), float(f[9]), float(f[10])))
    return items


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
async def test_mavproxy_download_matches_planned_missions(profile: str, short_dir: Path) -> None:
    async with sitl_and_daemon(short_dir, profile, 2.0, extra_outs=1) as (_, service, ports, stop):
        await wait_cycles(service, 3)
        stop.set()  # no new uploads while MAVProxy reads
        while any(up.busy for up in service.uploaders.values()):
            await asyncio.sleep(0.02)
        control = short_dir / "control.sock"
        ours = await _cli("missions", "--control", str(control), "--format", "wpl", "--sysid", "3")
        saved = short_dir / "held.txt"
        proc = await start_mavproxy(ports[1], 3, short_dir)
        mp = MavProxy(proc)
        try:
            await mp.wait_for("ARMED", 20)
            await mp.command("wp list")
            await mp.wait_for("Saved ", 20)
            await mp.command(f"wp save {saved}")
            await mp.wait_for(str(saved), 10)
        finally:
            proc.kill()
            await proc.wait()
    planned, held = wpl_items(ours), wpl_items(saved.read_text())
    start = 1 if profile == "ardupilot" else 0  # ArduPilot reports its own home at seq 0
    assert len(held) == len(planned) >= 5
    for a, b in zip(planned[start:], held[start:], strict=True):
        assert a[:3] == b[:3]
        # MAVProxy writes 6 decimals (0.1 m); ours are the 7 of degE7.
        assert a[3:5] == pytest.approx(b[3:5], abs=5.1e-7)
        assert a[5] == pytest.approx(b[5], abs=1e-3)
