"""Objective and constraints of one RHC subproblem (paper eq. 1-13), for a whole population.

    F = w_φ Σ_v Σ_{i=1..m} Δφ_vi  +  w_S Σ_v Σ_{i=1..m+1} S_vi
      + w_T Σ_v Σ_{i=1..m+1} Σ_{j≠v} r_j / d_vij
      + w_d Σ_v Σ_{u≠v} Σ_{i=1..m} d_min / d_vui                                   (eq. 9)

with yaw Δφ in rad (eq. 1, 10), segment lengths S in km (eq. 2, 11), d_vij the closest distance
of segment i to threat j (eq. 4, 12) and d_vui the spacing of UAVs v and u (eq. 6, 13).

The "∞" branches of eq. 10-13 are replaced by a separate total violation (DESIGN.md decision 3):
the sum of how far each constraint is broken (rad for yaw, km for the rest). A plan is feasible
exactly when that is 0. The optimiser ranks by (violation, cost), so every feasible plan beats
every infeasible one and a smaller violation beats a larger one.

Decisions (DESIGN.md):
- 5: the turn at O from the current heading is constrained too (``constrain_initial_turn``).
- 6: ``separation="time_sync"`` (default) flies every path at the common speed from t = 0 and
  takes the closed-form closest point of approach (CPA) over every window where both UAVs fly
  straight, up to ``lookahead_s`` (30 s) ahead, as ATC conflict detection does: the plan is
  re-solved every Δt by both UAVs, so a conflict further out is met again in later cycles,
  long before it can happen. 20 s made late cycles 2.5x cheaper, but without the warm start
  the closest approach between own UAVs over 20 seeds fell to 0.35 km (1.0-2.5 km at 30 s).
  ``"same_index"`` is the paper's literal eq. 6. The cost term is eq. 13 in both.
- 7: threats move at their measured velocity over the plan's time (``threat_vel``); zero
  velocities give the paper's static threats, where the CPA reduces exactly to eq. 4.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from planner_service.planning.equal_step import BoolArray, EqualStepFrame, FloatArray

TINY = 1e-9
TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class Limits:
    max_yaw_rad: float
    min_segment_km: float
    min_separation_km: float
    area_half_width_km: float


@dataclass(frozen=True)
class FixedTrack:
    """An aircraft that must be kept separated from but is not optimised (done or silent UAV).

    Its polyline is flown from t = 0 at the common speed, like a planned path.
    """

    x: FloatArray  # (Q,)
    y: FloatArray  # (Q,)


@dataclass(frozen=True)
class HorizonProblem:
    """One RHC subproblem: geometry of the cycle plus constraint limits and weights."""

    frame: EqualStepFrame
    heading_rad: FloatArray  # (N,) current heading at O, paper convention
    threat_pos: FloatArray  # (K, 2) km
    threat_vel: FloatArray  # (K, 2) km/s; zeros = static threats (the paper)
    threat_radius_km: FloatArray  # (K,)
    threat_mask: BoolArray  # (N, K): threat j applies to UAV v (not its target, alive)
    limits: Limits
    speed_kmps: float
    weights: tuple[float, float, float, float] = (0.2, 0.2, 0.3, 0.3)
    separation: str = "time_sync"
    lookahead_s: float = 30.0  # separation look-ahead
    threat_lookahead_s: float = 30.0  # threats' look-ahead (they do not give way)
    constrain_initial_turn: bool = True
    offset_bound_km: float = 10.0
    fixed: tuple[FixedTrack, ...] = field(default_factory=tuple)
    precision: str = "float64"

    @property
    def dimension(self) -> int:
        return self.frame.n_uavs * self.frame.m

    @cached_property
    def threat_lists(self) -> ThreatLists:
        return ThreatLists.build(self)

    @cached_property
    def _consts_by_size(self) -> dict[int, _Consts]:
        return {}

    def consts(self, n: int) -> _Consts:
        """The hot path's constants, broadcast for a population of n (built once per n)."""
        if n not in self._consts_by_size:
            self._consts_by_size[n] = _Consts.build(self, n)
        return self._consts_by_size[n]

    @cached_property
    def _scratch_by_size(self) -> dict[int, _Scratch]:
        return {}

    def scratch(self, n: int) -> _Scratch:
        """The hot path's buffers for a population of n (built once per n, then reused)."""
        if n not in self._scratch_by_size:
            self._scratch_by_size[n] = _Scratch.build(self, self.consts(n), n)
        return self._scratch_by_size[n]

    @cached_property
    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Unordered pairs (a, b) of aircraft to separate; a is always a planned UAV.

        Broad phase for ``time_sync``: two aircraft now further apart than d_min + 2 V H
        cannot close to d_min within the look-ahead H, whatever the plan, so the pair is
        dropped for this cycle (exact, not an approximation).
        """
        n_uavs = self.frame.n_uavs
        a, b = np.triu_indices(n_uavs + len(self.fixed), k=1)
        keep = a < n_uavs
        if self.separation == "time_sync":
            fixed = np.array([[t.x[0], t.y[0]] for t in self.fixed]).reshape(-1, 2)
            start = np.concatenate([self.frame.origin, fixed])
            gap = np.hypot(*(start[a] - start[b]).T)
            lim = self.limits
            keep &= gap <= lim.min_separation_km + 2.0 * self.speed_kmps * self.lookahead_s
        return a[keep], b[keep]

    @cached_property
    def index_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """All unordered pairs with a planned UAV, for eq. 13's cost term."""
        a, b = np.triu_indices(self.frame.n_uavs + len(self.fixed), k=1)
        keep = a < self.frame.n_uavs
        return a[keep], b[keep]


