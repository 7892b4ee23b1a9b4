"""Receding horizon control (paper section 3): one cycle, snapshot -> one waypoint list per UAV.

At t_k every UAV still hunting gets a 2D-equal-step path from its position O(t_k) to its target's
position T(t_k). The swarm couples through eq. 6 and 13 only, between UAVs that can meet within
the look-ahead: each group of such UAVs is optimised together, the groups apart and side by side
(``decompose``), which for the joint problem is exact. The UAV flies the first Δt of its path; at
t_k+1 the problem is posed again from the new positions. The searches may share a deadline
(``SearchClock``): the cycle is then anytime, the best plans found by it are taken.

Termination (DESIGN.md decision 9): a UAV is done when its target is within strike range or no
longer alive; the engagement ends when every UAV is done. A done UAV is planned toward a
holding point away from the live enemies (``holding.py``) under the same constraints as every
other path: flying straight on after its strike would take it out of the area, and flying home
would take it across enemies still fighting. Silent UAVs are not planned for, but planned UAVs
keep their separation from them (they fly straight on, as far as we know).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from planner_service.planning.assignment import Assigner, Assignment
from planner_service.planning.cost import (
    PlanBreakdown,
    breakdown,
    evaluate,
    evaluate_groups,
    model_of,
)
from planner_service.planning.decompose import (
    combined_result,
    group_settings,
    interaction_groups,
    subproblem,
)
from planner_service.planning.equal_step import EqualStepFrame, FloatArray
from planner_service.planning.firefly import (
    FireflyOptimizer,
    FireflySettings,
    Objective,
    OptimResult,
)
from planner_service.planning.flight import U_USED, FlownPath, flown_paths
from planner_service.planning.holding import EscapeCheck, holding_point
from planner_service.planning.intercept import aim_point
from planner_service.planning.problem import (
    TIER_CRITICAL,
    TIER_ESCAPE,
    TIER_SEPARATION,
    TIER_THREAT,
    Discs,
    FixedTrack,
    HorizonProblem,
    Limits,
)
from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot
from swarm_common.scenario import PlannerParams, Rules, default_turn_rate_dps
from swarm_common.zones import Airspace, push_out

FIXED_TRACK_KM = 20.0
"""How far ahead an aircraft we do not plan for is assumed to fly straight on."""
POLISH_POPULATION = 30
POLISH_ITERATIONS = 20
"""Budget of each UAV's search when the swarm's plan is infeasible (``RhcPlanner._polish``)."""


@dataclass(frozen=True)
class UavPlan:
    id: str
    waypoints: tuple[tuple[float, float], ...]  # P_1..P_mv, T in km
    flight: FlownPath | None = None  # how the vehicle is modelled to fly it
    holding: bool = False  # held off its target this cycle (its approach is blocked)
    target: str = ""  # the enemy it hunts (under auto: as assigned this cycle)


@dataclass(frozen=True)
class CyclePlan:
    t_s: float
    plans: tuple[UavPlan, ...]
    result: OptimResult | None  # None when nothing was left to plan
    breakdown: PlanBreakdown | None
    assignment: Assignment | None = None  # under auto: who hunts whom this cycle, and why
    groups: tuple[int, ...] = ()  # UAVs in each independent subproblem (``decompose``)
    searches: tuple[int, ...] = ()  # iterations each search ran, in order (``SearchClock``)
    # The deadline stopped a search of this cycle (any: one not taken moved the random stream
    # too) before its budget: the best plans found by then.
    cut_short: bool = False

    @property
    def feasible(self) -> bool:
        return self.result is None or self.result.feasible



@dataclass
class SearchClock:
    """The searches of one cycle: the deadline they share (``time.monotonic``; None: none) and
    how many iterations each ran, in order. ``caps``: those counts from a cut-short cycle, so
    that running each search to its count reproduces it (replay)."""

    deadline: float | None = None
    caps: tuple[int, ...] | None = None
    ran: list[int] = field(default_factory=list)
    cut: bool = False  # a search stopped before its budget

    def record(self, result: OptimResult) -> None:
        self.ran.append(result.iterations)
        self.cut = self.cut or result.cut_short

    def share(self, weights: Sequence[int]) -> float | None:
        """The next search's deadline: the time left, shared in proportion to the budgets of
        the searches still to run (``weights``, the next one's first)."""
        if self.deadline is None:
            return None
        now = time.monotonic()
        return now + max(0.0, self.deadline - now) * weights[0] / sum(weights)

    def cap(self) -> int | None:
        """The iterations the next search may run (None: its budget)."""
        if self.caps is None or len(self.ran) >= len(self.caps):
            return None
        return self.caps[len(self.ran)]


def is_done(uav: OwnState, snapshot: Snapshot, rules: Rules) -> bool:
    """Its strike is done: known done, its target struck, or its target within strike range on
    fresh tracks of both (a track flown on without reports, ours or theirs, is no evidence of
    anything)."""
    target = snapshot.enemy(uav.target)
    if uav.done or (target is not None and not target.alive):
        return True
    if target is None or not target.fresh or not uav.heard or not uav.fresh:
        return False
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


def turn_radius_km(speed_kmps: float, turn_rate_dps: float) -> float:
    return speed_kmps / math.radians(turn_rate_dps)


def escape_time_s(params: PlannerParams, turn_rate_dps: float) -> float:
    """``planner.escape_s``, or by default the time to turn half a circle: a UAV pointed at an
    enemy that turns toward it can be flying away from it by then (terms.escape_term)."""
    return params.escape_s if params.escape_s is not None else 180.0 / turn_rate_dps


def pair_after_strike_s(params: PlannerParams, turn_rate_dps: float) -> float:
    """How long after its strike a UAV's separation from the others is still judged on its
    plan: it flies on for a cycle before the next plan, which holds it with the others in view,
    and that plan's quarter turn takes it off the approach it may share with them."""
    return params.dt_s + 90.0 / turn_rate_dps


def build_problem(
    snapshot: Snapshot,
    planned: list[OwnState],
    rules: Rules,
    params: PlannerParams,
    speed_kmps: float,
    area_half_width_km: float,
    turn_rate_dps: float | None = None,
    holding: frozenset[str] = frozenset(),
) -> HorizonProblem:
    """Pose the cycle's subproblem for the UAVs in ``planned``; those in ``holding`` are held
    off their targets (planned to a holding point) this cycle."""
    rate = turn_rate_dps or default_turn_rate_dps(rules, speed_kmps * 1000.0)
    origin = np.array([[u.x_km, u.y_km] for u in planned])
    escape = EscapeCheck(rules.enemy_missile_range_km + params.threat_margin_km,
                         escape_time_s(params, rate), math.radians(rate))  # fmt: skip
    aims: list[tuple[float, float]] = []
    for u in planned:
        hold = u.id in holding
        # Only a holding point keeps clear of the companions: O(N) each, so only for those.
        companions = _companions(u, planned, aims, speed_kmps) if _holds(
            u, snapshot, rules, hold) else []  # fmt: skip
        aims.append(aim_for(u, snapshot, rules, params, speed_kmps, area_half_width_km,
                            hold, companions, escape))  # fmt: skip
    target = np.array(aims)
    frame = EqualStepFrame.build(origin, target, params.waypoints, rules.min_segment_km)
    others = [u for u in snapshot.own if u not in planned]
    airspaces, held = _airspaces(planned)
    return HorizonProblem(
        frame=frame,
        heading_rad=np.array([u.heading_rad for u in planned]),
        discs=_discs(snapshot, planned, others, rules, params, speed_kmps),
        limits=Limits(
            max_yaw_rad=math.radians(rules.max_yaw_deg),
            min_segment_km=rules.min_segment_km,
            min_separation_km=rules.min_separation_km + params.separation_margin_km,
            area_half_width_km=area_half_width_km,
            turn_radius_km=turn_radius_km(speed_kmps, rate),
            separation_margin_km=params.separation_margin_km,
        ),
        speed_kmps=speed_kmps,
        weights=params.weights,
        separation=params.separation,
        lookahead_s=params.lookahead_s,
        threat_lookahead_s=params.threat_lookahead_s,
        offset_bound_km=params.offset_bound_km,
        escape_s=escape_time_s(params, rate),
        pair_after_strike_s=pair_after_strike_s(params, rate),
        separation_growth_kmps=params.separation_growth_kmps,
        fixed=tuple(_fixed_track(u) for u in others if u.loiter is None),
        precision=params.precision,
        strike_target=np.array(
            [_strike_target(u, snapshot, rules, u.id in holding) for u in planned]
        ),
        airspaces=airspaces,
        airspace_mask=held,
        zone_margin_km=params.zone_margin_km,
    )


def _airspaces(planned: list[OwnState]) -> tuple[tuple[Airspace, ...], np.ndarray]:
    """The distinct airspaces that hold the planned UAVs (``OwnState.airspaces``: the
    scenario's no-fly zones, each vehicle's fence) and which holds which: one copy of the
    scenario's zones serves every UAV."""
    distinct = list(dict.fromkeys(a for u in planned for a in u.airspaces if a))
    index = {a: i for i, a in enumerate(distinct)}
    mask = np.zeros((len(planned), len(distinct)), dtype=bool)
    for v, u in enumerate(planned):
        for a in u.airspaces:
            if a:
                mask[v, index[a]] = True
    return tuple(distinct), mask


def _holds(uav: OwnState, snapshot: Snapshot, rules: Rules, hold: bool = False) -> bool:
    """It flies to a holding point this cycle: done, held off, or its target not tracked."""
    target = snapshot.enemy(uav.target)
    return hold or is_done(uav, snapshot, rules) or target is None or target.track == "lost"


def _strike_target(
    uav: OwnState, snapshot: Snapshot, rules: Rules, hold: bool = False
) -> tuple[float, ...]:
    """(x, y, vx, vy, strike range) of the target a hunting UAV's path is judged up to; zeros
    for a UAV flying to a holding point (its path is judged to the end)."""
    target = snapshot.enemy(uav.target)
    if target is None or _holds(uav, snapshot, rules, hold):
        return (0.0, 0.0, 0.0, 0.0, 0.0)
    return (target.x_km, target.y_km, target.vx_kmps, target.vy_kmps, rules.strike_range_km)


def _discs(
    snapshot: Snapshot,
    planned: list[OwnState],
    others: list[OwnState],
    rules: Rules,
    params: PlannerParams,
    speed_kmps: float,
) -> Discs:
    """Live enemies (every one a threat to all but its hunter, radii grown by how far it may
    be from its track) and the loiter circles of aircraft held by the operator."""
    live = [e for e in snapshot.enemies if e.alive]
    loitering = [u.loiter for u in others if u.loiter is not None]
    vel = [_threat_velocity(e, params) for e in live]
    grown = np.array([e.uncertainty_km for e in live])
    n_live, n_loiter = len(live), len(loitering)
    keepout = rules.min_separation_km + params.separation_margin_km
    mask = np.array(
        [[e.id != u.target for e in live] + [True] * n_loiter for u in planned], dtype=bool
    )
    return Discs(
        pos=np.array(
            [[e.x_km, e.y_km] for e in live] + [[c.x_km, c.y_km] for c in loitering]
        ).reshape(-1, 2),
        vel=np.array([*vel, *[(0.0, 0.0)] * n_loiter]).reshape(-1, 2),
        missile_km=np.concatenate(
            [rules.enemy_missile_range_km + params.threat_margin_km + grown, np.zeros(n_loiter)]
        ),
        keepout_km=np.concatenate([np.zeros(n_live), [c.radius_km + keepout for c in loitering]]),
        threat_km=np.concatenate(
            [rules.threat_radius_km + params.threat_margin_km + grown, np.zeros(n_loiter)]
        ),
        mask=mask.reshape(len(planned), n_live + n_loiter),
    )


def _threat_velocity(e: EnemyState, params: PlannerParams) -> tuple[float, float]:
    if params.threat_model == "constant_velocity" and e.track != "lost":
        return (e.vx_kmps, e.vy_kmps)
    return (0.0, 0.0)


def aim_for(
    uav: OwnState,
    snapshot: Snapshot,
    rules: Rules,
    params: PlannerParams,
    speed_kmps: float,
    area_half_width_km: float,
    hold: bool = False,
    companions: Sequence[EnemyState] = (),
    escape: EscapeCheck | None = None,
) -> tuple[float, float]:
    """The path's end point T for this UAV: its target now, or the intercept point; a holding
    point once its strike is done, while its target is not tracked (never heard, or lost), or
    when ``hold`` (its approach is blocked this cycle). A holding point keeps its leg clear of
    the ``companions`` (the other planned UAVs, flying on to their own T)."""
    target = snapshot.enemy(uav.target)
    if target is None or _holds(uav, snapshot, rules, hold):
        return holding_point(
            (uav.x_km, uav.y_km),
            uav.heading_rad,
            snapshot.enemies,
            speed_kmps,
            params.holding_radius_km,
            area_half_width_km - params.holding_margin_km,
            spread_rad=_spread_limit_rad(params.waypoints, rules.max_yaw_deg),
            companions=companions,
            spacing_km=2.0 * rules.min_separation_km,
            safe_km=rules.threat_radius_km + params.threat_margin_km,
            area_half_width_km=area_half_width_km - params.aim_margin_km,
            escape=escape,
            airspaces=uav.airspaces,
            zone_margin_km=params.zone_margin_km,
        )
    if params.target_model == "current":
        aim = (target.x_km, target.y_km)
    else:
        aim = aim_point(
            (uav.x_km, uav.y_km),
            (target.x_km, target.y_km),
            (target.vx_kmps, target.vy_kmps),
            speed_kmps,
            rules.strike_range_km,
            area_half_width_km,
            params.max_lead_s,
            aim_half_width=area_half_width_km - params.aim_margin_km,
        )
    # A path that ends in a no-fly zone can never be feasible: its end is moved out (an
    # enemy inside one is struck from its edge, within strike range).
    return push_out(uav.airspaces, *aim, params.zone_margin_km,
                    area_half_width_km - params.aim_margin_km)  # fmt: skip


def _companions(
    uav: OwnState, planned: list[OwnState], aims: list[tuple[float, float]], speed_kmps: float
) -> list[EnemyState]:
    """The other planned UAVs as movers for ``holding_point``: those already given a T fly
    toward it, the rest straight on along their heading."""
    out = []
    for i, u in enumerate(planned):
        if u.id == uav.id:
            continue
        if i < len(aims):
            dx, dy = aims[i][0] - u.x_km, aims[i][1] - u.y_km
            heading = math.atan2(dy, dx) if math.hypot(dx, dy) > 1e-9 else u.heading_rad
        else:
            heading = u.heading_rad
        vx, vy = speed_kmps * math.cos(heading), speed_kmps * math.sin(heading)
        out.append(EnemyState(u.id, u.x_km, u.y_km, vx, vy))
    return out


def _fixed_track(u: OwnState) -> FixedTrack:
    """An aircraft not planned this cycle: its predicted path when known, else straight on."""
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
        ev = evaluate(problem, x.reshape(-1, n_uavs, m))
        return ev.cost, ev.violation

    return n_uavs * m, objective


class RhcPlanner:
    """Keeps what one cycle hands the next (the previous plans, for warm starts).

    Each cycle first plans every UAV still hunting toward its target. A hunting UAV whose own
    path cannot keep out of missile ranges and threat radii on the way to its strike (another
    enemy stands between it and its target, or next to it) is then planned toward a holding
    point instead, with the rest of the swarm planned again around it, and that plan is taken
    when its violations are smaller, tier by tier: the paper's path always ends on the target,
    so without this a UAV whose approach is blocked pushes on into the blocking enemy. It takes
    the hunt up again as soon as a clear approach exists (the hunting plan is posed every
    cycle).

    A UAV held last cycle (``held``) stays a candidate for holding while its group's hunting
    plan breaks own separation, even when its own path alone is clear: the clear path may be
    what takes it into another UAV. Without it, two UAVs held side by side lost the
    plan that kept them apart the cycle one of them was cleared to hunt again, and no hunting
    plan from there could (``docs/reliability.md`` "Holding kept while the hunt breaks
    separation").
    """

    def __init__(
        self,
        rules: Rules,
        params: PlannerParams,
        speed_mps: float,
        area_half_width_km: float,
        seed: int,
        variant: str | None = None,
        turn_rate_dps: float | None = None,
        pins: dict[str, str] | None = None,
    ) -> None:
        """``pins``: the targets named in the file (UAV -> enemy), kept under auto."""
        self.rules = rules
        self.params = params
        self.speed_kmps = speed_mps / 1000.0
        self.area_half_width_km = area_half_width_km
        self.turn_rate_dps = turn_rate_dps or default_turn_rate_dps(rules, speed_mps)
        self.optimizer = FireflyOptimizer(settings_from(params, variant))
        self.polisher = FireflyOptimizer(
            replace(settings_from(params, variant), population=POLISH_POPULATION,
                    iterations=POLISH_ITERATIONS)
        )  # fmt: skip
        self.rng = np.random.default_rng(seed)
        # The kernel's second thread (cost.CostModel.rows); None: one thread.
        self.pool = ThreadPoolExecutor(1, "cost") if params.threads > 1 else None
        # (id, holding) -> the path last planned for it: the next cycle's warm start.
        self.warm_start: dict[tuple[str, bool], FloatArray] = {}
        self.held: frozenset[str] = frozenset()  # the UAVs last cycle's plan held off
        self.assigner = (
            Assigner(pins or {}, params.reassign_gain_s, self.speed_kmps, rules.strike_range_km,
                     area_half_width_km, self.turn_rate_dps,
                     threat_km=rules.threat_radius_km + params.threat_margin_km,
                     escape_s=escape_time_s(params, self.turn_rate_dps))
            if params.assignment == "auto"
            else None
        )  # fmt: skip

    def __getstate__(self) -> dict[str, object]:
        """Copies (a benchmark's twin of the planner) get a kernel thread of their own."""
        return {k: v for k, v in self.__dict__.items() if k != "pool"}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self.pool = ThreadPoolExecutor(1, "cost") if self.params.threads > 1 else None

    def assign(self, snapshot: Snapshot) -> tuple[Snapshot, Assignment | None]:
        """Under auto, the snapshot with this cycle's assignment (``assignment.py``)."""
        if self.assigner is None:
            return snapshot, None
        return self.assigner.assign(snapshot)

    def planned_uavs(self, snapshot: Snapshot) -> list[OwnState]:
        return [u for u in snapshot.own if u.commanded and self._needs_plan(u, snapshot)]

    def _needs_plan(self, uav: OwnState, snapshot: Snapshot) -> bool:
        return self.params.hold_when_done or not is_done(uav, snapshot, self.rules)

    def engagement_complete(self, snapshot: Snapshot) -> bool:
        return all(is_done(u, snapshot, self.rules) for u in snapshot.own)

    def step(
        self,
        snapshot: Snapshot,
        deadline: float | None = None,
        caps: tuple[int, ...] | None = None,
    ) -> CyclePlan:
        """Plan one cycle. ``deadline`` (``time.monotonic``): the searches stop by then and the
        best plans found so far are taken (``CyclePlan.cut_short``). ``caps``: the iterations
        each search of a cut-short cycle ran (``CyclePlan.searches``), to reproduce it."""
        snapshot, assignment = self.assign(snapshot)
        clock = SearchClock(deadline, caps)
        plan = self._step(snapshot, clock)
        return replace(plan, assignment=assignment, searches=tuple(clock.ran),
                       cut_short=clock.cut)  # fmt: skip

    def _step(self, snapshot: Snapshot, clock: SearchClock) -> CyclePlan:
        planned = self.planned_uavs(snapshot)
        if not planned:
            return CyclePlan(snapshot.t_s, (), None, None)
        hunt = self._pose(snapshot, planned, frozenset())
        groups = self._groups(hunt)
        parts = self._solve_groups(hunt, groups, planned, frozenset(), clock)
        blocked = frozenset(
            planned[v].id
            for g, part in zip(groups, parts, strict=True)
            for k, v in enumerate(g)
            if self._blocked(part, k)
        )
        kept = frozenset(
            planned[v].id
            for g, part in zip(groups, parts, strict=True)
            if _breaks_separation(part[1])
            for v in g
            if planned[v].id in self.held
        )
        held: set[str] = set()
        for holding, new in ((blocked, blocked), (blocked | kept, kept - blocked)):
            if not new:
                continue
            hold = self._pose(snapshot, planned, holding)
            redo = [i for i, g in enumerate(groups) if any(planned[v].id in new for v in g)]
            again = self._solve_groups(hold, [groups[i] for i in redo], planned, holding, clock)
            for i, candidate in zip(redo, again, strict=True):
                if tuple(candidate[1].violation) < tuple(parts[i][1].violation):
                    parts[i] = candidate
                    held -= {planned[v].id for v in groups[i]}
                    held |= {planned[v].id for v in groups[i] if planned[v].id in holding}
        self.held = frozenset(held)
        return self._commit(snapshot, planned, groups, parts, self.held)

    def _solve_groups(
        self,
        problem: HorizonProblem,
        groups: Sequence[np.ndarray],
        planned: list[OwnState],
        holding: frozenset[str],
        clock: SearchClock,
    ) -> list[tuple[HorizonProblem, OptimResult]]:
        """Each group's subproblem searched; groups of one size (one budget) together, in one
        ``minimize_many`` over their union (``decompose``), the time left to the deadline
        shared in proportion to the budgets."""
        m = problem.frame.m
        sizes = sorted({len(g) for g in groups})
        buckets = [[i for i, g in enumerate(groups) if len(g) == size] for size in sizes]
        weights = [self._settings_for(size * m, len(planned)).evaluations * len(b)
                   for size, b in zip(sizes, buckets, strict=True)]  # fmt: skip
        out: dict[int, tuple[HorizonProblem, OptimResult]] = {}
        for n_bucket, bucket in enumerate(buckets):
            members = [groups[i] for i in bucket]
            solved = self._solve_bucket(problem, members, planned, holding, clock,
                                        clock.share(weights[n_bucket:]))  # fmt: skip
            out.update(zip(bucket, solved, strict=True))
        return [out[i] for i in range(len(groups))]

    def _solve_bucket(
        self,
        problem: HorizonProblem,
        groups: list[np.ndarray],
        planned: list[OwnState],
        holding: frozenset[str],
        clock: SearchClock,
        deadline: float | None,
    ) -> list[tuple[HorizonProblem, OptimResult]]:
        """Groups of one size searched side by side on their union, each with its own ranking
        (the union's cost keeps a cost and tiers per group)."""
        size, m = len(groups[0]), problem.frame.m
        union = np.concatenate(groups)
        local = np.repeat(np.arange(len(groups)), size)
        joint = subproblem(problem, union, group_of=local)
        dim = size * m
        seeds = self._seeds(joint, [planned[v] for v in union], holding)

        def objective(x: FloatArray) -> tuple[FloatArray, FloatArray]:
            # (G, n, S m) -> (n, G, S, m): a view, copied once into the kernel's layout
            offsets = x.reshape(len(groups), x.shape[1], size, m).transpose(1, 0, 2, 3)
            ev = evaluate_groups(joint, offsets, self.pool)
            return ev.cost, ev.violation

        split = [None if seeds is None else seeds[:, i * dim : (i + 1) * dim]
                 for i in range(len(groups))]  # fmt: skip
        optimizer = FireflyOptimizer(self._settings_for(dim, len(planned)))
        bound = problem.offset_bound_km
        results = optimizer.minimize_many(
            objective, [dim] * len(groups), bound, self.rng, split, deadline, clock.cap()
        )
        clock.record(results[0])
        solved = []
        for g, result, start in zip(groups, results, split, strict=True):
            part = subproblem(problem, g)
            if not result.feasible and size > 1:
                result = self._polish(part, result, start, clock, deadline)
            solved.append((part, result))
        return solved

    def _pose(
        self, snapshot: Snapshot, planned: list[OwnState], holding: frozenset[str]
    ) -> HorizonProblem:
        return build_problem(snapshot, planned, self.rules, self.params, self.speed_kmps,
                             self.area_half_width_km, self.turn_rate_dps, holding)  # fmt: skip

    def _decomposes(self, n_uavs: int) -> bool:
        return self.params.decompose and n_uavs >= self.params.decompose_min_uavs

    def _groups(self, problem: HorizonProblem) -> tuple[np.ndarray, ...]:
        if not self._decomposes(problem.n_uavs):
            return (np.arange(problem.n_uavs),)
        return interaction_groups(problem)

    def _settings_for(self, dimension: int, n_planned: int) -> FireflySettings:
        """The search budget of a (sub)problem: Table 2's, or scaled to its dimension."""
        base = self.optimizer.settings
        if not self._decomposes(n_planned):
            return base
        return group_settings(base, dimension, self.params.waypoints)

    def _polish(
        self,
        problem: HorizonProblem,
        result: OptimResult,
        seeds: FloatArray | None,
        clock: SearchClock,
        deadline: float | None,
    ) -> OptimResult:
        """UAV by UAV, the best plan's block of offsets optimised again with the others held.

        Candidates that break a constraint are ranked by their violations tier by tier over the
        whole swarm, so when one UAV cannot avoid a threat, selection in the joint search is all
        about that threat and the other UAVs' turns drift: a short search over each UAV's own
        offsets, the others fixed, ranks by what that UAV changes."""
        n_uavs, m = problem.n_uavs, problem.frame.m
        best = result.x.copy()
        evaluations = result.evaluations
        cut_short = result.cut_short
        for v in range(n_uavs):
            block = slice(v * m, (v + 1) * m)

            def objective(x: FloatArray, block: slice = block) -> tuple[FloatArray, FloatArray]:
                full = np.repeat(best[None], x.shape[0], axis=0)
                full[:, block] = x
                ev = evaluate(problem, full.reshape(-1, n_uavs, m))
                return ev.cost, ev.violation

            starts = [best[block]]
            if seeds is not None:
                starts += [s[block] for s in seeds]
            polished = self.polisher.minimize(
                objective, m, problem.offset_bound_km, self.rng, initial=np.stack(starts),
                deadline=deadline, iterations=clock.cap(),
            )
            clock.record(polished)
            evaluations += polished.evaluations
            cut_short = cut_short or polished.cut_short
            best[block] = polished.x
        final = evaluate(problem, best.reshape(1, n_uavs, m))
        return replace(
            result,
            x=best,
            cost=float(final.cost[0]),
            violation=final.violation[:, 0].astype(float),
            evaluations=evaluations,
            cut_short=cut_short,
        )

    def _blocked(self, solved: tuple[HorizonProblem, OptimResult], v: int) -> bool:
        """UAV v hunts, and its own path (alone) enters a missile range or threat radius, or
        leaves it no escape from an enemy that turns toward it."""
        problem, result = solved
        if problem.strike_target is None or problem.strike_target[v, 4] <= 0.0:
            return False
        if not any(result.violation[t] for t in (TIER_CRITICAL, TIER_ESCAPE, TIER_THREAT)):
            return False
        offsets = result.x.reshape(problem.n_uavs, problem.frame.m)
        alone = breakdown(_solo(problem, v), offsets[v : v + 1]).violations
        return any(alone[name] > 0.0 for name in ("missile", "escape", "threat"))

    def _commit(
        self,
        snapshot: Snapshot,
        planned: list[OwnState],
        groups: tuple[np.ndarray, ...],
        parts: list[tuple[HorizonProblem, OptimResult]],
        holding: frozenset[str],
    ) -> CyclePlan:
        """Each component's best offsets decoded into its UAVs' waypoints (and kept as the next
        cycle's warm start); the components' results and breakdowns put together."""
        plans: list[UavPlan] = []
        breakdowns: list[PlanBreakdown] = []
        for members, (problem, result) in zip(groups, parts, strict=True):
            offsets = result.x.reshape(problem.frame.n_uavs, problem.frame.m)
            points = problem.frame.decode(offsets)
            px, py = points[..., 0], points[..., 1]
            model = model_of(problem)
            flights = flown_paths(offsets, model.uav, model.stations, model.k)
            for k, v in enumerate(members):
                uav = planned[v]
                used = int(problem.frame.waypoints_used[k])
                keep = [*range(1, used + 1), px.shape[-1] - 1]
                waypoints = tuple((float(px[k, i]), float(py[k, i])) for i in keep)
                plans.append(UavPlan(uav.id, waypoints, flights[k], uav.id in holding, uav.target))
                self.warm_start[(uav.id, uav.id in holding)] = np.column_stack([px[k], py[k]])
            breakdowns.append(breakdown(problem, offsets))
        order = {u.id: i for i, u in enumerate(planned)}
        plans.sort(key=lambda p: order[p.id])
        if len(parts) == 1:
            result, merged = parts[0][1], breakdowns[0]
        else:
            m = parts[0][0].frame.m
            result = combined_result(
                [(g, r) for g, (_, r) in zip(groups, parts, strict=True)], len(planned), m
            )
            merged = PlanBreakdown.merge(breakdowns)
        return CyclePlan(snapshot.t_s, tuple(plans), result, merged,
                         groups=tuple(len(g) for g in groups))  # fmt: skip

    def _seeds(
        self, problem: HorizonProblem, planned: list[OwnState], holding: frozenset[str]
    ) -> FloatArray | None:
        """Warm start (decision 11): last cycle's plans re-projected (a UAV without one: the
        path it flies by turning straight for its T), the arcs from the heading to T, the turns
        spread evenly over the waypoints, those turn-first paths, and the straight paths."""
        if not self.params.warm_start:
            return None
        frame = problem.frame
        turn_first = _turn_first(problem)
        seeds = [_tangent_arc(problem), _spread_turn(problem), turn_first,
                 np.zeros(frame.n_uavs * frame.m)]  # fmt: skip
        previous = [self.warm_start.get((u.id, u.id in holding)) for u in planned]
        if any(p is not None for p in previous):
            fallback = turn_first.reshape(frame.n_uavs, frame.m)
            seeds.insert(0, np.concatenate([
                fallback[v] if p is None else frame.project_path(v, p)
                for v, p in enumerate(previous)
            ]))  # fmt: skip
        return np.stack(seeds)


def _spread_limit_rad(m: int, max_yaw_deg: float) -> float:
    """The largest angle between heading and OT that a path of m waypoints turns within eq. 1:
    the turn at O and the m turns between its m + 1 legs, equal (``_spread_turn``), less 1 deg."""
    return math.radians((m + 2) / 2.0 * max_yaw_deg - 1.0)


def _spread_turn(problem: HorizonProblem) -> FloatArray:
    """Offsets whose legs turn the heading into OT evenly: leg i at b (m_v/2 - i) off OT, with
    b = 2 phi / (m_v + 2) for phi between heading and OT, so the turn at O and each turn between
    legs are all b, and the legs' lateral steps cancel by symmetry, ending on T. Eq. 1 holds
    whenever phi <= (m_v + 2) / 2 x max_yaw: the seed for a heading far off the path."""
    f = problem.frame
    out = np.zeros((f.n_uavs, f.m))
    theta = np.arctan2(f.sin, f.cos)
    for v in range(f.n_uavs):
        used = int(f.active[v].sum())
        phi = (problem.heading_rad[v] - theta[v] + math.pi) % (2.0 * math.pi) - math.pi
        if used == 0:
            continue
        b = 2.0 * phi / (used + 2)
        legs = np.clip(b * (used / 2.0 - np.arange(used)), -1.4, 1.4)  # within 80 deg of OT
        steps = np.diff(np.concatenate([[0.0], f.along[v, :used]]))
        out[v, :used] = np.cumsum(steps * np.tan(legs))
    return out.ravel()


def _breaks_separation(result: OptimResult) -> bool:
    """The plan breaks d_min (or a loitering aircraft's circle): a constraint of pairs, which
    ``RhcPlanner._blocked``, judging each UAV's own path alone, does not see."""
    return bool(result.violation[TIER_SEPARATION] > 0.0)


def _solo(problem: HorizonProblem, v: int) -> HorizonProblem:
    """UAV v's part of the problem alone: its frame row, heading, discs and strike target."""
    return replace(subproblem(problem, np.array([v])), fixed=())


def _turn_first(problem: HorizonProblem) -> FloatArray:
    """Offsets that put every UAV's waypoints on the path it flies by turning at once for its
    T and flying straight there (a CS path): the flyable plan nearest to its heading."""
    model = model_of(problem)
    direct = model.uav.copy()
    direct[U_USED] = 0  # no waypoints: one leg, O -> T
    m = problem.frame.m
    flights = flown_paths(np.zeros((problem.n_uavs, m)), direct, model.stations, model.k)
    out = []
    for v, f in enumerate(flights):
        total = f.durations[0] + f.durations[1]
        path = np.array([f.position_at(t) for t in np.linspace(0.0, total, 24)])
        out.append(problem.frame.project_path(v, path))
    return np.concatenate(out)


def _tangent_arc(problem: HorizonProblem) -> FloatArray:
    """Offsets on the circle through O and T tangent to the current heading: the turn spread
    evenly over the waypoints (about 2α / (m + 1) at each, α between the heading and OT), and
    flyable whenever its radius |OT| / (2 sin α) is at least the turn radius. Straight for a
    UAV whose T is behind it (the arc would pass 180 deg)."""
    f = problem.frame
    out = np.zeros((f.n_uavs, f.m))
    for v in range(f.n_uavs):
        d = f.target[v] - f.origin[v]
        h = np.array([math.cos(problem.heading_rad[v]), math.sin(problem.heading_rad[v])])
        cross, dot = h[0] * d[1] - h[1] * d[0], float(h @ d)
        length = float(np.hypot(*d))
        if dot <= 0.0 or abs(cross) < 1e-6 * length:
            continue
        radius = length * length / (2.0 * abs(cross))
        centre = f.origin[v] + radius * math.copysign(1.0, cross) * np.array([-h[1], h[0]])
        start = math.atan2(*(f.origin[v] - centre)[::-1])
        sweep = 2.0 * math.asin(min(length / (2.0 * radius), 1.0)) * math.copysign(1.0, cross)
        angles = start + np.linspace(0.0, sweep, 33)
        arc = centre + radius * np.column_stack([np.cos(angles), np.sin(angles)])
        out[v] = f.project_path(v, arc)
    return out.ravel()
