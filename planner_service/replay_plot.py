"""``replay --plot``: per UAV, the replayed plan's largest waypoint distance from the mission
uploaded (dots) and from the logged plan (line), per cycle, against the tolerance."""

from __future__ import annotations

import math
from pathlib import Path

from planner_service.replay import ReplayResult

FLOOR_M = 1e-3
"""Zero (the same degE7 items) is drawn here on the log axis."""


def plot_replay(result: ReplayResult, path: Path) -> None:  # pragma: no cover - drawing
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    uavs = sorted({u.uav for c in result.cycles for u in c.uavs})
    for uid in uavs:
        t, plan, t_up, up = [], [], [], []
        for c in result.cycles:
            for u in c.uavs:
                if u.uav != uid:
                    continue
                if u.plan_m is not None:
                    t.append(c.t_s)
                    plan.append(_clip(u.plan_m))
                if u.upload_m is not None:
                    t_up.append(c.t_s)
                    up.append(_clip(u.upload_m))
        (line,) = ax.plot(t, plan, lw=1, label=f"{uid} plan")
        ax.plot(t_up, up, "o", ms=3, color=line.get_color(), label=f"{uid} upload")
    ax.axhline(result.tolerance_m, color="k", ls="--", lw=1, label="tolerance")
    if result.first_differing_cycle is not None:
        first = next(c for c in result.cycles if c.cycle == result.first_differing_cycle)
        ax.axvline(first.t_s, color="r", lw=1, label=f"first difference (cycle {first.cycle})")
    ax.set_yscale("log")
    ax.set_xlabel("cycle time t (s)")
    ax.set_ylabel("largest waypoint distance (m; 0 drawn at 1 mm)")
    verdict = "MATCH" if result.matched else "DIFFERENT"
    ax.set_title(f"replay of {Path(result.tlog).name}: {verdict}")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"plot written to {path}")


def _clip(value: float) -> float:
    """Missing points (inf) at the top, zero at the floor: a log axis draws neither."""
    return 1e6 if math.isinf(value) else max(value, FLOOR_M)
