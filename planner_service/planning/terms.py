"""The cost terms and constraints of one RHC subproblem (eq. 1-13), each written once.

Every term is one compiled function over the whole population that computes its measure for
every candidate (a turn, a length, a clearance) and from it, in the same place, its weighted
cost (eq. 9), its violation and its margin, into rows of ``rows`` (ROW_NAMES, G, n): one block
per subproblem g, the one UAV v's terms go to being ``group[v]`` (a pair's: its first UAV's;
G = 1 for a joint problem, several when independent subproblems are searched together,
``decompose``). The fused evaluation (``cost.evaluate_rows``) calls them in turn;
``cost.breakdown`` reads the same rows for one plan. Adding a constraint is one function here,
one entry in ``CONSTRAINTS`` and its call in ``cost.evaluate_rows``.

The paths are the flown ones (``flight``): the arc from the current heading to P_1, its chord
judged with its bulge, and the run-on after T to the end of the look-ahead. The "∞" branches of
eq. 10-13 are violations (DESIGN.md decision 3), grouped in tiers that are compared in order
(``problem.TIER_NAMES``): a plan that enters a missile range loses to any that does not, however
much less it turns.

Loops run over (UAV, piece, ...) outside and over the candidates innermost, so that the
compiler vectorises them across the population (arrays are laid out with it last).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from planner_service.planning.equal_step import FloatArray
from planner_service.planning.flight import (
    BIG,
    HALF,
    K_AFTER_STRIKE,
    K_HALF_WIDTH,
    K_HORIZON,
    K_MAX_YAW,
    K_MIN_SEGMENT,
    K_MIN_SEPARATION,
    K_PAIR_AFTER_STRIKE,
    K_RADIUS,
    K_SEPARATION_GROWTH,
    K_SEPARATION_MARGIN,
    K_SPEED,
    K_W_LENGTH,
    K_W_SEPARATION,
    K_W_THREAT,
    K_W_YAW,
    K_ZONE_MARGIN,
    ONE,
    TINY,
    TWO,
    U_OX,
    U_OY,
    U_USED,
    ZERO,
    atan2,
    clearance_piece,
    flown_by_any,
)
from planner_service.planning.problem import (
    N_TIERS,
    TIER_CRITICAL,
    TIER_ESCAPE,
    TIER_SEPARATION,
    TIER_THREAT,
    TIER_TURN,
)

ROW_NAMES = (
    "cost",
    *(f"tier{i}" for i in range(N_TIERS)),
    # eq. 9's four weighted terms
    "yaw_cost",
    "length_cost",
    "threat_cost",
    "separation_cost",
    # violations, km or rad
    "reach",
    "missile",
    "escape",
    "separation",
    "keepout",
    "separation_band",
    "separation_ahead",
    "threat",
    "boundary",
    "zone",
    "yaw",
    "segment",
    # margins
    "min_threat_km",
    "min_separation_km",
    "max_yaw_rad",
    "min_segment_km",
    "max_coordinate_km",
    "max_sweep_rad",
    "min_zone_km",
)
ROW = {name: i for i, name in enumerate(ROW_NAMES)}
R_COST, R_TIER = ROW["cost"], ROW["tier0"]
R_YAW_COST, R_LENGTH_COST = ROW["yaw_cost"], ROW["length_cost"]
R_THREAT_COST, R_SEPARATION_COST = ROW["threat_cost"], ROW["separation_cost"]
R_REACH, R_MISSILE, R_SEPARATION = ROW["reach"], ROW["missile"], ROW["separation"]
R_ESCAPE = ROW["escape"]
R_KEEPOUT, R_THREAT, R_BOUNDARY = ROW["keepout"], ROW["threat"], ROW["boundary"]
R_SEPARATION_BAND, R_SEPARATION_AHEAD = ROW["separation_band"], ROW["separation_ahead"]
R_YAW, R_SEGMENT = ROW["yaw"], ROW["segment"]
R_MIN_THREAT, R_MIN_SEPARATION = ROW["min_threat_km"], ROW["min_separation_km"]
R_MAX_YAW, R_MIN_SEGMENT = ROW["max_yaw_rad"], ROW["min_segment_km"]
R_MAX_COORDINATE, R_MAX_SWEEP = ROW["max_coordinate_km"], ROW["max_sweep_rad"]
R_ZONE, R_MIN_ZONE = ROW["zone"], ROW["min_zone_km"]
N_ROWS = len(ROW_NAMES)

# Disc rows of ``disc`` (N_DISC_ROWS, K', N): each UAV's own discs (``problem.DiscLists``).
D_X, D_Y, D_VX, D_VY, D_MISSILE, D_KEEPOUT, D_THREAT = range(7)
N_DISC_ROWS = 7
# Fixed-track pieces ``lines`` (F, S_f, N_LINE): x(t) = c + w t for t0 <= t < t1.
L_CX, L_CY, L_WX, L_WY, L_T0, L_T1 = range(6)
N_LINE = 6
FOUR = TWO * TWO
# Zone rows of ``zones`` (N_ZONE_ROWS, Z) (``cost.pack_zones``): kind (Z_CIRCLE, Z_POLYGON),
# inclusion (1) or exclusion (0), its airspace, a circle's centre and radius, a polygon's edges
# ``edges[:, first : first + count]`` (rows E_X0, E_Y0, E_X1, E_Y1).
# Z_XLO .. Z_YHI: its bounding box (the broad phase of ``zone_term``).
Z_KIND, Z_INCLUSION, Z_AIRSPACE, Z_X, Z_Y, Z_RADIUS, Z_FIRST, Z_COUNT = range(8)
Z_XLO, Z_XHI, Z_YLO, Z_YHI = range(8, 12)
N_ZONE_ROWS = 12
ZONE_NEAR_KM = ONE
"""``min_zone_km`` is exact below this (beyond the margin and pads); an exclusion zone whose box is
further than that from every candidate's piece is skipped for that piece (its violation is 0)."""
Z_CIRCLE, Z_POLYGON = 0, 1
E_X0, E_Y0, E_X1, E_Y1 = range(4)


