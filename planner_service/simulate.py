"""Offline closed-loop engagement: the RHC planner against the sim's world model, no MAVLink.

Every Δt the planner sees one snapshot of the world (positions, headings and, for enemies,
velocities, as a perfect sensor would give them), plans, and each UAV's mission is replaced by
its new waypoints; the world then flies Δt of simulated time in 0.1 s ticks while the referee
judges every tick. The verdict comes from the referee, never from the planner's belief.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from planner_service.planning.cost import PlanBreakdown
from planner_service.planning.rhc import CyclePlan, RhcPlanner
from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot
from sim.referee import Referee, Verdict
from sim.world import TICK_S, World
from swarm_common.scenario import Scenario


@dataclass(frozen=True)
class CycleRecord:
    t_s: float
    plan_ms: float
    cost: float | None
    violation: float | None
    planned: int
    breakdown: PlanBreakdown | None = None  # the chosen plan's terms and margins


@dataclass
class EngagementResult:
    verdict: Verdict
    cycles: list[CycleRecord]
    tracks: dict[str, list[tuple[float, float, float]]]  # id -> (t, x_km, y_km)
    plans: list[CyclePlan] = field(default_factory=list)  # kept only when asked for

    def plan_time_ms(self) -> dict[str, float]:
        times = np.array([c.plan_ms for c in self.cycles if c.planned])
        if times.size == 0:
            return {"median": 0.0, "p95": 0.0, "max": 0.0}
        return {
            "median": float(np.median(times)),
            "p95": float(np.percentile(times, 95)),
            "max": float(np.max(times)),
        }

    def summary(self) -> dict[str, object]:
        v = self.verdict
        return {
            "outcome": v.outcome,
            "engagement_time_s": v.engagement_time_s,
            "strike_time_s": v.strike_time_s,
            "violations": v.violations,
            "lost": v.lost,
            "min_threat_distance_km": round(v.min_threat_distance_km, 4),
            "min_separation_km": round(v.min_separation_km, 4),
            "max_turn_deg": round(v.max_turn_deg, 3),
            "cycles": len(self.cycles),
            "plan_time_ms": {k: round(x, 2) for k, x in self.plan_time_ms().items()},
        }


def snapshot_of(world: World) -> Snapshot:
    """What a perfect sensor would report now: the planner's view of the world."""
    own = tuple(
        OwnState(u.id, u.x_km, u.y_km, u.heading_rad, u.target, done=u.done) for u in world.own
    )
    enemies = tuple(
        EnemyState(e.id, e.x_km, e.y_km, e.vx_kmps, e.vy_kmps, alive=e.alive) for e in world.enemies
    )
    return Snapshot(world.t, own, enemies)


def run_engagement(
    scenario: Scenario,
    *,
    algorithm: str | None = None,
    seed: int = 1,
    dt_s: float | None = None,
    keep_plans: bool = False,
    on_cycle: Callable[[CycleRecord, int, int], None] | None = None,
) -> EngagementResult:
    """Fly one engagement to its end (success, lost or timeout) and return the verdict.

    ``on_cycle(record, strikes_done, uavs)`` is called after every planning cycle.
    """
    params = scenario.planner
    if dt_s is not None:
        params = replace(params, dt_s=dt_s)
    world = World(scenario, seed)
    referee = Referee(world)
    planner = RhcPlanner(
        scenario.rules,
        params,
        scenario.speed_mps,
        scenario.area_half_width_km,
        seed=seed,
        variant=algorithm,
    )
    ticks_per_cycle = max(1, round(params.dt_s / TICK_S))
    cycles: list[CycleRecord] = []
    plans: list[CyclePlan] = []
    tracks: dict[str, list[tuple[float, float, float]]] = {a.id: [] for a in world.aircraft}
    _record(world, tracks)
    while not referee.ended:
        started = time.perf_counter()
        plan = planner.step(snapshot_of(world))
        plan_ms = (time.perf_counter() - started) * 1000.0
        for uav_plan in plan.plans:
            uav = next(u for u in world.own if u.id == uav_plan.id)
            uav.set_mission(list(uav_plan.waypoints))
        record = CycleRecord(
            t_s=round(world.t, 3),
            plan_ms=plan_ms,
            cost=plan.result.cost if plan.result else None,
            violation=plan.result.violation if plan.result else None,
            planned=len(plan.plans),
            breakdown=plan.breakdown,
        )
        cycles.append(record)
        if keep_plans:
            plans.append(plan)
        if on_cycle is not None:
            on_cycle(record, sum(u.done for u in world.own), len(world.own))
        for _ in range(ticks_per_cycle):
            world.step(TICK_S)
            referee.judge()
            _record(world, tracks)
            if referee.ended:
                break
    return EngagementResult(referee.verdict(), cycles, tracks, plans)


def _record(world: World, tracks: dict[str, list[tuple[float, float, float]]]) -> None:
    for a in world.aircraft:
        tracks[a.id].append((round(world.t, 3), a.x_km, a.y_km))
