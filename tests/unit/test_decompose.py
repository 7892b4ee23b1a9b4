"""Large swarms: the cycle's problem split where UAVs cannot interact, searched side by side, and
cut short by a deadline (planning/decompose.py, firefly.minimize_many, rhc.SearchClock)."""

import time
from dataclasses import replace

import numpy as np
import pytest

from bench.layouts import tiled_layout
from planner_service.planning.cost import evaluate, evaluate_groups
from planner_service.planning.decompose import (
    group_settings,
    interaction_groups,
    subproblem,
)
from planner_service.planning.firefly import FireflyOptimizer, FireflySettings
from planner_service.planning.rhc import RhcPlanner, build_problem
from tests.unit.horizon import problem


def planner(scenario, area_km, seed=3, **kw):
    params = replace(scenario.planner, **{"decompose_min_uavs": 1, **kw})
    return RhcPlanner(scenario.rules, params, scenario.speed_mps, area_km, seed=seed)


def posed(scenario, layout):
    p = planner(scenario, layout.area_half_width_km)
    planned = p.planned_uavs(layout.snapshot)
    return build_problem(layout.snapshot, planned, scenario.rules, scenario.planner,
                         p.speed_kmps, layout.area_half_width_km, p.turn_rate_dps)  # fmt: skip


def test_groups_are_the_components_of_the_pairs_that_can_meet():
    # reach = d_min + 2 V H = 1 + 2 * 0.2 * 30 = 13 km: A-B 10 km (a pair), B-C 12 km (a pair,
    # so A-B-C is one group though A-C are 22 km apart), D 40 km from all: alone.
    origins = [[0, 0], [10, 0], [22, 0], [0, 40]]
    targets = [[o[0], o[1] + 20] for o in origins]
    p = problem(origins, targets, lookahead_s=30.0)
    assert [g.tolist() for g in interaction_groups(p)] == [[0, 1, 2], [3]]
    assert [g.tolist() for g in interaction_groups(replace(p, separation="same_index"))] == [
        [0, 1, 2, 3]
    ]  # the paper's eq. 6 has no broad phase: one group


def test_the_split_is_exact_cost_and_every_tier_add_up(paper):
    """On the 16 v 16 tiled layout (groups of up to 4), for random plans: the whole problem's
    tiers equal the sums over its groups' subproblems, and so does its cost once eq. 13's terms
    between groups (UAVs that cannot meet) are left out (w_d = 0 here; with it, the whole costs
    more); the groups searched side by side on their union keep each its own."""
    spread = posed(paper, tiled_layout(16, paper))
    p = replace(spread, weights=(*spread.weights[:3], 0.0))
    groups = interaction_groups(p)
    assert len(groups) > 1 and max(len(g) for g in groups) > 1
    rng = np.random.default_rng(0)
    x = rng.uniform(-8.0, 8.0, size=(30, p.n_uavs, p.frame.m))
    whole = evaluate(p, x)
    parts = [evaluate(subproblem(p, g), x[:, g]) for g in groups]
    np.testing.assert_allclose(whole.cost, sum(e.cost for e in parts), rtol=1e-5)
    np.testing.assert_allclose(whole.violation, sum(e.violation for e in parts), rtol=1e-5,
                               atol=1e-6)  # fmt: skip
    extra = evaluate(spread, x).cost - whole.cost
    assert np.all(extra >= 0.0) and np.any(extra > 0.0)
    union = np.concatenate(groups)
    local = np.concatenate([np.full(len(g), i) for i, g in enumerate(groups)])
    side = evaluate_groups(subproblem(p, union, group_of=local), x[:, union])
    for i, e in enumerate(parts):
        np.testing.assert_allclose(side.cost[i], e.cost, rtol=1e-5)
        np.testing.assert_allclose(side.violation[:, i], e.violation, rtol=1e-5, atol=1e-6)


def test_decomposed_optimum_is_no_worse_than_the_joint_one_on_the_4v4(paper, snapshot0):
    """The paper's t = 0: its four UAVs are 19.6 km and more apart (no pair can meet within
    30 s), so the split is exact. Against a joint search with ten times the paper's budget, the
    decomposed search at its own (smaller) budget finds a plan as good, within 0.5 %."""
    joint = planner(paper, paper.area_half_width_km, decompose=False, population=200,
                    iterations=500).step(snapshot0)  # fmt: skip
    split = planner(paper, paper.area_half_width_km).step(snapshot0)
    assert split.groups == (1, 1, 1, 1) and joint.groups == (4,)
    default = RhcPlanner(paper.rules, paper.planner, paper.speed_mps, paper.area_half_width_km, 3)
    assert default.step(snapshot0).groups == (4,)  # 4 UAVs: joint, below decompose_min_uavs
    assert split.feasible and joint.feasible
    assert split.result is not None and joint.result is not None
    assert split.result.cost <= joint.result.cost * 1.005
    assert split.result.evaluations < joint.result.evaluations