@dataclass(frozen=True)
class ThreatLists:
    """Each UAV's own threats, padded to the same count K' (padding masked out): (N, K')."""

    x: FloatArray
    y: FloatArray
    vx: FloatArray
    vy: FloatArray
    radius: FloatArray  # r_j where the threat applies, 0 on padding
    mask: BoolArray

    @classmethod
    def build(cls, p: HorizonProblem) -> ThreatLists:
        """Broad phase, as for separation: a threat now further from a UAV than
        r_j + (V + |v_j|) H cannot reach it within the look-ahead H whatever the plan, so it
        is left out of that UAV's constraint and cost terms this cycle (at the paper's t = 0
        every threat is within reach: 15 km at H = 30 s)."""
        n_uavs = p.frame.n_uavs
        gap = np.hypot(
            p.frame.origin[:, None, 0] - p.threat_pos[None, :, 0],
            p.frame.origin[:, None, 1] - p.threat_pos[None, :, 1],
        ).reshape(n_uavs, -1)
        threat_speed = np.hypot(p.threat_vel[:, 0], p.threat_vel[:, 1])
        reach = p.threat_radius_km + (p.speed_kmps + threat_speed) * p.threat_lookahead_s
        applies = p.threat_mask & (gap <= reach[None, :])
        count = int(applies.sum(axis=1).max()) if applies.size else 0
        idx = np.zeros((n_uavs, count), dtype=int)
        mask = np.zeros((n_uavs, count), dtype=bool)
        for v in range(n_uavs):
            js = np.flatnonzero(applies[v])
            idx[v, : js.size], mask[v, : js.size] = js, True
        pos = p.threat_pos[idx] if count else np.zeros((n_uavs, 0, 2))
        vel = p.threat_vel[idx] if count else np.zeros((n_uavs, 0, 2))
        radius = np.where(mask, p.threat_radius_km[idx], 0.0) if count else np.zeros((n_uavs, 0))
        return cls(pos[..., 0], pos[..., 1], vel[..., 0], vel[..., 1], radius, mask)


@dataclass(frozen=True)
class Evaluation:
    cost: FloatArray  # (n,) F of eq. 9 (finite even where infeasible)
    violation: FloatArray  # (n,) total violation, 0 = feasible


@dataclass(frozen=True)
class Terms:
    """Eq. 9's four terms (weighted) and each constraint's violation, per candidate."""

    yaw: FloatArray
    length: FloatArray
    threat: FloatArray
    separation: FloatArray
    yaw_violation: FloatArray
    segment_violation: FloatArray
    threat_violation: FloatArray
    separation_violation: FloatArray
    boundary_violation: FloatArray

    @property
    def cost(self) -> FloatArray:
        return self.yaw + self.length + self.threat + self.separation

    @property
    def violation(self) -> FloatArray:
        return (
            self.yaw_violation
            + self.segment_violation
            + self.threat_violation
            + self.separation_violation
            + self.boundary_violation
        )


@dataclass(frozen=True)
class PlanBreakdown:
    """One plan's cost terms and constraint margins (positive = satisfied), for tests and logs."""

    cost: float
    violation: float
    yaw_cost: float
    length_cost: float
    threat_cost: float
    separation_cost: float
    violations: dict[str, float]
    max_yaw_deg: float
    min_segment_km: float
    min_threat_distance_km: float
    min_separation_km: float
    max_abs_coordinate_km: float

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0


def evaluate(problem: HorizonProblem, offsets: FloatArray) -> Evaluation:
    """Cost and total violation of n plans, offsets (n, N, m) in km, in one vectorised pass.

    The same sums as ``cost_terms``, but every term writes into one of two buffers, reduced
    once each: the optimiser needs only the totals, and at these sizes every numpy call saved
    is time saved. Not re-entrant for one problem: calls share the problem's scratch buffers
    (a problem belongs to one planning cycle on one thread).
    """
    return _Paths(problem, offsets).evaluation()


