"""Service behaviour under vehicle faults, against the sim in-process on loopback:

- a vehicle that reports no mission (rebooted: MISSION_CURRENT total 0 / NO_MISSION) gets its
  mission uploaded again although the plan did not change;
- a UAV whose link drops out (``--dropout``) is left out of the plan, the others are kept clear
  of the path it is predicted to fly along its mission, and it is planned again once heard.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from sim.dropout import Dropout
from tests.integration.inprocess import sim_and_service, wait_for

# Timing bounds (deadlines, timeouts) that another test's CPU load beside it could break: run
# alone, after the parallel part of the suite (Makefile, test).
pytestmark = pytest.mark.serial

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"


async def test_rebooted_vehicle_gets_its_mission_again(short_dir: Path) -> None:
    async with sim_and_service(short_dir, PAPER) as (sim, service, _):
        up = service.uploaders["UAV0"]
        server = sim.vehicles[0].missions
        await wait_for(lambda: up.held is not None and server.total > 0, 20.0)
        server._clear()  # the autopilot rebooted: its mission is gone
        assert server.total == 0
        await wait_for(lambda: up.counters.no_mission_reported >= 1, 10.0)
        await wait_for(lambda: server.total > 0 and up.held is not None, 10.0)
        assert up.counters.no_mission_reported >= 1


@pytest.mark.slow
async def test_dropout_keeps_others_clear_and_takes_it_back(short_dir: Path) -> None:
    # UAV1 (sysid 2) is silent from t = 12 s to 32 s of sim time.
    drop = Dropout(sysid=2, start_s=12.0, duration_s=20.0)
    async with sim_and_service(short_dir, PAPER, dropouts=(drop,)) as (sim, service, cycles):
        await wait_for(lambda: any("UAV1" in c.silent for c in cycles), 20.0)
        assert sim.silent(2)
        await asyncio.sleep(1.0)  # some cycles planned without it
        plan = service.last_plan
        assert plan is not None
        planned = {p.id for p in plan.plans}
        assert "UAV1" not in planned and planned  # the others are still planned
        snap = service.take_snapshot()
        silent = next(u for u in snap.own if u.id == "UAV1")
        assert not silent.heard and silent.predicted_path is not None
        held = service.uploaders["UAV1"].held
        assert held is not None
        # The predicted path ends on the mission's waypoints (plus the run-out past T).
        assert tuple(silent.predicted_path[-2]) == tuple(held.waypoints_km[-1])
        await wait_for(lambda: not sim.silent(2) and "UAV1" not in cycles[-1].silent, 20.0)
        await wait_for(lambda: any(p.id == "UAV1" for p in service.last_plan.plans), 5.0)  # type: ignore[union-attr]
        # Separation was kept throughout, as the sim's referee judges from the truth.
        assert sim.referee.verdict().violations["separation"] == 0