@dataclass(frozen=True)
class Constraint:
    name: str
    tier: int
    row: int
    what: str


CONSTRAINTS = (
    Constraint("reach", TIER_CRITICAL, R_REACH, "a waypoint cannot be flown to (turn circle)"),
    Constraint("missile", TIER_CRITICAL, R_MISSILE, "inside an enemy's missile range"),
    Constraint("escape", TIER_ESCAPE, R_ESCAPE, "an enemy turning now could reach it"),
    Constraint("separation", TIER_SEPARATION, R_SEPARATION, "own UAVs closer than d_min"),
    Constraint("keepout", TIER_SEPARATION, R_KEEPOUT, "inside a loitering aircraft's circle"),
    Constraint("separation_band", TIER_THREAT, R_SEPARATION_BAND, "within d_min's margin"),
    Constraint("separation_ahead", TIER_THREAT, R_SEPARATION_AHEAD, "within the grown margin"),
    Constraint("threat", TIER_THREAT, R_THREAT, "inside a threat radius (eq. 5)"),
    Constraint("boundary", TIER_THREAT, R_BOUNDARY, "outside the mission area (eq. 3)"),
    Constraint("zone", TIER_THREAT, R_ZONE, "inside a no-fly zone / outside the inclusion zones"),
    Constraint("yaw", TIER_TURN, R_YAW, "turn above the yaw limit (eq. 1)"),
    Constraint("segment", TIER_TURN, R_SEGMENT, "segment below S_min (eq. 2)"),
)
COST_ROWS = np.array([R_YAW_COST, R_LENGTH_COST, R_THREAT_COST, R_SEPARATION_COST])
CONSTRAINT_ROWS = np.array([c.row for c in CONSTRAINTS])
CONSTRAINT_TIERS = np.array([c.tier for c in CONSTRAINTS])
MIN_ROWS = np.array([R_MIN_THREAT, R_MIN_SEPARATION, R_MIN_SEGMENT, R_MIN_ZONE])


# -- P_1 reachable (the flown model's own precondition) ------------------------------------
@numba.njit(cache=True, error_model="numpy")
def reach_term(reach: FloatArray, group: np.ndarray, rows: FloatArray) -> None:
    """How far waypoints are inside the turn circle (or behind within 2R), summed."""
    n_uavs, n = reach.shape
    for v in range(n_uavs):
        g = group[v]
        for c in range(n):
            rows[R_REACH, g, c] += max(reach[v, c], ZERO)


# -- eq. 4, 5, 12: discs (threats, missile ranges, loiter circles) -------------------------
@numba.njit(cache=True, error_model="numpy")
def disc_term(
    vx: FloatArray,
    vy: FloatArray,
    dur: FloatArray,
    t0: FloatArray,
    pad: FloatArray,
    judged: FloatArray,  # (N, n): no piece after the strike counts
    uav: FloatArray,
    disc: FloatArray,
    k: FloatArray,
    group: np.ndarray,  # (N,): the subproblem of each UAV (``decompose``), a row block each
    rows: FloatArray,
    dist: FloatArray,  # scratch (n,)
    first: FloatArray,  # scratch (n,)
) -> None:
    """Closest distance of every flown piece to every disc of its UAV, the disc moving at its
    velocity while the UAV flies the piece (relative motion is a straight line, so eq. 4's
    clamped foot point applies to it: u = -(r · s) / |s|² in [0, 1]), less the piece's pad;
    pieces only up to the strike (``flight``). The pieces are the clearance pieces
    (``flight.turn_chords``: a wide turn onto the plan as chords). From it: eq. 12's cost
    r_j / d on the paper's segments (each the arc and the tangent of one leg), and on every
    piece the excess over each radius."""
    n_pieces, n_uavs, n = dur.shape
    w_threat, min_sep, band = k[K_W_THREAT], k[K_MIN_SEPARATION], k[K_SEPARATION_MARGIN]
    # What does not depend on the disc, once per piece and candidate: the piece's own motion,
    # how much of it is flown before the UAV's judged time, whether it is judged at all.
    step_x = np.empty((n_pieces, n), dtype=dur.dtype)
    step_y = np.empty((n_pieces, n), dtype=dur.dtype)
    flown = np.empty((n_pieces, n), dtype=dur.dtype)
    live = np.empty(n_pieces, dtype=np.bool_)
    for v in range(n_uavs):
        g = group[v]
        used = int(uav[U_USED, v])
        for i in range(n_pieces):
            # An arc's piece that no candidate flies (a narrow turn's chords) is skipped.
            live[i] = not clearance_piece(i, n_pieces)[1] or flown_by_any(dur, i, v)
            for c in range(n):
                t, d_t = t0[i, v, c], dur[i, v, c]
                step_x[i, c] = vx[i + 1, v, c] - vx[i, v, c]
                step_y[i, c] = vy[i + 1, v, c] - vy[i, v, c]
                flown[i, c] = min(max((judged[v, c] - t) / max(d_t, TINY), ZERO), ONE)
        for j in range(disc.shape[1]):
            x0, y0 = disc[D_X, j, v], disc[D_Y, j, v]
            wx, wy = disc[D_VX, j, v], disc[D_VY, j, v]
            missile, keepout = disc[D_MISSILE, j, v], disc[D_KEEPOUT, j, v]
            threat = disc[D_THREAT, j, v]
            if missile <= ZERO and keepout <= ZERO and threat <= ZERO:
                continue  # padding
            first[:] = BIG  # the nearest over the leg's arc so far
            for i in range(n_pieces):
                if not live[i]:
                    continue
                leg, on_arc = clearance_piece(i, n_pieces)
                for c in range(n):
                    t, d_t = t0[i, v, c], dur[i, v, c]
                    rx = vx[i, v, c] - (x0 + wx * t)
                    ry = vy[i, v, c] - (y0 + wy * t)
                    sx = step_x[i, c] - wx * d_t
                    sy = step_y[i, c] - wy * d_t
                    ss = max(sx * sx + sy * sy, TINY)
                    u = min(max(-(rx * sx + ry * sy) / ss, ZERO), flown[i, c])
                    ex, ey = rx + u * sx, ry + u * sy
                    d = np.sqrt(ex * ex + ey * ey) - pad[i, v, c]
                    # An arc's piece flown for no time is a point the next piece starts from.
                    judge = t < judged[v, c] and (not on_arc or d_t > ZERO)
                    dist[c] = d if judge else BIG
                if missile > ZERO:
                    for c in range(n):
                        rows[R_MISSILE, g, c] += max(missile - dist[c], ZERO)
                if keepout > ZERO:
                    for c in range(n):
                        hard, soft = _shortfall(keepout, band, dist[c])
                        rows[R_KEEPOUT, g, c] += hard
                        rows[R_SEPARATION_BAND, g, c] += soft
                        clear = dist[c] - keepout + min_sep
                        rows[R_MIN_SEPARATION, g, c] = min(rows[R_MIN_SEPARATION, g, c], clear)
                if threat <= ZERO:
                    continue
                for c in range(n):
                    rows[R_THREAT, g, c] += max(threat - dist[c], ZERO)
                    rows[R_MIN_THREAT, g, c] = min(rows[R_MIN_THREAT, g, c], dist[c])
                if leg < 0 or leg > used:
                    continue  # the run-on after T, and unused segments, cost nothing
                if on_arc:
                    for c in range(n):
                        first[c] = min(first[c], dist[c])
                else:  # the paper's segment: the leg's arc and tangent together
                    weight = w_threat * threat
                    for c in range(n):
                        rows[R_THREAT_COST, g, c] += weight / max(min(dist[c], first[c]), TINY)
                        first[c] = BIG


