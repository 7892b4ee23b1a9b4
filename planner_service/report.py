"""Human-readable summaries and plots of engagements and convergence runs."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner_service.convergence import ConvergenceRun
    from planner_service.simulate import EngagementResult
    from swarm_common.scenario import Scenario


class PlotUnavailable(RuntimeError):
    pass


def require_matplotlib() -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise PlotUnavailable(
            "plotting needs matplotlib: pip install 'swarm-planner[plot]'"
        ) from exc


def engagement_text(s: dict[str, Any]) -> str:
    strikes = ", ".join(
        f"{uav} {'-' if t is None else f'{t:.1f} s'}" for uav, t in s["strike_time_s"].items()
    )
    v = s["violations"]
    pt = s["plan_time_ms"]
    lines = [
        f"outcome            {s['outcome']}"
        + (f" (lost: {', '.join(s['lost'])})" if s["lost"] else ""),
        f"engagement time    {s['engagement_time_s']:.1f} s",
        f"strikes            {strikes}",
        *(
            ["struck by          " + ", ".join(f"{e} by {u}" for e, u in s["struck_by"].items())]
            if s.get("struck_by")
            else []
        ),
        *([f"shot down (kill)   {', '.join(s['killed'])}"] if s.get("killed") else []),
        "violations         "
        + ", ".join(f"{k} {v.get(k, 0)}" for k in KINDS if k in v or _held(k, s)),
        f"min threat dist    {s['min_threat_distance_km']:.3f} km",
        *([f"zone clearance     {_zones(s['zone_clearance_km'])}"]
          if s.get("zone_clearance_km") else []),
        f"min separation     {s['min_separation_km']:.3f} km",
        f"max turn / S_min   {s['max_turn_deg']:.2f} deg",
        f"cycles             {s['cycles']}",
        f"plan time          median {pt['median']:.1f} ms, p95 {pt['p95']:.1f} ms, "
        f"max {pt['max']:.1f} ms",
    ]
    if "faults" in s:  # the daemon demo: what the link did to it
        f = s["faults"]
        lines.append(
            f"faults             loss {f['loss']:g}, delay {f['delay_ms']:g} ms, jitter "
            f"{f['jitter_ms']:g} ms, dup {f['dup']:g}"
            + (f", dropouts {', '.join(f['dropouts'])}" if f["dropouts"] else "")
            + (f", kills {', '.join(f['kills'])}" if f.get("kills") else "")
        )
        lines.append(
            f"uploads            accepted {s['uploads_accepted_total']}, timeouts "
            f"{s['upload_timeouts']} (retried next cycle), superseded {s['upload_superseded']}, "
            f"retries {s['upload_retries_total']}, no-mission re-uploads {s['no_mission_reported']}"
        )
    return "\n".join(lines)


KINDS = ("threat", "separation", "yaw", "boundary", "no_fly")  # no_fly: only with zones


def _held(kind: str, s: dict[str, Any]) -> bool:
    """no_fly is shown wherever a zone was judged: a fence loaded mid-run and never entered
    leaves the referee's (and the judge's) count out, but not its clearance."""
    return kind == "no_fly" and bool(s.get("zone_clearance_km"))


def _zones(clearance: dict[str, float]) -> str:
    return ", ".join(f"{z} {d:.3f} km" for z, d in clearance.items())


def _num(x: Any) -> str:
    return "-" if x is None else f"{x:.4f}"


def convergence_text(data: dict[str, dict[str, Any]]) -> str:
    header = ("algo", "seeds", "feasible", "median final", "min", "max", "evals", "1st feasible")
    rows = [header]
    for algo, s in data.items():
        first = s["first_feasible_iteration_median"]
        rows.append(
            (
                algo,
                str(s["seeds"]),
                f"{s['feasible_fraction']:.2f}",
                _num(s["final_cost_median"]),
                _num(s["final_cost_min"]),
                _num(s["final_cost_max"]),
                str(s["evaluations"]),
                "-" if first is None else f"{first:g}",
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows)


def plot_engagement(
    scenario: Scenario, result: EngagementResult, path: Path
) -> None:  # pragma: no cover - drawing
    """The engagement as the paper's Figures 5-6: tracks, threat circles, strikes, in 4 panels."""
    require_matplotlib()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    end = result.verdict.engagement_time_s
    moments = [end * f for f in (0.0, 1 / 3, 2 / 3, 1.0)]
    fig, axes = plt.subplots(2, 2, figsize=(11, 11))
    half = scenario.area_half_width_km
    own_ids = {o.id for o in scenario.own}
    colours = plt.get_cmap("tab10")
    for ax, t in zip(axes.ravel(), moments, strict=True):
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_aspect("equal")
        ax.set_title(f"t = {t:.1f} s")
        ax.grid(alpha=0.3)
        for i, (aid, track) in enumerate(result.tracks.items()):
            pts = [(x, y) for (tt, x, y) in track if tt <= t + 1e-9]
            if not pts:
                continue
            xs, ys = zip(*pts, strict=True)
            own = aid in own_ids
            ax.plot(xs, ys, "-" if own else "--", color=colours(i % 10), lw=1.5 if own else 1.0)
            ax.plot(xs[-1], ys[-1], "^" if own else "s", color=colours(i % 10), ms=7)
            ax.annotate(
                aid, (xs[-1], ys[-1]), fontsize=7, xytext=(3, 3), textcoords="offset points"
            )
            if not own and _alive_at(result, aid, t):
                ax.add_patch(
                    plt.Circle(
                        (xs[-1], ys[-1]),
                        scenario.rules.threat_radius_km,
                        fill=False,
                        color=colours(i % 10),
                        alpha=0.5,
                    )
                )
        plan = _plan_at(result, t)
        if plan is not None:
            for up in plan.plans:
                xs, ys = zip(*up.waypoints, strict=True)
                start = result.tracks[up.id]
                x0, y0 = next(
                    ((x, y) for (tt, x, y) in start if tt >= plan.t_s - 1e-9), start[-1][1:]
                )
                ax.plot([x0, *xs], [y0, *ys], ":", color="k", lw=0.8)
        for uav, ts in result.verdict.strike_time_s.items():
            if ts is not None and ts <= t + 1e-9:
                x, y = _position_at(result.tracks[uav], ts)
                ax.plot(x, y, "*", color="red", ms=14)
    fig.suptitle(
        f"{scenario.name}: {result.verdict.outcome} at {end:.1f} s "
        f"(dotted: plan in force; circles: threat radius {scenario.rules.threat_radius_km:g} km)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _alive_at(result: EngagementResult, enemy_id: str, t: float) -> bool:
    for uav, ts in result.verdict.strike_time_s.items():
        del uav
        if ts is not None and ts <= t and _struck(result, enemy_id, ts):
            return False
    return True


def _struck(result: EngagementResult, enemy_id: str, ts: float) -> bool:
    track = result.tracks[enemy_id]
    later = [p for p in track if p[0] > ts + 0.15]
    return bool(later) and all(math.isclose(p[1], later[0][1]) for p in later)


def _plan_at(result: EngagementResult, t: float) -> Any:
    best = None
    for plan in result.plans:
        if plan.t_s <= t + 1e-9:
            best = plan
    return best


def _position_at(track: list[tuple[float, float, float]], t: float) -> tuple[float, float]:
    for tt, x, y in track:
        if tt >= t - 1e-9:
            return x, y
    return track[-1][1], track[-1][2]


def plot_convergence(runs: dict[str, ConvergenceRun], path: Path) -> None:  # pragma: no cover
    """Figure 7: best-so-far violation (top) and cost of the feasible runs (bottom) per
    iteration, median and 10-90 % band over the seeds."""
    require_matplotlib()
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 8), sharex=True)
    for algo, run in runs.items():
        viol = np.array([r.history_violation for r in run.results])
        costs = run.costs
        it = np.arange(costs.shape[1])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            top.plot(it, np.median(viol, axis=0), label=f"{algo.upper()}")
            top.fill_between(
                it, np.percentile(viol, 10, axis=0), np.percentile(viol, 90, axis=0), alpha=0.2
            )
            med = np.nanmedian(costs, axis=0)
            lo, hi = np.nanpercentile(costs, 10, axis=0), np.nanpercentile(costs, 90, axis=0)
        feasible = np.isfinite(costs).mean(axis=0)
        shown = feasible >= 0.5  # a median of feasible runs only where most are feasible
        bottom.plot(it[shown], med[shown], label=f"{algo.upper()} ({len(run.results)} seeds)")
        bottom.fill_between(it[shown], lo[shown], hi[shown], alpha=0.2)
    top.set_ylabel("best-so-far total violation")
    top.set_yscale("symlog", linthresh=1e-3)
    top.set_ylim(bottom=0.0)
    top.set_title("t = 0 subproblem: FA vs improved FA")
    top.legend()
    bottom.set_xlabel("iteration")
    bottom.set_ylabel("best cost F (eq. 9), where >= 50 % of runs are feasible")
    bottom.legend()
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
