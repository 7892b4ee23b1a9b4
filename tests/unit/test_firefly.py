from itertools import pairwise

import numpy as np
import pytest

from planner_service.planning.firefly import (
    FireflyOptimizer,
    FireflySettings,
    attraction,
    brightness,
    crowded_subgroups,
    deb_order,
    normalised_sq_distances,
)


def sphere(x):
    """A feasible region |x| <= 5 around a sphere centred at 3."""
    cost = ((x - 3.0) ** 2).sum(axis=1)
    violation = np.maximum(np.abs(x) - 5.0, 0.0).sum(axis=1)
    return cost, violation


@pytest.mark.parametrize("variant", ["fa", "ifa"])
def test_deterministic_under_a_seed(variant):
    opt = FireflyOptimizer(FireflySettings(variant=variant, population=30, iterations=40))
    a = opt.minimize(sphere, 6, 10.0, np.random.default_rng(7))
    b = opt.minimize(sphere, 6, 10.0, np.random.default_rng(7))
    c = opt.minimize(sphere, 6, 10.0, np.random.default_rng(8))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.history_cost, b.history_cost)
    assert not np.array_equal(a.x, c.x)


@pytest.mark.parametrize("variant", ["fa", "ifa"])
def test_elitism_best_never_gets_worse_and_counts_evaluations(variant):
    opt = FireflyOptimizer(FireflySettings(variant=variant, population=25, iterations=60))
    r = opt.minimize(sphere, 4, 10.0, np.random.default_rng(1))
    keys = list(zip(r.history_violation, r.history_cost, strict=True))
    assert all(later <= earlier for earlier, later in pairwise(keys))
    assert r.evaluations == 25 * 61
    assert len(r.history_cost) == 61
    cost, viol = sphere(r.x[None])
    assert cost[0] == pytest.approx(r.cost) and viol[0] == r.violation


def test_improved_fa_converges_on_the_sphere():
    opt = FireflyOptimizer(FireflySettings(variant="ifa", population=40, iterations=150))
    r = opt.minimize(sphere, 4, 10.0, np.random.default_rng(2))
    assert r.feasible
    assert r.cost < 1e-3


def test_a_wholly_infeasible_swarm_still_moves_toward_feasibility():
    # Feasible only in a small box: a flat penalty would leave every firefly equally dark.
    def box(x):
        return (x**2).sum(axis=1), np.maximum(np.abs(x - 8.0) - 0.5, 0.0).sum(axis=1)

    opt = FireflyOptimizer(FireflySettings(variant="ifa", population=30, iterations=80))
    r = opt.minimize(box, 3, 10.0, np.random.default_rng(4))
    assert r.history_violation[0] > 0
    assert r.feasible


def test_brightness_ranks_feasible_before_infeasible_and_grades_violation():
    cost = np.array([5.0, 1.0, 100.0, 0.5, 2.0])
    viol = np.array([0.0, 0.0, 0.0, 3.0, 1.0])
    light = brightness(deb_order(cost, viol))
    assert list(np.argsort(-light)) == [1, 0, 2, 4, 3]
    assert light.max() == 1.0


def test_reinitialisation_fires_when_a_subgroup_crowds():
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, size=(20, 8))
    u[5:11] = u[5] + rng.normal(scale=1e-5, size=(6, 8))  # 6 fireflies on one spot
    sq = normalised_sq_distances(u)
    redraw = crowded_subgroups(sq, d_near=1e-3, fraction=0.2)  # more than 4 others near
    assert set(np.flatnonzero(redraw)) == set(range(5, 11))


def test_reinitialisation_does_not_fire_otherwise():
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, size=(20, 8))
    u[5:9] = u[5] + rng.normal(scale=1e-5, size=(4, 8))  # 3 others near: not more than 4
    assert not crowded_subgroups(normalised_sq_distances(u), 1e-3, 0.2).any()


def test_basic_fa_never_reinitialises_and_improved_fa_does_on_convergence():
    fa = FireflyOptimizer(FireflySettings(variant="fa", population=30, iterations=100))
    ifa = FireflyOptimizer(FireflySettings(variant="ifa", population=30, iterations=100))
    assert fa.minimize(sphere, 4, 10.0, np.random.default_rng(3)).reinitialised == 0
    assert ifa.minimize(sphere, 4, 10.0, np.random.default_rng(3)).reinitialised > 0


