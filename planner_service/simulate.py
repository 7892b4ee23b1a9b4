"""Offline closed-loop engagement: the RHC planner against the sim's world model, no MAVLink.

Every Δt the planner sees one snapshot of the world (positions, headings and, for enemies,
velocities, as a perfect sensor would give them), plans, and each UAV's mission is replaced by
its new waypoints (the referee judges each as an accepted mission, eq. 1-2); the world then
flies Δt of simulated time in 0.1 s ticks while the referee judges every tick. The verdict
comes from the referee, never from the planner's belief.

What the planner believed is kept beside it: each cycle's plan margins and violations by tier,
the snapshot and warm start it planned from (so that ``recheck`` can pose the same cycle again
with more budget), and the tracking error, the flown positions against the plan in force at the
same instants. ``EngagementResult.summary`` says, for every threat or separation episode on the
flown tracks, whether the plan in force when it began already broke that constraint's tier.

Under ``assignment: auto`` each plan says whom each UAV hunts (``UavPlan.target``), and the
world's UAV takes it on (``OwnUav.hunt``), so that the referee credits the strike on the enemy it
hunts now. ``kills`` (``--kill SYSID:T``, ``sim/kill.py``) shoot UAVs down as the SITL does: from
then on the snapshot has it silent where it fell (``heard`` false), as a daemon would see it.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from itertools import pairwise

import numpy as np

from planner_service.planning.cost import PlanBreakdown
from planner_service.planning.equal_step import FloatArray
from planner_service.planning.problem import N_TIERS, TIER_SEPARATION, TIER_THREAT
from planner_service.planning.rhc import CyclePlan, RhcPlanner, UavPlan
from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot
from planner_service.silent_track import flown_on
from sim.kill import Kill, killed
from sim.referee import Referee, Verdict
from sim.world import TICK_S, World
from swarm_common.scenario import Scenario

log = logging.getLogger(__name__)

KNOWN_TIER = {"threat": TIER_THREAT, "separation": TIER_SEPARATION, "no_fly": TIER_THREAT}
"""The plan's constraint tier that a flown episode of each kind breaks."""


@dataclass(frozen=True)
class CycleRecord:
    t_s: float
    plan_ms: float
    cost: float | None
    violation: float | None  # all tiers summed
    planned: int
    breakdown: PlanBreakdown | None = None  # the chosen plan's terms and margins
    holding: tuple[str, ...] = ()  # UAVs held off a blocked approach this cycle
    assignment: tuple[tuple[str, str], ...] = ()  # auto: (UAV, enemy) hunted this cycle
    snapshot: Snapshot | None = None  # what it planned from (for ``recheck``)
    warm: dict[tuple[str, bool], FloatArray] | None = None  # the planner's warm start then
    held: tuple[str, ...] = ()  # with the snapshot: the UAVs the cycle before held off

    @property
    def tiers(self) -> tuple[float, ...]:
        return (0.0,) * N_TIERS if self.breakdown is None else self.breakdown.tiers


@dataclass
class TrackingError:
    """Flown positions against where the plan in force put each UAV at the same instant."""

    modelled_m: list[float] = field(default_factory=list)  # the flown-path model (arc, tangent)
    polyline_m: list[float] = field(default_factory=list)  # the bare polyline O, P_1 .. T

    def add(self, plan: UavPlan, origin: tuple[float, float], elapsed_s: float,
            at: tuple[float, float]) -> None:  # fmt: skip
        if plan.flight is None:
            return
        x, y = plan.flight.position_at(elapsed_s)
        self.modelled_m.append(1000.0 * math.hypot(at[0] - x, at[1] - y))
        px, py = _along(origin, plan.waypoints, plan.flight.speed_kmps * elapsed_s)
        self.polyline_m.append(1000.0 * math.hypot(at[0] - px, at[1] - py))

    def summary(self) -> dict[str, dict[str, float]]:
        return {"tracking_error_m": _percentiles(self.modelled_m),
                "tracking_error_polyline_m": _percentiles(self.polyline_m)}  # fmt: skip


def _percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {"p50": 0.0, "p99": 0.0, "max": 0.0}
    a = np.asarray(values)
    return {
        "p50": round(float(np.percentile(a, 50)), 1),
        "p99": round(float(np.percentile(a, 99)), 1),
        "max": round(float(a.max()), 1),
    }


def _along(
    origin: tuple[float, float], waypoints: tuple[tuple[float, float], ...], distance: float
) -> tuple[float, float]:
    """The point ``distance`` along the polyline origin, waypoints..., held at its end."""
    points = [origin, *waypoints]
    for (x0, y0), (x1, y1) in pairwise(points):
        leg = math.hypot(x1 - x0, y1 - y0)
        if distance <= leg and leg > 0.0:
            f = distance / leg
            return x0 + f * (x1 - x0), y0 + f * (y1 - y0)
        distance -= leg
    return points[-1]


