"""Receding horizon control (paper section 3): one cycle, snapshot -> one waypoint list per UAV.

At t_k every UAV still hunting gets a 2D-equal-step path from its position O(t_k) to its target's
position T(t_k), all optimised together (the swarm couples through eq. 6). The UAV flies the
first Δt of it; at t_k+1 the problem is posed again from the new positions.

Termination (DESIGN.md decision 9): a UAV is done when its target is within strike range or no
longer alive; the engagement ends when every UAV is done. A done UAV is planned toward a
holding point away from the live enemies (``holding.py``) under the same constraints as every
other path: flying straight on after its strike would take it out of the area, and flying home
would take it across enemies still fighting. Silent UAVs are not planned for, but planned UAVs
keep their separation from them (they fly straight on, as far as we know).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner_service.planning.cost import (
    Evaluation,
    FixedTrack,
    HorizonProblem,
    Limits,
    PlanBreakdown,
    breakdown,
    evaluate,
)
from planner_service.planning.equal_step import EqualStepFrame, FloatArray
from planner_service.planning.firefly import (
    FireflyOptimizer,
    FireflySettings,
    Objective,
    OptimResult,
)
from planner_service.planning.holding import holding_point
from planner_service.planning.intercept import aim_point
from planner_service.planning.snapshot import OwnState, Snapshot
from swarm_common.scenario import PlannerParams, Rules

FIXED_TRACK_KM = 20.0
"""How far ahead a done or silent UAV is assumed to fly straight on."""


@dataclass(frozen=True)
class UavPlan:
    id: str
    waypoints: tuple[tuple[float, float], ...]  # P_1..P_mv, T in km


@dataclass(frozen=True)
class CyclePlan:
    t_s: float
    plans: tuple[UavPlan, ...]
    result: OptimResult | None  # None when nothing was left to plan
    breakdown: PlanBreakdown | None

    @property
    def feasible(self) -> bool:
        return self.result is None or self.result.feasible


def is_done(uav: OwnState, snapshot: Snapshot, rules: Rules) -> bool:
    target = snapshot.enemy(uav.target)
    if uav.done or target is None or not target.alive:
        return True
    return math.hypot(target.x_km - uav.x_km, target.y_km - uav.y_km) <= rules.strike_range_km


def settings_from(params: PlannerParams, variant: str | None = None) -> FireflySettings:
    return FireflySettings(
        variant=variant or params.algorithm,
        population=params.population,
        iterations=params.iterations,
        gamma=params.gamma,
        beta0=params.beta0,
        alpha=params.alpha,
        alpha_damping=params.alpha_damping,
        subgroup_fraction=params.subgroup_fraction,
        d_near=params.d_near,
    )


def build_problem(
    snapshot: Snapshot,
    planned: list[OwnState],
    rules: Rules,
    params: PlannerParams,
    speed_kmps: float,
    area_half_width_km: float,
) -> HorizonProblem:
    """Pose the cycle's subproblem for the UAVs in ``planned``."""
    origin = np.array([[u.x_km, u.y_km] for u in planned])
    target = np.array(
        [aim_for(u, snapshot, rules, params, speed_kmps, area_half_width_km) for u in planned]
    )
    frame = EqualStepFrame.build(origin, target, params.waypoints, rules.min_segment_km)
    live = [e for e in snapshot.enemies if e.alive]
    threat_pos = np.array([[e.x_km, e.y_km] for e in live]).reshape(-1, 2)
    if params.threat_model == "constant_velocity":
        threat_vel = np.array([[e.vx_kmps, e.vy_kmps] for e in live]).reshape(-1, 2)
    else:
        threat_vel = np.zeros_like(threat_pos)
    mask = np.array([[e.id != u.target for e in live] for u in planned], dtype=bool)
    fixed = tuple(_fixed_track(u) for u in snapshot.own if u not in planned)
    return HorizonProblem(
        frame=frame,
        heading_rad=np.array([u.heading_rad for u in planned]),
        threat_pos=threat_pos,
        threat_vel=threat_vel,
        threat_radius_km=np.full(len(live), rules.threat_radius_km + params.threat_margin_km),
        threat_mask=mask.reshape(len(planned), len(live)),
        limits=Limits(
            max_yaw_rad=math.radians(rules.max_yaw_deg),
            min_segment_km=rules.min_segment_km,
            min_separation_km=rules.min_separation_km,
            area_half_width_km=area_half_width_km,
        ),
        speed_kmps=speed_kmps,
        weights=params.weights,
        separation=params.separation,
        lookahead_s=params.lookahead_s,
        threat_lookahead_s=params.threat_lookahead_s,
        constrain_initial_turn=params.constrain_initial_turn,
        offset_bound_km=params.offset_bound_km,
        fixed=fixed,
        precision=params.precision,
    )