def test_initial_seed_is_used():
    opt = FireflyOptimizer(FireflySettings(variant="ifa", population=10, iterations=0))
    r = opt.minimize(sphere, 3, 10.0, np.random.default_rng(0), initial=np.full((1, 3), 3.0))
    np.testing.assert_allclose(r.x, 3.0)
    assert r.cost == 0.0


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="variant"):
        FireflySettings(variant="pso")


def _numpy_attraction(sq, log_light, gamma):
    """Eq. 14 as the optimiser wrote it in numpy before ``attraction``: one pass per operation
    over (G, n, n)."""
    g, n, _ = sq.shape
    sq = np.maximum(sq, 0.0)
    score = np.sqrt(sq)
    if gamma != 1.0:
        score *= np.float32(gamma)
    np.subtract(log_light[:, None, :], score, out=score)
    score.reshape(g, n * n)[:, :: n + 1] = -np.inf
    j = score.argmax(axis=2)
    flat = (np.arange(g)[:, None] * n + np.arange(n)[None, :]) * n + j
    return j, score.take(flat) > log_light, sq.take(flat)


def _numpy_crowded(sq, d_near, fraction):
    g, n, _ = sq.shape
    near = np.maximum(sq, 0.0) < d_near * d_near
    itself = near.reshape(g, n * n)[:, :: n + 1]
    adjacent = near.astype(np.float32)
    crowded = adjacent @ np.ones(n, dtype=np.float32) - itself > n * fraction
    return crowded | ((crowded.astype(np.float32)[:, None, :] @ adjacent)[:, 0, :] > 0.0)


@pytest.mark.parametrize("gamma", [1.0, 0.7])
def test_attraction_kernel_is_the_numpy_formulation_bit_for_bit(gamma):
    rng = np.random.default_rng(5)
    g, n, w = 3, 40, 6
    u = rng.uniform(-1, 1, size=(g, n, w))
    u[1, 10:20] = u[1, 10]  # ties: equal distances and exact zeros (rounded below 0 too)
    u[2, :] = u[2, 0]  # a whole search on one spot
    sq = normalised_sq_distances(u, np.full(g, w), clip=False)
    light = np.log(brightness(np.arange(n))).astype(np.float32)
    log_light = np.ascontiguousarray(np.stack([rng.permutation(light) for _ in range(g)]))
    log_light[0, 5:9] = log_light[0, 5]  # equal brightness: the first wins, as argmax
    j = np.empty((g, n), dtype=np.int64)
    attracted = np.empty((g, n), dtype=bool)
    sq_j = np.empty((g, n), dtype=np.float32)
    attraction(sq, log_light, np.float32(gamma), j, attracted, sq_j)
    want_j, want_attracted, want_sq = _numpy_attraction(sq.copy(), log_light, gamma)
    np.testing.assert_array_equal(j, want_j)
    np.testing.assert_array_equal(attracted, want_attracted)
    np.testing.assert_array_equal(sq_j, want_sq)
    for d_near, fraction in [(1e-3, 0.2), (0.3, 0.05), (2.0, 0.2)]:
        np.testing.assert_array_equal(
            crowded_subgroups(sq, d_near, fraction), _numpy_crowded(sq, d_near, fraction)
        )


def test_deb_order_without_the_idle_tiers_is_the_full_lexicographic_order():
    rng = np.random.default_rng(2)
    cost = rng.integers(0, 4, size=(3, 50)).astype(np.float32)  # ties: the index breaks them
    for live in ([], [1], [0, 3]):
        viol = np.zeros((5, 3, 50), dtype=np.float32)
        for t in live:
            viol[t] = rng.integers(0, 3, size=(3, 50)) * (rng.random((3, 50)) < 0.3)
        want = np.lexsort((cost, *viol[::-1]), axis=-1)
        np.testing.assert_array_equal(deb_order(cost, viol), want)
        np.testing.assert_array_equal(deb_order(cost[0], viol[:, 0]), want[0])