# -- the next seconds against an enemy that turns toward us now ---------------------------------
@numba.njit(cache=True, error_model="numpy")
def escape_term(
    px: FloatArray,  # (steps, N, n): the flown path at t = 1, 2, .. s (flight.sample_positions)
    py: FloatArray,
    pad: FloatArray,
    judged: FloatArray,
    uav: FloatArray,
    disc: FloatArray,
    k: FloatArray,
    group: np.ndarray,
    rows: FloatArray,
) -> None:
    """Enemies change course without warning, and the constant-velocity prediction the other
    disc terms use says nothing of it. For the first ``escape`` seconds of the plan, at every
    second t, the UAV must be beyond an enemy's missile range of everywhere that enemy could be
    by then if it turned toward it now: |p(t) - e_0| >= r_missile + v_e t, with e_0 where it is
    now and v_e its speed (or ours, if it is slower). The vehicle flies the plan for a cycle
    before the next one sees the turn, and it cannot outrun an enemy as fast as itself once it
    is pointed at it: this keeps it from closing in where a turn would trap it."""
    steps, n_uavs, n = px.shape
    speed, radius = k[K_SPEED], k[K_RADIUS]
    for v in range(n_uavs):
        g = group[v]
        ox, oy = uav[U_OX, v], uav[U_OY, v]
        for j in range(disc.shape[1]):
            missile = disc[D_MISSILE, j, v]
            if missile <= ZERO:
                continue
            x0, y0 = disc[D_X, j, v], disc[D_Y, j, v]
            reach_speed = max(np.sqrt(disc[D_VX, j, v] ** 2 + disc[D_VY, j, v] ** 2), speed)
            # Broad phase (exact): a sample at t is within V t of O plus its chord's bulge
            # (at most 2R) and less its pad (as much): an enemy further from O than it can
            # reach in ``steps`` seconds, plus that, adds nothing for any candidate.
            gap = np.sqrt((ox - x0) ** 2 + (oy - y0) ** 2)
            if gap > missile + (speed + reach_speed) * steps + FOUR * radius + ONE:
                continue
            for step in range(steps):
                t = ONE * (step + 1)
                limit = missile + reach_speed * t
                for c in range(n):
                    dx, dy = px[step, v, c] - x0, py[step, v, c] - y0
                    d = np.sqrt(dx * dx + dy * dy) - pad[step, v, c]
                    excess = max(limit - d, ZERO)
                    rows[R_ESCAPE, g, c] += excess if t < judged[v, c] else ZERO


# -- eq. 6 at equal time (decision 6), over the flown pieces --------------------------------
@numba.njit(cache=True, error_model="numpy")
def piece_lines(vx: FloatArray, vy: FloatArray, dur: FloatArray, t0: FloatArray,
                lines: FloatArray) -> None:  # fmt: skip
    """Each piece as x(t) = c + w t over [t0, t0 + dur): lines (4, S, N, n) = cx, cy, wx, wy."""
    n_pieces, n_uavs, n = dur.shape
    for i in range(n_pieces):
        for v in range(n_uavs):
            for c in range(n):
                d_t = dur[i, v, c]
                inv = ONE / d_t if d_t > TINY else ZERO
                wx = (vx[i + 1, v, c] - vx[i, v, c]) * inv
                wy = (vy[i + 1, v, c] - vy[i, v, c]) * inv
                lines[0, i, v, c] = vx[i, v, c] - wx * t0[i, v, c]
                lines[1, i, v, c] = vy[i, v, c] - wy * t0[i, v, c]
                lines[2, i, v, c] = wx
                lines[3, i, v, c] = wy