def cost_terms(problem: HorizonProblem, offsets: FloatArray) -> Terms:
    return _Paths(problem, offsets).terms()


def breakdown(problem: HorizonProblem, offsets: FloatArray) -> PlanBreakdown:
    """Every term and margin of one plan, offsets (N, m)."""
    paths = _Paths(problem, np.asarray(offsets, dtype=float)[None])
    t = paths.terms()
    seg_active = paths.c.seg_active[..., 0] > 0  # (S, N)
    lengths = paths.length[..., 0][seg_active]
    mask = problem.threat_lists.mask.T[:, None, :] & seg_active[None]  # (K', S, N)
    threat_d = paths.threat_distance()[..., 0][mask]
    sep = paths.separation_distance()[:, 0]
    active = problem.frame.active.T
    inner = np.concatenate([paths.px[1:-1, :, 0][active], paths.py[1:-1, :, 0][active]])
    return PlanBreakdown(
        cost=float(t.cost[0]),
        violation=float(t.violation[0]),
        yaw_cost=float(t.yaw[0]),
        length_cost=float(t.length[0]),
        threat_cost=float(t.threat[0]),
        separation_cost=float(t.separation[0]),
        violations={
            "yaw": float(t.yaw_violation[0]),
            "segment": float(t.segment_violation[0]),
            "threat": float(t.threat_violation[0]),
            "separation": float(t.separation_violation[0]),
            "boundary": float(t.boundary_violation[0]),
        },
        max_yaw_deg=float(np.degrees(paths.max_yaw()[0])),
        min_segment_km=_min_or_inf(lengths),
        min_threat_distance_km=_min_or_inf(threat_d),
        min_separation_km=_min_or_inf(sep),
        max_abs_coordinate_km=float(np.max(np.abs(inner))) if inner.size else 0.0,
    )


def _total(x: FloatArray) -> FloatArray:
    """Sum over every axis but the last (the population): one contiguous reduction."""
    return np.add.reduce(x.reshape(-1, x.shape[-1]), axis=0)


def _min_or_inf(values: FloatArray) -> float:
    return float(np.min(values)) if values.size else float("inf")


