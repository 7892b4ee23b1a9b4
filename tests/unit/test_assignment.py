"""The auto assignment: bottleneck then sum, spares, hysteresis, events and the safety rules."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from planner_service.planning.assignment import (
    Assigner,
    better,
    bottleneck_pairs,
    intercept_times,
    score,
    solve,
    with_spares,
)
from planner_service.planning.snapshot import (
    TRACK_COASTING,
    TRACK_LOST,
    EnemyState,
    OwnState,
    Snapshot,
)

SPEED = 0.2  # km/s
REACH = 3.0


def test_min_sum_alone_gives_a_worse_bound():
    """1 + 8 = 9 is the least sum but ends at 8 s; 5 + 5 ends at 5 s."""
    t = np.array([[1.0, 5.0], [5.0, 8.0]])
    pairs = bottleneck_pairs(t)
    assert sorted(pairs) == [(0, 1), (1, 0)]
    assert score(t, pairs) == (5.0, 10.0)


def test_among_equal_bounds_the_least_sum():
    """Bound 6 is forced by row 2 (6 or 9); rows 0 and 1 then take 1 + 1, not 2 + 2."""
    t = np.array([[1.0, 2.0, 7.0], [2.0, 1.0, 7.0], [9.0, 9.0, 6.0]])
    pairs = bottleneck_pairs(t)
    assert sorted(pairs) == [(0, 0), (1, 1), (2, 2)]
    assert score(t, pairs) == (6.0, 8.0)


def test_bottleneck_then_sum_is_optimal_against_brute_force():
    rng = np.random.default_rng(7)
    for _ in range(40):
        n = int(rng.integers(1, 5))
        t = np.round(rng.uniform(0, 20, (n, n)), 0)
        best = min(
            (max(t[i, p[i]] for i in range(n)), sum(t[i, p[i]] for i in range(n)))
            for p in itertools.permutations(range(n))
        )
        assert score(t, bottleneck_pairs(t)) == pytest.approx(best)


def test_fewer_uavs_than_enemies_take_the_earliest_bound():
    """Two UAVs, three enemies: one to one on two of them, bound as low as it goes."""
    t = np.array([[10.0, 3.0, 4.0], [2.0, 9.0, 5.0]])
    pairs = solve(t)
    assert sorted(pairs) == [(0, 1), (1, 0)]
    assert score(t, pairs) == (3.0, 5.0)


def test_spares_hunt_the_enemy_with_the_latest_intercept():
    """Three UAVs, two enemies: enemy 1 (8 s) is the latest; the spare reaching it first
    (UAV 2 at 6 s) joins, and brings the bound to 6 s."""
    t = np.array([[2.0, 9.0], [9.0, 8.0], [7.0, 6.0]])
    one_to_one = bottleneck_pairs(t)
    assert sorted(one_to_one) == [(0, 0), (1, 1)] or sorted(one_to_one) == [(0, 0), (2, 1)]
    pairs = with_spares(t, one_to_one)
    assert sorted(pairs) == [(0, 0), (1, 1), (2, 1)]
    assert score(t, pairs)[0] == 6.0


def test_hysteresis():
    assert not better((20.0, 50.0), (16.0, 40.0), 5.0)  # 4 s on the bound: kept
    assert better((22.0, 50.0), (16.0, 40.0), 5.0)
    assert better((16.0, 50.0), (16.0, 40.0), 5.0)  # tied bound, 10 s on the sum
    assert not better((16.0, 44.0), (16.0, 40.0), 5.0)


def test_intercept_time_counts_the_turn():
    """An enemy standing 10 km ahead: (10 - 3) / 0.2 = 35 s; behind: 15 s more (180 deg at
    12 deg/s)."""
    ahead = OwnState("U", 0.0, 0.0, 0.0, "")
    behind = OwnState("U", 0.0, 0.0, math.pi, "")
    e = EnemyState("E", 10.0, 0.0)
    t = intercept_times([ahead, behind], [e], SPEED, REACH, 100.0, math.radians(12.0))
    assert t[0, 0] == pytest.approx(35.0, abs=1e-6)
    assert t[1, 0] == pytest.approx(50.0, abs=1e-6)


def assigner(pins=None, gain=5.0):
    return Assigner(pins or {}, gain, SPEED, REACH, 10.0, 12.0)


def own(uid, x, y, target="", **kw):
    return OwnState(uid, x, y, 0.0, target, **kw)


def test_assigner_rewrites_targets_and_keeps_them_without_an_event():
    a = assigner()
    snap = Snapshot(0.0, (own("A", -8, 0), own("B", 8, 0)),
                    (EnemyState("E0", -4, 5), EnemyState("E1", 4, 5)))  # fmt: skip
    out, assignment = a.assign(snap)
    assert [u.target for u in out.own] == ["E0", "E1"] and assignment.reason == "event"
    # The same UAVs and enemies, B and E0 swapped sides a little: within the hysteresis.
    moved = Snapshot(1.0, tuple(out.own), (EnemyState("E0", -3.5, 5), EnemyState("E1", 3.5, 5)))
    again, assignment = a.assign(moved)
    assert [u.target for u in again.own] == ["E0", "E1"] and assignment.reason == "kept"


def test_a_strike_frees_the_uav_for_the_next_target():
    a = assigner()
    snap = Snapshot(0.0, (own("A", 0, 0, "E0", done=True),),
                    (EnemyState("E0", 1, 0, alive=False), EnemyState("E1", 6, 0)))  # fmt: skip
    out, assignment = a.assign(snap)
    assert out.own[0].target == "E1" and not out.own[0].done and assignment.reason == "event"


def test_a_silent_enemy_keeps_its_hunter_and_a_lost_one_is_never_struck():
    a = assigner()
    coasting = EnemyState("E0", 5, 0, track=TRACK_COASTING, uncertainty_km=1.0)
    snap = Snapshot(0.0, (own("A", 0, 0, "E0"),), (coasting, EnemyState("E1", -9, 0)))
    out, _ = a.assign(snap)
    assert out.own[0].target == "E0"  # silence is no reason to leave it
    lost = EnemyState("E0", 5, 0, track=TRACK_LOST, uncertainty_km=4.0)
    out, _ = a.assign(Snapshot(1.0, out.own, (lost, EnemyState("E1", -9, 0))))
    assert out.own[0].target == "E1"  # deprioritised...
    assert out.enemies[0].alive  # ...and never taken for struck
    only_lost = Snapshot(2.0, (own("B", 0, 0, "E0"),), (lost,))
    out, _ = assigner().assign(only_lost)
    assert out.own[0].target == "E0"  # nothing else to hunt: it keeps it (and holds)


def test_the_planner_never_assigns_a_vehicle_it_does_not_command():
    a = assigner()
    silent = own("A", 0, 0, "E0", heard=False)
    held = own("B", 0, 5, "", operator_mode="LOITER")
    snap = Snapshot(0.0, (silent, held, own("C", 9, 9)),
                    (EnemyState("E0", 3, 3), EnemyState("E1", 8, 8)))  # fmt: skip
    out, assignment = a.assign(snap)
    assert [u.target for u in out.own] == ["E0", "", "E1"]
    assert out.own[0] == snap.own[0] and out.own[1] == snap.own[1]
    assert {u for u, _ in assignment.targets} <= {"A", "C"}


def test_pinned_uavs_keep_their_target_until_it_is_struck():
    a = assigner(pins={"A": "E1"})
    snap = Snapshot(0.0, (own("A", 0, 0, "E1"), own("B", 1, 0)),
                    (EnemyState("E0", 4, 0), EnemyState("E1", 30, 0)))  # fmt: skip
    out, assignment = a.assign(snap)
    assert [u.target for u in out.own] == ["E1", "E0"] and assignment.pinned == ("A",)
    struck = Snapshot(1.0, out.own, (EnemyState("E0", 4, 0), EnemyState("E1", 30, 0, alive=False)))
    out, _ = a.assign(struck)
    assert [u.target for u in out.own] == ["E0", "E0"]  # the pin fulfilled, A joins the pool


def test_a_large_gain_reassigns_without_an_event():
    """Same pool, same enemies, but the flown assignment crosses the area (A at -8 on E1 at
    +4, B at +8 on E0 at -4): the swap gains far more than 5 s."""
    a = assigner()
    enemies = (EnemyState("E0", -4, 5), EnemyState("E1", 4, 5))
    a.assign(Snapshot(0.0, (own("A", -8, 0), own("B", 8, 0)), enemies))
    crossed = Snapshot(1.0, (own("A", -8, 0, "E1"), own("B", 8, 0, "E0")), enemies)
    out, assignment = a.assign(crossed)
    assert [u.target for u in out.own] == ["E0", "E1"] and assignment.reason == "gain"
    assert assignment.bound_s is not None and assignment.bound_s < 30.0


def test_a_uav_closing_on_its_target_is_not_taken_off_it():
    """The field defect (a random 8 v 9 under auto, gen-s29-007): a reassignment took UAV1 off
    the enemy it was closing on 4 km away and gave that enemy to another UAV. Its target then
    was a threat it was already inside the escape reach of: the plan broke the missile tier at
    once and UAV1 was shot down 4.5 s later. A UAV whose target, closing, could come within
    the threat radius before it could turn away (escape_s) keeps that target.

    A hunts E1, 4.5 km ahead and flying at it; B is 3.5 km north of E1. The bound prefers A on
    E2 behind it (25 s) and B on E1 (1 s) to A on E1 (3.75 s) and B on E2 (41 s)."""
    snap = Snapshot(0.0, (own("A", 0, 0, "E1"), OwnState("B", 4.5, 3.5, -math.pi / 2, "E2")),
                    (EnemyState("E1", 4.5, 0, vx_kmps=-0.2), EnemyState("E2", -5, 0)))  # fmt: skip
    free, _ = assigner().assign(snap)
    assert [u.target for u in free.own] == ["E2", "E1"]  # what the bound alone picks
    a = Assigner({}, 5.0, SPEED, REACH, 10.0, 12.0, threat_km=3.1, escape_s=15.0)
    out, assignment = a.assign(snap)
    assert [u.target for u in out.own] == ["E1", "E2"] and assignment.committed == ("A",)
    # Fleeing at our speed it never closes: A is free to go (E1 stays B's to take).
    fleeing = replace(snap, enemies=(EnemyState("E1", 4.5, 0, vx_kmps=0.2), snap.enemies[1]))
    out, assignment = a.assign(fleeing)
    assert assignment.committed == ()


def test_at_most_three_hunt_one_enemy_and_the_other_spares_hold():
    """Five UAVs, one enemy: the three reaching it first hunt it; two hold (target "")."""
    t = np.array([[9.0], [3.0], [7.0], [4.0], [8.0]])
    assert sorted(with_spares(t, bottleneck_pairs(t))) == [(1, 0), (2, 0), (3, 0)]
    a = assigner()
    uavs = tuple(own(f"U{i}", -2.0 * i, 0, "E0") for i in range(5))
    out, assignment = a.assign(Snapshot(0.0, uavs, (EnemyState("E0", 6, 0),)))
    assert [u.target for u in out.own] == ["E0", "E0", "E0", "", ""]
    assert len(assignment.targets) == 3
    # Next cycle, nothing changed: no event, the two keep it and the three keep holding.
    again, assignment = a.assign(Snapshot(1.0, out.own, (EnemyState("E0", 6, 0),)))
    assert [u.target for u in again.own] == ["E0", "E0", "E0", "", ""]
    assert assignment.reason == "kept"
