"""The daemon's side of the no-fly zones: planner.yaml's scenario brings its zones, and every
own UAV's snapshot state is held to them (the fence the vehicle holds is added by branch
``fence``)."""

from __future__ import annotations

from dataclasses import replace

from planner_service.config import load_config
from planner_service.mavlink.tracks import TrackStore
from swarm_common.scenario import load_scenario
from tests.integration.conftest import ROOT
from tests.integration.test_tracks import gpi, mission_heartbeat, wire

NO_FLY = ROOT / "config" / "scenario-no-fly.yaml"


def test_the_named_scenario_brings_its_zones(tmp_path):
    text = (ROOT / "config" / "planner.yaml").read_text()
    text = text.replace("scenario: scenario-paper.yaml", f"scenario: {NO_FLY}")
    path = tmp_path / "planner.yaml"
    path.write_text(text)
    config = load_config(path)
    assert config.planner.no_fly == load_scenario(NO_FLY).no_fly
    assert not load_config(ROOT / "config" / "planner.yaml").planner.no_fly


def test_every_own_uav_in_the_snapshot_is_held_to_the_zones():
    base = load_config(ROOT / "config" / "planner.yaml")
    zones = load_scenario(NO_FLY).no_fly
    for no_fly, want in ((zones, (zones,)), (replace(zones, zones=()), ())):
        store = TrackStore(replace(base, planner=replace(base.planner, no_fly=no_fly)))
        for sysid in (1, 2, 3, 4):
            store.on_message(wire(gpi(), sysid), now=0.0)
            store.on_message(wire(mission_heartbeat(), sysid), now=0.0)
        snap, _ = store.snapshot(now=0.1, t_s=0.1, done=set())
        assert len(snap.own) == 4
        assert all(u.airspaces == want for u in snap.own)