class _Paths:
    """Decoded paths of a population and the geometry the terms share.

    The planner's hot path, written for the fewest element operations: arrays are laid out
    (path index, UAV, candidate), with the population last and contiguous, and every constant
    is broadcast to full shape once per population size, so that numpy runs each operation as
    one flat loop rather than many short ones.
    """

    def __init__(self, problem: HorizonProblem, offsets: FloatArray) -> None:
        self.p = problem
        n = offsets.shape[0]
        self.c = c = problem.consts(n)
        self.s = s = problem.scratch(n)
        y = np.ascontiguousarray(np.asarray(offsets).transpose(2, 1, 0), dtype=c.dtype)
        self.pts = pts = problem.frame.decode_columns(y, c.basis, out=s.pts)  # (2, Q, N, n)
        self.px, self.py = pts[0], pts[1]
        # Segment vectors, preceded by the current heading as a unit vector so that one pass
        # of atan2 gives the turn at O and at every waypoint.
        self.legs = legs = s.legs
        np.subtract(pts[:, 1:], pts[:, :-1], out=legs[:, 1:])
        self.seg = legs[:, 1:]  # (2, S, N, n), S = m + 1
        self.sx, self.sy = self.seg[0], self.seg[1]
        sq = np.square(self.seg)
        self.length_sq = sq[0] + sq[1]
        self.length = np.sqrt(self.length_sq)

    # -- eq. 1, 10 --------------------------------------------------------------------------
    def turns(self) -> FloatArray:
        """|Δφ| at O (index 0, from the current heading) and at P_1..P_m: (S, N, n).

        From the heading of every leg, φ = atan2(dy, dx): |Δφ| folded into [0, π].
        """
        heading = np.arctan2(self.legs[1], self.legs[0])
        turn = heading[1:] - heading[:-1]
        np.abs(turn, out=turn)
        np.minimum(turn, np.subtract(self.c.k.two_pi, turn), out=turn)
        if not self.c.all_active:
            turn[1:] *= self.c.active
        return turn

    def yaw_angles(self) -> FloatArray:
        """|Δφ| at P_1..P_m (m, N, n), zero where the waypoint is unused (eq. 1)."""
        return self.turns()[1:]

    def initial_turn(self) -> FloatArray:
        """|φ_1 - ψ|: the turn at O from the current heading (decision 5), (N, n)."""
        return self.turns()[0]

    def max_yaw(self) -> FloatArray:
        yaw = self.yaw_angles().max(axis=(0, 1))
        if self.p.constrain_initial_turn:
            yaw = np.maximum(yaw, self.initial_turn().max(axis=0))
        return yaw

    # -- eq. 4, 12 (with moving threats, decision 7) -----------------------------------------
    def segment_times(self) -> tuple[FloatArray, FloatArray]:
        """Start and end time of every segment flown at the common speed from t = 0."""
        dur = self.length * self.c.k.inv_speed
        # A running sum over the few segments as one small product: numpy's cumsum over a
        # leading axis is several times slower at this size.
        end = (self.c.cumulative @ dur.reshape(dur.shape[0], -1)).reshape(dur.shape)
        return end - dur, end

    def threat_distance(self) -> FloatArray:
        """Closest distance of each segment to each of its UAV's threats: (K', S, N, n).

        The threat moves v_j t while the UAV flies the segment, so the relative motion is a
        straight line and eq. 4's clamped foot point applies to it unchanged. With v_j = 0 this
        is eq. 4 exactly: the foot parameter (P_{i-1}T · P_{i-1}P_i) / |P_{i-1}P_i|² clamped
        to [0, 1].
        """
        c = self.c
        start, seg = self.pts[:, None, :-1], self.seg[:, None]  # (2, 1, S, N, n)
        # In place wherever possible: fewer temporaries is what makes this faster.
        if c.moving_threats:
            # The UAV starts segment i after flying C_i = S_1 + ... + S_{i-1} at speed V, when
            # threat j is at T_j + (v_j / V) C_i, and while it flies S_i the threat drifts
            # (v_j / V) S_i: both relative quantities need only the path lengths.
            flown = self.c.flown_before @ self.length.reshape(self.length.shape[0], -1)
            rel = c.threat_drift * flown.reshape(self.length.shape)
            rel += c.threat_pos
            np.subtract(start, rel, out=rel)
            drift = c.threat_drift * self.length
            seg = np.subtract(seg, drift, out=drift)
            sq = np.square(seg)
            dd = sq[0]
            dd += sq[1]
            np.maximum(dd, c.k.tiny, out=dd)
        else:
            rel = start - c.threat_pos
            dd = np.maximum(self.length_sq, c.k.tiny)
        prod = rel * seg
        u = prod[0]
        u += prod[1]
        u /= dd
        np.minimum(u, c.k.zero, out=u)  # minus the foot parameter, clamped to [-1, 0]
        np.maximum(u, c.k.minus_one, out=u)
        prod = np.multiply(u, seg, out=prod)
        rel -= prod
        np.square(rel, out=rel)
        d = rel[0]
        d += rel[1]
        return np.sqrt(d, out=d)

    # -- eq. 6, 13 ---------------------------------------------------------------------------
    def _pair_windows(self) -> tuple[FloatArray, ...]:
        """For every pair and every (segment of a, segment of b) flown at a common time inside
        the look-ahead: relative position at the window's start, relative velocity, and the
        window's length (< 0: no common time). Shapes (S', S', P, n).

        Only the first S' segments can start inside the look-ahead, since segment i starts no
        earlier than i·d / V. Each segment is written x(t) = c + w t.
        """
        k, (a, b) = self.c.lookahead_segments, self.p.pairs
        t0, t1 = self.segment_times()
        t0, t1 = t0[:k], np.minimum(t1[:k], self.c.k.lookahead)
        inv = np.divide(self.c.k.speed, np.maximum(self.length[:k], self.c.k.tiny))
        wx, wy = self.sx[:k] * inv, self.sy[:k] * inv
        lines = np.stack([self.px[:k] - wx * t0, self.py[:k] - wy * t0, wx, wy, t0, t1])
        if self.p.fixed:
            lines = np.concatenate([lines, self.c.fixed_lines[:, :k]], axis=2)
        la, lb = lines[:, :, None, a], lines[:, None, :, b]  # (6, S', 1, P, n), (6, 1, S', P, n)
        lo = np.maximum(la[4], lb[4])
        span = np.minimum(la[5], lb[5]) - lo
        rel = la[:4] - lb[:4]
        dvx, dvy = rel[2], rel[3]
        return rel[0] + dvx * lo, rel[1] + dvy * lo, dvx, dvy, span

    def separation_distance(self) -> FloatArray:
        """Minimum spacing per unordered pair (P, n), by the configured model."""
        if self.p.pairs[0].size == 0:
            return np.zeros((0, self.px.shape[-1]), dtype=self.px.dtype)
        if self.p.separation == "same_index":  # here pairs == index_pairs
            dx, dy = self._same_index_deltas()
            return np.sqrt((dx * dx + dy * dy).min(axis=0))
        # Closed-form CPA inside every common window (BlueSky's state-based detector):
        # t_cpa = -(r · v) / |v|², clamped to the window.
        k = self.c.k
        rx, ry, dvx, dvy, span = self._pair_windows()
        vv = dvx * dvx
        vv += dvy * dvy
        np.maximum(vv, k.tiny, out=vv)
        t_cpa = rx * dvx
        t_cpa += ry * dvy
        t_cpa /= vv  # minus the time of closest approach from the window's start
        apart = span < k.zero  # the two segments are never flown at the same time
        np.maximum(span, k.zero, out=span)
        np.minimum(t_cpa, k.zero, out=t_cpa)
        np.maximum(t_cpa, -span, out=t_cpa)
        rx -= dvx * t_cpa
        ry -= dvy * t_cpa
        d2 = rx * rx
        d2 += ry * ry
        np.copyto(d2, np.inf, where=apart)
        return np.sqrt(d2.min(axis=(0, 1)))

    def _same_index_deltas(self) -> tuple[FloatArray, FloatArray]:
        """P_ai - P_bi for every pair (a, b) of ``index_pairs`` and i = 1..m, x and y (m, P, n):
        a product with the pairs' ±1 incidence matrix, plus the fixed tracks' constant part."""
        delta = self.c.pair_incidence @ self.pts[:, 1:-1]
        if self.p.fixed:
            delta += self.c.fixed_pair_part
        return delta[0], delta[1]

    def separation_cost(self) -> FloatArray:
        """Eq. 13's finite branch: Σ over ordered pairs (v, u), i = 1..m, d_min / d(P_vi, P_ui).

        The cost term stays the paper's in both separation models: it is a soft incentive to
        spread out. What keeps aircraft apart is the constraint, which ``time_sync`` judges at
        equal time (``separation_distance``).
        """
        if self.p.index_pairs[0].size == 0:
            return np.zeros(self.px.shape[-1], dtype=self.px.dtype)
        dx, dy = self._same_index_deltas()
        inv = 1.0 / np.sqrt(np.maximum(dx * dx + dy * dy, TINY))
        return (2.0 * self.p.limits.min_separation_km) * _total(inv)

    # -- all terms ---------------------------------------------------------------------------
    def evaluation(self) -> Evaluation:
        """Weighted cost terms into the rows of one buffer, signed excesses (positive =
        violated) into another, then one clamp and one reduction each."""
        p, c, s, k = self.p, self.c, self.s, self.c.k
        turns = self.turns()
        yaw = turns[1:]
        np.multiply(yaw, k.w_yaw, out=s.cost_yaw)
        np.subtract(turns if p.constrain_initial_turn else yaw, k.max_yaw, out=s.over_yaw)
        length = self.length if c.all_active else self.length * c.seg_active
        np.multiply(length, k.w_len, out=s.cost_length)
        np.subtract(k.min_segment, length, out=s.over_segment)
        if not c.all_active:
            np.multiply(s.over_segment, c.segment_checked, out=s.over_segment)
        if c.has_threats:
            d = self.threat_distance()
            np.subtract(c.threat_radius, d, out=s.over_threat)
            np.maximum(d, k.tiny, out=d)
            np.divide(c.weighted_radius, d, out=s.cost_threat)
        if p.pairs[0].size:
            sep = self.separation_distance()
            np.subtract(k.min_separation, sep, out=s.over_separation)
        if p.index_pairs[0].size:
            dx, dy = self._same_index_deltas()
            d2 = dx * dx
            d2 += dy * dy
            np.maximum(d2, k.tiny, out=d2)
            inv = np.sqrt(d2, out=d2)
            np.divide(k.separation_weight, inv, out=s.cost_separation)
        np.abs(self.pts[:, 1:-1], out=s.over_boundary)
        np.subtract(s.over_boundary, k.half_width, out=s.over_boundary)
        if not c.all_active:
            np.multiply(s.over_boundary, c.active, out=s.over_boundary)
        cost, over = s.cost, s.over
        np.maximum(over, k.zero, out=over)
        # Column sums as products with a row of ones: BLAS does them 3x faster than add.reduce.
        return Evaluation(c.ones_cost @ cost, c.ones_violation @ over)

    # -- all terms ---------------------------------------------------------------------------
    def terms(self) -> Terms:
        p, lim, c = self.p, self.p.limits, self.c
        w_yaw, w_len, w_threat, w_sep = p.weights
        zeros = np.zeros(self.px.shape[-1], dtype=c.dtype)
        turns = self.turns()
        yaw = turns[1:]
        judged = turns if p.constrain_initial_turn else yaw
        yaw_excess = _total(np.maximum(judged - lim.max_yaw_rad, 0.0))
        length = self.length if c.all_active else self.length * c.seg_active
        segment_excess = np.maximum(lim.min_segment_km - length, 0.0)
        if not c.all_active:
            segment_excess *= c.segment_checked
        if c.has_threats:
            d = self.threat_distance()
            threat = _total(c.threat_radius / np.maximum(d, TINY))
            threat_excess = _total(np.maximum(c.threat_radius - d, 0.0))
        else:
            threat = threat_excess = zeros
        if p.pairs[0].size:
            sep_excess = np.maximum(lim.min_separation_km - self.separation_distance(), 0.0)
            sep_excess = sep_excess.sum(axis=0)
        else:
            sep_excess = zeros
        sep_cost = self.separation_cost() if p.index_pairs[0].size else zeros
        out = np.abs(self.pts[:, 1:-1])
        out -= lim.area_half_width_km
        np.maximum(out, 0.0, out=out)
        if not c.all_active:
            out *= c.active
        return Terms(
            yaw=w_yaw * _total(yaw),
            length=w_len * _total(length),
            threat=w_threat * threat,
            separation=w_sep * sep_cost,
            yaw_violation=yaw_excess,
            segment_violation=_total(segment_excess),
            threat_violation=threat_excess,
            separation_violation=sep_excess,
            boundary_violation=_total(out),
        )


