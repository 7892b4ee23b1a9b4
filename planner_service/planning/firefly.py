"""Firefly algorithm (paper section 4.1, eq. 14-17) and the improved FA (section 4.2, eq. 18).

Both move the whole population at once; there is no Python loop over fireflies.

Search space. A firefly holds every UAV's lateral offsets, D = N * m (DESIGN.md decision 4),
stored in unit coordinates u = y' / bound in [-1, 1]^D. Distances between fireflies are
normalised, r_ij = |u_i - u_j| / sqrt(D) in [0, 2], because on raw km (random fireflies ~33 km
apart in D = 16) exp(-γ r²) underflows and attraction vanishes. With γ = 1 (Table 2) β then
spans [e^-4, 1], which is what the paper's γ = 1 needs to mean anything.

Brightness. Candidates are ranked by their violations, tier by tier (most severe first), then
by cost (Deb's rules; DESIGN.md decision 3), and a firefly's own brightness is
I_i0 = 1 - rank_i / n. A flat "∞" for every infeasible plan would
make a wholly infeasible swarm equally dark everywhere, so it would never move; ranking grades
violation and needs no scale for the cost.

Per iteration k:
    I_ji = I_j0 · exp(-γ r_ij)                                  (eq. 14, relative brightness)
    j*   = argmax_j I_ji;  if I_j*i <= I_i0:  x_i += λ α_k,  λ ~ U[-1, 1]^D     (eq. 15)
    else FA:  x_i += β_j*i (x_j* - x_i)                          (eq. 16)
         IFA: x_i += β_j*i S^k ⊙ (x_j* - x_i),  S^k ~ U[0, 1]^D  (eq. 18)
    β_ji = β0 · exp(-γ r_ij²)                                    (eq. 17)
with α_k = α · damping^k. Positions are clipped to the bounds. A firefly makes one of the two
moves, so one uniform draw per coordinate serves as S^k or as λ = 2 draw - 1.

Improved FA, subgroup re-initialisation (4.2.1): on the positions the last move produced,
firefly i counts the others within d_near; if that count exceeds n·C, i and those neighbours
are re-drawn uniformly (in the iteration that follows, in place of their move, so that one
distance matrix per iteration serves both this check and the attraction).
d_near is compared with r_ij itself, in per mille: Table 2's d_near = 10 is r_ij < 0.01, i.e.
plans whose waypoints differ by less than 1 % of the offset bound RMS (100 m for the paper's
10 km) count as one. Read as km, or as a raw distance, every pair of fireflies is "near" and
the swarm is re-drawn every iteration, so it never converges; read as 10 m the subgroups
dissolve too late to matter (t = 0 subproblem, 20 seeds: median 1.2 % above the best-known
against 0.7 % at 100 m; `planner-service convergence`).

Elitism. The brightest firefly has no brighter neighbour; its random move (eq. 15) is kept only
if it is better, so the best plan stays in the swarm, and it is never re-initialised. The best
ever seen is returned.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba
import numpy as np

from planner_service.planning.equal_step import FloatArray

Objective = Callable[[FloatArray], tuple[FloatArray, FloatArray]]
"""Maps positions (n, D) in km to (cost (n,), violation (tiers, n) or (n,)): tiers are compared
in order, the first most severe; 0 everywhere is feasible."""

VARIANTS = ("fa", "ifa")


@dataclass(frozen=True)
class FireflySettings:
    variant: str = "ifa"  # "fa" = eq. 14-17, "ifa" = eq. 18 + subgroup re-initialisation
    population: int = 100
    iterations: int = 100
    gamma: float = 1.0
    beta0: float = 1.0
    alpha: float = 0.05
    alpha_damping: float = 0.97
    subgroup_fraction: float = 0.2  # C
    d_near: float = 10.0  # per mille of the bound, see the module docstring

    @property
    def evaluations(self) -> int:
        """The budget: the first population, then one per iteration."""
        return self.population * (1 + self.iterations)

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.population < 2 or self.iterations < 0:
            raise ValueError("population must be >= 2 and iterations >= 0")


@dataclass(frozen=True)
class OptimResult:
    x: FloatArray  # (D,) best position, km
    cost: float
    violation: FloatArray  # (tiers,) of the best plan, most severe first
    evaluations: int
    history_cost: FloatArray  # (iterations + 1,) best-so-far cost after each iteration
    history_violation: FloatArray  # total over the tiers
    reinitialised: int  # fireflies re-drawn by the subgroup rule, over the run
    iterations: int = 0  # run (t_max unless stopped by the deadline)
    cut_short: bool = False  # the deadline stopped it before t_max

    @property
    def feasible(self) -> bool:
        return not bool(np.any(self.violation))

    @property
    def total_violation(self) -> float:
        return float(np.sum(self.violation))


def _tiers(violation: FloatArray) -> FloatArray:
    return violation if violation.ndim == 2 else violation[None]


def brightness(order: np.ndarray) -> FloatArray:
    """I_i0 = 1 - rank_i / n, from the population sorted best first under (violation, cost)."""
    n = order.shape[0]
    light = np.empty(n)
    light[order] = 1.0 - np.arange(n) / n
    return light


def deb_order(cost: FloatArray, violation: FloatArray) -> np.ndarray:
    """Indices best first: smaller violation tier by tier (violation (tiers, n) or (n,)), then
    smaller cost (Deb's rules). With a leading axis of searches (cost (G, n), violation
    (tiers, G, n)): each search's order, (G, n)."""
    tiers = violation if violation.ndim == cost.ndim + 1 else violation[None]
    # A tier 0 for every candidate of every search orders nothing (each sort is stable), and
    # a feasible swarm has only such tiers: sorting by the others alone gives the same order.
    live = [t for t in tiers[::-1] if t.any()]
    if not live:
        return np.argsort(cost, axis=-1, kind="stable")
    return np.lexsort((cost, *live), axis=-1)