@numba.njit(cache=True, error_model="numpy")
def separation_term(
    lines: FloatArray,
    dur: FloatArray,
    t0: FloatArray,
    pad: FloatArray,
    judged: FloatArray,  # (N, n): the strike + escape_s (``flight``), or BIG
    pairs: np.ndarray,
    fixed_pairs: np.ndarray,
    fixed_lines: FloatArray,
    k: FloatArray,
    group: np.ndarray,
    rows: FloatArray,
    nearest: FloatArray,  # scratch (n,)
) -> None:
    """Closest approach at equal time of every pair within the look-ahead H: for every two
    pieces flown at a common time, the closed-form CPA of two straight lines (BlueSky's
    state-based detector: t_cpa = -(r · v) / |v|², clamped to the common window), less the
    pieces' pads. Planned UAVs against each other and against the fixed tracks. The pieces are
    the clearance pieces (``flight.turn_chords``: a wide turn onto the plan as four chords).

    A pair is judged only while both fly their plans: up to the earlier strike plus
    ``pair_after_strike_s`` (K_PAIR_AFTER_STRIKE; a fixed track, up to the planned UAV's). A UAV
    whose strike is done is planned to a holding point from the next cycle on, with the others
    in view, so the rest of its polyline, which runs on through its target, is never flown. The
    discs keep the longer escape_s after the strike, since enemies do not give way. Judged to
    the end, two hunters of one target kept clear of each other's paths beyond the strike that
    ends both hunts, and looped away from it (``docs/reliability.md``).

    The band above d_min grows with the time ahead t: d_min + margin + g t, g =
    ``separation_growth_kmps`` (``_grown``; the growth adds at most the margin again). Every
    cycle replans both UAVs, so the further ahead a planned clearance, the less either will
    fly it; judged alike at every t, two UAVs closing head-on each planned to give way later,
    every cycle, until they could not (``docs/reliability.md`` "Own separation ahead")."""
    n_pieces, n_uavs, n = dur.shape
    horizon, min_sep, band = k[K_HORIZON], k[K_MIN_SEPARATION], k[K_SEPARATION_MARGIN]
    growth = k[K_SEPARATION_GROWTH]
    ahead = np.empty_like(nearest)  # per candidate: the least clearance less the growth
    # When a pair stops counting, per UAV and candidate: BIG for one that does not strike.
    until = np.minimum(judged - k[K_AFTER_STRIKE] + k[K_PAIR_AFTER_STRIKE], judged)
    # When each piece starts at the earliest and ends at the latest over the population: two
    # pieces that no candidate flies at a common time within H need no window at all (most of
    # them: piece i of one path overlaps a few pieces of the other).
    first = np.empty((n_pieces, n_uavs))
    last = np.empty((n_pieces, n_uavs))
    for i in range(n_pieces):
        for v in range(n_uavs):
            lo, hi = BIG, -BIG
            for c in range(n):
                lo = min(lo, t0[i, v, c])
                hi = max(hi, t0[i, v, c] + dur[i, v, c])
            first[i, v], last[i, v] = lo, min(hi, horizon)
            if not flown_by_any(dur, i, v):
                first[i, v] = BIG  # an empty chord (``flight.turn_chords``): never judged
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        nearest[:] = BIG
        ahead[:] = BIG
        for i in range(n_pieces):
            for j in range(n_pieces):
                if max(first[i, a], first[j, b]) > min(last[i, a], last[j, b]):
                    continue  # never flown at a common time by any candidate
                for c in range(n):
                    lo = max(t0[i, a, c], t0[j, b, c])
                    hi = min(t0[i, a, c] + dur[i, a, c], t0[j, b, c] + dur[j, b, c], horizon,
                             until[a, c], until[b, c])  # fmt: skip
                    dvx = lines[2, i, a, c] - lines[2, j, b, c]
                    dvy = lines[3, i, a, c] - lines[3, j, b, c]
                    rx = lines[0, i, a, c] - lines[0, j, b, c] + dvx * lo
                    ry = lines[1, i, a, c] - lines[1, j, b, c] + dvy * lo
                    vv = max(dvx * dvx + dvy * dvy, TINY)
                    t = min(max(-(rx * dvx + ry * dvy) / vv, ZERO), max(hi - lo, ZERO))
                    ex, ey = rx + dvx * t, ry + dvy * t
                    pads = pad[i, a, c] + pad[j, b, c]
                    d = np.sqrt(ex * ex + ey * ey) - pads
                    d = d if hi >= lo else BIG  # never flown at the same time
                    nearest[c] = min(nearest[c], d)
                    late = _grown(rx, ry, dvx, dvy, vv, lo, hi, growth) - pads
                    ahead[c] = min(ahead[c], late if hi >= lo else BIG)
        _close_pair(nearest, ahead, min_sep, band, group[a], rows)
    for p in range(fixed_pairs.shape[0]):
        a, f = fixed_pairs[p, 0], fixed_pairs[p, 1]
        nearest[:] = BIG
        ahead[:] = BIG
        for j in range(fixed_lines.shape[1]):
            fcx, fcy = fixed_lines[f, j, L_CX], fixed_lines[f, j, L_CY]
            fwx, fwy = fixed_lines[f, j, L_WX], fixed_lines[f, j, L_WY]
            ft0, ft1 = fixed_lines[f, j, L_T0], min(fixed_lines[f, j, L_T1], horizon)
            if ft1 <= ft0:
                continue  # padding
            for i in range(n_pieces):
                if max(first[i, a], ft0) > min(last[i, a], ft1):
                    continue
                for c in range(n):
                    lo = max(t0[i, a, c], ft0)
                    hi = min(t0[i, a, c] + dur[i, a, c], ft1, until[a, c])
                    dvx, dvy = lines[2, i, a, c] - fwx, lines[3, i, a, c] - fwy
                    rx = lines[0, i, a, c] - fcx + dvx * lo
                    ry = lines[1, i, a, c] - fcy + dvy * lo
                    vv = max(dvx * dvx + dvy * dvy, TINY)
                    t = min(max(-(rx * dvx + ry * dvy) / vv, ZERO), max(hi - lo, ZERO))
                    ex, ey = rx + dvx * t, ry + dvy * t
                    d = np.sqrt(ex * ex + ey * ey) - pad[i, a, c]
                    d = d if hi >= lo else BIG
                    nearest[c] = min(nearest[c], d)
                    late = _grown(rx, ry, dvx, dvy, vv, lo, hi, growth) - pad[i, a, c]
                    ahead[c] = min(ahead[c], late if hi >= lo else BIG)
        _close_pair(nearest, ahead, min_sep, band, group[a], rows)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _grown(
    rx: float, ry: float, dvx: float, dvy: float, vv: float, lo: float, hi: float, growth: float
) -> float:
    """min over the window of |r + v τ| - g (lo + τ), τ in [0, hi - lo]: the clearance less a
    band that grows at g km/s with the time ahead. Convex in τ; its minimum is where the range
    rate equals g: with q = |r × v| / |v| the miss distance and ρ = g / |v| < 1, at
    τ* = -(r · v) / |v|² + q ρ / (|v| sqrt(1 - ρ²)) (the CPA when g = 0); for ρ >= 1 the range
    never grows faster than the band, so at the window's end."""
    span = max(hi - lo, ZERO)
    speed = np.sqrt(vv)
    if growth >= speed:
        tau = span
    else:
        ratio = growth / speed
        miss = abs(rx * dvy - ry * dvx) / speed
        tau = -(rx * dvx + ry * dvy) / vv + miss * ratio / (speed * np.sqrt(ONE - ratio * ratio))
        tau = min(max(tau, ZERO), span)
    ex, ey = rx + dvx * tau, ry + dvy * tau
    return np.sqrt(ex * ex + ey * ey) - growth * (lo + tau)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _shortfall(limit: float, band: float, clear: float) -> tuple[float, float]:
    """How far ``clear`` falls short of ``limit``, split at limit - band (the hard d_min):
    (inside it, inside the band above it)."""
    hard = max(limit - band - clear, ZERO)
    return hard, max(limit - clear, ZERO) - hard


