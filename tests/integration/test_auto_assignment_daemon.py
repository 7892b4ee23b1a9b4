"""The daemon under ``assignment: auto`` against the SITL: status and missions show who hunts
whom, and a UAV shot down (``--kill``) leaves the assignment."""

from __future__ import annotations

from pathlib import Path

from planner_service.mission_view import as_table, from_service
from planner_service.status_view import status_text
from sim.kill import Kill
from tests.integration.inprocess import sim_and_service, wait_for

ROOT = Path(__file__).resolve().parents[2]
AUTO = ROOT / "config" / "scenario-paper-auto.yaml"


async def test_status_shows_the_assignment_and_a_killed_uav_leaves_it(short_dir: Path) -> None:
    async with sim_and_service(short_dir, AUTO, kills=(Kill(2, 8.0),)) as (sim, service, cycles):
        await wait_for(lambda: service.last_plan is not None, 30.0)
        a = service.status()["assignment"]
        assert a["mode"] == "auto" and a["reason"] == "event"
        before = a["targets"]
        assert sorted(before) == ["UAV0", "UAV1", "UAV2", "UAV3"]
        assert sorted(before.values()) == ["ENEMY0", "ENEMY1", "ENEMY2", "ENEMY3"]
        assert "assignment: auto" in status_text(service.status())
        missions = service.missions()
        assert {m["id"]: m["target"] for m in missions} == before
        assert "hunting ENEMY" in as_table(from_service(missions))
        await wait_for(lambda: any("UAV1" in c.silent for c in cycles), 30.0)
        n = service.cycle_count
        await wait_for(lambda: service.cycle_count >= n + 2, 10.0)
        plan = service.last_plan
        assert plan is not None and plan.assignment is not None
        assert "UAV1" not in {p.id for p in plan.plans}  # never planned, never uploaded to
        hunting = {u: t for u, t in plan.assignment.targets if u != "UAV1"}
        # Three UAVs left for four enemies: each on its own, none taken from a live hunt.
        assert len(set(hunting.values())) == 3
        assert sim.referee.killed == ["UAV1"] and sim.referee.outcome == "running"