def normalised_sq_distances(
    u: FloatArray, dims: np.ndarray | None = None, clip: bool = True
) -> FloatArray:
    """r_ij² = |u_i - u_j|² / D for all pairs, (n, n), as one matrix product; for u (G, n, W)
    of G searches (``dims`` (G,) their D, the columns past it zero), (G, n, n).

    |u_i - u_j|² = |u_i|² + |u_j|² - 2 u_i · u_j: with a_i = (-2 u_i, |u_i|², 1) / D and
    b_j = (u_j, 1, |u_j|²), a_i · b_j is the whole of it. In float32: the distances only choose
    whom to follow and how far, and flag crowding; the positions themselves stay in float64.
    """
    d = u.shape[-1]
    if dims is None or u.ndim == 2:
        scale: FloatArray | float = 1.0 / (d if dims is None else float(np.asarray(dims)[0]))
        norm_scale: FloatArray | float = scale
    else:
        per = (1.0 / np.asarray(dims, dtype=float)).astype(np.float32)
        scale, norm_scale = per[:, None, None], per[:, None]
    sq_norm = np.einsum("...ij,...ij->...i", u, u)
    a = np.empty((*u.shape[:-1], d + 2), dtype=np.float32)
    np.multiply(u, -2.0 * scale, out=a[..., :d], casting="same_kind")
    np.multiply(sq_norm, norm_scale, out=a[..., d], casting="same_kind")
    a[..., d + 1] = norm_scale
    b_t = np.empty((*u.shape[:-2], d + 2, u.shape[-2]), dtype=np.float32)
    b_t[..., :d, :] = np.swapaxes(u, -1, -2)
    b_t[..., d, :] = 1.0
    b_t[..., d + 1, :] = sq_norm
    d2 = a @ b_t
    if clip:
        np.maximum(d2, 0.0, out=d2)  # rounding can leave -1e-8 where u_i = u_j
    return d2


