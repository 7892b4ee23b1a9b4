"""The independent judge agrees with the sim's referee on an offline engagement's truth log."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from planner_service import report
from sim.referee import Referee, Verdict
from sim.truth import TruthLog
from sim.truth_judge import Judgement, judge_truth
from sim.world import TICK_S, World
from swarm_common.scenario import Scenario, load_scenario
from swarm_common.zones import Airspace, PolygonZone
from tests.integration.conftest import PAPER, ROOT

NO_FLY = ROOT / "config" / "scenario-no-fly.yaml"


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
    # no zones: judged as before, without the no_fly kind or any clearance
    assert "no_fly" not in j.violations and not j.zone_clearance_km and not j.episodes
    assert "zone_clearance_km" not in j.summary()


# -- no-fly zones and fences ------------------------------------------------------------------


def fly_straight(
    scenario: Scenario,
    path: Path,
    fences: dict[float, tuple[str, tuple[Airspace, ...]]],
    kills: dict[float, str] | None = None,
) -> Verdict:
    """Every UAV straight on along its first heading, no planner, until the referee ends it,
    judged against the scenario's zones and each UAV's fence as the SITL's runner gives them:
    a fence loaded at T (between ticks, a ``fence`` event at T in the truth log) is held from
    the next tick on. ``kills``: a UAV shot down at T, as the runner does it."""
    world = World(scenario, seed=3)
    held: dict[str, tuple[Airspace, ...]] = {}

    def airspaces_of(uav: str) -> tuple[Airspace, ...]:  # sim/runner.py's _airspaces_of
        return ((scenario.no_fly,) if scenario.no_fly else ()) + held.get(uav, ())

    referee = Referee(world, airspaces=airspaces_of)
    log = TruthLog(path)
    log.scenario(scenario)
    log.state(world.t, world.aircraft)
    for uav in world.own:
        uav.set_mission([(uav.x_km + 30 * math.cos(uav.heading_rad),
                          uav.y_km + 30 * math.sin(uav.heading_rad))])  # fmt: skip
    pending = dict(fences)
    shoot = dict(kills or {})
    while not referee.ended:
        world.step(TICK_S)
        events = []
        for at in [at for at in shoot if world.t + 1e-9 >= at]:
            events += referee.kill(shoot.pop(at))
        for e in events + referee.judge():
            log.event(e.t, e.kind, e.id or None, **e.detail)
        log.state(world.t, world.aircraft)
        for at in [at for at in pending if world.t + 1e-9 >= at]:
            uav_id, airspaces = pending.pop(at)
            held[uav_id] = airspaces
            log.event(world.t, "fence", uav_id,
                      airspaces=[dataclasses.asdict(a) for a in airspaces])  # fmt: skip
    log.close()
    return referee.verdict()


def assert_agree(j: Judgement, v: Verdict) -> None:
    assert j.outcome == v.outcome and j.engagement_time_s == v.engagement_time_s
    assert j.violations == v.violations
    assert j.zone_clearance_km.keys() == v.zone_clearance_km.keys()
    for zone, clear in v.zone_clearance_km.items():
        assert j.zone_clearance_km[zone] == pytest.approx(clear, abs=1e-5), zone
    mine = [e for e in v.episodes if e.kind == "no_fly"]
    assert [(e.ids, e.t_start, e.t_end) for e in j.episodes] == [
        (e.ids, e.t_start, e.t_end) for e in mine]  # fmt: skip
    for a, b in zip(j.episodes, mine, strict=True):
        assert a.worst == pytest.approx(b.worst, abs=1e-5)


def test_judge_and_referee_agree_on_no_fly_zones_kept_clear(tmp_path: Path) -> None:
    """The no-fly scenario's zones, flown past (0.2 km from the chevron): no episode, and the
    same least clearance from each zone."""
    scenario = load_scenario(NO_FLY)
    v = fly_straight(scenario, tmp_path / "t.jsonl", {})
    j = judge_truth(tmp_path / "t.jsonl")
    assert v.violations["no_fly"] == 0 and not [e for e in v.episodes if e.kind == "no_fly"]
    assert set(v.zone_clearance_km) == {"no_fly[0]", "no_fly[1]"}
    assert 0.0 < v.zone_clearance_km["no_fly[0]"] < 0.5
    assert_agree(j, v)
    s = j.summary()
    assert s["zone_clearance_km"] == {k: round(x, 4) for k, x in v.zone_clearance_km.items()}
    assert s["no_fly_episodes"] == [] and s["violations"]["no_fly"] == 0


def test_judge_and_referee_agree_on_entering_a_zone_and_a_fence_loaded_mid_run(
    tmp_path: Path,
) -> None:
    """UAV0 flies through a scenario box; UAV1 starts inside a box its fence excludes, loaded
    at 3 s: its episode begins with the next tick, not before, and ends as it leaves."""
    box = PolygonZone(((-8.0, -8.5), (-7.0, -8.5), (-7.0, -7.0), (-8.0, -7.0)))
    scenario = dataclasses.replace(load_scenario(PAPER), no_fly=Airspace((box,)))
    start = PolygonZone(((7.9, -10.0), (10.0, -10.0), (10.0, -7.9), (7.9, -7.9)))
    v = fly_straight(scenario, tmp_path / "t.jsonl", {3.0: ("UAV1", (Airspace((start,)),))})
    j = judge_truth(tmp_path / "t.jsonl")
    assert v.violations["no_fly"] == 2
    assert_agree(j, v)
    by_uav = {e.ids[0]: e for e in j.episodes}
    assert by_uav["UAV0"].ids == ("UAV0", "no_fly") and by_uav["UAV0"].t_end is not None
    assert by_uav["UAV0"].worst == pytest.approx(0.5, abs=0.02)
    fenced = by_uav["UAV1"]
    assert fenced.ids == ("UAV1", "UAV1:airspace1")  # after the scenario's no_fly
    assert fenced.t_start == pytest.approx(3.1) and fenced.t_end is not None
    assert fenced.t_end == pytest.approx(1.9 * math.sqrt(2) / 0.2, abs=0.3)  # out at x = 7.9
    assert j.zone_clearance_km["UAV1:airspace1[0]"] < 0.0
    assert "UAV0:airspace1[0]" not in j.zone_clearance_km  # only UAV1 holds that fence
    # what the demo prints of it
    s = {**j.summary(), "cycles": 0, "plan_time_ms": {"median": 0.0, "p95": 0.0, "max": 0.0}}
    text = report.engagement_text(s)
    assert "no_fly 2" in text
    assert "no_fly[0] " in text and "UAV1:airspace1[0] " in text


def test_a_fence_never_entered_is_judged_and_shown(tmp_path: Path) -> None:
    """A fence loaded mid-run far from the tracks: no episode, the clearance from it, and the
    no_fly count (0) in the text though, as for the referee, not in ``violations``."""
    far = PolygonZone(((0.0, 8.0), (1.0, 8.0), (1.0, 9.0), (0.0, 9.0)))
    v = fly_straight(load_scenario(PAPER), tmp_path / "t.jsonl",
                     {5.0: ("UAV2", (Airspace((far,)),))})  # fmt: skip
    j = judge_truth(tmp_path / "t.jsonl")
    assert_agree(j, v)
    assert not j.episodes and set(j.zone_clearance_km) == {"UAV2:airspace0[0]"}
    s = {**j.summary(), "cycles": 0, "plan_time_ms": {"median": 0.0, "p95": 0.0, "max": 0.0}}
    assert "no_fly 0" in report.engagement_text(s)
    assert "UAV2:airspace0[0] " in report.engagement_text(s)


def test_a_kill_ends_the_wrecks_no_fly_episode_for_both(tmp_path: Path) -> None:
    """UAV1 shot down at 6 s inside the zone its fence excludes: its episode ends then, as the
    referee's ``kill`` ends it (the others fight on)."""
    start = PolygonZone(((7.9, -10.0), (10.0, -10.0), (10.0, -7.9), (7.9, -7.9)))
    v = fly_straight(load_scenario(PAPER), tmp_path / "t.jsonl",
                     {1.0: ("UAV1", (Airspace((start,)),))}, kills={6.0: "UAV1"})  # fmt: skip
    j = judge_truth(tmp_path / "t.jsonl")
    assert v.killed == ["UAV1"]
    assert_agree(j, v)
    (episode,) = j.episodes
    assert episode.ids == ("UAV1", "UAV1:airspace0")
    assert (episode.t_start, episode.t_end) == (pytest.approx(1.1), pytest.approx(6.0))
