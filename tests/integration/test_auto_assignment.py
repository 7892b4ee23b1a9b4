"""Issue 12's checks, offline: auto assignment after a loss, and with unequal numbers."""

from __future__ import annotations

import math

import pytest

from planner_service.cli import main
from planner_service.simulate import run_engagement
from sim.kill import Kill
from swarm_common.scenario import load_scenario

from ..conftest import ROOT

AUTO = ROOT / "config" / "scenario-paper-auto.yaml"
NONE = {"threat": 0, "separation": 0, "yaw": 0, "boundary": 0}


def test_paper_auto_one_uav_shot_down_at_20_s_the_others_strike_every_enemy():
    result = run_engagement(load_scenario(AUTO), seed=1, kills=[Kill(2, 20.0)])
    s = result.summary()
    assert s["outcome"] == "success"
    assert s["killed"] == ["UAV1"] and s["lost"] == []  # no further loss
    v = s["violations"]
    assert v["threat"] == v["separation"] == v["boundary"] == 0, v
    # The three left all hunt the last enemy, and closing on it together their plans may
    # break eq. 1 by a few degrees: only in cycles logged infeasible, on the turn tier alone.
    turn_only = [c for c in result.cycles if c.violation and c.tiers[-1] == c.violation]
    assert v["yaw"] <= len(turn_only) == s["infeasible_cycles"], (v, s["infeasible_cycles"])
    struck_by = s["struck_by"]
    assert sorted(struck_by) == ["ENEMY0", "ENEMY1", "ENEMY2", "ENEMY3"]
    assert "UAV1" not in struck_by.values()  # struck by the others


def test_a_shot_down_uav_is_flown_on_along_its_mission_as_the_daemon_sees_it():
    """Silent, not gone, and not frozen where it fell: the planner keeps clear of where the
    mission it held would have taken it (as ``Service._with_predictions``), so the phantom moves
    on instead of standing as the same straight track cycle after cycle."""
    result = run_engagement(load_scenario(AUTO), seed=4, kills=[Kill(2, 20.0)],
                            keep_snapshots=True)  # fmt: skip
    fell = result.tracks["UAV1"][-1][1:]
    seen = {c.t_s: next(u for u in c.snapshot.own if u.id == "UAV1")
            for c in result.cycles if c.snapshot is not None and 21.0 <= c.t_s <= 40.0}  # fmt: skip
    for t, u in seen.items():
        assert not u.heard and u.predicted_path is not None and len(u.predicted_path) >= 2
        flown = math.dist((u.x_km, u.y_km), fell)
        assert flown == pytest.approx(0.2 * (t - 20.0), abs=0.25), (t, flown)


def test_hunters_of_one_target_do_not_break_eq_1_against_each_other():
    """Seed 4: the three left all hunt the last enemy from t = 40 s. Their pairs were judged
    past the first strike and against a phantom frozen where UAV1 fell: 25 plans broke eq. 1.
    Now pairs count until the earlier strike (terms.separation_term) and the phantom flies on."""
    s = run_engagement(load_scenario(AUTO), seed=4, kills=[Kill(2, 20.0)]).summary()
    assert s["outcome"] == "success" and s["lost"] == []
    v = s["violations"]
    assert v["threat"] == v["separation"] == v["boundary"] == 0, v
    assert v["yaw"] <= 2, v


def test_simulate_cli_takes_kill(tmp_path, capsys):
    code = main(["simulate", "--scenario", str(AUTO), "--kill", "2:20", "--quiet"])
    out = capsys.readouterr().out
    assert code == 0 and "shot down (kill)   UAV1" in out and "struck by" in out
    assert main(["simulate", "--scenario", str(AUTO), "--kill", "9:20", "--quiet"]) == 2
    assert "no own UAV has sysid 9" in capsys.readouterr().err


def test_four_uavs_strike_all_six_enemies():
    scenario = load_scenario(ROOT / "config" / "scenario-4v6-auto.yaml")
    s = run_engagement(scenario, seed=1).summary()
    assert s["outcome"] == "success" and s["lost"] == []
    assert sorted(s["struck_by"]) == [f"ENEMY{i}" for i in range(6)]


def test_six_uavs_strike_all_three_enemies():
    scenario = load_scenario(ROOT / "config" / "scenario-6v3-auto.yaml")
    s = run_engagement(scenario, seed=1).summary()
    assert s["outcome"] == "success" and s["lost"] == []
    assert sorted(s["struck_by"]) == ["ENEMY0", "ENEMY1", "ENEMY2"]
