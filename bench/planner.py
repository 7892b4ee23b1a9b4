"""Planner benchmark: one RHC cycle of the paper's engagement, our FA / improved FA vs peers.

    python -m bench.planner [--quick] [--json PATH] [--only-nvn] [--sizes 4,16,64] [--seeds K]

Prints one JSON document on stdout (and writes it to PATH), one progress line per stage on
stderr. Stages:

1. ``own``: our FA and improved FA at the scenario's budget (Table 2: n = 100, 100 iterations,
   n (1 + iterations) = 10,100 evaluations) on the t = 0 subproblem of the scenario, K seeds.
   Two timings per seed, both wall clock with ``time.perf_counter``:
   - ``step``: a fresh ``RhcPlanner(seed).step(snapshot)``, i.e. one production cycle (pose the
     problem, warm start from the straight plan, optimise, decode, breakdown);
   - ``minimize``: ``FireflyOptimizer.minimize`` alone on the already-built problem, no warm
     start, rng = default_rng(seed). This is what the peers are compared with.
   ``split``: where the improved FA's cycle goes: ``evaluate`` of one population and of one
   candidate alone, the optimiser alone on a trivial objective, and the rest (what the two
   cost together and neither alone).
2. ``peers``: NiaPy FA, scipy DE (scalar and vectorised) and pymoo PSO on the same objective
   and box, at exactly the evaluation count that our improved FA reports, same seeds, timed in
   the same process. Scalarisation and budget rules: ``bench/peers.py``.
3. ``best_known``: the best feasible cost seen by long runs (improved FA with a large swarm and
   many iterations over several seeds, scipy DE with a large budget, then Nelder-Mead from the
   best point) and by every run of stages 1-2. ``gap_pct`` = 100 (cost - best) / best.
4. ``nvn``: ``RhcPlanner.step`` time and feasibility on tiled N vs N layouts
   (``bench/layouts.py``), N = 4, 8, 16, 32, 64, 128, each twice: ``joint`` (one search of
   D = N m at the paper budget) and ``decomposed`` (independent subproblems searched apart, their
   budgets scaled to their dimension: ``planning/decompose.py``), with ``speedup_vs_joint``.
   If no benchmark run is feasible, a long improved-FA
   run looks for a feasible witness, so that "never feasible" and "infeasible layout" differ.

Own and NvN runs also report ``cpu_median_ms`` (``time.process_time``, all threads of this
process): CPU well above wall time means numpy's BLAS ran threads (firefly.py's distance matmul
does at D >= 64), and wall time well above CPU time means other work held the cores.

Costs are eq. 9 as ``planner_service.planning.cost.evaluate`` computes it, in the scenario's
working precision (``planner.precision``, float32 by default); a feasible plan has violation 0.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from bench import peers
from bench.layouts import Layout, paper_layout, tiled_layout
from planner_service.planning.equal_step import FloatArray
from planner_service.planning.firefly import FireflyOptimizer, Objective, OptimResult
from planner_service.planning.rhc import RhcPlanner, build_problem, objective_for, settings_from
from planner_service.runtime import tune_for_planning
from swarm_common.scenario import PlannerParams, Scenario, load_scenario

DEFAULT_SCENARIO = "config/scenario-paper.yaml"
THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Recorded because firefly.py's distance matmul runs on OpenBLAS threads at D >= 64."""
Json = dict[str, Any]
DESCRIPTION = "Planner benchmark: one RHC cycle, our FA / improved FA vs peers, NvN scaling."


@dataclass(frozen=True)
class BenchConfig:
    """How much to run; ``FULL`` and ``QUICK`` are the command-line presets."""

    seeds: int = 20
    peer_seeds: int = 20
    niapy_small_population: int = 20
    best_population: int = 200
    best_iterations: int = 1000
    best_seeds: int = 6
    best_de_population: int = 200
    best_de_generations: int = 2000
    best_polish_evals: int = 20000
    nvn_sizes: tuple[int, ...] = (4, 8, 16, 32, 64, 128)
    nvn_seeds: int = 10
    nvn_joint_full_max: int = 32  # the joint search beyond this size (seconds a cycle): fewer seeds
    nvn_joint_large_seeds: int = 3
    witness_population: int = 200
    witness_iterations: int = 500
    params_override: dict[str, Any] | None = None  # e.g. tiny budgets for the smoke test


