"""The independent judge agrees with the sim's referee on an offline engagement's truth log."""

from __future__ import annotations

from pathlib import Path

from sim.referee import Referee
from sim.truth import TruthLog
from sim.truth_judge import judge_truth
from sim.world import TICK_S, World
from swarm_common.scenario import load_scenario
from tests.integration.conftest import PAPER


def test_judge_recomputes_the_referee_verdict(tmp_path: Path) -> None:
    """Straight flight, no planner: the UAVs fly into trouble, and both must say the same."""
    scenario = load_scenario(PAPER)
    world = World(scenario, seed=3)
    referee = Referee(world)
    log = TruthLog(tmp_path / "t.jsonl")
    log.scenario(scenario)
    log.state(world.t, world.aircraft)
    for uav in world.own:  # head for the own target's starting point, through the others
        target = world.enemy(uav.target)
        uav.set_mission([(target.x_km, target.y_km)])
    while not referee.ended:
        world.step(TICK_S)
        for e in referee.judge():
            log.event(e.t, e.kind, e.id or None, **e.detail)
        log.state(world.t, world.aircraft)
    log.close()
    v = referee.verdict()
    j = judge_truth(tmp_path / "t.jsonl")
    assert j.outcome == v.outcome and j.agrees_with_sim
    assert j.engagement_time_s == v.engagement_time_s
    assert j.violations == v.violations
    assert abs(j.min_threat_distance_km - v.min_threat_distance_km) < 1e-5
    assert abs(j.min_separation_km - v.min_separation_km) < 1e-5
    assert abs(j.max_turn_deg - v.max_turn_deg) < 0.01
