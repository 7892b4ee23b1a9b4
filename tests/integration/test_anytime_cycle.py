"""The daemon's cycle is anytime: with a planning deadline far shorter than a search, every cycle
is cut short, still plans and uploads every UAV, and says so (log, metrics, status)."""

from __future__ import annotations

from pathlib import Path

from planner_service.status_view import status_text
from tests.integration.inprocess import sim_and_service, wait_for

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"


async def test_a_cycle_cut_short_flies_the_best_plan_found_and_says_so(short_dir: Path) -> None:
    text = PAPER.read_text()
    assert "deadline_fraction: 0.5" in text
    # 0.2 ms of search a cycle: the searches stop after their first iterations, if any.
    scenario = short_dir / "scenario.yaml"
    scenario.write_text(text.replace("deadline_fraction: 0.5", "deadline_fraction: 0.0008"))
    async with sim_and_service(short_dir, scenario) as (_, service, cycles):
        await wait_for(lambda: sum(c.uploaded for c in cycles) >= 8, 60.0)
        status = service.status()
    planned = [c for c in cycles if c.planned]
    assert planned and all(c.cut_short for c in planned)
    assert all(c.searches for c in planned)  # how far each search ran: what replay reruns
    assert status["cut_short_cycles"] >= len(planned) - 1  # the last may end after the status
    assert max(c.uploaded for c in planned) == 4  # every UAV got the best plan found
    assert "cut short by the planning deadline" in status_text(status)
    assert "(cut short)" in status_text(status)