def aim_for(
    uav: OwnState,
    snapshot: Snapshot,
    rules: Rules,
    params: PlannerParams,
    speed_kmps: float,
    area_half_width_km: float,
) -> tuple[float, float]:
    """The path's end point T for this UAV: its target now, or the intercept point."""
    if is_done(uav, snapshot, rules):
        return holding_point(
            (uav.x_km, uav.y_km),
            uav.heading_rad,
            snapshot.enemies,
            speed_kmps,
            params.holding_radius_km,
            area_half_width_km - params.holding_margin_km,
        )
    target = snapshot.enemy(uav.target)
    if target is None:
        raise ValueError(f"{uav.id}: target {uav.target!r} is not in the snapshot")
    if params.target_model == "current":
        return (target.x_km, target.y_km)
    return aim_point(
        (uav.x_km, uav.y_km),
        (target.x_km, target.y_km),
        (target.vx_kmps, target.vy_kmps),
        speed_kmps,
        rules.strike_range_km,
        area_half_width_km,
        params.max_lead_s,
        aim_half_width=area_half_width_km - params.aim_margin_km,
    )


def _fixed_track(u: OwnState) -> FixedTrack:
    """A UAV not planned this cycle: its predicted path when known, else straight on."""
    path = u.predicted_path
    if path is not None and len(path) >= 2:
        return FixedTrack(x=np.array([p[0] for p in path]), y=np.array([p[1] for p in path]))
    return _straight_track(u)


def _straight_track(u: OwnState) -> FixedTrack:
    c, s = math.cos(u.heading_rad), math.sin(u.heading_rad)
    return FixedTrack(
        x=np.array([u.x_km, u.x_km + FIXED_TRACK_KM * c]),
        y=np.array([u.y_km, u.y_km + FIXED_TRACK_KM * s]),
    )


def objective_for(problem: HorizonProblem) -> tuple[int, Objective]:
    """The problem as a function of flat positions (n, N*m), for the optimiser."""
    n_uavs, m = problem.frame.n_uavs, problem.frame.m

    def objective(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        ev: Evaluation = evaluate(problem, x.reshape(-1, n_uavs, m))
        return ev.cost, ev.violation

    return n_uavs * m, objective


class RhcPlanner:
    """Keeps what one cycle hands the next (the previous plans, for warm starts)."""

    def __init__(
        self,
        rules: Rules,
        params: PlannerParams,
        speed_mps: float,
        area_half_width_km: float,
        seed: int,
        variant: str | None = None,
    ) -> None:
        self.rules = rules
        self.params = params
        self.speed_kmps = speed_mps / 1000.0
        self.area_half_width_km = area_half_width_km
        self.optimizer = FireflyOptimizer(settings_from(params, variant))
        self.rng = np.random.default_rng(seed)
        self._previous: dict[str, FloatArray] = {}

    def planned_uavs(self, snapshot: Snapshot) -> list[OwnState]:
        return [u for u in snapshot.own if u.heard and self._needs_plan(u, snapshot)]

    def _needs_plan(self, uav: OwnState, snapshot: Snapshot) -> bool:
        return self.params.hold_when_done or not is_done(uav, snapshot, self.rules)

    def engagement_complete(self, snapshot: Snapshot) -> bool:
        return all(is_done(u, snapshot, self.rules) for u in snapshot.own)

    def step(self, snapshot: Snapshot) -> CyclePlan:
        planned = self.planned_uavs(snapshot)
        if not planned:
            return CyclePlan(snapshot.t_s, (), None, None)
        problem = build_problem(
            snapshot, planned, self.rules, self.params, self.speed_kmps, self.area_half_width_km
        )
        dim, objective = objective_for(problem)
        result = self.optimizer.minimize(
            objective,
            dim,
            problem.offset_bound_km,
            self.rng,
            initial=self._seeds(problem, planned),
        )
        offsets = result.x.reshape(problem.frame.n_uavs, problem.frame.m)
        points = problem.frame.decode(offsets)
        px, py = points[..., 0], points[..., 1]
        plans = []
        for v, uav in enumerate(planned):
            used = int(problem.frame.waypoints_used[v])
            keep = [*range(1, used + 1), px.shape[-1] - 1]
            waypoints = tuple((float(px[v, i]), float(py[v, i])) for i in keep)
            plans.append(UavPlan(uav.id, waypoints))
            self._previous[uav.id] = np.column_stack([px[v], py[v]])
        return CyclePlan(snapshot.t_s, tuple(plans), result, breakdown(problem, offsets))

    def _seeds(self, problem: HorizonProblem, planned: list[OwnState]) -> FloatArray | None:
        """Warm start (decision 11): last cycle's plans re-projected, and the straight paths."""
        if not self.params.warm_start:
            return None
        frame = problem.frame
        straight = np.zeros(frame.n_uavs * frame.m)
        if not all(u.id in self._previous for u in planned):
            return straight[None]
        previous = np.concatenate(
            [frame.project_path(v, self._previous[u.id]) for v, u in enumerate(planned)]
        )
        return np.stack([previous, straight])
