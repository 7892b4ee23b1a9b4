"""bench.e2e times the daemon's own path (the planner's child process) and its peer, the same
planner in the bench's process, on the same snapshots. Structure and pairing only, never speed."""

from __future__ import annotations

import asyncio

from bench.e2e import measure


def test_e2e_plans_each_snapshot_in_the_child_and_offline_alike() -> None:
    out = asyncio.run(measure("px4", 3))
    assert out["iterations"] == 3
    # The offline planner, fed the same snapshots in the same order, planned what the child did:
    # so the ratios compare the same work.
    assert out["same_plans"] is True and out["planner_errors"] == []
    split = out["plan_split_ms"]
    assert set(split) == {"to_child", "child_step", "back", "snapshot_and_loop"}
    # The child's step is a part of the plan as the cycle waited for it.
    assert 0 < split["child_step"]["max"] <= out["plan_ms"]["max"]
    assert 0 < out["plan_ms"]["p50"] < out["e2e_ms"]["p50"]
    for key in ("plan", "child_step"):
        for stat in ("p50_ratio", "p95_ratio", "paired_median_ratio"):
            assert out["child_vs_offline"][f"{key}_{stat}"] > 0
    assert out["offline_warm_step_ms"]["p50"] > 0