def test_budget_grows_with_the_dimension():
    base = FireflySettings(population=100, iterations=100)
    assert group_settings(base, 16, 4) == base  # the paper's 4 UAVs: Table 2's budget
    one, eight = group_settings(base, 4, 4), group_settings(base, 32, 4)
    assert (one.population, one.iterations) == (50, 100)
    assert eight.population * (eight.iterations + 1) > 2 * base.population * base.iterations
    tiny = FireflySettings(population=10, iterations=5)
    assert group_settings(tiny, 4, 4).population <= 10  # floors never exceed the budget


def sphere_many(centres):
    def objective(x):
        cost = np.stack([((x[g, :, : len(c)] - c) ** 2).sum(axis=1) for g, c in
                         enumerate(centres)])  # fmt: skip
        return cost, np.zeros((1, *cost.shape))

    return objective


def test_searches_side_by_side_each_find_their_own_optimum():
    centres = [np.full(2, 3.0), np.full(6, -4.0), np.array([1.0, -2.0, 5.0])]
    opt = FireflyOptimizer(FireflySettings(population=30, iterations=80))
    results = opt.minimize_many(sphere_many(centres), [2, 6, 3], 10.0, np.random.default_rng(1))
    for r, c in zip(results, centres, strict=True):
        assert r.x.shape == c.shape
        np.testing.assert_allclose(r.x, c, atol=0.5)
        assert r.iterations == 80 and not r.cut_short


def test_a_deadline_cuts_the_search_short_and_its_count_reproduces_it():
    opt = FireflyOptimizer(FireflySettings(population=20, iterations=1_000_000))
    objective = sphere_many([np.full(4, 2.0)])
    cut = opt.minimize_many(objective, [4], 10.0, np.random.default_rng(2),
                            deadline=time.monotonic() + 0.3)[0]  # fmt: skip
    assert cut.cut_short and 0 < cut.iterations < 1_000_000
    again = opt.minimize_many(objective, [4], 10.0, np.random.default_rng(2),
                              iterations=cut.iterations)[0]  # fmt: skip
    np.testing.assert_array_equal(again.x, cut.x)
    past = opt.minimize_many(objective, [4], 10.0, np.random.default_rng(2),
                             initial=[np.full((1, 4), 2.0)], deadline=0.0)[0]  # fmt: skip
    assert past.iterations == 0 and past.cut_short and past.cost == pytest.approx(0.0)


def test_a_cycle_cut_short_plans_every_uav_and_replays_from_its_counts(paper):
    layout = tiled_layout(16, paper)
    area = layout.area_half_width_km
    cut = planner(paper, area, seed=4).step(layout.snapshot, deadline=time.monotonic() + 0.02)
    assert cut.cut_short and len(cut.plans) == 16
    assert all(len(p.waypoints) >= 1 for p in cut.plans)
    assert len(cut.searches) >= len(set(cut.groups))  # one search per size of group at least
    again = planner(paper, area, seed=4).step(layout.snapshot, caps=cut.searches)
    assert again.plans == cut.plans and again.cut_short
    full = planner(paper, area, seed=4).step(layout.snapshot)
    assert not full.cut_short and full.result is not None and cut.result is not None
    assert full.result.evaluations > cut.result.evaluations


def test_two_kernel_threads_give_the_same_rows_bit_for_bit(paper):
    from concurrent.futures import ThreadPoolExecutor

    p = posed(paper, tiled_layout(16, paper))
    x = np.random.default_rng(5).uniform(-8.0, 8.0, size=(200, p.n_uavs, p.frame.m))
    one = evaluate_groups(p, x)
    with ThreadPoolExecutor(1) as pool:
        two = evaluate_groups(p, x, pool)
    np.testing.assert_array_equal(two.cost, one.cost)
    np.testing.assert_array_equal(two.violation, one.violation)
    snap = tiled_layout(16, paper).snapshot
    same = planner(paper, 40.0, threads=1).step(snap)
    assert planner(paper, 40.0, threads=2).step(snap).plans == same.plans