FULL = BenchConfig()
QUICK = BenchConfig(
    seeds=5,
    peer_seeds=3,
    best_iterations=300,
    best_seeds=2,
    best_de_generations=300,
    best_polish_evals=5000,
    nvn_seeds=3,
    witness_iterations=200,
)


@dataclass(frozen=True)
class Subproblem:
    """A built cycle: the objective on flat km positions (n, D) and its box half-width."""

    layout: Layout
    dimension: int
    objective: Objective
    bound: float


def progress(message: str) -> None:
    print(f"[bench] {message}", file=sys.stderr, flush=True)


def pose(scenario: Scenario, params: PlannerParams, layout: Layout) -> Subproblem:
    """The layout's t = 0 subproblem, posed exactly as ``RhcPlanner.step`` poses it."""
    planner = RhcPlanner(
        scenario.rules, params, scenario.speed_mps, layout.area_half_width_km, seed=0
    )
    planned = planner.planned_uavs(layout.snapshot)
    problem = build_problem(
        layout.snapshot,
        planned,
        scenario.rules,
        params,
        planner.speed_kmps,
        layout.area_half_width_km,
    )
    dim, objective = objective_for(problem)
    return Subproblem(layout, dim, objective, problem.offset_bound_km)


# -- statistics -----------------------------------------------------------------------------


def time_stats(seconds: Sequence[float]) -> Json:
    ms = np.asarray(seconds, dtype=float) * 1000.0
    return {
        "median_ms": round(float(np.median(ms)), 3),
        "p95_ms": round(float(np.percentile(ms, 95)), 3),
        "min_ms": round(float(np.min(ms)), 3),
    }


def cpu_median_ms(runs: Sequence[OwnRun]) -> float:
    """Median CPU time of this process (all its threads) per run, ms."""
    return round(1000.0 * float(np.median([r.cpu_seconds for r in runs])), 3)


def cost_stats(costs: Sequence[float], violations: Sequence[float], best: float | None) -> Json:
    """Median cost (all runs and feasible runs), feasible fraction and gap to best-known.

    ``gap_pct`` is from the median over feasible runs; null when no run is feasible.
    """
    c, v = np.asarray(costs, dtype=float), np.asarray(violations, dtype=float)
    feasible = v == 0.0
    med_feasible = float(np.median(c[feasible])) if feasible.any() else None
    out: Json = {
        "median_cost": float(np.median(c)),
        "median_cost_feasible": med_feasible,
        "best_cost_feasible": float(np.min(c[feasible])) if feasible.any() else None,
        "median_violation": float(np.median(v)),
        "feasible_fraction": float(feasible.mean()),
    }
    if best is not None:
        out["gap_pct"] = None if med_feasible is None else gap_pct(med_feasible, best)
    return out


def gap_pct(cost: float, best: float) -> float:
    return round(100.0 * (cost - best) / abs(best), 4)


# -- stage 1: our optimiser -----------------------------------------------------------------


@dataclass(frozen=True)
class OwnRun:
    seconds: float  # wall clock
    cpu_seconds: float  # this process's CPU time: tells contention apart from slowness
    cost: float
    violation: float
    evaluations: int
    groups: tuple[int, ...] = ()  # UAVs per subproblem (a production step)


NVN_PLANNERS = ("joint", "decomposed")


def own_step(
    scenario: Scenario, params: PlannerParams, layout: Layout, variant: str, seed: int
) -> OwnRun:
    """One production cycle: a fresh planner's ``step`` on the layout's t = 0 snapshot."""
    planner = RhcPlanner(
        scenario.rules, params, scenario.speed_mps, layout.area_half_width_km, seed, variant
    )
    started, cpu = time.perf_counter(), time.process_time()
    plan = planner.step(layout.snapshot)
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    result = plan.result
    if result is None:
        raise RuntimeError(f"{layout.name}: nothing to plan at t = 0")
    return OwnRun(seconds, cpu, result.cost, result.total_violation, result.evaluations,
                  plan.groups)  # fmt: skip


def own_minimize(sub: Subproblem, params: PlannerParams, variant: str, seed: int) -> OwnRun:
    """The optimiser alone on a built problem, no warm start."""
    optimizer = FireflyOptimizer(settings_from(params, variant))
    rng = np.random.default_rng(seed)
    started, cpu = time.perf_counter(), time.process_time()
    result: OptimResult = optimizer.minimize(sub.objective, sub.dimension, sub.bound, rng)
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    return OwnRun(seconds, cpu, result.cost, result.total_violation, result.evaluations)