def crowded_subgroups(sq_dist: FloatArray, d_near: float, fraction: float) -> np.ndarray:
    """Fireflies to re-draw (4.2.1): each i with more than n·C others within d_near, plus those
    others. ``sq_dist`` are squared distances in the unit of ``d_near``, (n, n) or (G, n, n)."""
    if sq_dist.ndim == 2:
        return crowded_subgroups(sq_dist[None], d_near, fraction)[0]
    sq = np.ascontiguousarray(sq_dist, dtype=np.float32)
    out = np.zeros(sq.shape[:2], dtype=np.bool_)
    _crowded(sq, np.float32(d_near * d_near), np.float32(sq.shape[1] * fraction), out)
    return out


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _crowded(sq: FloatArray, near_sq: np.float32, limit: np.float32, out: np.ndarray) -> None:
    """``crowded_subgroups`` into ``out`` (G, n), on squared distances (G, n, n) in float32 (a
    negative one read as 0): i is crowded with more than ``limit`` others j at
    max(sq_ij, 0) < ``near_sq``, and re-drawn with every k at max(sq_ik, 0) < near_sq."""
    g, n, _ = sq.shape
    zero = np.float32(0.0)
    crowded = np.zeros(n, dtype=np.bool_)
    for s in range(g):
        some = False
        for i in range(n):
            count = 0
            for j in range(n):
                count += max(sq[s, i, j], zero) < near_sq
            count -= max(sq[s, i, i], zero) < near_sq  # the others only
            crowded[i] = np.float32(count) > limit
            some = some or crowded[i]
        if not some:
            continue
        for i in range(n):
            if crowded[i]:
                out[s, i] = True
                for k in range(n):
                    if max(sq[s, i, k], zero) < near_sq:
                        out[s, k] = True


@numba.njit(cache=True, error_model="numpy", nogil=True)
def attraction(
    sq: FloatArray,
    log_light: FloatArray,
    gamma: np.float32,
    followed: np.ndarray,
    attracted: np.ndarray,
    sq_followed: FloatArray,
) -> None:
    """Eq. 14 in logs for every firefly i of every search (sq (G, n, n) float32 squared
    distances, a negative one read as 0; log_light (G, n) float32 ln I_j0): the j != i that
    maximises ln I_j - γ r_ij (the first such), whether it is brighter there than i itself
    (ln I_j - γ r_ij > ln I_i), and its max(sq_ij, 0), into ``followed``, ``attracted`` and
    ``sq_followed`` (G, n). One pass over the distances, where the same in numpy took a pass
    per operation over (G, n, n) arrays (sqrt, scale, subtract, the diagonal, argmax, take)."""
    g, n, _ = sq.shape
    zero = np.float32(0.0)
    scaled = gamma != np.float32(1.0)
    score = np.empty(n, dtype=np.float32)
    for s in range(g):
        for i in range(n):
            for j in range(n):
                r = np.sqrt(max(sq[s, i, j], zero))
                if scaled:
                    r = r * gamma
                score[j] = log_light[s, j] - r
            best, at = np.float32(-np.inf), 0
            for j in range(n):
                if j != i and score[j] > best:
                    best, at = score[j], j
            followed[s, i] = at
            attracted[s, i] = best > log_light[s, i]
            sq_followed[s, i] = max(sq[s, i, at], zero)


def _keys(cost: FloatArray, violation: FloatArray) -> FloatArray:
    """Every candidate's rank key: (tiers + 1, G, n), the tiers in order, then the cost."""
    return np.concatenate((violation, cost[None]))


def _less(a: FloatArray, b: FloatArray) -> np.ndarray:
    """Key a before key b, per search (columns of (tiers + 1, G) keys): lexicographic, decided
    by the first row where they differ."""
    if a.shape[1] == 1:  # one search: as tuples, without the array calls
        return np.array([a[:, 0].tolist() < b[:, 0].tolist()])
    differ = a != b
    first = differ.argmax(axis=0)
    columns = np.arange(a.shape[1])
    return differ[first, columns] & (a[first, columns] < b[first, columns])


