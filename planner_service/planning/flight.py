"""The path a vehicle really flies for a plan (DESIGN.md "Safety model"), for a whole population.

A plan is the polyline O -> P_1 .. P_m -> T of eq. 19. The vehicle flies it at speed V under a
turn-rate limit ω (the SITL's point masses, and fixed-wing autopilots alike): heading for the
next waypoint it turns at the full rate until it points at it, then flies straight, so each leg
is a Dubins CS path, an arc of radius R = V / ω and the tangent from it to the waypoint, begun
from the heading it arrived with. At 200 m/s and 12 deg/s R is 955 m: a heading 90 deg off a
leg takes the vehicle about R off it, and eq. 1's 30 deg at eq. 2's 500 m cannot be flown on
the polyline at all (the next waypoint is inside the turn circle). Constraints are therefore
judged on this flown path. From a point X with unit heading h toward the next waypoint P, with
s = +1 when P lies left of h (a counter-clockwise turn) and -1 otherwise:

    C   = X + s R (-h_y, h_x)                          centre of the turn
    q   = P - C,  D = |q|                              D < R: P inside the circle (unreachable)
    u   = q / D turned by s asin(R / D)                heading along the tangent = at P
    A   = P - sqrt(D² - R²) u                          where the arc meets the tangent
    sweep = atan2(s (h × u), h · u) mod 2π             the turn flown on the arc

Each arc is carried as its chord X -> A, flown in R sweep / V seconds, with a bulge
b = R (1 - cos(sweep / 2)): every point of the arc, and the vehicle's position on it at every
instant, is within b of the chord's (``tests/unit/test_cost.py``), so a clearance judged on the
chord minus b holds for the arc. Through a reversal b is 0.87 km, and a clearance judged so is
that much short of the flight; so for the clearances (discs, separation, the escape samples) the
turn onto the plan, leg 0's arc from the heading the vehicle has now and the only one eq. 1 does
not bound, is judged as four chords when it is wide, each with its own bulge (``turn_chords``:
65 m through a reversal).

The sim flies toward a waypoint only if it is outside its turn circle and not behind it within
2R (``sim.world.OwnUav.steer`` skips such a waypoint); ``reach`` is by how much a waypoint
misses that (positive: the plan cannot be flown as modelled), summed over a UAV's legs. Arcs
start at the waypoints: the vehicle's 100 m acceptance radius makes it start a little earlier,
which the measured tracking error covers (``docs/performance.md``).

After T the vehicle flies on along its last heading (the SITL does so at the end of a mission),
so every path is extended to the look-ahead H: every path is judged over the whole look-ahead.

A hunting UAV is done the moment its target, flown on at its velocity, comes within strike range
(DESIGN.md decision 9), and is planned to a holding point from then on: the rest of its path,
which ends on the target and may pass other enemies close to it, is never flown. It still has
to get away: it flies on for a cycle before the next plan turns it, and at 12 deg/s it turns
away over seconds. ``judged`` is that moment plus ``after_strike_s`` (never, for a UAV not
hunting or a path that never gets there), and the constraints on where the UAV itself goes
(discs, area) are judged only until then.

Legs i = 0..m go from P_i (P_0 = O) to P_i+1 (P_m+1 = T), each an arc chord and a tangent:
    vertices (Q = 2m + 4):  O, A_0, P_1, A_1, P_2, ..., P_m, A_m, T, E
    pieces   (S = 2m + 3):  2i: P_i -> A_i (arc chord of leg i), 2i + 1: A_i -> P_i+1 (tangent),
                            2m + 2: T -> E (on after T)
A UAV with fewer waypoints (decision 8) has its unused ones on T and zero-length legs after.
Arrays are laid out (piece or vertex, UAV, candidate) with the population last and contiguous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from planner_service.planning.equal_step import FloatArray

# Per-UAV constants, rows of ``uav`` (n_rows, N): origin, path end, unit normal of OT, heading,
# waypoints in use, and the hunted target's track now (position, velocity) with the strike range
# (0: not hunting, e.g. flying to a holding point).
U_OX, U_OY, U_TX, U_TY, U_NX, U_NY, U_HX, U_HY, U_USED = range(9)
U_GX, U_GY, U_GVX, U_GVY, U_STRIKE = range(9, 14)
N_UAV_ROWS = 14
# Scalars, entries of ``k`` (in the working precision).
K_SPEED, K_RADIUS, K_HORIZON, K_MAX_YAW, K_MIN_SEGMENT, K_MIN_SEPARATION = range(6)
K_HALF_WIDTH, K_W_YAW, K_W_LENGTH, K_W_THREAT, K_W_SEPARATION, K_AFTER_STRIKE = range(6, 12)
K_SEPARATION_MARGIN = 12  # the band of K_MIN_SEPARATION above the hard d_min
K_ZONE_MARGIN = 13  # planned clearance from the no-fly zones' edges (terms.zone_term)
K_PAIR_AFTER_STRIKE = 14  # own separation: judged this long after a strike (terms.separation_term)
K_SEPARATION_GROWTH = 15  # own separation: the band grows this much per second ahead (km/s)
N_SCALARS = 16
# Compile-time constants of the kernels. Clamps against a run-time value stop the compiler
# from vectorising a loop over the candidates (docs/performance.md), so the fixed bounds are
# constants; float32 constants keep float32 arithmetic float32.


def _f32(x: float) -> float:
    """A float32 constant that the kernels are typed with, read by mypy as a float."""
    return np.float32(x)  # type: ignore[return-value]


ZERO, ONE, HALF, TWO = _f32(0.0), _f32(1.0), _f32(0.5), _f32(2.0)
TINY, BIG = _f32(1e-9), _f32(1e30)
PI, HALF_PI, QUARTER_PI = _f32(math.pi), _f32(math.pi / 2), _f32(math.pi / 4)
TAN_PI_8 = _f32(math.tan(math.pi / 8))
TWO_PI = _f32(2 * math.pi)
FOLD_SWEEP_RAD = _f32(0.5)
"""A sweep within this of a full turn is rounding of a waypoint straight ahead (real sweeps stay
under about π plus the angle the waypoint lies behind): it is taken as 0."""
ATAN = (
    _f32(8.05374449538e-2),
    _f32(-1.38776856032e-1),
    _f32(1.99777106478e-1),
    _f32(-3.33329491539e-1),
)
"""Cephes atanf on |x| <= tan(π/8): error 1.2e-7 rad over the whole circle."""


def piece_count(m: int) -> int:
    return 2 * m + 3


def vertex_count(m: int) -> int:
    return 2 * m + 4


@numba.njit(cache=True, error_model="numpy", inline="always")
def atan2(y: float, x: float) -> float:
    """atan2 by a polynomial and selects, so that loops using it vectorise (libm's does not)."""
    ax, ay = abs(x), abs(y)
    hi, lo = max(ax, ay), min(ax, ay)
    a = lo / max(hi, TINY)
    mid = a > TAN_PI_8
    reduced = (a - ONE) / (a + ONE)  # computed either way: a division under a branch
    z = reduced if mid else a  # stops the compiler from vectorising the loop around it
    zz = z * z
    r = (((ATAN[0] * zz + ATAN[1]) * zz + ATAN[2]) * zz + ATAN[3]) * zz * z + z
    r = r + QUARTER_PI if mid else r
    r = HALF_PI - r if ay > ax else r
    r = PI - r if x < ZERO else r
    return -r if y < ZERO else r


@numba.njit(cache=True, error_model="numpy")
def fly(
    y: FloatArray,  # (m, N, n) lateral offsets y'_k, km
    uav: FloatArray,  # (N_UAV_ROWS, N)
    stations: FloatArray,  # (2, m, N): where each L_k crosses OT
    k: FloatArray,  # (N_SCALARS,)
    vx: FloatArray,  # out (Q, N, n): vertices
    vy: FloatArray,
    dur: FloatArray,  # out (S, N, n): time each piece is flown, s
    t0: FloatArray,  # out (S, N, n): when each piece starts, s
    head_x: FloatArray,  # out (m + 2, N, n): unit heading at P_i (at O: now; at T: arriving)
    head_y: FloatArray,
    bulge: FloatArray,  # out (m + 1, N, n): each leg's arc's distance from its chord at most
    reach: FloatArray,  # out (N, n): by how much waypoints cannot be flown to, summed
    sweep: FloatArray,  # out (m + 1, N, n): rad turned on each leg's arc
    judged: FloatArray,  # out (N, n): until when the path is judged (the strike, or BIG)
    scratch: FloatArray,  # (LEG_ROWS, n)
) -> None:
    """Decode the offsets (eq. 19-20 inverted) and fly every candidate's path."""
    m, n_uavs, n = y.shape
    speed, radius, horizon = k[K_SPEED], k[K_RADIUS], k[K_HORIZON]
    inv_speed = ONE / speed
    last = 2 * m + 2  # the vertex of T
    for v in range(n_uavs):
        ox, oy, tx, ty = uav[U_OX, v], uav[U_OY, v], uav[U_TX, v], uav[U_TY, v]
        nx, ny = uav[U_NX, v], uav[U_NY, v]
        used = int(uav[U_USED, v])
        for c in range(n):
            vx[0, v, c], vy[0, v, c] = ox, oy
            vx[last, v, c], vy[last, v, c] = tx, ty
            head_x[0, v, c], head_y[0, v, c] = uav[U_HX, v], uav[U_HY, v]
            reach[v, c] = ZERO
        for i in range(m):
            sx, sy = stations[0, i, v], stations[1, i, v]
            on = ONE if i < used else ZERO  # unused waypoints sit on T (decision 8)
            for c in range(n):
                off = y[i, v, c] * on
                vx[2 * i + 2, v, c] = sx + off * nx
                vy[2 * i + 2, v, c] = sy + off * ny
        for leg in range(m + 1):
            _leg(v, leg, radius, inv_speed, leg <= used, vx, vy, dur, head_x, head_y, bulge,
                 reach, sweep, scratch)  # fmt: skip
        # Tangent durations, start times, then the run-on after T to the look-ahead.
        for j in range(1, 2 * m + 2, 2):
            for c in range(n):
                dx = vx[j + 1, v, c] - vx[j, v, c]
                dy = vy[j + 1, v, c] - vy[j, v, c]
                dur[j, v, c] = np.sqrt(dx * dx + dy * dy) * inv_speed
        for c in range(n):
            t0[0, v, c] = ZERO
        for j in range(1, 2 * m + 3):
            for c in range(n):
                t0[j, v, c] = t0[j - 1, v, c] + dur[j - 1, v, c]
        for c in range(n):
            run = max(horizon - t0[last, v, c], ZERO) * speed
            vx[last + 1, v, c] = tx + head_x[m + 1, v, c] * run
            vy[last + 1, v, c] = ty + head_y[m + 1, v, c] * run
            dur[last, v, c] = run * inv_speed
        _strike_times(v, uav, vx, vy, dur, t0, k[K_AFTER_STRIKE], judged)


LEG_ROWS = 8  # _leg's results per candidate: A x, y; heading at the next waypoint x, y; sweep,
# bulge, the arc's time, the miss


@numba.njit(cache=True, error_model="numpy")
def _leg(
    v: int, leg: int, radius: float, inv_speed: float, in_use: bool, vx: FloatArray,
    vy: FloatArray, dur: FloatArray, head_x: FloatArray, head_y: FloatArray, bulge: FloatArray,
    reach: FloatArray, sweep: FloatArray, out: FloatArray,
) -> None:  # fmt: skip
    """The CS path of one leg for every candidate, from vertex 2 leg with heading head[leg] to
    vertex 2 leg + 2 (module docstring): vertex A, the arc's time, bulge and sweep, the heading
    at the next waypoint. Selects only, and the results go to one scratch array first: the
    compiler vectorises a loop only when it can check cheaply that what it writes does not
    overlap what it reads, and eight outputs beside six inputs are too many pairs for it."""
    start, end = 2 * leg, 2 * leg + 2
    n = vx.shape[2]
    for c in range(n):
        hx, hy = head_x[leg, v, c], head_y[leg, v, c]
        x0, y0 = vx[start, v, c], vy[start, v, c]
        px, py = vx[end, v, c], vy[end, v, c]
        dx, dy = px - x0, py - y0
        chord = np.sqrt(dx * dx + dy * dy)
        s = ONE if hx * dy - hy * dx >= ZERO else -ONE
        qx, qy = dx + s * radius * hy, dy - s * radius * hx
        dist = np.sqrt(qx * qx + qy * qy)
        behind = hx * dx + hy * dy < ZERO
        miss = radius - dist  # inside the turn circle
        passed = TWO * radius - chord  # behind and within 2R: the sim passes it by
        miss = max(miss, passed) if behind else miss
        # A zero-length leg (after T, or onto a waypoint on T) is no turn at all.
        real = in_use & (chord > TINY)
        d = max(max(dist, radius), TINY)
        # Inside the circle (unreachable, counted above) the arc ends where the circle meets
        # the line from its centre through the waypoint: q is scaled out onto the circle.
        grow = d / max(dist, TINY) - ONE
        r = radius / d
        along = np.sqrt(max(ONE - r * r, ZERO))
        sqx, sqy = qx * (ONE + grow), qy * (ONE + grow)
        ux = (sqx * along - s * r * sqy) / d  # q's direction turned by s asin(R / D)
        uy = (sqy * along + s * r * sqx) / d
        run = np.sqrt(max(d * d - radius * radius, ZERO))
        cos_sweep = hx * ux + hy * uy
        sin_sweep = s * (hx * uy - hy * ux)
        turned = atan2(sin_sweep, cos_sweep)
        turned = turned + TWO_PI if turned < ZERO else turned
        flat = (turned > TWO_PI - FOLD_SWEEP_RAD) | (not real)
        turned = ZERO if flat else turned
        half_cos = np.sqrt(max(HALF * (ONE + cos_sweep), ZERO))
        # Beyond π the arc bulges past its chord's ends: cos(sweep / 2) < 0.
        half_cos = -half_cos if sin_sweep < ZERO else half_cos
        half_cos = ONE if flat else half_cos
        out[0, c] = px + grow * qx - run * ux if real else x0
        out[1, c] = py + grow * qy - run * uy if real else y0
        out[2, c] = ux if real else hx
        out[3, c] = uy if real else hy
        out[4, c] = turned
        out[5, c] = radius * (ONE - half_cos)
        out[6, c] = radius * turned * inv_speed
        out[7, c] = max(miss, ZERO) if real else ZERO
    for c in range(n):
        vx[start + 1, v, c] = out[0, c]
    for c in range(n):
        vy[start + 1, v, c] = out[1, c]
    for c in range(n):
        head_x[leg + 1, v, c] = out[2, c]
    for c in range(n):
        head_y[leg + 1, v, c] = out[3, c]
    for c in range(n):
        sweep[leg, v, c] = out[4, c]
    for c in range(n):
        bulge[leg, v, c] = out[5, c]
    for c in range(n):
        dur[start, v, c] = out[6, c]
    for c in range(n):
        reach[v, c] += out[7, c]


@numba.njit(cache=True, error_model="numpy")
def _strike_times(
    v: int, uav: FloatArray, vx: FloatArray, vy: FloatArray, dur: FloatArray, t0: FloatArray,
    after: float, judged: FloatArray,
) -> None:  # fmt: skip
    """First time each candidate's flown path is within strike range of the target flown on at
    its velocity (per piece the relative motion is straight: the first root of
    |r0 + w τ|² = R² within the piece), plus ``after``; BIG when never (or not hunting)."""
    n_pieces, _, n = dur.shape
    for c in range(n):
        judged[v, c] = BIG
    reach = uav[U_STRIKE, v]
    if reach <= ZERO:
        return
    gx, gy, gvx, gvy = uav[U_GX, v], uav[U_GY, v], uav[U_GVX, v], uav[U_GVY, v]
    for j in range(n_pieces):
        for c in range(n):
            start, d_t = t0[j, v, c], dur[j, v, c]
            rx = vx[j, v, c] - (gx + gvx * start)
            ry = vy[j, v, c] - (gy + gvy * start)
            inv = ONE / max(d_t, TINY)
            wx = (vx[j + 1, v, c] - vx[j, v, c]) * inv - gvx
            wy = (vy[j + 1, v, c] - vy[j, v, c]) * inv - gvy
            cc = rx * rx + ry * ry - reach * reach
            a = max(wx * wx + wy * wy, TINY)
            b = TWO * (rx * wx + ry * wy)
            disc = b * b - TWO * TWO * a * cc
            tau = (-b - np.sqrt(max(disc, ZERO))) / (TWO * a)
            hit = cc <= ZERO or (b < ZERO and disc >= ZERO and tau <= d_t and d_t > TINY)
            at = start if cc <= ZERO else start + tau
            judged[v, c] = min(judged[v, c], at + after) if hit else judged[v, c]


TURN_CHORDS = 4  # by two half-angle steps from the sweep (turn_chords): a power of two
"""Chords the turn onto the plan (leg 0's arc, from the heading the vehicle has now) is judged
as for clearances (discs, separation, the escape samples), when it is wide: an arc's chord less
its bulge R (1 - cos(sweep / 2)) is 0.87 km short of the flight through a reversal, and two UAVs
that both turn each lose that; in four chords it is 65 m. The later arcs are bounded by eq. 1
in a feasible plan (30 deg: 33 m) and keep one chord."""
SPLIT_SWEEP_RAD = _f32(math.radians(45.0))
"""A turn onto the plan narrower than this stays one chord (its bulge at most 73 m, a
reversal's in four)."""


def clearance_vertex_count(m: int) -> int:
    return vertex_count(m) + TURN_CHORDS - 1


@numba.njit(cache=True, error_model="numpy", inline="always")
def clearance_piece(i: int, n_pieces: int) -> tuple[int, bool]:
    """The leg of clearance piece i and whether it is (a chord of) its arc; leg -1 for the
    run-on after T. Pieces: leg 0's TURN_CHORDS chords, its tangent, then fly's pieces."""
    if i == n_pieces - 1:
        return -1, False
    j = max(i - TURN_CHORDS + 1, 0)  # fly's piece
    return j // 2, i < TURN_CHORDS or j % 2 == 0


@numba.njit(cache=True, error_model="numpy", inline="always")
def flown_by_any(dur: FloatArray, i: int, v: int) -> bool:
    """Whether any candidate spends time on piece i of UAV v (an arc's piece flown for no time
    is a point that the next piece starts from: it needs no judging of its own)."""
    longest = ZERO
    for c in range(dur.shape[2]):
        longest = max(longest, dur[i, v, c])
    return longest > ZERO


@numba.njit(cache=True, error_model="numpy")
def turn_chords(
    vx: FloatArray, vy: FloatArray, dur: FloatArray, t0: FloatArray, head_x: FloatArray,
    head_y: FloatArray, sweep: FloatArray, bulge: FloatArray, k: FloatArray, cx: FloatArray,
    cy: FloatArray, cdur: FloatArray, ct0: FloatArray, pad: FloatArray,
) -> None:  # fmt: skip
    """The clearance pieces: ``fly``'s, with the turn onto the plan split, when wide (over
    SPLIT_SWEEP_RAD), into TURN_CHORDS chords of equal sweep, each flown in an equal share of
    the arc's time and padded with its own bulge; every arc's piece padded with its bulge, the
    tangents and the run-on with 0. Vertices (clearance_vertex_count(m), N, n):
    O, S_1 .. S_(K-1), A_0, P_1, A_1, ..., T, E, with S_k = C + rot(O - C, s k sweep / K) about
    the turn's centre C (module docstring). A narrow turn is its first chord, with fly's bulge,
    and the others are empty (no time, at A_0)."""
    n_uavs, n = sweep.shape[1], sweep.shape[2]
    radius = k[K_RADIUS]
    parts = TURN_CHORDS
    shift = parts - 1
    inv_parts = ONE / parts
    for v in range(n_uavs):
        for c in range(n):
            x0, y0 = vx[0, v, c], vy[0, v, c]
            ax, ay = vx[1, v, c], vy[1, v, c]
            hx, hy = head_x[0, v, c], head_y[0, v, c]
            dx, dy = vx[2, v, c] - x0, vy[2, v, c] - y0
            s = ONE if hx * dy - hy * dx >= ZERO else -ONE  # the side _leg turned to
            wide = sweep[0, v, c] > SPLIT_SWEEP_RAD
            # cos and sin of a quarter of the sweep, and cos of an eighth, by half angles from
            # fly's cos(sweep / 2) = 1 - bulge / R (square roots vectorise; libm's cos not).
            cos_half = ONE - bulge[0, v, c] / radius
            cos_step = np.sqrt(max(HALF * (ONE + cos_half), ZERO))
            sin_step = s * np.sqrt(max(HALF * (ONE - cos_half), ZERO))
            cos_eighth = np.sqrt(max(HALF * (ONE + cos_step), ZERO))
            rx, ry = s * radius * hy, -s * radius * hx  # O - C
            centre_x, centre_y = x0 - rx, y0 - ry
            arc_t = dur[0, v, c]
            share = arc_t * inv_parts
            chord_pad = radius * (ONE - cos_eighth)
            cx[0, v, c], cy[0, v, c] = x0, y0
            cdur[0, v, c] = share if wide else arc_t
            ct0[0, v, c] = ZERO
            pad[0, v, c] = chord_pad if wide else bulge[0, v, c]
            for part in range(1, parts):
                rx, ry = rx * cos_step - ry * sin_step, rx * sin_step + ry * cos_step
                cx[part, v, c] = centre_x + rx if wide else ax
                cy[part, v, c] = centre_y + ry if wide else ay
                cdur[part, v, c] = share if wide else ZERO
                ct0[part, v, c] = part * share if wide else arc_t
                pad[part, v, c] = chord_pad if wide else ZERO
        # fly's vertices from A_0 on and its pieces from leg 0's tangent on, moved up.
        for q in range(1, vx.shape[0]):
            for c in range(n):
                cx[q + shift, v, c], cy[q + shift, v, c] = vx[q, v, c], vy[q, v, c]
        for j in range(1, dur.shape[0]):
            arc = j % 2 == 0 and j < dur.shape[0] - 1
            for c in range(n):
                cdur[j + shift, v, c], ct0[j + shift, v, c] = dur[j, v, c], t0[j, v, c]
                pad[j + shift, v, c] = bulge[j // 2, v, c] if arc else ZERO


@numba.njit(cache=True, error_model="numpy")
def sample_positions(
    vx: FloatArray, vy: FloatArray, dur: FloatArray, t0: FloatArray, pad: FloatArray,
    px: FloatArray, py: FloatArray, at_pad: FloatArray,
) -> None:  # fmt: skip
    """Where each candidate's flown path is at t = 1, 2, .. s (rows of px, py: (steps, N, n)),
    on the clearance pieces' chords (``turn_chords``), with ``at_pad`` the pad of the piece it
    is on (an arc chord's bulge, 0 on a straight piece)."""
    steps = px.shape[0]
    n_pieces, n_uavs, n = dur.shape
    for v in range(n_uavs):
        for step in range(steps):
            for c in range(n):
                px[step, v, c], py[step, v, c] = vx[n_pieces, v, c], vy[n_pieces, v, c]
                at_pad[step, v, c] = ZERO
        # Piece by piece, at the seconds some candidate flies it (pieces start in order, so a
        # later piece that holds t replaces an earlier one, as for each t on its own).
        for i in range(n_pieces):
            earliest, latest = BIG, -BIG
            for c in range(n):
                earliest = min(earliest, t0[i, v, c])
                latest = max(latest, t0[i, v, c] + dur[i, v, c])
            if earliest > steps:
                break  # none from here on holds any of the seconds
            for step in range(steps):
                t = ONE * (step + 1)
                if earliest > t or latest <= t:
                    continue  # no candidate flies piece i at t
                for c in range(n):
                    start, d_t = t0[i, v, c], dur[i, v, c]
                    inside = start <= t and t < start + d_t
                    f = (t - start) / max(d_t, TINY)
                    x = vx[i, v, c] + f * (vx[i + 1, v, c] - vx[i, v, c])
                    y = vy[i, v, c] + f * (vy[i + 1, v, c] - vy[i, v, c])
                    px[step, v, c] = x if inside else px[step, v, c]
                    py[step, v, c] = y if inside else py[step, v, c]
                    at_pad[step, v, c] = pad[i, v, c] if inside else at_pad[step, v, c]


def fly_one(
    offsets: FloatArray,
    uav: FloatArray,
    stations: FloatArray,
    k: FloatArray,
) -> dict[str, FloatArray]:
    """``fly`` for one plan (offsets (N, m)), every output for candidate 0. In the precision of
    ``k`` (the cost's), so that the kernel is compiled once: float32 holds a position 10 km out
    to 1 mm."""
    n_uavs, m = offsets.shape
    q, s = vertex_count(m), piece_count(m)
    f = k.dtype
    out = {
        "x": np.zeros((q, n_uavs, 1), f),
        "y": np.zeros((q, n_uavs, 1), f),
        "dur": np.zeros((s, n_uavs, 1), f),
        "t0": np.zeros((s, n_uavs, 1), f),
        "head_x": np.zeros((m + 2, n_uavs, 1), f),
        "head_y": np.zeros((m + 2, n_uavs, 1), f),
        "bulge": np.zeros((m + 1, n_uavs, 1), f),
        "reach": np.zeros((n_uavs, 1), f),
        "sweep": np.zeros((m + 1, n_uavs, 1), f),
        "judged": np.zeros((n_uavs, 1), f),
    }
    y = np.ascontiguousarray(np.asarray(offsets, f).T[:, :, None])
    scratch = np.zeros((LEG_ROWS, 1), f)
    fly(y, uav.astype(f), stations.astype(f), k.astype(f), *out.values(), scratch)  # type: ignore[call-arg]
    return {name: a[..., 0] for name, a in out.items()}


@dataclass(frozen=True)
class FlownPath:
    """One UAV's modelled flight for a plan, to say where the plan puts it at time t."""

    radius_km: float
    speed_kmps: float
    vertices: tuple[tuple[float, float], ...]  # O, A_0, P_1, A_1, ..., A_m, T, E
    durations: tuple[float, ...]  # of each piece, s
    headings: tuple[tuple[float, float], ...]  # unit heading at O, P_1 .. P_m (arc starts)
    sweeps: tuple[float, ...]  # of each leg's arc, rad

    def position_at(self, t: float) -> tuple[float, float]:
        """On each leg's arc (a circle of the turn radius), then along its tangent."""
        elapsed = 0.0
        last = len(self.durations) - 1
        for j, d in enumerate(self.durations):
            if t < elapsed + d or j == last:
                return self._on_piece(j, max(t - elapsed, 0.0))
            elapsed += d
        return self.vertices[-1]

    def _on_piece(self, j: int, dt: float) -> tuple[float, float]:
        (x0, y0), (x1, y1) = self.vertices[j], self.vertices[j + 1]
        d = self.durations[j]
        leg = j // 2
        if j % 2 == 0 and j < len(self.durations) - 1 and self.sweeps[leg] > 0.0:
            hx, hy = self.headings[leg]
            side = 1.0 if hx * (y1 - y0) - hy * (x1 - x0) >= 0 else -1.0
            cx, cy = x0 - side * self.radius_km * hy, y0 + side * self.radius_km * hx
            turn = side * self.speed_kmps * min(dt, d) / self.radius_km
            rx, ry = x0 - cx, y0 - cy
            c, s = math.cos(turn), math.sin(turn)
            return cx + c * rx - s * ry, cy + s * rx + c * ry
        f = 0.0 if d <= 0.0 else min(dt / d, 1.0)
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0)


def flown_paths(
    offsets: FloatArray, uav: FloatArray, stations: FloatArray, k: FloatArray
) -> list[FlownPath]:
    """Every UAV's FlownPath for one plan (offsets (N, m))."""
    one = fly_one(offsets, uav, stations, k)
    m = offsets.shape[1]
    paths = []
    for v in range(offsets.shape[0]):
        vertices = zip(one["x"][:, v].tolist(), one["y"][:, v].tolist(), strict=True)
        headings = zip(
            one["head_x"][: m + 1, v].tolist(), one["head_y"][: m + 1, v].tolist(), strict=True
        )
        paths.append(
            FlownPath(
                radius_km=float(k[K_RADIUS]),
                speed_kmps=float(k[K_SPEED]),
                vertices=tuple(vertices),
                durations=tuple(one["dur"][:, v].tolist()),
                headings=tuple(headings),
                sweeps=tuple(one["sweep"][:, v].tolist()),
            )
        )
    return paths