def summarise_runs(runs: Sequence[OwnRun], timed: str) -> Json:
    return {
        "timed": timed,
        **time_stats([r.seconds for r in runs]),
        "cpu_median_ms": cpu_median_ms(runs),
        "evaluations": int(np.median([r.evaluations for r in runs])),
        "costs": [r.cost for r in runs],
        "violations": [r.violation for r in runs],
    }


def own_stage(
    scenario: Scenario, params: PlannerParams, sub: Subproblem, seeds: int
) -> dict[str, Json]:
    out: dict[str, Json] = {}
    for variant in ("fa", "ifa"):
        own_minimize(sub, params, variant, 10_000)  # warm-up: imports, per-size constants
        steps = [own_step(scenario, params, sub.layout, variant, s) for s in range(seeds)]
        mins = [own_minimize(sub, params, variant, s) for s in range(seeds)]
        out[variant] = {
            "step": summarise_runs(steps, "RhcPlanner(seed).step(snapshot), fresh planner"),
            "minimize": summarise_runs(mins, "FireflyOptimizer.minimize on the built problem"),
        }
    return out


def split_stage(sub: Subproblem, params: PlannerParams, minimize_median_ms: float) -> Json:
    """Where a cycle's time goes: the cost evaluations alone, the optimiser alone (on a
    trivial objective, so that only its own work is timed), and what neither takes alone."""
    rng = np.random.default_rng(0)
    n = params.population
    populations = [rng.uniform(-sub.bound, sub.bound, (n, sub.dimension)) for _ in range(50)]
    singles = [p[:1] for p in populations]

    def per_call_us(batch: Sequence[FloatArray], repeats: int = 6) -> float:
        best = float("inf")
        for _ in range(repeats):
            started = time.perf_counter()
            for x in batch:
                sub.objective(x)
            best = min(best, (time.perf_counter() - started) / len(batch))
        return best * 1e6

    def trivial(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        return np.square(x[:, 0]), np.zeros(len(x))

    optimizer = FireflyOptimizer(settings_from(params, "ifa"))
    alone = []
    for seed in range(20):
        started = time.perf_counter()
        optimizer.minimize(trivial, sub.dimension, sub.bound, np.random.default_rng(seed))
        alone.append(time.perf_counter() - started)
    evaluate_us = per_call_us(populations)
    evaluations_ms = evaluate_us * (params.iterations + 1) / 1000.0
    optimiser_ms = float(np.median(alone)) * 1000.0
    return {
        "evaluate_population_us": round(evaluate_us, 1),
        "evaluate_one_candidate_us": round(per_call_us(singles), 1),
        "evaluations_per_cycle_ms": round(evaluations_ms, 2),
        "optimiser_alone_ms": round(optimiser_ms, 2),
        "neither_alone_ms": round(minimize_median_ms - evaluations_ms - optimiser_ms, 2),
        "note": "evaluate: best of 6 passes over 50 random populations; optimiser: improved "
        "FA on a trivial objective, median of 20 seeds; the rest of the improved FA's "
        "minimize median is what the two cost together and neither alone (caches)",
    }


# -- stage 2: peers -------------------------------------------------------------------------

PeerFn = Callable[[Subproblem, int, int], peers.PeerRun]


def peer_table(population: int, niapy_small: int) -> dict[str, PeerFn]:
    """Each peer as f(subproblem, budget, seed)."""

    def niapy(n: int) -> PeerFn:
        return lambda s, b, seed: peers.run_niapy_fa(
            s.objective, s.dimension, s.bound, b, seed, population=n
        )

    return {
        f"niapy_fa_n{population}": niapy(population),
        f"niapy_fa_n{niapy_small}": niapy(niapy_small),
        "scipy_de_scalar": lambda s, b, seed: peers.run_scipy_de(
            s.objective, s.dimension, s.bound, b, seed, population=population
        ),
        "scipy_de_vectorized": lambda s, b, seed: peers.run_scipy_de(
            s.objective, s.dimension, s.bound, b, seed, population=population, vectorized=True
        ),
        "pymoo_pso": lambda s, b, seed: peers.run_pymoo_pso(
            s.objective, s.dimension, s.bound, b, seed, population=population
        ),
    }


def peer_stage(
    sub: Subproblem, params: PlannerParams, budget: int, seeds: int, niapy_small: int
) -> dict[str, list[peers.PeerRun]]:
    out: dict[str, list[peers.PeerRun]] = {}
    for name, fn in peer_table(params.population, niapy_small).items():
        progress(f"peer {name}: {seeds} seeds x {budget} evaluations")
        out[name] = [fn(sub, budget, s) for s in range(seeds)]
    return out


def summarise_peer(runs: Sequence[peers.PeerRun], own_median_s: float, best: float | None) -> Json:
    seconds = [r.seconds for r in runs]
    return {
        **time_stats(seconds),
        "time_ratio_vs_own_ifa": round(float(np.median(seconds)) / own_median_s, 3),
        "evaluations": int(np.median([r.evaluations for r in runs])),
        "generations": int(np.median([r.generations for r in runs])),
        "out_of_bounds_points": int(sum(r.out_of_bounds for r in runs)),
        **cost_stats([r.cost for r in runs], [r.violation for r in runs], best),
    }


# -- stage 3: best-known --------------------------------------------------------------------


def best_known_stage(sub: Subproblem, params: PlannerParams, config: BenchConfig) -> list[Json]:
    """Long runs; each candidate as {method, cost, violation, x}."""
    candidates: list[Json] = []
    settings = replace(
        settings_from(params, "ifa"),
        population=config.best_population,
        iterations=config.best_iterations,
    )
    for seed in range(config.best_seeds):
        r = FireflyOptimizer(settings).minimize(
            sub.objective, sub.dimension, sub.bound, np.random.default_rng(1000 + seed)
        )
        method = f"ifa n={settings.population} it={settings.iterations} seed={1000 + seed}"
        candidates.append(_candidate(method, r.cost, r.total_violation, r.x))
    pop, gens = config.best_de_population, config.best_de_generations
    de = peers.run_scipy_de(
        sub.objective, sub.dimension, sub.bound, pop * (gens + 1), 2000, pop, vectorized=True
    )
    method = f"scipy DE vectorized pop={pop} gens={gens} seed=2000"
    candidates.append(_candidate(method, de.cost, de.violation, de.x))
    feasible = [c for c in candidates if c["violation"] == 0.0]
    if feasible:
        start = min(feasible, key=lambda c: c["cost"])
        candidates.append(polish(sub, np.asarray(start["x"]), config.best_polish_evals))
    return candidates


def polish(sub: Subproblem, x0: FloatArray, max_evals: int) -> Json:
    """Bounded Nelder-Mead on the penalised objective from a feasible point."""
    from scipy.optimize import minimize

    counter = peers.CountingObjective(sub.objective, sub.bound)
    res = minimize(
        counter.scalar,
        x0,
        method="Nelder-Mead",
        bounds=[(-sub.bound, sub.bound)] * sub.dimension,
        options={"maxfev": max_evals, "xatol": 1e-7, "fatol": 1e-9, "adaptive": True},
    )
    cost, violation = sub.objective(np.asarray(res.x)[None])
    method = f"Nelder-Mead polish ({counter.points} evaluations) from the best feasible above"
    # violation is per tier, (N_TIERS, n): the candidate's total
    return _candidate(method, float(cost[0]), float(np.sum(violation[:, 0])), np.asarray(res.x))


def _candidate(method: str, cost: float, violation: float, x: FloatArray) -> Json:
    return {
        "method": method,
        "cost": float(cost),
        "violation": float(violation),
        "x": [float(v) for v in np.asarray(x).ravel()],
    }


def pick_best(candidates: Sequence[Json], extra: Sequence[tuple[str, float, float]]) -> Json:
    """Best feasible over long-run candidates and (method, cost, violation) of all other runs."""
    pool = [(c["method"], c["cost"], c["violation"]) for c in candidates] + list(extra)
    feasible = [p for p in pool if p[2] == 0.0]
    if not feasible:
        return {
            "cost": None,
            "method": "no feasible plan found",
            "x_km": None,
            "candidates": _strip(candidates),
        }
    method, cost, _ = min(feasible, key=lambda p: p[1])
    x = next((c["x"] for c in candidates if c["method"] == method), None)
    return {"cost": cost, "method": method, "x_km": x, "candidates": _strip(candidates)}


def _strip(candidates: Sequence[Json]) -> list[Json]:
    return [{k: v for k, v in c.items() if k != "x"} for c in candidates]


# -- stage 4: N vs N ------------------------------------------------------------------------


def nvn_stage(scenario: Scenario, params: PlannerParams, config: BenchConfig) -> list[Json]:
    """Each size twice: the joint search of the paper (one problem of D = N m at Table 2's
    budget) and the decomposed one (independent subproblems, budgets scaled to their dimension;
    ``planning/decompose.py``), side by side on the same layout and seeds."""
    rows = []
    for n in config.nvn_sizes:
        layout = tiled_layout(n, scenario)
        runs_by: dict[str, list[OwnRun]] = {}
        for planner in NVN_PLANNERS:
            chosen = replace(params, decompose=planner == "decomposed", decompose_min_uavs=1)
            seeds = config.nvn_seeds
            if planner == "joint" and n > config.nvn_joint_full_max:
                seeds = min(seeds, config.nvn_joint_large_seeds)
            progress(f"nvn {n}v{n} {planner}: {seeds} seeds")
            own_step(scenario, chosen, layout, "ifa", 10_000)  # warm-up
            runs = [own_step(scenario, chosen, layout, "ifa", s) for s in range(seeds)]
            runs_by[planner] = runs
            rows.append({
                "n_uavs": n,
                "planner": planner,
                "layout": layout.name,
                "area_half_width_km": layout.area_half_width_km,
                "density_vs_paper": round(layout.density_vs_paper, 3),
                "dimension": n * params.waypoints,
                "subproblems": len(runs[0].groups),
                "largest_subproblem_uavs": max(runs[0].groups, default=0),
                "timed": f"RhcPlanner(seed).step(snapshot), improved FA, {planner}, fresh planner",
                **time_stats([r.seconds for r in runs]),
                "cpu_median_ms": cpu_median_ms(runs),
                "evaluations": runs[0].evaluations,
                **cost_stats([r.cost for r in runs], [r.violation for r in runs], None),
            })  # fmt: skip
        every = [r for runs in runs_by.values() for r in runs]
        exists = feasibility(scenario, params, layout, every, config)
        for row in rows[-len(NVN_PLANNERS):]:
            row["feasible_plan_exists"] = exists
        joint, split = rows[-2]["median_ms"], rows[-1]["median_ms"]
        rows[-1]["speedup_vs_joint"] = round(joint / split, 2) if split else None
    return rows


def feasibility(
    scenario: Scenario,
    params: PlannerParams,
    layout: Layout,
    runs: Sequence[OwnRun],
    config: BenchConfig,
) -> Json:
    """Evidence that the layout admits a feasible plan: a feasible run, else a long search."""
    if any(r.violation == 0.0 for r in runs):
        return {"exists": True, "witness": "a benchmark run at the paper budget"}
    sub = pose(scenario, params, layout)
    settings = replace(
        settings_from(params, "ifa"),
        population=config.witness_population,
        iterations=config.witness_iterations,
    )
    r = FireflyOptimizer(settings).minimize(
        sub.objective, sub.dimension, sub.bound, np.random.default_rng(3000)
    )
    return {
        "exists": r.feasible or None,  # None: not shown either way
        "witness": f"ifa n={settings.population} it={settings.iterations}",
        "witness_cost": r.cost,
        "witness_violation": r.total_violation,
    }


# -- the whole benchmark --------------------------------------------------------------------


def machine_info() -> Json:
    import niapy
    import pymoo
    import scipy

    return {
        "cpu_count": os.cpu_count(),
        "affinity_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "niapy": niapy.__version__,
        "pymoo": pymoo.__version__,
        "load_average_1_5_15": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "thread_env": {k: os.environ.get(k) for k in THREAD_ENV},
    }


def run_benchmark(
    config: BenchConfig, scenario_path: str = DEFAULT_SCENARIO, mode: str = "custom"
) -> Json:
    """All four stages; returns the JSON document."""
    started = time.perf_counter()
    machine_at_start = machine_info()
    scenario = load_scenario(scenario_path)
    params = scenario.planner
    if config.params_override:
        params = replace(params, **config.params_override)
        scenario = replace(scenario, planner=params)
    sub = pose(scenario, params, paper_layout(scenario))

    progress(f"own FA / IFA: {config.seeds} seeds, n={params.population} it={params.iterations}")
    own = own_stage(scenario, params, sub, config.seeds)
    budget = int(own["ifa"]["minimize"]["evaluations"])
    progress("split of a cycle: evaluations alone, optimiser alone")
    split = split_stage(sub, params, own["ifa"]["minimize"]["median_ms"])
    peer_runs = peer_stage(sub, params, budget, config.peer_seeds, config.niapy_small_population)

    progress("best-known: long improved-FA and DE runs")
    candidates = best_known_stage(sub, params, config)
    extra = _all_runs(own, peer_runs)
    best = pick_best(candidates, extra)
    best_cost = best["cost"]

    own_out = {
        variant: {
            kind: {
                **{k: v for k, v in d.items() if k not in ("costs", "violations")},
                **cost_stats(d["costs"], d["violations"], best_cost),
            }
            for kind, d in runs.items()
        }
        for variant, runs in own.items()
    }
    own_median_s = own["ifa"]["minimize"]["median_ms"] / 1000.0
    peers_out = {name: summarise_peer(r, own_median_s, best_cost) for name, r in peer_runs.items()}

    nvn = nvn_stage(scenario, params, config)
    return {
        "meta": {
            "timestamp": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
            "mode": mode,
            "config": {k: v for k, v in vars(config).items() if k != "params_override"},
            "scenario": scenario_path,
            "machine": machine_at_start,
            "load_average_at_end": machine_info()["load_average_1_5_15"],
            "elapsed_s": round(time.perf_counter() - started, 2),
        },
        "problem": {
            "layout": sub.layout.name,
            "n_uavs": len(sub.layout.snapshot.own),
            "dimension": sub.dimension,
            "bound_km": sub.bound,
            "precision": params.precision,
            "population": params.population,
            "iterations": params.iterations,
            "evaluations_per_cycle": budget,
            "seeds": list(range(config.seeds)),
        },
        "own": own_out,
        "split": split,
        "peers": {
            "scalarisation": "f = cost if violation == 0 else 1e6 + violation (Deb-consistent)",
            "budget_evaluations": budget,
            "seeds": list(range(config.peer_seeds)),
            "own_reference": "ifa minimize median_ms",
            "runs": peers_out,
        },
        "best_known": best,
        "nvn": nvn,
    }


def _all_runs(
    own: dict[str, Json], peer_runs: dict[str, list[peers.PeerRun]]
) -> list[tuple[str, float, float]]:
    extra = []
    for variant, kinds in own.items():
        for kind, d in kinds.items():
            for seed, (c, v) in enumerate(zip(d["costs"], d["violations"], strict=True)):
                extra.append((f"own {variant} {kind} seed={seed}", float(c), float(v)))
    for name, runs in peer_runs.items():
        extra += [(f"{name} seed={s}", r.cost, r.violation) for s, r in enumerate(runs)]
    return extra


def _sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of sizes: {text!r}") from None
    if not sizes or any(n <= 0 or n % 4 for n in sizes):
        raise argparse.ArgumentTypeError("sizes must be positive multiples of 4")
    return sizes


def run_nvn_only(config: BenchConfig, scenario_path: str = DEFAULT_SCENARIO) -> Json:
    """Stage 4 alone: the scaling rows, joint and decomposed side by side."""
    started = time.perf_counter()
    machine_at_start = machine_info()
    scenario = load_scenario(scenario_path)
    rows = nvn_stage(scenario, scenario.planner, config)
    return {
        "meta": {
            "timestamp": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
            "mode": "nvn",
            "scenario": scenario_path,
            "machine": machine_at_start,
            "load_average_at_end": machine_info()["load_average_1_5_15"],
            "elapsed_s": round(time.perf_counter() - started, 2),
        },
        "nvn": rows,
    }


def main(argv: Sequence[str] | None = None) -> int:
    tune_for_planning()
    parser = argparse.ArgumentParser(prog="python -m bench.planner", description=DESCRIPTION)
    parser.add_argument("--quick", action="store_true", help="fewer seeds and shorter long runs")
    parser.add_argument("--json", type=Path, help="also write the JSON document here")
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO)
    parser.add_argument("--only-nvn", action="store_true",
                        help="the N v N scaling rows alone (joint and decomposed)")  # fmt: skip
    parser.add_argument("--sizes", type=_sizes, help="N v N sizes, e.g. 4,16,64 (multiples of 4)")
    parser.add_argument("--seeds", type=int, help="seeds per N v N row")
    args = parser.parse_args(argv)
    mode = "quick" if args.quick else "full"
    config = QUICK if args.quick else FULL
    if args.sizes:
        config = replace(config, nvn_sizes=args.sizes)
    if args.seeds:
        config = replace(config, nvn_seeds=args.seeds)
    if args.only_nvn:
        doc = run_nvn_only(config, args.scenario)
    else:
        doc = run_benchmark(config, args.scenario, mode)
    text = json.dumps(doc, indent=2)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    progress(f"done in {doc['meta']['elapsed_s']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