@numba.njit(cache=True, error_model="numpy", inline="always")
def _close_pair(
    nearest: FloatArray, ahead: FloatArray, min_sep: float, band: float, g: int,
    rows: FloatArray,
) -> None:  # fmt: skip
    """A pair's violation split at the hard d_min: inside it in the separation tier; the band
    above it a tier lower (with the threat radii and the area), and in that tier too, what the
    band's growth with the time ahead adds (``ahead``: the least clearance less that growth)."""
    for c in range(nearest.shape[0]):
        hard, soft = _shortfall(min_sep, band, nearest[c])
        rows[R_SEPARATION, g, c] += hard
        rows[R_SEPARATION_BAND, g, c] += soft
        grown = max(min_sep - ahead[c], ZERO) - max(min_sep - nearest[c], ZERO)
        rows[R_SEPARATION_AHEAD, g, c] += min(max(grown, ZERO), band)
        rows[R_MIN_SEPARATION, g, c] = min(rows[R_MIN_SEPARATION, g, c], nearest[c])


@numba.njit(cache=True, error_model="numpy")
def same_index_separation_term(
    vx: FloatArray, vy: FloatArray, uav: FloatArray, pairs: np.ndarray, k: FloatArray,
    group: np.ndarray, rows: FloatArray, nearest: FloatArray,
) -> None:  # fmt: skip
    """The paper's literal eq. 6 (``separation: same_index``): d(P_vi, P_ui) >= d_min over the
    waypoints both use."""
    n = vx.shape[2]
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        shared = min(int(uav[U_USED, a]), int(uav[U_USED, b]))
        nearest[:] = BIG
        for i in range(1, shared + 1):
            at = 2 * i  # the vertex of P_i
            for c in range(n):
                dx, dy = vx[at, a, c] - vx[at, b, c], vy[at, a, c] - vy[at, b, c]
                nearest[c] = min(nearest[c], np.sqrt(dx * dx + dy * dy))
        _close_pair(nearest, nearest, k[K_MIN_SEPARATION], k[K_SEPARATION_MARGIN], group[a], rows)


# -- eq. 13: the spacing cost at equal indices ------------------------------------------------
@numba.njit(cache=True, error_model="numpy")
def spacing_term(
    vx: FloatArray, vy: FloatArray, uav: FloatArray, pairs: np.ndarray, k: FloatArray,
    group: np.ndarray, rows: FloatArray,
) -> None:  # fmt: skip
    """Eq. 13's finite branch, Σ over ordered pairs (v, u) and the waypoints i both use of
    d_min / d(P_vi, P_ui): a soft incentive to spread out. What keeps aircraft apart is the
    separation constraint, judged at equal time."""
    n = vx.shape[2]
    weight = TWO * k[K_MIN_SEPARATION] * k[K_W_SEPARATION]  # (v, u) and (u, v)
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        g = group[a]
        shared = min(int(uav[U_USED, a]), int(uav[U_USED, b]))
        for i in range(1, shared + 1):
            at = 2 * i  # the vertex of P_i
            for c in range(n):
                dx, dy = vx[at, a, c] - vx[at, b, c], vy[at, a, c] - vy[at, b, c]
                rows[R_SEPARATION_COST, g, c] += weight / max(np.sqrt(dx * dx + dy * dy), TINY)


# -- eq. 1, 10: the turn at each waypoint -------------------------------------------------------
@numba.njit(cache=True, error_model="numpy")
def yaw_term(vx: FloatArray, vy: FloatArray, uav: FloatArray, k: FloatArray,
             group: np.ndarray, rows: FloatArray) -> None:  # fmt: skip
    """Eq. 1 as the paper writes it, on the plan: |Δφ| at P_1 .. P_m (those in use) between the
    chords P_i-1 P_i and P_i P_i+1 (P_0 = O), Δφ = atan2(|in × out|, in · out). What the vehicle
    turns on the way is flown by ``flight`` and judged by the other terms; this is the paper's
    limit on the plan itself, which the referee checks on every accepted mission."""
    n_uavs, n = vx.shape[1], vx.shape[2]
    w_yaw, max_yaw = k[K_W_YAW], k[K_MAX_YAW]
    for v in range(n_uavs):
        g = group[v]
        for i in range(1, int(uav[U_USED, v]) + 1):
            at = 2 * i  # the vertex of P_i
            for c in range(n):
                ix, iy = vx[at, v, c] - vx[at - 2, v, c], vy[at, v, c] - vy[at - 2, v, c]
                ox, oy = vx[at + 2, v, c] - vx[at, v, c], vy[at + 2, v, c] - vy[at, v, c]
                turn = atan2(abs(ix * oy - iy * ox), ix * ox + iy * oy)
                rows[R_YAW_COST, g, c] += w_yaw * turn
                rows[R_YAW, g, c] += max(turn - max_yaw, ZERO)
                rows[R_MAX_YAW, g, c] = max(rows[R_MAX_YAW, g, c], turn)