ManyObjective = Callable[[FloatArray], tuple[FloatArray, FloatArray]]
"""Maps positions (G, n, W) in km of G searches (each using its first D_g columns) to (cost
(G, n), violation (tiers, G, n)), each search's own."""


class FireflyOptimizer:
    """FA or improved FA on a box [-bound, bound]^D, minimising under Deb's order."""

    def __init__(self, settings: FireflySettings) -> None:
        self.settings = settings

    def minimize(
        self,
        objective: Objective,
        dimension: int,
        bound: float,
        rng: np.random.Generator,
        initial: FloatArray | None = None,
        deadline: float | None = None,
        iterations: int | None = None,
    ) -> OptimResult:
        """Run t_max iterations (or ``iterations``, if fewer). ``initial`` (k, D) km seeds the
        first k fireflies.

        ``deadline`` (``time.monotonic``): no iteration starts after it, and the best plan found
        so far is returned (anytime); ``cut_short`` says so. The draws of the iterations run are
        those of a run with t_max set to their number, so a cut run is reproduced by that.

        Process-wide settings that make this fast (one BLAS thread, glibc keeping freed heap
        pages: ``planner_service.runtime``) are the process entry points' to make, not this."""

        def many(x: FloatArray) -> tuple[FloatArray, FloatArray]:
            cost, violation = objective(x[0])
            return cost[None], _tiers(np.asarray(violation))[:, None]

        seeds = None if initial is None else [initial]
        return self.minimize_many(many, [dimension], bound, rng, seeds, deadline, iterations)[0]

    def minimize_many(
        self,
        objective: ManyObjective,
        dimensions: Sequence[int],
        bound: float,
        rng: np.random.Generator,
        initial: Sequence[FloatArray | None] | None = None,
        deadline: float | None = None,
        iterations: int | None = None,
    ) -> list[OptimResult]:
        """G independent searches in lockstep, one per entry of ``dimensions``: each has its own
        population, ranking, elite and best, and only the arrays are shared, so that a swarm of
        small independent subproblems (``decompose``) pays the per-iteration cost once.
        ``iterations``: stop after that many (a cut-short run reproduced), else t_max."""
        s = self.settings
        t_max = s.iterations if iterations is None else min(iterations, s.iterations)
        g, n, width = len(dimensions), s.population, max(dimensions)
        dims = np.asarray(dimensions)
        real = np.arange(width)[None, :] < dims[:, None]  # (G, W): the columns each one uses
        u = rng.uniform(-1.0, 1.0, size=(g, n, width)) * real[:, None, :]
        for i, seeds in enumerate(initial or ()):
            if seeds is not None and len(seeds):
                clipped = np.clip(np.asarray(seeds, dtype=float)[:n] / bound, -1.0, 1.0)
                u[i, : len(clipped), : dims[i]] = clipped
        cost, viol = objective(u * bound)
        keys = _keys(cost, viol)
        evaluations = n
        order = deb_order(cost, viol)
        searches = np.arange(g)
        best_u = u[searches, order[:, 0]].copy()
        best_key = keys[:, searches, order[:, 0]]
        history = [best_key.copy()]
        d_near_unit = s.d_near / 1000.0  # r_ij is already relative to the bound
        reinitialised = np.zeros(g, dtype=int)
        # Flat indices into (G, n) arrays: each search's first firefly.
        firefly_flat = searches[:, None] * n
        padded = bool((dims < width).any())  # some searches leave columns unused
        # ln I_i0 by rank, in float32 like the distances it is compared with.
        log_light_by_rank = np.broadcast_to(
            np.log(brightness(np.arange(n))).astype(np.float32), (g, n)
        )
        log_light = np.empty((g, n), dtype=np.float32)
        neg_gamma, gamma = np.float32(-s.gamma), np.float32(s.gamma)
        near_sq, limit = np.float32(d_near_unit * d_near_unit), np.float32(n * s.subgroup_fraction)
        j = np.empty((g, n), dtype=np.int64)
        attracted = np.empty((g, n), dtype=np.bool_)
        sq_followed = np.empty((g, n), dtype=np.float32)
        done = t_max
        for k in range(t_max):
            if deadline is not None and time.monotonic() >= deadline:
                done = k
                break
            log_light.put(firefly_flat + order, log_light_by_rank)
            elite = order[:, 0]
            sq = normalised_sq_distances(u[0], dims, clip=False)[None] if g == 1 else (
                normalised_sq_distances(u, dims, clip=False))  # fmt: skip
            # 4.2.1 on the positions the last location update produced: crowded subgroups
            # are re-drawn now, evaluated with this iteration's moves, and join the next
            # attraction round (the elite is never re-drawn).
            redraw = np.zeros((g, n), dtype=np.bool_)
            if s.variant == "ifa":
                _crowded(sq, near_sq, limit, redraw)
            redraw[searches, elite] = False
            # Eq. 14 in logs: argmax_j I_j exp(-γ r_ij) = argmax_j (ln I_j - γ r_ij).
            attraction(sq, log_light, gamma, j, attracted, sq_followed)
            beta = np.exp(sq_followed * neg_gamma)
            if s.beta0 != 1.0:
                beta *= np.float32(s.beta0)  # eq. 17
            # One draw per coordinate serves both moves, since a firefly makes only one of
            # them: S^k of eq. 18 where it is attracted, λ = 2 draw - 1 of eq. 15 where not.
            draw = rng.random((g, n, width))
            new_u = u.reshape(g * n, width).take((firefly_flat + j).ravel(), axis=0)
            new_u = new_u.reshape(g, n, width)
            new_u -= u
            if s.variant == "ifa":
                new_u *= draw
            new_u *= beta[..., None]
            new_u += u
            # The few with no brighter firefly in sight walk instead (eq. 15).
            alone = ~attracted
            alpha = s.alpha * s.alpha_damping**k
            new_u[alone] = u[alone] + ((2.0 * alpha) * draw[alone] - alpha)
            np.minimum(new_u, 1.0, out=new_u)
            np.maximum(new_u, -1.0, out=new_u)
            if padded and alone.any():
                new_u *= real[:, None, :]  # the walk moved the columns a search does not use
            count = int(np.count_nonzero(redraw))
            if count:
                rows = np.nonzero(redraw)[0]
                new_u[redraw] = rng.uniform(-1.0, 1.0, size=(count, width)) * real[rows]
                reinitialised += np.bincount(rows, minlength=g)
            new_cost, new_viol = objective(new_u * bound)
            new_keys = _keys(new_cost, new_viol)
            evaluations += n
            # The elite keeps its place unless its own trial move is better (elitism).
            keep = ~_less(new_keys[:, searches, elite], keys[:, searches, elite])
            if keep.any():
                at, e = searches[keep], elite[keep]
                new_u[at, e], new_cost[at, e] = u[at, e], cost[at, e]
                new_viol[:, at, e] = viol[:, at, e]
                new_keys[:, at, e] = keys[:, at, e]
            u, cost, viol, keys = new_u, new_cost, new_viol, new_keys
            order = deb_order(cost, viol)
            top = keys[:, searches, order[:, 0]]
            better = _less(top, best_key)
            if better.any():
                best_u[better] = u[searches[better], order[better, 0]]
                best_key[:, better] = top[:, better]
            history.append(best_key.copy())
        trail = np.stack(history)  # (iterations + 1, tiers + 1, G)
        return [
            OptimResult(
                x=best_u[i, : dims[i]] * bound,
                cost=float(best_key[-1, i]),
                violation=best_key[:-1, i].astype(float),
                evaluations=evaluations,
                history_cost=trail[:, -1, i].astype(float),
                history_violation=trail[:, :-1, i].sum(axis=1).astype(float),
                reinitialised=int(reinitialised[i]),
                iterations=done,
                cut_short=done < s.iterations,
            )
            for i in range(g)
        ]
