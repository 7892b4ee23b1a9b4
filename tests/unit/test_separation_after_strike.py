"""Own separation is judged while both paths are flown as planned: up to the earlier strike.

A hunting UAV's path is judged only until its strike plus ``escape_s`` (``flight``): from then
on it is planned to a holding point, so the rest of its polyline, which runs on through its
target, is never flown. Judging a pair's separation past that moment made every UAV that hunts
the same target as another (auto assignment, more UAVs than targets) keep clear of a path
nobody flies: the optimiser looped them away from the shared target and their plans broke
eq. 1 (the paper's scenario with one UAV shot down, seed 4: 12 to 25 such plans).

Geometry (200 m/s, no waypoint offsets): A flies east from (-6, 0) to its target at (0, 0),
within strike range (3 km) at t = 15 s, judged until 17 s (escape_s 2). B flies north from
(0, -5) and meets A's polyline near the origin at t = 25 s, after A's judged time and inside
the 30 s look-ahead. Before 17 s they are 3 km apart or more.
"""

from __future__ import annotations

import numpy as np

from planner_service.planning.cost import breakdown
from planner_service.planning.problem import FixedTrack

from .horizon import problem

ESCAPE_S = 2.0


def crossing(strike_km_a: float, strike_km_b: float = 0.0, **kw):
    origins = [(-6.0, 0.0), (0.0, -5.0)]
    targets = [(0.0, 0.0), (0.0, 5.0)]
    strike = np.array([[0.0, 0.0, 0.0, 0.0, strike_km_a], [0.0, 5.0, 0.0, 0.0, strike_km_b]])
    return problem(origins, targets, threats=(), strike_target=strike, escape_s=ESCAPE_S,
                   lookahead_s=30.0, **kw)  # fmt: skip


def test_a_pair_is_not_judged_after_the_earlier_strike():
    b = breakdown(crossing(3.0), np.zeros((2, 4)))
    assert b.violations["separation"] == 0.0 and b.violations["separation_band"] == 0.0, b
    assert b.min_separation_km >= 3.0 - 1e-6


def test_without_a_strike_the_same_pair_is_judged_over_the_whole_lookahead():
    b = breakdown(crossing(0.0), np.zeros((2, 4)))
    assert b.violations["separation"] > 0.0
    assert b.min_separation_km < 1.0


def test_the_later_strike_does_not_shorten_the_window():
    """Only B hunts, and its target is 10 km on: it strikes at 35 s, after the crossing."""
    late = breakdown(crossing(0.0, strike_km_b=3.0), np.zeros((2, 4)))
    assert late.violations["separation"] > 0.0


def test_a_fixed_track_is_not_judged_after_the_planned_uavs_strike():
    """A alone is planned; B is a fixed track (a silent UAV flown on): same crossing."""
    track = FixedTrack(x=np.array([0.0, 0.0]), y=np.array([-5.0, 5.0]))
    cut = problem([(-6.0, 0.0)], [(0.0, 0.0)], strike_target=np.array([[0, 0, 0, 0, 3.0]]),
                  escape_s=ESCAPE_S, lookahead_s=30.0, fixed=(track,))  # fmt: skip
    whole = problem([(-6.0, 0.0)], [(0.0, 0.0)], strike_target=np.array([[0, 0, 0, 0, 0.0]]),
                    escape_s=ESCAPE_S, lookahead_s=30.0, fixed=(track,))  # fmt: skip
    assert breakdown(cut, np.zeros((1, 4))).violations["separation"] == 0.0
    assert breakdown(whole, np.zeros((1, 4))).violations["separation"] > 0.0