# -- eq. 2, 11: segment lengths --------------------------------------------------------------
@numba.njit(cache=True, error_model="numpy")
def segment_term(
    vx: FloatArray, vy: FloatArray, dur: FloatArray, uav: FloatArray, k: FloatArray,
    group: np.ndarray, rows: FloatArray,
) -> None:  # fmt: skip
    """S_i = |P_i-1 P_i| for the segments in use, >= S_min where the UAV has waypoints
    (decision 8 exempts a lone O -> T); the length cost counts each segment as flown (its arc
    and tangent)."""
    n_uavs, n = dur.shape[1], dur.shape[2]
    w_len, s_min, speed = k[K_W_LENGTH], k[K_MIN_SEGMENT], k[K_SPEED]
    for v in range(n_uavs):
        g = group[v]
        used = int(uav[U_USED, v])
        for i in range(used + 1):
            start, end = 2 * i, 2 * i + 2  # P_i, P_i+1 (T after the last in use)
            for c in range(n):
                flown = dur[start, v, c] + dur[start + 1, v, c]
                rows[R_LENGTH_COST, g, c] += w_len * flown * speed
            if used == 0:
                continue
            for c in range(n):
                dx = vx[end, v, c] - vx[start, v, c]
                dy = vy[end, v, c] - vy[start, v, c]
                chord = np.sqrt(dx * dx + dy * dy)
                rows[R_SEGMENT, g, c] += max(s_min - chord, ZERO)
                rows[R_MIN_SEGMENT, g, c] = min(rows[R_MIN_SEGMENT, g, c], chord)


# -- eq. 3: the mission area -------------------------------------------------------------------
@numba.njit(cache=True, error_model="numpy")
def boundary_term(
    vx: FloatArray, vy: FloatArray, t0: FloatArray, bulge: FloatArray, judged: FloatArray,
    uav: FloatArray, k: FloatArray, group: np.ndarray, rows: FloatArray,
) -> None:  # fmt: skip
    """|x|, |y| <= half width at P_1 .. P_m in use, and on every arc (its chord's ends plus its
    bulge), up to the strike: the box is convex, so the straight pieces between those points
    stay inside too."""
    n_uavs, n = bulge.shape[1], bulge.shape[2]
    half = k[K_HALF_WIDTH]
    for v in range(n_uavs):
        g = group[v]
        for leg in range(int(uav[U_USED, v]) + 1):
            for at in (2 * leg, 2 * leg + 1):  # the arc's start (P_leg, or O) and its end A
                for c in range(n):
                    pad = bulge[leg, v, c] if t0[at, v, c] < judged[v, c] else -BIG
                    ax, ay = abs(vx[at, v, c]) + pad, abs(vy[at, v, c]) + pad
                    rows[R_BOUNDARY, g, c] += max(ax - half, ZERO) + max(ay - half, ZERO)
                    rows[R_MAX_COORDINATE, g, c] = max(rows[R_MAX_COORDINATE, g, c], ax, ay)


# -- no-fly zones (issue 12): exclusions and inclusions, on the clearance pieces ----------------
@numba.njit(cache=True, error_model="numpy", inline="always")
def _to_segment(px: float, py: float, x0: float, y0: float, ex: float, ey: float) -> float:
    """Distance from p to the segment from (x0, y0) along (ex, ey) (clamped foot point)."""
    ll = max(ex * ex + ey * ey, TINY)
    u = min(max(((px - x0) * ex + (py - y0) * ey) / ll, ZERO), ONE)
    dx, dy = px - x0 - u * ex, py - y0 - u * ey
    return np.sqrt(dx * dx + dy * dy)


