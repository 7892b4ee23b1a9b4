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

from collections.abc import Callable
from dataclasses import dataclass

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

    @property
    def feasible(self) -> bool:
        return not bool(np.any(self.violation))

    @property
    def total_violation(self) -> float:
        return float(np.sum(self.violation))


def _key(cost: FloatArray, violation: FloatArray, i: int) -> tuple[float, ...]:
    """Candidate i's rank key: its violations tier by tier, then its cost."""
    return (*violation[:, i].tolist(), cost.item(i))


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
    smaller cost (Deb's rules)."""
    return np.lexsort((cost, *_tiers(violation)[::-1]))


def normalised_sq_distances(u: FloatArray) -> FloatArray:
    """r_ij² = |u_i - u_j|² / D for all pairs, (n, n), as one matrix product.

    |u_i - u_j|² = |u_i|² + |u_j|² - 2 u_i · u_j: with a_i = (-2 u_i, |u_i|², 1) / D and
    b_j = (u_j, 1, |u_j|²), a_i · b_j is the whole of it. In float32: the distances only choose
    whom to follow and how far, and flag crowding; the positions themselves stay in float64.
    """
    n, d = u.shape
    sq_norm = np.einsum("ij,ij->i", u, u)
    a = np.empty((n, d + 2), dtype=np.float32)
    np.multiply(u, -2.0 / d, out=a[:, :d], casting="same_kind")
    np.multiply(sq_norm, 1.0 / d, out=a[:, d], casting="same_kind")
    a[:, d + 1] = 1.0 / d
    b_t = np.empty((d + 2, n), dtype=np.float32)
    b_t[:d] = u.T
    b_t[d] = 1.0
    b_t[d + 1] = sq_norm
    d2 = a @ b_t
    np.maximum(d2, 0.0, out=d2)  # rounding can leave -1e-8 where u_i = u_j
    return d2


def crowded_subgroups(sq_dist: FloatArray, d_near: float, fraction: float) -> np.ndarray:
    """Fireflies to re-draw (4.2.1): each i with more than n·C others within d_near, plus those
    others. ``sq_dist`` are squared distances in the unit of ``d_near``."""
    n = sq_dist.shape[0]
    near = sq_dist < d_near * d_near
    limit = n * fraction
    # Every firefly is within d_near of itself: count the others only. A crowded firefly alone
    # has more than n·C near pairs, so few near pairs in all settles it without the row sums.
    itself = near.diagonal()
    if np.count_nonzero(near) - np.count_nonzero(itself) <= limit:
        return np.zeros(n, dtype=bool)
    # Counted by products with float32 0/1 (exact up to 2^24): faster than reductions.
    adjacent = near.astype(np.float32)
    crowded = adjacent @ np.ones(n, dtype=np.float32) - itself > limit
    if not crowded.any():
        return crowded
    return crowded | (crowded.astype(np.float32) @ adjacent > 0.0)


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
    ) -> OptimResult:
        """Run t_max iterations. ``initial`` (k, D) km seeds the first k fireflies.

        Process-wide settings that make this fast (one BLAS thread, glibc keeping freed heap
        pages: ``planner_service.runtime``) are the process entry points' to make, not this."""
        s = self.settings
        n, d = s.population, dimension
        u = rng.uniform(-1.0, 1.0, size=(n, d))
        if initial is not None and len(initial):
            seeds = np.clip(np.asarray(initial, dtype=float)[:n] / bound, -1.0, 1.0)
            u[: len(seeds)] = seeds
        cost, viol = self._evaluate(objective, u * bound)
        evaluations = n
        order = deb_order(cost, viol)
        best = int(order[0])
        best_u, best_key = u[best].copy(), _key(cost, viol, best)
        hist_c, hist_v = [best_key[-1]], [sum(best_key[:-1])]
        d_near_unit = s.d_near / 1000.0  # r_ij is already relative to the bound
        reinitialised = 0
        row_start = np.arange(n) * n  # flat index of each row of an (n, n) matrix
        diagonal = row_start + np.arange(n)
        # ln I_i0 by rank, in float32 like the distances it is compared with.
        log_light_by_rank = np.log(brightness(np.arange(n))).astype(np.float32)
        log_light = np.empty(n, dtype=np.float32)
        neg_gamma = np.float32(-s.gamma)
        for k in range(s.iterations):
            log_light[order] = log_light_by_rank
            elite = int(order[0])
            sq = normalised_sq_distances(u)
            # 4.2.1 on the positions the last location update produced: crowded subgroups
            # are re-drawn now, evaluated with this iteration's moves, and join the next
            # attraction round (the elite is never re-drawn).
            redraw = (
                crowded_subgroups(sq, d_near_unit, s.subgroup_fraction)
                if s.variant == "ifa"
                else np.zeros(n, dtype=bool)
            )
            redraw[elite] = False
            # Eq. 14 in logs: argmax_j I_j exp(-γ r_ij) = argmax_j (ln I_j - γ r_ij).
            score = np.sqrt(sq)
            if s.gamma != 1.0:
                score *= np.float32(s.gamma)
            np.subtract(log_light, score, out=score)  # row i: ln I_j - γ r_ij over j
            score.put(diagonal, -np.inf)  # nobody follows itself
            j = score.argmax(axis=1)
            followed = row_start + j
            attracted = score.take(followed) > log_light
            beta = np.exp(sq.take(followed) * neg_gamma)  # eq. 17
            if s.beta0 != 1.0:
                beta *= np.float32(s.beta0)
            # One draw per coordinate serves both moves, since a firefly makes only one of
            # them: S^k of eq. 18 where it is attracted, λ = 2 draw - 1 of eq. 15 where not.
            draw = rng.random((n, d))
            new_u = u.take(j, axis=0)
            new_u -= u
            if s.variant == "ifa":
                new_u *= draw
            new_u *= beta[:, None]
            new_u += u
            # The few with no brighter firefly in sight walk instead (eq. 15).
            alone = (~attracted).nonzero()[0]
            alpha = s.alpha * s.alpha_damping**k
            new_u[alone] = u[alone] + ((2.0 * alpha) * draw[alone] - alpha)
            np.minimum(new_u, 1.0, out=new_u)
            np.maximum(new_u, -1.0, out=new_u)
            count = int(np.count_nonzero(redraw))
            if count:
                new_u[redraw] = rng.uniform(-1.0, 1.0, size=(count, d))
                reinitialised += count
            new_cost, new_viol = self._evaluate(objective, new_u * bound)
            evaluations += n
            # The elite keeps its place unless its own trial move is better (elitism).
            if not _key(new_cost, new_viol, elite) < _key(cost, viol, elite):
                new_u[elite], new_cost[elite] = u[elite], cost[elite]
                new_viol[:, elite] = viol[:, elite]
            u, cost, viol = new_u, new_cost, new_viol
            order = deb_order(cost, viol)
            i = int(order[0])
            if _key(cost, viol, i) < best_key:
                best_u, best_key = u[i].copy(), _key(cost, viol, i)
            hist_c.append(best_key[-1])
            hist_v.append(sum(best_key[:-1]))
        return OptimResult(
            x=best_u * bound,
            cost=best_key[-1],
            violation=np.array(best_key[:-1]),
            evaluations=evaluations,
            history_cost=np.array(hist_c),
            history_violation=np.array(hist_v),
            reinitialised=reinitialised,
        )

    @staticmethod
    def _evaluate(objective: Objective, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        cost, violation = objective(x)
        return cost, _tiers(np.asarray(violation))
