"""Peer optimisers on our subproblem, at an exactly equal number of objective evaluations.

Every peer minimises the same scalar over the same box [-bound, bound]^D (km):

    f(x) = cost(x)               if violation(x) == 0
         = 1e6 + violation(x)    otherwise

This is consistent with Deb's rules as long as every feasible cost is below 1e6 (eq. 9's costs
here are O(10..1000)): every feasible plan beats every infeasible one, two infeasible plans
compare by total violation and two feasible ones by cost, the order our own FA ranks by.

Peers and how the budget is made exact (``budget`` objective calls, counted by a wrapper):
- NiaPy ``FireflyAlgorithm``: ``Task(max_evals=budget)`` stops exactly. Its attraction uses the
  raw Euclidean distance and its random step is scaled by the box width, so γ is rescaled to
  γ / (D bound²) and α is passed unchanged: the same β(r) and step size as our FA, whose
  distances are normalised (see firefly.py). One call per firefly move, not per generation.
- scipy ``differential_evolution``: a seeded uniform initial population of ``population``
  points (``init=``), ``maxiter = (budget - population) / population`` generations,
  ``polish=False``, ``tol = atol = 0`` (no early stop): exactly ``budget`` calls. Scalar
  (one point per call, ``updating="immediate"``) and ``vectorized=True`` (one call per
  generation, ``updating="deferred"``); the latter counts points, not calls.
- pymoo ``PSO`` on a vectorised ``Problem``, termination ``("n_eval", budget)``; pymoo counts
  points, so the budget is exact in points.
Every peer is timed around its whole run (setup included) with ``time.perf_counter``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner_service.planning.equal_step import FloatArray
from planner_service.planning.firefly import Objective
from planner_service.planning.problem import N_TIERS

INFEASIBLE_BASE = 1e6
"""Penalty floor for infeasible plans: above every feasible cost of this problem."""


TIER_WEIGHTS = 100.0 ** np.arange(N_TIERS - 1, -1, -1)
"""Violation tiers (most severe first) as one number for scalar optimisers: an approximation of
our lexicographic order that holds while each tier's violation stays under 100."""


def penalised(cost: FloatArray, violation: FloatArray) -> FloatArray:
    """Deb-consistent scalarisation: cost where feasible, 1e6 + weighted violation where not."""
    cost = np.asarray(cost, dtype=float)
    tiers = np.atleast_2d(np.asarray(violation, dtype=float))
    total = TIER_WEIGHTS[-len(tiers) :] @ tiers
    return np.where(total == 0.0, cost, INFEASIBLE_BASE + total)


@dataclass(frozen=True)
class PeerRun:
    """One peer run: its best point re-evaluated on the true (cost, violation)."""

    name: str
    seconds: float
    evaluations: int  # points evaluated, counted by our wrapper
    cost: float
    violation: float
    out_of_bounds: int  # points the peer asked us to evaluate outside the box
    generations: int  # the peer's own iteration count within the budget
    x: FloatArray  # the peer's best point, km

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0


class CountingObjective:
    """Wraps the batch objective: counts points, flags points outside the box."""

    def __init__(self, objective: Objective, bound: float) -> None:
        self.objective = objective
        self.bound = bound
        self.points = 0
        self.out_of_bounds = 0

    def batch(self, x: FloatArray) -> FloatArray:
        """(n, D) km -> penalised f (n,)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        self.points += x.shape[0]
        self.out_of_bounds += int(np.count_nonzero(np.abs(x).max(axis=1) > self.bound + 1e-9))
        cost, violation = self.objective(x)
        return penalised(cost, violation)

    def scalar(self, x: FloatArray) -> float:
        return float(self.batch(np.asarray(x)[None])[0])

    def finish(self, name: str, seconds: float, x: FloatArray, generations: int) -> PeerRun:
        """Re-evaluate the peer's best point (not counted) and package the run."""
        cost, violation = self.objective(np.asarray(x, dtype=float).reshape(1, -1))
        return PeerRun(
            name=name,
            seconds=seconds,
            evaluations=self.points,
            cost=float(cost[0]),
            violation=float(np.atleast_2d(violation)[:, 0].sum()),
            out_of_bounds=self.out_of_bounds,
            generations=generations,
            x=np.asarray(x, dtype=float).ravel(),
        )