@dataclass(frozen=True)
class _Consts:
    """Per-cycle constants of the hot path, broadcast to full shape for a population of n and
    cast to the working precision once."""

    dtype: np.dtype
    all_active: bool
    active: FloatArray  # (m, N, n)
    seg_active: FloatArray  # (S, N, n)
    segment_checked: FloatArray  # (S, N, n): S_min applies
    basis: tuple[FloatArray, FloatArray, FloatArray]  # stations, normals (2, m, N, n); active
    heading: FloatArray  # (2, N, n) current heading unit vector
    has_threats: bool
    moving_threats: bool
    threat_pos: FloatArray  # (2, K', S, N, n)
    threat_drift: FloatArray  # v_j / V, (2, K', S, N, n)
    threat_radius: FloatArray  # r_j, zero on padding and unused segments
    weighted_radius: FloatArray  # w_T r_j
    rows: _Rows
    k: _Scalars
    cumulative: FloatArray  # (S, S) lower-triangular ones: running sum over segments
    flown_before: FloatArray  # (S, S) strictly lower-triangular ones
    ones_cost: FloatArray  # (rows.cost,)
    ones_violation: FloatArray  # (rows.violation,)
    lookahead_segments: int
    fixed_lines: FloatArray  # (6, S, F, n): c_x, c_y, w_x, w_y, t0, t1 of fixed tracks
    pair_incidence: FloatArray  # (P, N): +1 at a, -1 at b for each index pair with b planned
    fixed_pair_part: FloatArray  # (2, m, P, n): -F_b at the waypoint indices where b is fixed

    @classmethod
    def build(cls, p: HorizonProblem, n: int) -> _Consts:
        f, dt = p.frame, np.dtype(p.precision)
        used = f.waypoints_used
        seg_active = np.arange(f.m + 1)[:, None] <= used[None, :]  # (S, N)
        tl = p.threat_lists
        q = f.m + 2
        fx = np.stack([_resample(t.x, q) for t in p.fixed]) if p.fixed else np.zeros((0, q))
        fy = np.stack([_resample(t.y, q) for t in p.fixed]) if p.fixed else np.zeros((0, q))

        def full(x: np.ndarray) -> FloatArray:
            """(...,) -> (..., n), contiguous, in the working precision."""
            x = np.asarray(x)
            out = np.empty((*x.shape, n), dtype=dt)
            out[...] = x[..., None]
            return out

        def per_threat(x: np.ndarray) -> FloatArray:
            """(..., N, K') -> (..., K', S, N, n)."""
            return full(np.repeat(np.swapaxes(x, -1, -2)[..., None, :], f.m + 1, axis=-2))

        sx, sy = f.stations
        rows = _Rows.build(p)
        incidence, fixed_part = _pair_parts(p.index_pairs, f.n_uavs, fx[:, 1:-1], fy[:, 1:-1])
        radius = per_threat(tl.radius) * full(seg_active)  # 0 on unused segments
        return cls(
            dtype=dt,
            all_active=bool(f.active.all()),
            active=full(f.active.T),
            seg_active=full(seg_active),
            segment_checked=full(seg_active & (used[None, :] > 0)),
            basis=(
                full(np.stack([sx.T, sy.T])),
                full(np.broadcast_to(np.stack([-f.sin, f.cos])[:, None, :], (2, *sx.T.shape))),
                full(f.active.T),
            ),
            heading=full(np.stack([np.cos(p.heading_rad), np.sin(p.heading_rad)])),
            has_threats=bool(tl.mask.any()),
            moving_threats=bool(np.any(tl.vx) or np.any(tl.vy)),
            threat_pos=per_threat(np.stack([tl.x, tl.y])),
            threat_drift=per_threat(np.stack([tl.vx, tl.vy]) / p.speed_kmps),
            threat_radius=radius,
            weighted_radius=radius * p.weights[2],
            rows=rows,
            k=_Scalars.build(p, dt),
            cumulative=np.tri(f.m + 1, dtype=dt),
            flown_before=np.tri(f.m + 1, k=-1, dtype=dt),
            ones_cost=np.ones(rows.cost, dtype=dt),
            ones_violation=np.ones(rows.violation, dtype=dt),
            lookahead_segments=_segments_in_lookahead(p, f.m + 1),
            fixed_lines=(
                full(np.stack(_fixed_segments(fx, fy, p.speed_kmps)).transpose(0, 2, 1))
                if p.fixed
                else np.zeros((6, f.m + 1, 0, n), dtype=dt)
            ),
            pair_incidence=incidence.astype(dt),
            fixed_pair_part=full(fixed_part),
        )


