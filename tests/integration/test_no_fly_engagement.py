"""No-fly zones end to end (issue 12 item 3): the planner keeps the flown tracks out of them,
and the referee judges the tracks against them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bench.scenarios import write_corpus
from planner_service.cli import main
from planner_service.simulate import run_engagement
from sim.referee import Referee
from sim.world import TICK_S, World
from swarm_common.scenario import load_scenario
from swarm_common.zones import Airspace, PolygonZone, clearance_at

from .conftest import ROOT

NO_FLY = ROOT / "config" / "scenario-no-fly.yaml"


def flown_clearance(tracks: dict[str, list[tuple[float, float, float]]], ids: list[str],
                    airspace: Airspace) -> float:  # fmt: skip
    """The least clearance of the flown own tracks from the airspace's zones, recomputed."""
    points = np.array([(x, y) for uid in ids for _, x, y in tracks[uid]])
    return float(clearance_at(airspace, points[:, 0], points[:, 1]).min())


def test_the_paper_with_zones_across_the_tracks_completes_clear_of_them():
    scenario = load_scenario(NO_FLY)
    polygon = scenario.no_fly.zones[0]
    assert isinstance(polygon, PolygonZone) and not polygon.inclusion
    result = run_engagement(scenario, algorithm="ifa", seed=2)
    s = result.summary()
    assert s["outcome"] == "success" and not s["lost"]
    assert s["violations"]["no_fly"] == 0
    assert not [e for e in s["episodes"] if e["kind"] == "no_fly"]
    ids = [o.id for o in scenario.own]
    # the zones were in the way: without them UAV0 and UAV1 fly through (the paper's tracks)
    plain = run_engagement(load_scenario(ROOT / "config" / "scenario-paper.yaml"), seed=2)
    assert flown_clearance(plain.tracks, ids, Airspace((polygon,))) < 0
    # reported per zone, and equal to the tracks' own distance to the polygon
    clear = s["zone_clearance_km"]
    assert set(clear) == {"no_fly[0]", "no_fly[1]"}
    mine = flown_clearance(result.tracks, ids, Airspace((polygon,)))
    assert clear["no_fly[0]"] == pytest.approx(mine, abs=1e-4)
    assert mine > 0.0 and s["min_zone_km"] > 0.0
    print(f"\nengagement {s['engagement_time_s']} s; flown clearance {clear}")


def test_simulate_json_reports_the_zones(tmp_path, capsys):
    out = tmp_path / "out.json"
    assert main(["simulate", "--scenario", str(NO_FLY), "--seed", "2", "--quiet",
                 "--json", str(out)]) == 0  # fmt: skip
    data = json.loads(out.read_text())
    assert data["violations"]["no_fly"] == 0 and set(data["zone_clearance_km"]) == {
        "no_fly[0]", "no_fly[1]"}  # fmt: skip
    assert "zone clearance" in capsys.readouterr().out


def test_the_referee_records_entering_a_zone_with_its_depth_and_duration():
    # No planner: UAV0 flies straight through a box on its way, whatever the airspace.
    scenario = load_scenario(ROOT / "config" / "scenario-paper.yaml")
    box = Airspace((PolygonZone(((-8.0, -8.5), (-7.0, -8.5), (-7.0, -7.0), (-8.0, -7.0))),))
    world = World(scenario, seed=1)
    referee = Referee(world, {"UAV0": (box,)})
    for uav in world.own:
        uav.set_mission([(uav.x_km + 10 * math.cos(uav.heading_rad),
                          uav.y_km + 10 * math.sin(uav.heading_rad))])  # fmt: skip
    for _ in range(round(20.0 / TICK_S)):
        world.step(TICK_S)
        referee.judge()
    v = referee.verdict()
    episodes = [e for e in v.episodes if e.kind == "no_fly"]
    assert v.violations["no_fly"] == 1 and len(episodes) == 1
    e = episodes[0]
    assert e.ids == ("UAV0", "UAV0:airspace0") and e.t_end is not None
    # along the diagonal through the box: in for sqrt(2) km at 0.2 km/s, 0.5 km deep at most
    assert e.t_end - e.t_start == pytest.approx(math.sqrt(2) / 0.2, abs=0.3)
    assert e.worst == pytest.approx(0.5, abs=0.02)
    assert v.zone_clearance_km["UAV0:airspace0[0]"] == pytest.approx(-0.5, abs=0.02)
    assert "no_fly" in Referee(World(scenario, 1), {"UAV0": (box,)}).violations
    assert "no_fly" not in Referee(World(scenario, 1)).violations  # no zones: as before


def test_generated_scenarios_with_zones_keep_out_of_them(tmp_path):
    # Seeded, small: two 2 v N files whose tracks, flown without the zone constraint, enter a
    # zone (seed 1 file 2: 3 zones, seed 2 file 6: one).
    paths = [write_corpus(3, 1, tmp_path / "s1", no_fly=True)[2],
             write_corpus(7, 2, tmp_path / "s2", no_fly=True)[6]]  # fmt: skip
    for path in paths:
        scenario = load_scenario(path)
        assert scenario.no_fly
        result = run_engagement(scenario, seed=1)
        s = result.summary()
        assert not s["lost"], path
        assert s["violations"]["no_fly"] == 0, (path, s["zone_clearance_km"])
        ids = [o.id for o in scenario.own]
        assert flown_clearance(result.tracks, ids, scenario.no_fly) >= 0.0
