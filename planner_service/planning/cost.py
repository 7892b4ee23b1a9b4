"""Objective and constraints of one RHC subproblem (paper eq. 1-13), for a whole population.

    F = w_φ Σ_v Σ_{i=1..m} Δφ_vi  +  w_S Σ_v Σ_{i=1..m+1} S_vi
      + w_T Σ_v Σ_{i=1..m+1} Σ_{j≠v} r_j / d_vij
      + w_d Σ_v Σ_{u≠v} Σ_{i=1..m} d_min / d_vui                                   (eq. 9)

with yaw Δφ in rad (eq. 1, 10), segment lengths S in km (eq. 2, 11), d_vij the closest distance
of segment i to threat j (eq. 4, 12) and d_vui the spacing of UAVs v and u (eq. 6, 13), all
judged on the path the vehicle flies (``flight``), each term written once (``terms``).

The "∞" branches of eq. 10-13 are replaced by violations (DESIGN.md decision 3), how far each
constraint is broken (rad for turns, km for the rest), summed per tier (``problem.TIER_NAMES``).
A plan is feasible exactly when every tier is 0. The optimiser ranks by the tiers in order, then
by cost (Deb's rules, tier by tier), so every feasible plan beats every infeasible one, and a
plan that keeps out of missile ranges beats one that does not, whatever its turns.

``evaluate_rows`` is the fused evaluation: one compiled call that flies every candidate and runs
every term; ``evaluate`` and ``breakdown`` read its rows. Not re-entrant for one problem: calls
share the problem's scratch buffers (a problem belongs to one planning cycle on one thread).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numba
import numpy as np

from planner_service.planning import flight, terms
from planner_service.planning.equal_step import FloatArray
from planner_service.planning.flight import fly, sample_positions, turn_chords
from planner_service.planning.problem import (
    N_TIERS,
    DiscLists,
    FixedTrack,
    HorizonProblem,
    Limits,
)
from planner_service.planning.terms import (
    CONSTRAINT_ROWS,
    CONSTRAINT_TIERS,
    CONSTRAINTS,
    COST_ROWS,
    MIN_ROWS,
    N_ROWS,
    R_COST,
    R_TIER,
    ROW,
    boundary_term,
    disc_term,
    escape_term,
    piece_lines,
    reach_term,
    same_index_separation_term,
    segment_term,
    separation_term,
    spacing_term,
    sweep_margin,
    yaw_term,
    zone_term,
)
from swarm_common.zones import Airspace, CircleZone

__all__ = [
    "Evaluation",
    "FixedTrack",
    "HorizonProblem",
    "Limits",
    "PlanBreakdown",
    "breakdown",
    "evaluate",
]

TINY = 1e-9
BIG = float(flight.BIG)
MIN_SPLIT_WORK = 2000
"""UAV-candidates (planned UAVs x population) of one call below which a second thread costs
more than it saves: the paper's 4 x 100 took 1.24x as long on two (the hand-off per call),
40 x 100 (the 64 v 64 layout's components of 4, side by side) 0.87x."""


@dataclass(frozen=True)
class Evaluation:
    cost: FloatArray  # (n,) F of eq. 9 (finite even where infeasible)
    violation: FloatArray  # (N_TIERS, n) per tier, most severe first; all 0 = feasible

    @property
    def total_violation(self) -> FloatArray:
        return self.violation.sum(axis=0)


@dataclass(frozen=True)
class PlanBreakdown:
    """One plan's cost terms and constraint margins (as flown), for tests and logs."""

    cost: float
    violation: float  # all tiers summed
    tiers: tuple[float, ...]  # per tier, most severe first (problem.TIER_NAMES)
    yaw_cost: float
    length_cost: float
    threat_cost: float
    separation_cost: float
    violations: dict[str, float]  # per constraint (terms.CONSTRAINTS)
    max_yaw_deg: float  # at P_1 .. P_m
    max_sweep_deg: float  # turned on the arc from the current heading to the tangent
    min_segment_km: float
    min_threat_distance_km: float
    min_separation_km: float
    max_abs_coordinate_km: float
    # The flown path's least clearance from the no-fly zones (outside the exclusions, inside the
    # inclusions), exact below terms.ZONE_NEAR_KM; inf with no zone near.
    min_zone_km: float = float("inf")

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0

    @classmethod
    def merge(cls, parts: Sequence[PlanBreakdown]) -> PlanBreakdown:
        """The breakdown of a plan made of the parts of independent subproblems
        (``decompose``): costs and violations add, margins take the worst part."""
        if len(parts) == 1:
            return parts[0]
        tiers = tuple(float(sum(t)) for t in zip(*(p.tiers for p in parts), strict=True))
        return cls(
            cost=sum(p.cost for p in parts),
            violation=sum(tiers),
            tiers=tiers,
            yaw_cost=sum(p.yaw_cost for p in parts),
            length_cost=sum(p.length_cost for p in parts),
            threat_cost=sum(p.threat_cost for p in parts),
            separation_cost=sum(p.separation_cost for p in parts),
            violations={c.name: sum(p.violations[c.name] for p in parts) for c in CONSTRAINTS},
            max_yaw_deg=max(p.max_yaw_deg for p in parts),
            max_sweep_deg=max(p.max_sweep_deg for p in parts),
            min_segment_km=min(p.min_segment_km for p in parts),
            min_threat_distance_km=min(p.min_threat_distance_km for p in parts),
            min_separation_km=min(p.min_separation_km for p in parts),
            max_abs_coordinate_km=max(p.max_abs_coordinate_km for p in parts),
            min_zone_km=min(p.min_zone_km for p in parts),
        )

    @property
    def worst(self) -> tuple[str, float] | None:
        """The broken constraint of the most severe tier (largest violation within it)."""
        broken = [c for c in CONSTRAINTS if self.violations[c.name] > 0.0]
        if not broken:
            return None
        top = min(c.tier for c in broken)
        name = max((c for c in broken if c.tier == top), key=lambda c: self.violations[c.name])
        return name.name, self.violations[name.name]


@numba.njit(cache=True, error_model="numpy", nogil=True)
def evaluate_rows(
    y: FloatArray,
    uav: FloatArray,
    stations: FloatArray,
    disc: FloatArray,
    pairs: np.ndarray,
    fixed_pairs: np.ndarray,
    fixed_lines: FloatArray,
    spacing_pairs: np.ndarray,
    k: FloatArray,
    same_index: bool,
    group: np.ndarray,
    zones: FloatArray,
    edges: FloatArray,
    applies: FloatArray,
    scratch: tuple[FloatArray, ...],
    rows: FloatArray,
) -> None:
    """Fly every candidate, run every term into ``rows`` (N_ROWS, G, n), then eq. 9's sum and
    the tiers of each subproblem g (``group[v]``: UAV v's)."""
    vx, vy, dur, t0, head_x, head_y, bulge, reach, sweep, judged = scratch[:10]
    lines, nearest, first, sample_x, sample_y, sample_pad, legs = scratch[10:17]
    clear_x, clear_y, clear_dur, clear_t0, clear_pad = scratch[17:]
    fly(y, uav, stations, k, vx, vy, dur, t0, head_x, head_y, bulge, reach, sweep, judged, legs)
    rows[:] = 0
    for r in MIN_ROWS:
        rows[r] = flight.BIG
    reach_term(reach, group, rows)
    # Clearances are judged on the clearance pieces: a wide turn onto the plan as chords.
    turn_chords(vx, vy, dur, t0, head_x, head_y, sweep, bulge, k, clear_x, clear_y, clear_dur,
                clear_t0, clear_pad)  # fmt: skip
    disc_term(clear_x, clear_y, clear_dur, clear_t0, clear_pad, judged, uav, disc, k, group,
              rows, nearest, first)  # fmt: skip
    if sample_x.shape[0]:
        sample_positions(clear_x, clear_y, clear_dur, clear_t0, clear_pad, sample_x, sample_y,
                         sample_pad)  # fmt: skip
        escape_term(sample_x, sample_y, sample_pad, judged, uav, disc, k, group, rows)
    if same_index:  # the paper's eq. 6 between planned UAVs; fixed tracks at equal time
        same_index_separation_term(vx, vy, uav, pairs, k, group, rows, nearest)
        pairs = pairs[:0]
    piece_lines(clear_x, clear_y, clear_dur, clear_t0, lines)
    separation_term(lines, clear_dur, clear_t0, clear_pad, judged, pairs, fixed_pairs,
                    fixed_lines, k, group, rows, nearest)  # fmt: skip
    spacing_term(vx, vy, uav, spacing_pairs, k, group, rows)
    yaw_term(vx, vy, uav, k, group, rows)
    segment_term(vx, vy, dur, uav, k, group, rows)
    boundary_term(vx, vy, t0, bulge, judged, uav, k, group, rows)
    zone_term(clear_x, clear_y, clear_dur, clear_t0, clear_pad, judged, zones, edges, applies, k,
              group, rows)  # fmt: skip
    sweep_margin(sweep, group, rows)
    n_groups, n = rows.shape[1], rows.shape[2]
    for g in range(n_groups):
        for r in COST_ROWS:
            for c in range(n):
                rows[R_COST, g, c] += rows[r, g, c]
        for i in range(CONSTRAINT_ROWS.shape[0]):
            r, tier = CONSTRAINT_ROWS[i], R_TIER + CONSTRAINT_TIERS[i]
            for c in range(n):
                rows[tier, g, c] += rows[r, g, c]


class CostModel:
    """A problem's constants packed for ``evaluate_rows`` in the working precision, and its
    scratch buffers per population size (built once per cycle, reused by every call)."""

    def __init__(self, p: HorizonProblem) -> None:
        self.p = p
        dt = np.dtype(p.precision)
        self.dtype = dt
        f = p.frame
        used = f.waypoints_used
        uav = np.zeros((flight.N_UAV_ROWS, f.n_uavs))
        uav[flight.U_OX], uav[flight.U_OY] = f.origin.T
        uav[flight.U_TX], uav[flight.U_TY] = f.target.T
        uav[flight.U_NX], uav[flight.U_NY] = -f.sin, f.cos
        uav[flight.U_HX], uav[flight.U_HY] = np.cos(p.heading_rad), np.sin(p.heading_rad)
        uav[flight.U_USED] = used
        strike = np.zeros((f.n_uavs, 5)) if p.strike_target is None else p.strike_target
        uav[flight.U_GX], uav[flight.U_GY], uav[flight.U_GVX], uav[flight.U_GVY] = strike.T[:4]
        uav[flight.U_STRIKE] = strike.T[4]
        self.uav = uav.astype(dt)
        self.stations = np.ascontiguousarray(np.stack([s.T for s in f.stations]), dtype=dt)
        self.disc = _disc_rows(p.disc_lists).astype(dt)
        self.pairs = _pair_rows(*p.pairs)
        self.fixed_pairs = _pair_rows(*p.fixed_pairs)
        self.fixed_lines = fixed_lines(p.fixed, p.speed_kmps, p.lookahead_s).astype(dt)
        self.spacing_pairs = _pair_rows(*p.spacing_pairs)
        self.k = scalars(p).astype(dt)
        self.same_index = p.separation == "same_index"
        self.group = np.ascontiguousarray(p.group, dtype=np.int64)
        self.n_groups = int(self.group.max()) + 1 if self.group.size else 1
        held = p.held
        zones, edges = pack_zones(p.airspaces if held.any() else ())
        self.zones, self.edges = zones.astype(dt), edges.astype(dt)
        self.applies = np.ascontiguousarray(held.T, dtype=dt).reshape(len(p.airspaces), f.n_uavs)
        self._scratch: dict[tuple[int, int], tuple[tuple[FloatArray, ...], FloatArray]] = {}

    def scratch(self, n: int, slot: int = 0) -> tuple[tuple[FloatArray, ...], FloatArray]:
        """Buffers for a population of n, one set per thread ``slot``."""
        if (n, slot) not in self._scratch:
            m, n_uavs, dt = self.p.frame.m, self.p.n_uavs, self.dtype
            steps = int(self.p.escape_s)
            q, s = flight.vertex_count(m), flight.piece_count(m)
            qc = flight.clearance_vertex_count(m)
            buffers = (
                np.zeros((q, n_uavs, n), dt),  # vx
                np.zeros((q, n_uavs, n), dt),  # vy
                np.zeros((s, n_uavs, n), dt),  # dur
                np.zeros((s, n_uavs, n), dt),  # t0
                np.zeros((m + 2, n_uavs, n), dt),  # head_x
                np.zeros((m + 2, n_uavs, n), dt),  # head_y
                np.zeros((m + 1, n_uavs, n), dt),  # bulge
                np.zeros((n_uavs, n), dt),  # reach
                np.zeros((m + 1, n_uavs, n), dt),  # sweep
                np.zeros((n_uavs, n), dt),  # judged
                np.zeros((4, qc - 1, n_uavs, n), dt),  # lines of the clearance pieces
                np.zeros(n, dt),  # nearest
                np.zeros(n, dt),  # first
                *(np.zeros((steps, n_uavs, n), dt) for _ in range(3)),  # the escape samples
                np.zeros((flight.LEG_ROWS, n), dt),  # fly's per-leg results
                np.zeros((qc, n_uavs, n), dt),  # the clearance pieces' vertices x
                np.zeros((qc, n_uavs, n), dt),  # y
                np.zeros((qc - 1, n_uavs, n), dt),  # their durations
                np.zeros((qc - 1, n_uavs, n), dt),  # start times
                np.zeros((qc - 1, n_uavs, n), dt),  # pads
            )
            self._scratch[(n, slot)] = (buffers, np.zeros((N_ROWS, self.n_groups, n), dt))
        return self._scratch[(n, slot)]

    def rows(self, offsets: FloatArray, pool: Executor | None = None) -> FloatArray:
        """``evaluate_rows`` for offsets (n, N, m) km: the rows (N_ROWS, G, n), scratch.
        Offsets (n, G, S, m) are the N = G S UAVs in order, G groups of S (a view of the
        optimiser's positions: copied once, into the kernel's layout).

        With a ``pool``, the population's two halves are evaluated at once, one on a pool
        thread (the kernel releases the GIL): the same rows, on two cores."""
        halves = self._halves(offsets, pool)
        if len(halves) == 1:
            return halves[0]
        return np.concatenate(halves, axis=2)

    def ranked(
        self, offsets: FloatArray, pool: Executor | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """As ``rows``, only what the optimiser ranks by: cost (G, n), tiers (N_TIERS, G, n)."""
        halves = self._halves(offsets, pool)
        tiers = slice(R_TIER, R_TIER + N_TIERS)
        if len(halves) == 1:
            return halves[0][R_COST].copy(), halves[0][tiers].copy()
        return (np.concatenate([h[R_COST] for h in halves], axis=1),
                np.concatenate([h[tiers] for h in halves], axis=2))  # fmt: skip

    def _halves(self, offsets: FloatArray, pool: Executor | None) -> list[FloatArray]:
        offsets = np.asarray(offsets)
        n = offsets.shape[0]
        if pool is None or n < 2 or n * self.p.n_uavs < MIN_SPLIT_WORK:
            return [self._rows(offsets, 0)]
        half = n // 2
        first = pool.submit(self._rows, offsets[:half], 1)
        second = self._rows(offsets[half:], 0)
        return [first.result(), second]

    def _rows(self, offsets: FloatArray, slot: int) -> FloatArray:
        if offsets.ndim == 4:  # (n, G, S, m) -> (m, G, S, n) -> (m, N, n)
            y = np.ascontiguousarray(offsets.transpose(3, 1, 2, 0), dtype=self.dtype)
            y = y.reshape(y.shape[0], -1, y.shape[-1])
        else:
            y = np.ascontiguousarray(offsets.transpose(2, 1, 0), dtype=self.dtype)
        buffers, rows = self.scratch(offsets.shape[0], slot)
        evaluate_rows(
            y, self.uav, self.stations, self.disc, self.pairs, self.fixed_pairs,
            self.fixed_lines, self.spacing_pairs, self.k, self.same_index, self.group,
            self.zones, self.edges, self.applies, buffers, rows,
        )  # fmt: skip
        return rows


def scalars(p: HorizonProblem) -> FloatArray:
    lim = p.limits
    k = np.zeros(flight.N_SCALARS)
    k[flight.K_SPEED] = p.speed_kmps
    k[flight.K_RADIUS] = lim.turn_radius_km
    k[flight.K_HORIZON] = p.lookahead_s
    k[flight.K_MAX_YAW] = lim.max_yaw_rad
    k[flight.K_MIN_SEGMENT] = lim.min_segment_km
    k[flight.K_MIN_SEPARATION] = lim.min_separation_km
    k[flight.K_HALF_WIDTH] = lim.area_half_width_km
    k[flight.K_AFTER_STRIKE] = p.escape_s
    k[flight.K_SEPARATION_MARGIN] = lim.separation_margin_km
    k[flight.K_ZONE_MARGIN] = p.zone_margin_km
    k[flight.K_PAIR_AFTER_STRIKE] = p.pair_after_strike_s
    k[flight.K_SEPARATION_GROWTH] = p.separation_growth_kmps
    (k[flight.K_W_YAW], k[flight.K_W_LENGTH], k[flight.K_W_THREAT], k[flight.K_W_SEPARATION]) = (
        p.weights
    )
    return k


def pack_zones(airspaces: Sequence[Airspace]) -> tuple[FloatArray, FloatArray]:
    """The airspaces' zones as ``terms.zone_term`` reads them: rows (N_ZONE_ROWS, Z), zone z in
    airspace ``zones[Z_AIRSPACE, z]`` (the index in ``airspaces``), and every polygon's edges
    (4, E), each closed back to its first vertex."""
    rows: list[list[float]] = []
    edges: list[tuple[float, float, float, float]] = []
    for a, airspace in enumerate(airspaces):
        for z in airspace.zones:
            row = [0.0] * terms.N_ZONE_ROWS
            row[terms.Z_INCLUSION], row[terms.Z_AIRSPACE] = float(z.inclusion), float(a)
            if isinstance(z, CircleZone):
                row[terms.Z_KIND] = terms.Z_CIRCLE
                row[terms.Z_X], row[terms.Z_Y], row[terms.Z_RADIUS] = z.x_km, z.y_km, z.radius_km
                r = z.radius_km
                xs, ys = [z.x_km - r, z.x_km + r], [z.y_km - r, z.y_km + r]
            else:
                row[terms.Z_KIND] = terms.Z_POLYGON
                ring = z.vertices_km
                row[terms.Z_FIRST], row[terms.Z_COUNT] = len(edges), len(ring)
                edges += [(*ring[i], *ring[(i + 1) % len(ring)]) for i in range(len(ring))]
                xs, ys = [x for x, _ in ring], [y for _, y in ring]
            row[terms.Z_XLO], row[terms.Z_XHI] = min(xs), max(xs)
            row[terms.Z_YLO], row[terms.Z_YHI] = min(ys), max(ys)
            rows.append(row)
    zones = np.array(rows, dtype=float).reshape(-1, terms.N_ZONE_ROWS).T
    out = np.array(edges, dtype=float).reshape(-1, 4).T
    return np.ascontiguousarray(zones), np.ascontiguousarray(out)


def _disc_rows(d: DiscLists) -> FloatArray:
    rows = np.stack([d.x, d.y, d.vx, d.vy, d.missile_km, d.keepout_km, d.threat_km])
    return np.ascontiguousarray(rows.transpose(0, 2, 1))  # (rows, K', N)


def _pair_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.stack([a, b], axis=1).reshape(-1, 2), dtype=np.int64)


def fixed_lines(tracks: tuple[FixedTrack, ...], speed: float, horizon: float) -> FloatArray:
    """Fixed tracks as pieces x(t) = c + w t over [t0, t1), flown at ``speed`` from t = 0 and
    on along the last leg to ``horizon``: (F, S_f, 6), padding with t1 <= t0."""
    pieces = [_track_pieces(t, speed, horizon) for t in tracks]
    width = max((len(p) for p in pieces), default=0)
    out = np.zeros((len(tracks), width, terms.N_LINE))
    out[:, :, terms.L_T0] = 1.0  # padding: empty window
    for f, rows in enumerate(pieces):
        out[f, : len(rows)] = rows
    return out


def _track_pieces(track: FixedTrack, speed: float, horizon: float) -> list[list[float]]:
    x, y = np.asarray(track.x, float), np.asarray(track.y, float)
    rows: list[list[float]] = []
    t = 0.0
    heading = np.zeros(2)
    for i in range(len(x) - 1):
        leg = np.array([x[i + 1] - x[i], y[i + 1] - y[i]])
        length = float(np.hypot(*leg))
        if length <= TINY:
            continue
        heading = leg / length
        t1 = t + length / speed
        rows.append(_line(x[i], y[i], heading * speed, t, min(t1, horizon)))
        t = t1
        if t >= horizon:
            return rows
    # On along the last leg (or holding, for a single point) to the look-ahead.
    rows.append(_line(x[-1], y[-1], heading * speed, t, horizon))
    return rows


def _line(x: float, y: float, w: np.ndarray, t0: float, t1: float) -> list[float]:
    return [x - w[0] * t0, y - w[1] * t0, float(w[0]), float(w[1]), t0, t1]


def model_of(problem: HorizonProblem) -> CostModel:
    """The problem's packed model, built on first use (a problem lives for one cycle)."""
    model = problem.cache.get("cost_model")
    if not isinstance(model, CostModel):
        model = problem.cache["cost_model"] = CostModel(problem)
    return model


def evaluate(problem: HorizonProblem, offsets: FloatArray) -> Evaluation:
    """Cost and violation per tier of n plans, offsets (n, N, m) in km, in one compiled pass:
    over the whole problem, the subproblems of ``problem.group`` summed."""
    rows = model_of(problem).rows(offsets)
    return Evaluation(rows[R_COST].sum(axis=0), rows[R_TIER : R_TIER + N_TIERS].sum(axis=1))


def evaluate_groups(
    problem: HorizonProblem, offsets: FloatArray, pool: Executor | None = None
) -> Evaluation:
    """As ``evaluate``, per subproblem: cost (G, n), violation (N_TIERS, G, n); ``pool``: on
    two threads (``CostModel.rows``). Offsets (n, N, m), or (n, G, S, m) (``CostModel.rows``)."""
    return Evaluation(*model_of(problem).ranked(offsets, pool))


def breakdown(problem: HorizonProblem, offsets: FloatArray) -> PlanBreakdown:
    """Every term and margin of one plan, offsets (N, m) (of every subproblem, merged)."""
    rows = model_of(problem).rows(np.asarray(offsets, dtype=float)[None]).astype(float)[..., 0]
    return PlanBreakdown.merge([_breakdown_of(rows[:, g]) for g in range(rows.shape[1])])


def _breakdown_of(rows: FloatArray) -> PlanBreakdown:
    tiers = tuple(float(rows[R_TIER + i]) for i in range(N_TIERS))

    def finite(name: str) -> float:
        value = float(rows[ROW[name]])
        return float("inf") if value >= BIG / 10 else value

    return PlanBreakdown(
        cost=float(rows[R_COST]),
        violation=sum(tiers),
        tiers=tiers,
        yaw_cost=float(rows[ROW["yaw_cost"]]),
        length_cost=float(rows[ROW["length_cost"]]),
        threat_cost=float(rows[ROW["threat_cost"]]),
        separation_cost=float(rows[ROW["separation_cost"]]),
        violations={c.name: float(rows[c.row]) for c in CONSTRAINTS},
        max_yaw_deg=float(np.degrees(rows[ROW["max_yaw_rad"]])),
        max_sweep_deg=float(np.degrees(rows[ROW["max_sweep_rad"]])),
        min_segment_km=finite("min_segment_km"),
        min_threat_distance_km=finite("min_threat_km"),
        min_separation_km=finite("min_separation_km"),
        max_abs_coordinate_km=float(rows[ROW["max_coordinate_km"]]),
        min_zone_km=finite("min_zone_km"),
    )
