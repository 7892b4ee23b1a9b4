"""The planner keeps freed heap pages between evaluations (planning/heap.py)."""

import subprocess
import sys
import textwrap

import pytest

from planner_service.planning.heap import retain_freed_memory

# A fresh interpreter: the setting is per process, and this test process has it already.
PROGRAM = textwrap.dedent(
    """
    import resource
    import numpy as np
    from bench.layouts import tiled_layout
    from planner_service.planning.firefly import FireflyOptimizer
    from planner_service.planning.rhc import RhcPlanner, build_problem, objective_for
    from planner_service.planning.rhc import settings_from
    from swarm_common.scenario import load_scenario

    sc = load_scenario("config/scenario-paper.yaml")
    layout = tiled_layout(16, sc)
    half = layout.area_half_width_km
    planner = RhcPlanner(sc.rules, sc.planner, sc.speed_mps, half, seed=0)
    planned = planner.planned_uavs(layout.snapshot)
    problem = build_problem(
        layout.snapshot, planned, sc.rules, sc.planner, sc.speed_mps / 1000, half
    )
    dim, objective = objective_for(problem)
    optimizer = FireflyOptimizer(settings_from(sc.planner))
    optimizer.minimize(objective, dim, 10.0, np.random.default_rng(0))  # warm up
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    optimizer.minimize(objective, dim, 10.0, np.random.default_rng(1))
    print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    """
)


@pytest.mark.skipif(not retain_freed_memory(), reason="needs glibc's mallopt")
def test_a_16v16_cycle_does_not_fault_its_temporaries_back_in():
    # With glibc's default thresholds one 16 v 16 cycle page-faults about 80,000 times (its
    # temporaries are handed back to the kernel after every evaluation); kept, about none.
    out = subprocess.run(
        [sys.executable, "-c", PROGRAM], capture_output=True, text=True, check=True, timeout=120
    )
    faults = int(out.stdout.strip())
    assert faults < 1000, f"{faults} page faults in one 16 v 16 planning cycle"