@dataclass(frozen=True)
class _Scalars:
    """The hot path's scalar operands as 0-d arrays of the working precision: numpy converts a
    Python float on every call, about 0.25 µs, as long as a whole small operation."""

    zero: FloatArray
    minus_one: FloatArray
    tiny: FloatArray
    two_pi: FloatArray
    inv_speed: FloatArray  # 1 / V
    speed: FloatArray
    lookahead: FloatArray  # s
    max_yaw: FloatArray
    min_segment: FloatArray
    min_separation: FloatArray
    half_width: FloatArray
    w_yaw: FloatArray
    w_len: FloatArray
    separation_weight: FloatArray  # 2 d_min w_d: eq. 13 over ordered pairs, from unordered ones

    @classmethod
    def build(cls, p: HorizonProblem, dtype: np.dtype) -> _Scalars:
        lim = p.limits

        def k(x: float) -> FloatArray:
            return np.array(x, dtype=dtype)

        return cls(
            zero=k(0.0),
            minus_one=k(-1.0),
            tiny=k(TINY),
            two_pi=k(TWO_PI),
            inv_speed=k(1.0 / p.speed_kmps),
            speed=k(p.speed_kmps),
            lookahead=k(p.lookahead_s),
            max_yaw=k(lim.max_yaw_rad),
            min_segment=k(lim.min_segment_km),
            min_separation=k(lim.min_separation_km),
            half_width=k(lim.area_half_width_km),
            w_yaw=k(p.weights[0]),
            w_len=k(p.weights[1]),
            separation_weight=k(2.0 * lim.min_separation_km * p.weights[3]),
        )