@numba.njit(cache=True, error_model="numpy")
def zone_term(
    vx: FloatArray,
    vy: FloatArray,
    dur: FloatArray,
    t0: FloatArray,
    pad: FloatArray,
    judged: FloatArray,
    zones: FloatArray,  # (N_ZONE_ROWS, Z)
    edges: FloatArray,  # (4, E): every polygon's edges
    applies: FloatArray,  # (A, N): 1 where airspace a holds UAV v
    k: FloatArray,
    group: np.ndarray,
    rows: FloatArray,
) -> None:
    """No-fly zones (``swarm_common.zones``, the MAVLink fence's semantics): a UAV must stay
    outside every exclusion zone and, in an airspace with inclusion zones, inside one of them,
    for each airspace that holds it. Judged like the discs: on the clearance pieces (the turn
    onto the plan as chords, each with its pad p for the arc's bulge), each piece cut at the
    UAV's judged time (the strike), with the planned clearance μ = ``zone_margin_km``. Per piece
    AB and zone Z, with sd the signed distance to Z's boundary (negative inside):

    - exclusion: δ = min_{q ∈ AB} sd(q) when AB stays outside Z (for a polygon, the closest
      approach of AB to Z's edges), and -max(depth(A), depth(B), depth(M)) once AB enters Z,
      depth = -sd where inside, 0 elsewhere, M the middle of the stretch of AB inside Z (between
      the first and last edge crossings, or AB's ends inside Z: exact for a convex polygon, a
      lower bound of the deepest point for a non-convex one); violation max(μ + p - δ, 0);
    - inclusion: ε = max_{q ∈ AB} sd(q) when AB does not cross Z's boundary (inside: minus the
      closest approach to the edges; outside: the further end), max(sd(A), sd(B), sd(M), 0) when
      it does (M the middle of the stretch outside); violation max(ε + μ + p, 0), the least
      over the airspace's inclusions.
    A circle's are exact: δ = |c - foot| - r, ε = max(|A - c|, |B - c|) - r. Every measure is
    continuous in the path (it is 0 where AB touches the boundary, from either side), so the
    optimiser can descend it, and zero exactly when the piece keeps μ + p clear. Polygons may be
    non-convex: AB is tested against every edge (a crossing between its ends counts), and
    inside by the even-odd rule.

    Tier: with the area's boundary (``TIER_THREAT``): a fixed region of airspace the vehicle
    must not enter, like the edge of the area; breaking it loses no aircraft (unlike a missile
    range or a d_min), so it is traded below those, and above the turn limits the vehicle
    absorbs. ``min_zone_km``: the least clearance μ-free (sd or -ε, less the pad), exact when
    under ZONE_NEAR_KM + μ + p; an airspace without zones costs nothing (no loop runs)."""
    n_pieces, n_uavs, n = dur.shape
    n_zones, n_air = zones.shape[1], applies.shape[0]
    if n_zones == 0:
        return
    margin = k[K_ZONE_MARGIN]
    dt = dur.dtype
    ax = np.empty((n_pieces, n), dtype=dt)
    ay = np.empty((n_pieces, n), dtype=dt)
    bx = np.empty((n_pieces, n), dtype=dt)
    by = np.empty((n_pieces, n), dtype=dt)
    judge = np.empty((n_pieces, n), dtype=dt)  # 1: the piece is judged (flown before the strike)
    box = np.empty((4, n_pieces), dtype=dt)  # each piece's box over the candidates, padded
    live = np.empty(n_pieces, dtype=np.bool_)
    best = np.empty((n_pieces, n), dtype=dt)  # inclusions: the least violation over them
    clear = np.empty((n_pieces, n), dtype=dt)  # and the largest clearance
    sd = np.empty(n, dtype=dt)
    work = np.empty((10, n), dtype=dt)
    for v in range(n_uavs):
        g = group[v]
        held = False
        for a in range(n_air):
            held = held or applies[a, v] > ZERO
        if not held:
            continue
        for i in range(n_pieces):
            on_arc = clearance_piece(i, n_pieces)[1]
            live[i] = not on_arc or flown_by_any(dur, i, v)
            for c in range(n):
                t, d_t = t0[i, v, c], dur[i, v, c]
                f = min(max((judged[v, c] - t) / max(d_t, TINY), ZERO), ONE)
                x0, y0 = vx[i, v, c], vy[i, v, c]
                ax[i, c], ay[i, c] = x0, y0
                bx[i, c] = x0 + f * (vx[i + 1, v, c] - x0)
                by[i, c] = y0 + f * (vy[i + 1, v, c] - y0)
                judge[i, c] = ONE if t < judged[v, c] and (not on_arc or d_t > ZERO) else ZERO
            lo_x, hi_x, lo_y, hi_y, grow = BIG, -BIG, BIG, -BIG, ZERO
            for c in range(n):
                lo_x = min(lo_x, min(ax[i, c], bx[i, c]))
                hi_x = max(hi_x, max(ax[i, c], bx[i, c]))
                lo_y = min(lo_y, min(ay[i, c], by[i, c]))
                hi_y = max(hi_y, max(ay[i, c], by[i, c]))
                grow = max(grow, pad[i, v, c])
            grow = grow + margin + ZONE_NEAR_KM
            box[0, i], box[1, i] = lo_x - grow, hi_x + grow
            box[2, i], box[3, i] = lo_y - grow, hi_y + grow
        for a in range(n_air):
            if applies[a, v] <= ZERO:
                continue
            inclusions = False
            for z in range(n_zones):
                inclusions = inclusions or (
                    int(zones[Z_AIRSPACE, z]) == a and zones[Z_INCLUSION, z] > ZERO
                )
            if inclusions:
                best[:] = BIG
                clear[:] = -BIG
            for z in range(n_zones):
                if int(zones[Z_AIRSPACE, z]) != a:
                    continue
                inclusion = zones[Z_INCLUSION, z] > ZERO
                for i in range(n_pieces):
                    if not live[i]:
                        continue
                    if not inclusion and (
                        zones[Z_XLO, z] > box[1, i] or zones[Z_XHI, z] < box[0, i]
                        or zones[Z_YLO, z] > box[3, i] or zones[Z_YHI, z] < box[2, i]
                    ):  # fmt: skip
                        continue  # no candidate's piece comes near: nothing to add
                    if zones[Z_KIND, z] == Z_CIRCLE:
                        x0, y0, r = zones[Z_X, z], zones[Z_Y, z], zones[Z_RADIUS, z]
                        _circle_measure(ax[i], ay[i], bx[i], by[i], x0, y0, r, inclusion, sd)
                    else:
                        first, count = int(zones[Z_FIRST, z]), int(zones[Z_COUNT, z])
                        _polygon_measure(ax[i], ay[i], bx[i], by[i], edges, first, count,
                                         inclusion, sd, work)  # fmt: skip
                    if inclusion:
                        for c in range(n):
                            p = pad[i, v, c]
                            best[i, c] = min(best[i, c], max(sd[c] + margin + p, ZERO))
                            clear[i, c] = max(clear[i, c], -sd[c] - p)
                        continue
                    for c in range(n):
                        p = pad[i, v, c]
                        on = judge[i, c] > ZERO
                        rows[R_ZONE, g, c] += max(margin + p - sd[c], ZERO) if on else ZERO
                        gap = sd[c] - p if on else BIG
                        rows[R_MIN_ZONE, g, c] = min(rows[R_MIN_ZONE, g, c], gap)
            if not inclusions:
                continue
            for i in range(n_pieces):
                if not live[i]:
                    continue
                for c in range(n):
                    on = judge[i, c] > ZERO
                    rows[R_ZONE, g, c] += best[i, c] if on else ZERO
                    gap = clear[i, c] if on else BIG
                    rows[R_MIN_ZONE, g, c] = min(rows[R_MIN_ZONE, g, c], gap)


@numba.njit(cache=True, error_model="numpy")
def _circle_measure(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray, x0: float,
                    y0: float, radius: float, inclusion: bool, sd: FloatArray) -> None:  # fmt: skip
    """``zone_term``'s δ (exclusion) or ε (inclusion) of each candidate's piece AB."""
    for c in range(sd.shape[0]):
        if inclusion:
            da = np.sqrt((ax[c] - x0) ** 2 + (ay[c] - y0) ** 2)
            db = np.sqrt((bx[c] - x0) ** 2 + (by[c] - y0) ** 2)
            sd[c] = max(da, db) - radius
        else:
            sd[c] = _to_segment(x0, y0, ax[c], ay[c], bx[c] - ax[c], by[c] - ay[c]) - radius