@dataclass
class EngagementResult:
    verdict: Verdict
    cycles: list[CycleRecord]
    tracks: dict[str, list[tuple[float, float, float]]]  # id -> (t, x_km, y_km)
    plans: list[CyclePlan] = field(default_factory=list)  # kept only when asked for
    tracking: TrackingError = field(default_factory=TrackingError)

    def plan_time_ms(self) -> dict[str, float]:
        times = np.array([c.plan_ms for c in self.cycles if c.planned])
        if times.size == 0:
            return {"median": 0.0, "p95": 0.0, "max": 0.0}
        return {
            "median": float(np.median(times)),
            "p95": float(np.percentile(times, 95)),
            "max": float(np.max(times)),
        }

    def cycle_at(self, t: float) -> CycleRecord | None:
        """The cycle whose plan was in force at time t."""
        before = [c for c in self.cycles if c.t_s <= t + 1e-9]
        return before[-1] if before else None

    def episodes(self) -> list[dict[str, object]]:
        """The referee's episodes; threat and separation ones say whether the planner knew:
        the plan in force when it began broke that tier (or a more severe one)."""
        out = []
        for e in self.verdict.episodes:
            rec: dict[str, object] = {
                "kind": e.kind, "ids": list(e.ids), "t_start": e.t_start, "t_end": e.t_end,
                "worst": round(e.worst, 4),
            }  # fmt: skip
            tier = KNOWN_TIER.get(e.kind)
            cycle = self.cycle_at(e.t_start)
            if tier is not None and cycle is not None:
                rec["cycle_t_s"] = cycle.t_s
                rec["planner_knew"] = any(x > 0.0 for x in cycle.tiers[: tier + 1])
                worst = None if cycle.breakdown is None else cycle.breakdown.worst
                rec["plan_worst"] = None if worst is None else [worst[0], round(worst[1], 4)]
            out.append(rec)
        return out

    def struck_by(self) -> dict[str, str]:
        """Enemy -> the UAV that struck it (the referee's strike events)."""
        return dict(self.verdict.struck_by)

    def summary(self) -> dict[str, object]:
        v = self.verdict
        return {
            "outcome": v.outcome,
            "engagement_time_s": v.engagement_time_s,
            "strike_time_s": v.strike_time_s,
            "violations": v.violations,
            "lost": v.lost,
            "killed": v.killed,
            "struck_by": self.struck_by(),
            "min_threat_distance_km": round(v.min_threat_distance_km, 4),
            "min_separation_km": round(v.min_separation_km, 4),
            "max_turn_deg": round(v.max_turn_deg, 3),
            "cycles": len(self.cycles),
            "infeasible_cycles": sum(1 for c in self.cycles if c.violation),
            "holding_cycles": sum(1 for c in self.cycles if c.holding),
            "plans_judged": v.plans_judged,
            "plan_time_ms": {k: round(x, 2) for k, x in self.plan_time_ms().items()},
            **self.tracking.summary(),
            **self._zones(),
            "episodes": self.episodes(),
        }

    def _zones(self) -> dict[str, object]:
        """With no-fly zones: the flown tracks' least clearance from each (negative: in it)."""
        zones = self.verdict.zone_clearance_km
        if not zones:
            return {}
        return {"min_zone_km": round(min(zones.values()), 4),
                "zone_clearance_km": {k: round(x, 4) for k, x in zones.items()}}  # fmt: skip


def snapshot_of(world: World) -> Snapshot:
    """What a perfect sensor would report now: the planner's view of the world."""
    no_fly = world.scenario.no_fly
    airspaces = (no_fly,) if no_fly else ()  # every UAV is held to the scenario's zones
    own = tuple(
        OwnState(u.id, u.x_km, u.y_km, u.heading_rad, u.target, done=u.done, heard=u.alive,
                 airspaces=airspaces)
        for u in world.own
    )
    enemies = tuple(
        EnemyState(e.id, e.x_km, e.y_km, e.vx_kmps, e.vy_kmps, alive=e.alive) for e in world.enemies
    )
    return Snapshot(world.t, own, enemies)


def silent_flown_on(snapshot: Snapshot, world: World, silent_since: dict[str, float]) -> Snapshot:
    """The daemon's view of a UAV shot down: silent, not gone. As ``Service._with_predictions``
    does, it is flown on from where it was last heard along the mission it held
    (``silent_track.flown_on``), so the others keep clear of where it would be, not of a track
    frozen where it fell and pointing the same way cycle after cycle."""
    if not silent_since:
        return snapshot
    world_uav = {a.id: a for a in world.own}
    own = []
    for u in snapshot.own:
        since = silent_since.get(u.id)
        if u.heard or since is None:
            own.append(u)
            continue
        w = world_uav[u.id]
        own.append(flown_on(u, (w.x_km, w.y_km), world.t - since, w.speed_kmps, w.mission,
                            w.current))  # fmt: skip
    return replace(snapshot, own=tuple(own))