@dataclass(frozen=True)
class _Scratch:
    """Buffers that one evaluation of n candidates fills and the next reuses (allocating them
    anew costs more than filling them at these sizes): the decoded points, the legs, and the
    two buffers of ``_Paths.evaluation`` with a view per term, shaped like the term."""

    pts: FloatArray  # (2, Q, N, n): rows O and T written once, here
    legs: FloatArray  # (2, Q, N, n): row 0, the current heading, written once, here
    cost: FloatArray  # (rows.cost, n)
    over: FloatArray  # (rows.violation, n)
    cost_yaw: FloatArray  # (m, N, n)
    cost_length: FloatArray  # (S, N, n)
    cost_threat: FloatArray  # (K', S, N, n)
    cost_separation: FloatArray  # (m, index pairs, n)
    over_yaw: FloatArray  # (S or m, N, n)
    over_segment: FloatArray  # (S, N, n)
    over_threat: FloatArray  # (K', S, N, n)
    over_separation: FloatArray  # (pairs, n)
    over_boundary: FloatArray  # (2, m, N, n)

    @classmethod
    def build(cls, p: HorizonProblem, c: _Consts, n: int) -> _Scratch:
        f, rows = p.frame, c.rows
        n_uavs, m = f.n_uavs, f.m
        pts = np.empty((2, m + 2, n_uavs, n), dtype=c.dtype)
        pts[:, 0] = f.origin.T[:, :, None]
        pts[:, -1] = f.target.T[:, :, None]
        legs = np.empty_like(pts)
        legs[:, 0] = c.heading
        cost = np.empty((rows.cost, n), dtype=c.dtype)
        over = np.empty((rows.violation, n), dtype=c.dtype)
        threats = (c.threat_radius.shape[0] if c.has_threats else 0, m + 1, n_uavs, n)
        judged = m + 1 if p.constrain_initial_turn else m
        return cls(
            pts=pts,
            legs=legs,
            cost=cost,
            over=over,
            cost_yaw=cost[rows.yaw].reshape(m, n_uavs, n),
            cost_length=cost[rows.length].reshape(m + 1, n_uavs, n),
            cost_threat=cost[rows.threat].reshape(threats),
            cost_separation=cost[rows.separation].reshape(m, p.index_pairs[0].size, n),
            over_yaw=over[rows.yaw_excess].reshape(judged, n_uavs, n),
            over_segment=over[rows.segment_excess].reshape(m + 1, n_uavs, n),
            over_threat=over[rows.threat_excess].reshape(threats),
            over_separation=over[rows.separation_excess].reshape(p.pairs[0].size, n),
            over_boundary=over[rows.boundary_excess].reshape(2, m, n_uavs, n),
        )


