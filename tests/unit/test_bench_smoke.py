"""Smoke test of bench.planner: every stage runs on tiny budgets and yields finite JSON.

It checks structure and finiteness only, never speed or quality.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench import peers
from bench.layouts import paper_layout, tiled_layout
from bench.planner import BenchConfig, main, pick_best, pose, run_benchmark
from swarm_common.scenario import Scenario

# One worker runs the tiny benchmark that the tests here share.
pytestmark = pytest.mark.xdist_group("bench-smoke")

PAPER = Path(__file__).resolve().parents[2] / "config" / "scenario-paper.yaml"

TINY = BenchConfig(
    seeds=1,
    peer_seeds=1,
    niapy_small_population=4,
    best_population=10,
    best_iterations=3,
    best_seeds=1,
    best_de_population=10,
    best_de_generations=2,
    best_polish_evals=40,
    nvn_sizes=(4, 8),
    nvn_seeds=1,
    witness_population=10,
    witness_iterations=2,
    params_override={"population": 10, "iterations": 5},
)

# Fields that are legitimately null when a tiny run finds no feasible plan.
MAY_BE_NULL = {
    "median_cost_feasible",
    "best_cost_feasible",
    "gap_pct",
    "cost",
    "exists",
    "affinity_cpus",
    "load_average_1_5_15",
    "load_average_at_end",
    "x_km",
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
}


def numbers(node: Any, path: str = "") -> Iterator[tuple[str, Any]]:
    """Every leaf of a JSON tree with its path."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from numbers(v, f"{path}.{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from numbers(v, f"{path}[{i}]")
    else:
        yield path, node


@pytest.fixture(scope="module")
def doc() -> dict[str, Any]:
    return run_benchmark(TINY, str(PAPER), "tiny")


def test_structure(doc: dict[str, Any]) -> None:
    assert set(doc) == {"meta", "problem", "own", "split", "peers", "best_known", "nvn"}
    split = doc["split"]
    assert split["evaluate_population_us"] > 0 and split["evaluate_one_candidate_us"] > 0
    assert split["optimiser_alone_ms"] > 0 and split["evaluations_per_cycle_ms"] > 0
    assert doc["meta"]["machine"]["cpu_count"] >= 1
    assert doc["meta"]["machine"]["numpy"] == np.__version__
    budget = doc["problem"]["evaluations_per_cycle"]
    assert budget == 10 * (5 + 1)
    for variant in ("fa", "ifa"):
        for kind in ("step", "minimize"):
            run = doc["own"][variant][kind]
            assert {"median_ms", "p95_ms", "feasible_fraction", "median_cost"} <= set(run)
        assert doc["own"][variant]["minimize"]["evaluations"] == budget
        # The production step searches the paper's four UAVs apart at t = 0 (each its own
        # subproblem, 19.6 km and more from the others), within the same per-dimension budget.
        assert 0 < doc["own"][variant]["step"]["evaluations"] <= 4 * budget
    runs = doc["peers"]["runs"]
    assert set(runs) == {
        "niapy_fa_n10",
        "niapy_fa_n4",
        "scipy_de_scalar",
        "scipy_de_vectorized",
        "pymoo_pso",
    }
    for name, run in runs.items():
        assert run["evaluations"] == budget, name
        assert run["out_of_bounds_points"] == 0, name
        assert run["time_ratio_vs_own_ifa"] > 0, name
    assert doc["best_known"]["method"]
    assert [(r["n_uavs"], r["planner"]) for r in doc["nvn"]] == [
        (4, "joint"), (4, "decomposed"), (8, "joint"), (8, "decomposed")
    ]
    assert [r["subproblems"] for r in doc["nvn"][:2]] == [1, 4]


def test_numbers_finite(doc: dict[str, Any]) -> None:
    json.dumps(doc, allow_nan=False)  # raises on NaN / inf
    for path, value in numbers(doc):
        key = path.rsplit(".", 1)[-1]
        if value is None:
            assert key in MAY_BE_NULL, path
        elif isinstance(value, float):
            assert math.isfinite(value), path


def test_pick_best_takes_the_cheapest_feasible_plan_and_its_point() -> None:
    # The best-known is the minimum of a pool that holds every run, so "it bounds every run"
    # cannot fail; what can is picking it: infeasible plans never count, however cheap, and
    # the point reported is that of the run picked.
    candidates = [
        {"method": "long a", "cost": 5.0, "violation": 0.0, "x": [1.0]},
        {"method": "long b", "cost": 4.0, "violation": 0.0, "x": [2.0]},
        {"method": "long c", "cost": 1.0, "violation": 0.3, "x": [3.0]},
    ]
    best = pick_best(candidates, [("own seed=0", 4.5, 0.0), ("peer", 0.5, 2.0)])
    assert (best["cost"], best["method"], best["x_km"]) == (4.0, "long b", [2.0])
    from_run = pick_best(candidates, [("own seed=0", 3.0, 0.0)])
    assert (from_run["cost"], from_run["method"], from_run["x_km"]) == (3.0, "own seed=0", None)
    assert pick_best(candidates[2:], [])["cost"] is None


def test_best_known_point_reproduces_its_cost(doc: dict[str, Any], paper: Scenario) -> None:
    best = doc["best_known"]
    if best["x_km"] is None:  # the best came from a run that keeps no point
        return
    params = replace(paper.planner, **TINY.params_override)
    sub = pose(paper, params, paper_layout(paper))
    cost, violation = sub.objective(np.asarray(best["x_km"])[None])
    assert float(np.sum(violation)) == 0.0
    assert float(cost[0]) == pytest.approx(best["cost"], rel=1e-5)


def test_penalty_is_deb_consistent() -> None:
    f = peers.penalised(np.array([5.0, 3.0, 3.0]), np.array([0.0, 0.1, 0.2]))
    assert f[0] < f[1] < f[2]


def test_tiled_layout_is_one_to_one(paper: Scenario) -> None:
    layout = tiled_layout(16, paper)
    targets = [u.target for u in layout.snapshot.own]
    assert len(set(targets)) == 16
    assert {e.id for e in layout.snapshot.enemies} == set(targets)
    assert layout.area_half_width_km == 20.0
    coords = [max(abs(u.x_km), abs(u.y_km)) for u in layout.snapshot.own]
    assert max(coords) < layout.area_half_width_km


def test_cli_rejects_unknown_flag() -> None:
    with pytest.raises(SystemExit):
        main(["--no-such-flag"])


def test_ab_kernel_probe_times_the_cost_kernel_of_this_tree() -> None:
    """``bench.ab``'s ``kernel`` measurement runs in a subprocess of the measured tree and
    returns one positive median per seed (its figures are the ratios docs/performance.md
    quotes for kernel changes)."""
    from bench import ab

    values = ab._measure(ab.ROOT, "kernel", [1, 2])
    assert len(values) == 2 and all(0.0 < v < 1000.0 for v in values), values