def run_engagement(
    scenario: Scenario,
    *,
    algorithm: str | None = None,
    seed: int = 1,
    dt_s: float | None = None,
    keep_plans: bool = False,
    keep_snapshots: bool = False,
    on_cycle: Callable[[CycleRecord, int, int], None] | None = None,
    kills: Sequence[Kill] = (),
) -> EngagementResult:
    """Fly one engagement to its end (success, lost or timeout) and return the verdict.

    ``on_cycle(record, strikes_done, uavs)`` is called after every planning cycle;
    ``keep_snapshots`` keeps what each cycle planned from, for ``recheck``; ``kills`` shoot
    UAVs down (by sysid) at their times.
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
        turn_rate_dps=scenario.turn_rate_dps,
        pins={o.id: o.target for o in scenario.own},
    )
    sysid_of = {o.id: o.sysid for o in scenario.own}
    tracking = TrackingError()
    in_force: dict[str, tuple[UavPlan, tuple[float, float], float]] = {}
    ticks_per_cycle = max(1, round(params.dt_s / TICK_S))
    cycles: list[CycleRecord] = []
    plans: list[CyclePlan] = []
    tracks: dict[str, list[tuple[float, float, float]]] = {a.id: [] for a in world.aircraft}
    _record(world, tracks)
    silent_since: dict[str, float] = {}
    while not referee.ended:
        snapshot = silent_flown_on(snapshot_of(world), world, silent_since)
        warm = dict(planner.warm_start) if keep_snapshots else None
        held = tuple(sorted(planner.held)) if keep_snapshots else ()
        started = time.perf_counter()
        plan = planner.step(snapshot)
        plan_ms = (time.perf_counter() - started) * 1000.0
        for uav_plan in plan.plans:
            uav = next(u for u in world.own if u.id == uav_plan.id)
            uav.hunt(uav_plan.target)
            uav.set_mission(list(uav_plan.waypoints))
            referee.judge_mission(uav.id, list(uav_plan.waypoints))
            in_force[uav.id] = (uav_plan, (uav.x_km, uav.y_km), world.t)
        record = CycleRecord(
            t_s=round(world.t, 3),
            assignment=() if plan.assignment is None else plan.assignment.targets,
            plan_ms=plan_ms,
            cost=plan.result.cost if plan.result else None,
            violation=plan.result.total_violation if plan.result else None,
            planned=len(plan.plans),
            breakdown=plan.breakdown,
            holding=tuple(p.id for p in plan.plans if p.holding),
            snapshot=snapshot if keep_snapshots else None,
            warm=warm,
            held=held,
        )
        if plan.result is not None and not plan.result.feasible:
            _warn_infeasible(record)
        cycles.append(record)
        if keep_plans:
            plans.append(plan)
        if on_cycle is not None:
            on_cycle(record, _strikes(world), _strikes_owed(world))
        for _ in range(ticks_per_cycle):
            world.step(TICK_S)
            for uav in world.own:
                if uav.alive and killed(kills, sysid_of[uav.id], world.t):
                    referee.kill(uav.id)
                    silent_since[uav.id] = world.t
            referee.judge()
            _record(world, tracks)
            for uav in world.own:
                if uav.id in in_force and uav.alive and not uav.done:
                    p, origin, since = in_force[uav.id]
                    tracking.add(p, origin, world.t - since, (uav.x_km, uav.y_km))
            if referee.ended:
                break
    return EngagementResult(referee.verdict(), cycles, tracks, plans, tracking)


def _strikes(world: World) -> int:
    """Strikes done so far: enemies struck (under fixed, as many as UAVs done)."""
    return sum(not e.alive for e in world.enemies)


def _strikes_owed(world: World) -> int:
    """Strikes the engagement needs: every enemy under auto, one per UAV under fixed."""
    auto = world.scenario.planner.assignment == "auto"
    return len(world.enemies) if auto else len(world.own)


def _warn_infeasible(record: CycleRecord) -> None:
    b = record.breakdown
    worst = None if b is None else b.worst
    if worst is not None:
        log.warning(
            "t=%.1f s: no feasible plan found: %s violated by %.3f (tiers %s)",
            record.t_s, worst[0], worst[1], ", ".join(f"{x:.3f}" for x in record.tiers),
        )  # fmt: skip


def recheck(
    scenario: Scenario, record: CycleRecord, factor: int = 10, seed: int = 1
) -> PlanBreakdown | None:
    """The same cycle posed again with ``factor`` times the optimiser's budget (iterations),
    from the same snapshot, warm start and holding: does a feasible plan exist that the planner
    missed? Needs a record kept with ``keep_snapshots``."""
    if record.snapshot is None:
        raise ValueError("recheck needs the cycle's snapshot: run with keep_snapshots=True")
    params = replace(scenario.planner, iterations=scenario.planner.iterations * factor)
    planner = RhcPlanner(
        scenario.rules, params, scenario.speed_mps, scenario.area_half_width_km, seed=seed,
        turn_rate_dps=scenario.turn_rate_dps,
    )  # fmt: skip
    planner.warm_start.update(record.warm or {})
    planner.held = frozenset(record.held)
    return planner.step(record.snapshot).breakdown


def _record(world: World, tracks: dict[str, list[tuple[float, float, float]]]) -> None:
    for a in world.aircraft:
        tracks[a.id].append((round(world.t, 3), a.x_km, a.y_km))