@dataclass(frozen=True)
class _Rows:
    """Where each term sits in ``_Paths.evaluation``'s two buffers (rows of n candidates)."""

    cost: int
    violation: int
    yaw: slice
    length: slice
    threat: slice
    separation: slice
    yaw_excess: slice
    segment_excess: slice
    threat_excess: slice
    separation_excess: slice
    boundary_excess: slice

    @classmethod
    def build(cls, p: HorizonProblem) -> _Rows:
        n_uavs, m = p.frame.n_uavs, p.frame.m
        s = m + 1
        threats = p.threat_lists.mask.shape[1] * s * n_uavs if p.threat_lists.mask.any() else 0
        judged = (s if p.constrain_initial_turn else m) * n_uavs
        cost = _spans(
            yaw=m * n_uavs, length=s * n_uavs, threat=threats, separation=m * p.index_pairs[0].size
        )
        over = _spans(
            yaw_excess=judged,
            segment_excess=s * n_uavs,
            threat_excess=threats,
            separation_excess=p.pairs[0].size,
            boundary_excess=2 * m * n_uavs,
        )
        return cls(cost=cost.pop("_end").stop, violation=over.pop("_end").stop, **cost, **over)


def _spans(**sizes: int) -> dict[str, slice]:
    """Consecutive row ranges of the given sizes, and their end under ``_end``."""
    out, start = {}, 0
    for name, size in sizes.items():
        out[name] = slice(start, start + size)
        start += size
    out["_end"] = slice(start, start)
    return out


def _pair_parts(
    pairs: tuple[np.ndarray, np.ndarray], n_uavs: int, fx: FloatArray, fy: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """P_a - P_b = incidence @ planned points + fixed part, for pairs (a, b), a planned.

    Returns the incidence (P, N) and the fixed part (2, m, P): -F_b where b is a fixed track.
    """
    a, b = pairs
    rows = np.arange(a.size)
    incidence = np.zeros((a.size, n_uavs))
    incidence[rows, a] = 1.0
    planned = b < n_uavs
    incidence[rows[planned], b[planned]] = -1.0
    fixed_part = np.zeros((2, fx.shape[1], a.size))
    fixed = rows[~planned]
    fixed_part[0][:, fixed] = -fx[b[fixed] - n_uavs].T
    fixed_part[1][:, fixed] = -fy[b[fixed] - n_uavs].T
    return incidence, fixed_part


def _resample(v: FloatArray, q: int) -> FloatArray:
    """A fixed track's polyline padded (by repeating its end) or cut to q points."""
    v = np.asarray(v, dtype=float)
    if v.size >= q:
        return v[:q]
    return np.concatenate([v, np.full(q - v.size, v[-1])])


def _segments_in_lookahead(p: HorizonProblem, total: int) -> int:
    """How many leading segments can start within the look-ahead, for any UAV (at least 1)."""
    step = float(np.min(p.frame.along[:, 0])) if p.frame.m else 0.0
    if step <= 0.0:
        return total
    starts_before = int(np.ceil(p.lookahead_s * p.speed_kmps / step))
    return max(1, min(total, starts_before))


def _fixed_segments(fx: FloatArray, fy: FloatArray, speed: float) -> tuple[FloatArray, ...]:
    """Line form x(t) = c + w t of fixed tracks' segments with their time spans: six (F, S)."""
    sx, sy = np.diff(fx, axis=1), np.diff(fy, axis=1)
    length = np.sqrt(sx * sx + sy * sy)
    dur = length / speed
    t1 = np.cumsum(dur, axis=1)
    t0 = t1 - dur
    inv = speed / np.maximum(length, TINY)
    wx, wy = sx * inv, sy * inv
    return fx[:, :-1] - wx * t0, fy[:, :-1] - wy * t0, wx, wy, t0, t1
