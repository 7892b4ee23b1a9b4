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
    K_HALF_WIDTH,
    K_HORIZON,
    K_MAX_YAW,
    K_MIN_SEGMENT,
    K_MIN_SEPARATION,
    K_RADIUS,
    K_SEPARATION_MARGIN,
    K_SPEED,
    K_W_LENGTH,
    K_W_SEPARATION,
    K_W_THREAT,
    K_W_YAW,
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
    "threat",
    "boundary",
    "yaw",
    "segment",
    # margins
    "min_threat_km",
    "min_separation_km",
    "max_yaw_rad",
    "min_segment_km",
    "max_coordinate_km",
    "max_sweep_rad",
)
ROW = {name: i for i, name in enumerate(ROW_NAMES)}
R_COST, R_TIER = ROW["cost"], ROW["tier0"]
R_YAW_COST, R_LENGTH_COST = ROW["yaw_cost"], ROW["length_cost"]
R_THREAT_COST, R_SEPARATION_COST = ROW["threat_cost"], ROW["separation_cost"]
R_REACH, R_MISSILE, R_SEPARATION = ROW["reach"], ROW["missile"], ROW["separation"]
R_ESCAPE = ROW["escape"]
R_KEEPOUT, R_THREAT, R_BOUNDARY = ROW["keepout"], ROW["threat"], ROW["boundary"]
R_SEPARATION_BAND = ROW["separation_band"]
R_YAW, R_SEGMENT = ROW["yaw"], ROW["segment"]
R_MIN_THREAT, R_MIN_SEPARATION = ROW["min_threat_km"], ROW["min_separation_km"]
R_MAX_YAW, R_MIN_SEGMENT = ROW["max_yaw_rad"], ROW["min_segment_km"]
R_MAX_COORDINATE, R_MAX_SWEEP = ROW["max_coordinate_km"], ROW["max_sweep_rad"]
N_ROWS = len(ROW_NAMES)

# Disc rows of ``disc`` (N_DISC_ROWS, K', N): each UAV's own discs (``problem.DiscLists``).
D_X, D_Y, D_VX, D_VY, D_MISSILE, D_KEEPOUT, D_THREAT = range(7)
N_DISC_ROWS = 7
# Fixed-track pieces ``lines`` (F, S_f, N_LINE): x(t) = c + w t for t0 <= t < t1.
L_CX, L_CY, L_WX, L_WY, L_T0, L_T1 = range(6)
N_LINE = 6
FOUR = TWO * TWO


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
    Constraint("threat", TIER_THREAT, R_THREAT, "inside a threat radius (eq. 5)"),
    Constraint("boundary", TIER_THREAT, R_BOUNDARY, "outside the mission area (eq. 3)"),
    Constraint("yaw", TIER_TURN, R_YAW, "turn above the yaw limit (eq. 1)"),
    Constraint("segment", TIER_TURN, R_SEGMENT, "segment below S_min (eq. 2)"),
)
COST_ROWS = np.array([R_YAW_COST, R_LENGTH_COST, R_THREAT_COST, R_SEPARATION_COST])
CONSTRAINT_ROWS = np.array([c.row for c in CONSTRAINTS])
CONSTRAINT_TIERS = np.array([c.tier for c in CONSTRAINTS])
MIN_ROWS = np.array([R_MIN_THREAT, R_MIN_SEPARATION, R_MIN_SEGMENT])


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
                        hard = max(keepout - band - dist[c], ZERO)
                        rows[R_KEEPOUT, g, c] += hard
                        rows[R_SEPARATION_BAND, g, c] += max(keepout - dist[c], ZERO) - hard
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
    the clearance pieces (``flight.turn_chords``: a wide turn onto the plan as four chords)."""
    n_pieces, n_uavs, n = dur.shape
    horizon, min_sep, band = k[K_HORIZON], k[K_MIN_SEPARATION], k[K_SEPARATION_MARGIN]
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
        for i in range(n_pieces):
            for j in range(n_pieces):
                if max(first[i, a], first[j, b]) > min(last[i, a], last[j, b]):
                    continue  # never flown at a common time by any candidate
                for c in range(n):
                    lo = max(t0[i, a, c], t0[j, b, c])
                    hi = min(t0[i, a, c] + dur[i, a, c], t0[j, b, c] + dur[j, b, c], horizon)
                    dvx = lines[2, i, a, c] - lines[2, j, b, c]
                    dvy = lines[3, i, a, c] - lines[3, j, b, c]
                    rx = lines[0, i, a, c] - lines[0, j, b, c] + dvx * lo
                    ry = lines[1, i, a, c] - lines[1, j, b, c] + dvy * lo
                    vv = max(dvx * dvx + dvy * dvy, TINY)
                    t = min(max(-(rx * dvx + ry * dvy) / vv, ZERO), max(hi - lo, ZERO))
                    ex, ey = rx + dvx * t, ry + dvy * t
                    d = np.sqrt(ex * ex + ey * ey) - pad[i, a, c] - pad[j, b, c]
                    d = d if hi >= lo else BIG  # never flown at the same time
                    nearest[c] = min(nearest[c], d)
        _close_pair(nearest, min_sep, band, group[a], rows)
    for p in range(fixed_pairs.shape[0]):
        a, f = fixed_pairs[p, 0], fixed_pairs[p, 1]
        nearest[:] = BIG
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
                    hi = min(t0[i, a, c] + dur[i, a, c], ft1)
                    dvx, dvy = lines[2, i, a, c] - fwx, lines[3, i, a, c] - fwy
                    rx = lines[0, i, a, c] - fcx + dvx * lo
                    ry = lines[1, i, a, c] - fcy + dvy * lo
                    vv = max(dvx * dvx + dvy * dvy, TINY)
                    t = min(max(-(rx * dvx + ry * dvy) / vv, ZERO), max(hi - lo, ZERO))
                    ex, ey = rx + dvx * t, ry + dvy * t
                    d = np.sqrt(ex * ex + ey * ey) - pad[i, a, c]
                    d = d if hi >= lo else BIG
                    nearest[c] = min(nearest[c], d)
        _close_pair(nearest, min_sep, band, group[a], rows)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _close_pair(
    nearest: FloatArray, min_sep: float, band: float, g: int, rows: FloatArray
) -> None:
    """A pair's violation split at the hard d_min = min_sep - band: inside it in the separation
    tier, the band above it a tier lower (with the threat radii and the area)."""
    for c in range(nearest.shape[0]):
        hard = max(min_sep - band - nearest[c], ZERO)
        rows[R_SEPARATION, g, c] += hard
        rows[R_SEPARATION_BAND, g, c] += max(min_sep - nearest[c], ZERO) - hard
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
        _close_pair(nearest, k[K_MIN_SEPARATION], k[K_SEPARATION_MARGIN], group[a], rows)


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


@numba.njit(cache=True, error_model="numpy")
def sweep_margin(sweep: FloatArray, group: np.ndarray, rows: FloatArray) -> None:
    legs, n_uavs, n = sweep.shape
    for leg in range(legs):
        for v in range(n_uavs):
            g = group[v]
            for c in range(n):
                rows[R_MAX_SWEEP, g, c] = max(rows[R_MAX_SWEEP, g, c], sweep[leg, v, c])