@numba.njit(cache=True, error_model="numpy")
def _polygon_measure(
    ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray, edges: FloatArray,
    first: int, count: int, inclusion: bool, sd: FloatArray, work: FloatArray,
) -> None:  # fmt: skip
    """``zone_term``'s δ (exclusion) or ε (inclusion) of each candidate's piece AB against one
    polygon: a pass over the edges for AB's closest approach to them, A's and B's distances and
    insideness (even-odd), and where AB crosses edges (the first and last crossing, s along AB);
    then one for M, the middle of the stretch inside (exclusion) or outside (inclusion)."""
    n = sd.shape[0]
    d_seg, d_a, d_b, in_a, in_b = work[0], work[1], work[2], work[3], work[4]
    s_lo, s_hi, d_m, in_m, crossed = work[5], work[6], work[7], work[8], work[9]
    for c in range(n):
        d_seg[c], d_a[c], d_b[c], d_m[c] = BIG, BIG, BIG, BIG
        in_a[c], in_b[c], in_m[c], crossed[c] = ZERO, ZERO, ZERO, ZERO
        s_lo[c], s_hi[c] = BIG, -BIG
    for e in range(first, first + count):
        x0, y0, x1, y1 = edges[E_X0, e], edges[E_Y0, e], edges[E_X1, e], edges[E_Y1, e]
        ex, ey = x1 - x0, y1 - y0
        ey_safe = ey if ey != ZERO else ONE
        for c in range(n):
            px, py = ax[c], ay[c]
            dx, dy = bx[c] - px, by[c] - py
            da = _to_segment(px, py, x0, y0, ex, ey)
            db = _to_segment(bx[c], by[c], x0, y0, ex, ey)
            dp0 = _to_segment(x0, y0, px, py, dx, dy)
            dp1 = _to_segment(x1, y1, px, py, dx, dy)
            denom = dx * ey - dy * ex
            inv = ONE / denom if abs(denom) > TINY else ZERO
            wx, wy = x0 - px, y0 - py
            s = (wx * ey - wy * ex) * inv
            t = (wx * dy - wy * dx) * inv
            # & rather than and: no branches, so that the loop vectorises
            hit = (abs(denom) > TINY) & (s >= ZERO) & (s <= ONE) & (t >= ZERO) & (t <= ONE)
            near = min(min(da, db), min(dp0, dp1))
            d_seg[c] = min(d_seg[c], ZERO if hit else near)
            d_a[c] = min(d_a[c], da)
            d_b[c] = min(d_b[c], db)
            s_lo[c] = min(s_lo[c], s if hit else BIG)
            s_hi[c] = max(s_hi[c], s if hit else -BIG)
            crossed[c] = ONE if hit else crossed[c]
            # even-odd: does the ray from A (B) toward +x cross this edge?
            ray_a = ((y0 > py) != (y1 > py)) & (px < x0 + (py - y0) * ex / ey_safe)
            ray_b = ((y0 > by[c]) != (y1 > by[c])) & (bx[c] < x0 + (by[c] - y0) * ex / ey_safe)
            in_a[c] = ONE - in_a[c] if ray_a else in_a[c]
            in_b[c] = ONE - in_b[c] if ray_b else in_b[c]
    # M: the middle of the stretch inside (exclusion) or outside (inclusion); the ends count as
    # crossings when they lie in that stretch. Needed only where AB crosses an edge (or lies in
    # an exclusion zone): when no candidate's does, the second pass over the edges is skipped.
    needed = ZERO
    for c in range(n):
        needed = max(needed, crossed[c], ZERO if inclusion else in_a[c])
    mx, my = work[5], work[6]  # s_lo, s_hi are used up here: M goes in their place
    for c in range(n):
        a_in, b_in = in_a[c] > HALF, in_b[c] > HALF
        a_end = a_in != inclusion  # A is in the stretch
        b_end = b_in != inclusion
        lo = ZERO if a_end else s_lo[c]
        hi = ONE if b_end else s_hi[c]
        s = min(max(HALF * (lo + hi), ZERO), ONE)
        mx[c] = ax[c] + s * (bx[c] - ax[c])
        my[c] = ay[c] + s * (by[c] - ay[c])
    for e in range(first, first + count if needed > ZERO else first):
        x0, y0, x1, y1 = edges[E_X0, e], edges[E_Y0, e], edges[E_X1, e], edges[E_Y1, e]
        ex, ey = x1 - x0, y1 - y0
        ey_safe = ey if ey != ZERO else ONE
        for c in range(n):
            d_m[c] = min(d_m[c], _to_segment(mx[c], my[c], x0, y0, ex, ey))
            ray = ((y0 > my[c]) != (y1 > my[c])) & (mx[c] < x0 + (my[c] - y0) * ex / ey_safe)
            in_m[c] = ONE - in_m[c] if ray else in_m[c]
    for c in range(n):
        a_in, b_in, m_in = in_a[c] > HALF, in_b[c] > HALF, in_m[c] > HALF
        cross = crossed[c] > ZERO
        if inclusion:
            sa = -d_a[c] if a_in else d_a[c]
            sb = -d_b[c] if b_in else d_b[c]
            sm = -d_m[c] if m_in else d_m[c]
            across = max(max(sa, sb), max(sm, ZERO))
            whole = -d_seg[c] if a_in else max(d_a[c], d_b[c])
            sd[c] = across if cross else whole
        else:
            depth = max(d_a[c] if a_in else ZERO, d_b[c] if b_in else ZERO)
            depth = max(depth, d_m[c] if m_in else ZERO)
            sd[c] = -depth if cross or a_in else d_seg[c]


@numba.njit(cache=True, error_model="numpy")
def sweep_margin(sweep: FloatArray, group: np.ndarray, rows: FloatArray) -> None:
    legs, n_uavs, n = sweep.shape
    for leg in range(legs):
        for v in range(n_uavs):
            g = group[v]
            for c in range(n):
                rows[R_MAX_SWEEP, g, c] = max(rows[R_MAX_SWEEP, g, c], sweep[leg, v, c])
