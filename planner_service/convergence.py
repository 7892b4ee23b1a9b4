"""Convergence of FA and improved FA on the t = 0 subproblem (the paper's Figure 7).

Each seed runs the optimiser once on the same subproblem, from random fireflies only (no warm
start: there is no previous cycle at t = 0), and records the best-so-far cost and violation
after every iteration. The subproblem is the paper's: the escape constraint (ours, not the
paper's; ``planner.escape_s``) is left out, since Figure 7 compares the optimisers on eq. 9-13.
With it (15 s) the improved FA from random fireflies still ends feasible in 7 of 8 seeds.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from planner_service.planning.firefly import OptimResult
from planner_service.planning.rhc import RhcPlanner
from planner_service.simulate import snapshot_of
from sim.world import World
from swarm_common.scenario import PlannerParams, Scenario


@dataclass(frozen=True)
class ConvergenceRun:
    algorithm: str
    results: list[OptimResult]

    @property
    def costs(self) -> np.ndarray:
        """(seeds, iterations + 1) best-so-far cost; NaN while still infeasible."""
        hist = np.array([r.history_cost for r in self.results])
        viol = np.array([r.history_violation for r in self.results])
        return np.where(viol == 0.0, hist, np.nan)

    def summary(self) -> dict[str, object]:
        final = np.array([r.cost for r in self.results])
        feasible = np.array([r.feasible for r in self.results])
        costs = final[feasible]
        first = [int(np.argmax(r.history_violation == 0.0)) for r in self.results if r.feasible]
        return {
            "algorithm": self.algorithm,
            "seeds": len(self.results),
            "feasible_fraction": float(feasible.mean()),
            "final_cost_median": float(np.median(costs)) if costs.size else None,
            "final_cost_min": float(costs.min()) if costs.size else None,
            "final_cost_max": float(costs.max()) if costs.size else None,
            "first_feasible_iteration_median": float(np.median(first)) if first else None,
            "evaluations": int(self.results[0].evaluations),
            "reinitialised_median": float(np.median([r.reinitialised for r in self.results])),
        }

    def to_json(self) -> dict[str, object]:
        costs = self.costs
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: nobody feasible
            curves = {
                "median": _nan_list(np.nanmedian(costs, axis=0)),
                "p10": _nan_list(np.nanpercentile(costs, 10, axis=0)),
                "p90": _nan_list(np.nanpercentile(costs, 90, axis=0)),
                "feasible_fraction": (np.isfinite(costs).mean(axis=0)).round(4).tolist(),
            }
        return {**self.summary(), "curves": curves}


def _nan_list(a: np.ndarray) -> list[float | None]:
    return [None if not np.isfinite(x) else round(float(x), 6) for x in a]


def run_convergence(
    scenario: Scenario,
    params: PlannerParams,
    *,
    seeds: int,
    progress: Callable[[str], None] | None = None,
) -> ConvergenceRun:
    """Optimise the t = 0 subproblem once per seed 1..seeds."""
    params = replace(params, warm_start=False, escape_s=0.0)
    snapshot = snapshot_of(World(scenario, seed=0))
    results = []
    for seed in range(1, seeds + 1):
        planner = RhcPlanner(
            scenario.rules, params, scenario.speed_mps, scenario.area_half_width_km, seed=seed
        )
        plan = planner.step(snapshot)
        if plan.result is None:
            raise ValueError("nothing to plan at t = 0: every UAV is already done")
        results.append(plan.result)
        if progress is not None:
            r = plan.result
            progress(
                f"{params.algorithm} seed {seed}/{seeds}: cost {r.cost:.4f}, "
                f"violation {r.total_violation:.4f}, {r.evaluations} evaluations"
            )
    return ConvergenceRun(params.algorithm, results)