def run_niapy_fa(
    objective: Objective,
    dimension: int,
    bound: float,
    budget: int,
    seed: int,
    population: int = 100,
    alpha: float = 0.05,
    gamma: float = 1.0,
    beta0: float = 1.0,
    theta: float = 0.97,
) -> PeerRun:
    """NiaPy 2.7 FireflyAlgorithm with parameters mapped to ours (module docstring)."""
    from niapy.algorithms.basic import FireflyAlgorithm
    from niapy.problems import Problem
    from niapy.task import Task

    counter = CountingObjective(objective, bound)

    class Horizon(Problem):
        def __init__(self) -> None:
            super().__init__(dimension=dimension, lower=-bound, upper=bound)

        def _evaluate(self, x: FloatArray) -> float:
            return counter.scalar(x)

    started = time.perf_counter()
    algo = FireflyAlgorithm(
        population_size=population,
        alpha=alpha,
        beta0=beta0,
        gamma=gamma / (dimension * bound * bound),
        theta=theta,
        seed=seed,
    )
    task = Task(problem=Horizon(), max_evals=budget)
    x, _ = algo.run(task)
    seconds = time.perf_counter() - started
    return counter.finish(f"niapy_fa_n{population}", seconds, x, int(task.iters))


def _de_generations(budget: int, population: int) -> int:
    if budget < 2 * population or (budget - population) % population:
        raise ValueError(f"DE budget {budget} must be population {population} x (1 + generations)")
    return (budget - population) // population


def run_scipy_de(
    objective: Objective,
    dimension: int,
    bound: float,
    budget: int,
    seed: int,
    population: int = 100,
    vectorized: bool = False,
) -> PeerRun:
    """scipy differential_evolution (best1bin, default F and CR), exactly ``budget`` points."""
    from scipy.optimize import differential_evolution

    counter = CountingObjective(objective, bound)
    rng = np.random.default_rng(seed)
    init = rng.uniform(-bound, bound, size=(population, dimension))
    func: Callable[[FloatArray], Any]
    if vectorized:

        def func(x: FloatArray) -> FloatArray:  # scipy passes (D, S)
            return counter.batch(np.asarray(x).T)

    else:
        func = counter.scalar
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy warns that vectorized forces "deferred"
        res = differential_evolution(
            func,
            [(-bound, bound)] * dimension,
            maxiter=_de_generations(budget, population),
            init=init,
            tol=0.0,
            atol=0.0,
            polish=False,
            rng=rng,
            vectorized=vectorized,
            updating="deferred" if vectorized else "immediate",
        )
    seconds = time.perf_counter() - started
    name = "scipy_de_vectorized" if vectorized else "scipy_de_scalar"
    return counter.finish(name, seconds, res.x, int(res.nit))


def run_pymoo_pso(
    objective: Objective,
    dimension: int,
    bound: float,
    budget: int,
    seed: int,
    population: int = 100,
) -> PeerRun:
    """pymoo 0.6 PSO (its defaults: adaptive w, c1, c2) on a vectorised problem."""
    from pymoo.algorithms.soo.nonconvex.pso import PSO
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize

    counter = CountingObjective(objective, bound)

    class Horizon(Problem):
        def __init__(self) -> None:
            super().__init__(n_var=dimension, n_obj=1, xl=-bound, xu=bound)

        def _evaluate(self, x: FloatArray, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
            out["F"] = counter.batch(x)[:, None]

    started = time.perf_counter()
    res = minimize(Horizon(), PSO(pop_size=population), ("n_eval", budget), seed=seed)
    seconds = time.perf_counter() - started
    x = np.asarray(res.X, dtype=float).reshape(-1)
    return counter.finish("pymoo_pso", seconds, x, int(res.algorithm.n_gen))
