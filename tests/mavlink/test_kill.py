"""``uav-sim --kill SYSID:T``: the UAV is shot down at T, stops reporting, and is logged lost."""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path

import pytest
from conftest import running_sim

from sim.cli import build_parser
from sim.kill import Kill, parse_kill


def test_kill_parses_and_refuses_nonsense():
    assert parse_kill("2:20") == Kill(2, 20.0)
    for bad in ("2", "x:1", "0:5", "2:-1", "2:inf", "2:1:3"):
        with pytest.raises(ValueError):
            parse_kill(bad)
    args = build_parser().parse_args(
        ["--scenario", "s.yaml", "--out", "udp:127.0.0.1:9", "--kill", "2:3", "--kill", "3:4"]
    )
    assert args.kill == [Kill(2, 3.0), Kill(3, 4.0)]


async def test_killed_uav_stops_reporting_and_the_truth_says_lost(paper, tmp_path: Path):
    truth = tmp_path / "truth.jsonl"
    speed = 4.0
    async with running_sim(paper, speed=speed, truth_path=truth, kills=(Kill(2, 2.0),)) as (
        sim,
        gcs,
    ):
        await gcs.expect("GLOBAL_POSITION_INT", src=2, timeout=3.0)  # heard before T
        deadline = time.monotonic() + 10.0
        while sim.world.t < 2.5:
            assert time.monotonic() < deadline, "the sim did not reach t = 2.5 s"
            await asyncio.sleep(0.05)
        gcs.flush()
        with pytest.raises(TimeoutError):  # nothing more from sysid 2, of any kind
            await gcs.expect(("GLOBAL_POSITION_INT", "HEARTBEAT"), src=2, timeout=1.0)
        await gcs.expect("GLOBAL_POSITION_INT", src=1, timeout=1.0)  # the others report on
        assert sim.world.own[1].alive is False and sim.referee.killed == ["UAV1"]
        assert sim.referee.outcome == "running"  # the engagement goes on
    records = [json.loads(line) for line in truth.read_text().splitlines()]
    lost = [r for r in records if r["type"] == "event" and r["event"] == "lost"]
    assert [(r["id"], r["by"]) for r in lost] == [("UAV1", "kill")]
    assert 2.0 <= lost[0]["t"] < 2.1 + 1e-9
    last = [r for r in records if r["type"] == "state"][-1]
    uav1 = next(a for a in last["aircraft"] if a["id"] == "UAV1")
    assert uav1["alive"] is False


async def test_the_truth_judge_agrees_on_losses_and_kills_through_the_sitl(paper, tmp_path: Path):
    """No planner, fast: UAV1 shot down at 2 s inside a fence that holds it from the start, the
    others fly straight on into the enemies' missiles. In the SITL a lost UAV is already down
    in the state of the tick it was lost at (and a killed one in the tick of its kill): the
    judge, from the truth log alone, still finds the referee's losses and its episode."""
    from dataclasses import replace

    from sim.truth_judge import judge_truth
    from swarm_common.zones import Airspace, CircleZone

    truth = tmp_path / "truth.jsonl"
    u1 = paper.own[1]
    scenario = replace(paper, no_fly=Airspace((CircleZone(u1.x_km, u1.y_km, 0.5),)))
    async with running_sim(scenario, speed=20, truth_path=truth, kills=(Kill(2, 2.0),)) as (
        sim,
        _,
    ):
        deadline = time.monotonic() + 20.0
        while not sim.referee.ended:
            assert time.monotonic() < deadline, "the engagement did not end"
            await asyncio.sleep(0.05)
    v, j = sim.referee.verdict(), judge_truth(truth)
    assert v.outcome == "lost" and v.killed == ["UAV1"] and "UAV1" not in v.lost
    assert (j.outcome, j.engagement_time_s, j.lost) == (v.outcome, v.engagement_time_s, v.lost)
    assert j.agrees_with_sim and j.violations == v.violations
    referee_episodes = [(e.ids, e.t_start, e.t_end) for e in v.episodes if e.kind == "no_fly"]
    assert [(e.ids, e.t_start, e.t_end) for e in j.episodes] == referee_episodes
    assert referee_episodes[0][0] == ("UAV1", "no_fly") and referee_episodes[0][2] == 2.0
