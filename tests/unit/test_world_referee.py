import math

import pytest

from sim.referee import Referee
from sim.world import TICK_S, World


def fly(world: World, referee: Referee, seconds: float) -> list:
    events = []
    for _ in range(round(seconds / TICK_S)):
        events += world.step()
        events += referee.judge()
        if referee.ended:
            break
    return events


def test_patrols_are_seeded_and_change_course_every_50_s(paper):
    a, b, c = World(paper, 3), World(paper, 3), World(paper, 4)
    headings0 = [e.heading_rad for e in a.enemies]
    for w in (a, b, c):
        for _ in range(round(50.0 / TICK_S)):
            w.step()
    assert [e.heading_rad for e in a.enemies] == [e.heading_rad for e in b.enemies]
    assert [e.heading_rad for e in a.enemies] != headings0
    assert [e.heading_rad for e in a.enemies] != [e.heading_rad for e in c.enemies]


def test_patrols_reflect_at_the_boundary(paper):
    w = World(paper, 1)
    e = w.enemies[0]
    e.x_km, e.heading_rad = 9.99, 0.0  # east, 10 m from the edge, 20 m per tick
    w.step()
    assert e.x_km == pytest.approx(10.0 - 0.01) and abs(e.heading_rad) == pytest.approx(math.pi)


def test_waypoints_are_reached_and_turns_stay_within_the_rate(paper):
    w = World(paper, 1)
    uav = w.own[0]
    uav.set_mission([(-5.0, -9.0), (-5.0, -3.0), (-9.0, 0.0)])
    reached, prev = [], uav.heading_rad
    for _ in range(1000):
        reached += [e.detail["seq"] for e in w.step() if e.kind == "reached" and e.id == "UAV0"]
        turn = abs((uav.heading_rad - prev + math.pi) % (2 * math.pi) - math.pi)
        assert turn <= math.radians(paper.turn_rate_dps) * TICK_S + 1e-12
        prev = uav.heading_rad
    assert reached == [0, 1, 2]
    heading_after = uav.heading_rad
    w.step()
    assert uav.heading_rad == heading_after  # holds its course after the last item


def test_strike_kills_the_target_and_ends_the_engagement(paper):
    w = World(paper, 1)
    ref = Referee(w)
    for uav, enemy in zip(w.own, w.enemies, strict=True):
        uav.x_km, uav.y_km = enemy.x_km - 2.9, enemy.y_km  # inside strike range (3 km)
        uav.heading_rad = enemy.heading_rad  # flying alongside: range stays < 3 km
    events = fly(w, ref, 0.1)
    assert sorted(e.id for e in events if e.kind == "strike") == ["UAV0", "UAV1", "UAV2", "UAV3"]
    assert all(not e.alive for e in w.enemies)
    assert ref.outcome == "success" and events[-1].kind == "end"


def test_uav_inside_enemy_missile_range_is_lost(paper):
    w = World(paper, 1)
    ref = Referee(w)
    uav, threat = w.own[0], w.enemies[2]  # ENEMY2 is not UAV0's target
    uav.x_km, uav.y_km, uav.heading_rad = threat.x_km + 2.3, threat.y_km, math.pi  # head-on
    events = fly(w, ref, 5.0)
    lost = [e for e in events if e.kind == "lost"]
    assert lost and lost[0].id == "UAV0" and lost[0].detail["by"] == "ENEMY2"
    assert ref.outcome == "lost"
    assert ref.violations["threat"] == 1  # entered the 3 km radius once on the way
    assert ref.min_threat_distance_km <= 2.0


def test_separation_and_boundary_are_counted_as_episodes(paper):
    w = World(paper, 1)
    ref = Referee(w)
    a, b = w.own[0], w.own[1]
    a.x_km, a.y_km, a.heading_rad = 0.0, -9.5, 0.0
    b.x_km, b.y_km, b.heading_rad = 0.5, -9.5, 0.0
    a.y_km = b.y_km = -9.99
    a.heading_rad = b.heading_rad = -math.pi / 2  # both leave the area southwards
    fly(w, ref, 1.0)
    assert ref.violations["separation"] == 1
    assert ref.violations["boundary"] == 2
    assert ref.min_separation_km == pytest.approx(0.5)


def test_a_kill_is_a_loss_the_engagement_goes_on_after(paper):
    w = World(paper, 1)
    ref = Referee(w)
    events = ref.kill("UAV1")
    assert [(e.kind, e.id, e.detail) for e in events] == [("lost", "UAV1", {"by": "kill"})]
    assert not w.own[1].alive and ref.killed == ["UAV1"] and ref.kill("UAV1") == []
    x, y = w.own[1].x_km, w.own[1].y_km
    fly(w, ref, 2.0)
    assert (w.own[1].x_km, w.own[1].y_km) == (x, y)  # a wreck does not fly
    assert ref.outcome == "running" and ref.verdict().killed == ["UAV1"]
    assert ref.verdict().lost == []


def test_under_auto_a_uav_without_a_named_target_strikes_again(tmp_path):
    """The SITL under auto: the sim is never told the daemon's assignment, so a UAV with no
    named target strikes the nearest live enemy within range, and again after its first."""
    from swarm_common.scenario import load_scenario

    from ..conftest import ROOT

    w = World(load_scenario(ROOT / "config" / "scenario-paper-auto.yaml"), 1)
    ref = Referee(w)
    uav = w.own[0]
    for enemy in w.enemies[:2]:
        uav.x_km, uav.y_km = enemy.x_km - 2.9, enemy.y_km
        uav.heading_rad = enemy.heading_rad
        strikes = [e for e in fly(w, ref, 0.1) if e.kind == "strike"]
        assert [(e.id, e.detail["target"]) for e in strikes] == [("UAV0", enemy.id)]
    assert ref.verdict().struck_by == {"ENEMY0": "UAV0", "ENEMY1": "UAV0"}
    assert ref.outcome == "running"  # two enemies left
