"""Separation through the turn onto a plan (``flight.turn_chords``).

The geometry is cycle t = 101 s of a generated 4 v 4 scenario (``bench.scenarios --seed 7``,
gen-s7-041) in which UAV0 and UAV3 flew to 0.02 km of each other: side by side 1.43 km apart
when UAV0's target turned back towards them, UAV0 had to reverse, and an enemy to its north
ruled out the turn away from UAV3. The separation constraint judged each arc by its chord less
the arc's bulge, R (1 - cos(sweep / 2)): 0.87 km for a reversal, so every plan that reversed
next to UAV3 looked as bad as a collision, and with 30 times the budget the planner found no
plan keeping d_min, while one in thirty random plans keeps it as flown.
"""

import math

import numpy as np

from planner_service.planning.cost import breakdown, model_of
from planner_service.planning.flight import K_RADIUS, TURN_CHORDS, flown_paths
from planner_service.planning.problem import TIER_SEPARATION
from planner_service.planning.rhc import RhcPlanner
from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot
from swarm_common.scenario import Scenario
from tests.unit.horizon import problem

HALF_WIDTH_KM = 19.613
OWN = (
    OwnState("UAV0", 12.6641, -4.6462, 0.22227, "ENEMY3"),
    OwnState("UAV1", -4.9909, -4.9511, 0.88333, "ENEMY1"),
    OwnState("UAV2", 0.0583, -5.1421, 1.14337, "ENEMY2"),
    OwnState("UAV3", 11.8140, -5.7982, 0.52471, "ENEMY0"),
)
ENEMIES = (
    EnemyState("ENEMY0", 12.9185, 0.7490, 0.07576, -0.18510),
    EnemyState("ENEMY1", 6.3136, 0.9365, 0.17724, -0.09267),
    EnemyState("ENEMY2", 4.7762, 1.3723, -0.09381, 0.17663),
    EnemyState("ENEMY3", 4.5030, 5.2501, 0.16832, -0.10801),
)
SNAPSHOT = Snapshot(101.0, OWN, ENEMIES)


def _planner(paper: Scenario, seed: int = 1) -> RhcPlanner:
    return RhcPlanner(
        paper.rules, paper.planner, paper.speed_mps, HALF_WIDTH_KM, seed=seed,
        turn_rate_dps=paper.turn_rate_dps,
    )  # fmt: skip


def _flown_separation(flights, horizon_s: float = 30.0) -> float:
    times = np.arange(0.0, horizon_s + 1e-9, 0.05)
    tracks = [np.array([f.position_at(float(t)) for t in times]) for f in flights]
    return min(
        float(np.min(np.linalg.norm(tracks[a] - tracks[b], axis=1)))
        for a in range(len(tracks))
        for b in range(a + 1, len(tracks))
    )


def test_a_uav_reversing_beside_another_gets_a_plan_that_keeps_d_min(paper):
    """As flown, d_min holds; what the model still counts against the plan is at most a later
    turn's conservatism (those keep one chord, 73 m of bulge at 45 deg): it was 1.6 km."""
    for seed in (1, 2, 3):
        plan = _planner(paper, seed).step(SNAPSHOT)
        assert plan.breakdown is not None
        assert plan.breakdown.tiers[TIER_SEPARATION] <= 0.073, seed
        flights = [p.flight for p in plan.plans if p.id in ("UAV0", "UAV3")]
        assert _flown_separation(flights) >= paper.rules.min_separation_km, seed


def test_the_modelled_clearance_through_the_turn_onto_the_plan_is_close_to_the_flown_one():
    """Two UAVs 1.4 km apart, one reversing onto a plan towards a target 20 km behind it (its
    later turns small): for random first waypoints the model never claims more clearance than
    is flown, is short of it by at most twice the two largest pads (chord to arc and back),
    and by 0.2 km at the median (1.37 km when each arc was one chord)."""
    origins, targets = [[0.0, 0.0], [-0.85, -1.15]], [[-20.0, 2.0], [15.0, 12.0]]
    pair = problem(origins, targets, headings=[0.0, math.radians(30.0)], lookahead_s=30.0)
    model = model_of(pair)
    radius = float(model.k[K_RADIUS])
    rng = np.random.default_rng(0)
    gaps = []
    for _ in range(300):
        offsets = np.zeros((2, pair.frame.m))
        offsets[0, 0] = rng.uniform(-6.0, 6.0)
        offsets[0, 1] = offsets[0, 0] * rng.uniform(0.3, 0.7)
        offsets[1] = rng.uniform(-0.5, 0.5, pair.frame.m)
        flights = flown_paths(offsets, model.uav, model.stations, model.k)
        if any(max(f.sweeps[1:]) > math.radians(35.0) for f in flights):
            continue
        flown = _flown_separation(flights)
        modelled = breakdown(pair, offsets).min_separation_km
        pads = sum(radius * (1 - math.cos(max(f.sweeps[0] / TURN_CHORDS, *f.sweeps[1:]) / 2))
                   for f in flights)  # fmt: skip
        assert modelled <= flown + 1e-3
        assert modelled >= flown - 2 * pads - 0.4 * 0.05 - 1e-3
        gaps.append(flown - modelled)
    assert len(gaps) >= 50
    assert float(np.median(gaps)) <= 0.2
