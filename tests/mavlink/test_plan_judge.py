"""The referee judges the plans: eq. 1-2 on every mission a vehicle accepts over MAVLink.

A mission injected by a ground station (not by the planner) with a 35 deg turn at one of its
waypoints, against the paper's max_yaw of 30 deg, must count as a yaw violation, in the sim's
referee and in the judge that reads the truth log alone; the same mission bent 25 deg must not.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from conftest import running_sim
from mavgcs import Wp, waypoint

from sim.referee import plan_breaks_limits
from sim.truth_judge import judge_truth
from swarm_common.geo import LocalPoint, to_geodetic
from swarm_common.mavlink import mavlink2
from swarm_common.scenario import Scenario

UAV = 1  # sysid of UAV0 in the paper scenario


def bent(turn_deg: float, leg_km: float = 2.0) -> list[tuple[float, float]]:
    """Three waypoints ahead of UAV0 (at -9.8, -9.8, heading NE) turning ``turn_deg`` at the
    middle one: one turn between items, two legs of ``leg_km``."""
    heading = math.radians(45.0)
    x, y = -8.0, -8.0
    points = [(x, y)]
    for h in (heading, heading + math.radians(turn_deg)):
        x, y = x + leg_km * math.cos(h), y + leg_km * math.sin(h)
        points.append((x, y))
    return points


def items(scenario: Scenario, points: list[tuple[float, float]]) -> list[object]:
    out = []
    for seq, (x, y) in enumerate(points):
        g = to_geodetic(LocalPoint(x, y), scenario.origin)
        out.append(waypoint(UAV, seq, Wp(g.lat_deg, g.lon_deg), current=int(seq == 0)))
    return out


@pytest.mark.parametrize(
    ("points", "broken"),
    [
        (bent(35.0), True),
        (bent(25.0), False),
        (bent(0.0, leg_km=0.4), True),  # legs under S_min = 0.5 km
        ([(1.0, 1.0)], False),  # decision 8's lone O -> T: nothing between items to judge
    ],
)
def test_plan_limits_between_items(points: list[tuple[float, float]], broken: bool) -> None:
    got, turn, _ = plan_breaks_limits(points, max_yaw_deg=30.0, min_segment_km=0.5)
    assert got is broken
    if len(points) == 3 and turn > 1.0:
        assert turn == pytest.approx(35.0 if broken else 25.0, abs=0.01)


async def test_an_injected_35_deg_plan_is_a_yaw_violation(paper: Scenario, tmp_path: Path) -> None:
    truth = tmp_path / "truth.jsonl"
    async with running_sim(paper, "px4", speed=5, truth_path=truth) as (sim, gcs):
        for turn in (25.0, 35.0):
            accepted = await gcs.upload(UAV, items(paper, bent(turn)))
            assert accepted == mavlink2.MAV_MISSION_ACCEPTED
        referee = sim.referee
        assert referee.plans_judged == 2
        assert referee.violations["yaw"] == 1
        yaw = [e for e in referee.episodes if e.kind == "yaw"]
        assert len(yaw) == 1 and yaw[0].ids == ("UAV0",)
        assert yaw[0].worst == pytest.approx(35.0, abs=0.05)
    judged = judge_truth(truth)
    assert judged.plans_judged == 2
    assert judged.violations["yaw"] == 1
