"""Where to aim: the target's position now (the paper) or where it can first be struck.

The paper ends every path at the target's current position T(t_k), which under RHC is pure
pursuit. At equal speeds (assumption 2) pure pursuit of a crossing target ends in a tail chase
that closes slowly or not at all, so by default the planner aims at the intercept point: the
target's predicted position p(τ) at the first time τ at which a UAV flying straight at speed V
from O can be within strike range R of it:

    |p(τ) - O| <= V τ + R

The target is predicted at constant velocity, reflected at the area's edge as patrols are
(DESIGN.md decision 10): a target running away at equal speed cannot be caught until it turns,
and its turn at the edge is the one that can be foreseen. In open space (no reflection before τ)
the first root solves (|v|² - V²) τ² + 2 (q·v - V R) τ + |q|² - R² = 0 with q = p - O, which
``intercept_time`` gives in closed form. With no root within the look-ahead it aims at p.
"""

from __future__ import annotations

import math

import numpy as np

SCAN_STEP_S = 0.5


def intercept_time(
    q: tuple[float, float], v: tuple[float, float], speed: float, reach: float
) -> float | None:
    """Closed-form first τ >= 0 in open space, or None when the target cannot be reached."""
    qq = q[0] * q[0] + q[1] * q[1]
    if qq <= reach * reach:
        return 0.0
    a = v[0] * v[0] + v[1] * v[1] - speed * speed
    b = 2.0 * (q[0] * v[0] + q[1] * v[1] - speed * reach)
    c = qq - reach * reach
    if abs(a) < 1e-12:
        return -c / b if b < 0.0 else None
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return None
    root = math.sqrt(disc)
    roots = sorted(t for t in ((-b - root) / (2 * a), (-b + root) / (2 * a)) if t >= 0.0)
    return roots[0] if roots else None


def fold(x: np.ndarray | float, half: float) -> np.ndarray:
    """A coordinate moving freely, reflected into [-half, half] (a triangle wave)."""
    y = np.mod(np.asarray(x, dtype=float) + half, 4.0 * half)
    return np.where(y <= 2.0 * half, y, 4.0 * half - y) - half


def predicted_position(
    p: tuple[float, float], v: tuple[float, float], tau: np.ndarray, half: float
) -> tuple[np.ndarray, np.ndarray]:
    return fold(p[0] + v[0] * tau, half), fold(p[1] + v[1] * tau, half)


def first_reach(
    origin: tuple[float, float],
    target: tuple[float, float],
    target_vel: tuple[float, float],
    speed: float,
    reach: float,
    half_width: float,
    max_lead_s: float,
) -> float | None:
    """First τ in [0, max_lead_s] with |p(τ) - O| <= V τ + R, p reflected at the edge."""
    tau = np.arange(0.0, max_lead_s + SCAN_STEP_S, SCAN_STEP_S)
    x, y = predicted_position(target, target_vel, tau, half_width)
    gap = np.hypot(x - origin[0], y - origin[1]) - speed * tau - reach
    hits = np.flatnonzero(gap <= 0.0)
    if hits.size == 0:
        return None
    k = int(hits[0])
    if k == 0:
        return 0.0
    lo, hi = float(tau[k - 1]), float(tau[k])
    for _ in range(30):  # bisection to ~1e-9 s: the root is bracketed and g is continuous
        mid = 0.5 * (lo + hi)
        mx = _fold1(target[0] + target_vel[0] * mid, half_width)
        my = _fold1(target[1] + target_vel[1] * mid, half_width)
        if math.hypot(mx - origin[0], my - origin[1]) - speed * mid - reach <= 0:
            hi = mid
        else:
            lo = mid
    return hi


def _fold1(x: float, half: float) -> float:
    """``fold`` for one float, without numpy's per-call cost inside the bisection."""
    y = (x + half) % (4.0 * half)
    return (y if y <= 2.0 * half else 4.0 * half - y) - half


def aim_point(
    origin: tuple[float, float],
    target: tuple[float, float],
    target_vel: tuple[float, float],
    speed: float,
    reach: float,
    half_width: float,
    max_lead_s: float,
    aim_half_width: float | None = None,
) -> tuple[float, float]:
    """The intercept point, kept within ``aim_half_width`` of the centre (default: the area)."""
    inner = half_width if aim_half_width is None else aim_half_width
    tau = first_reach(origin, target, target_vel, speed, reach, half_width, max_lead_s)
    if tau is None:
        x, y = target
    else:
        px, py = predicted_position(target, target_vel, np.array(tau), half_width)
        x, y = float(px), float(py)
    return (min(max(x, -inner), inner), min(max(y, -inner), inner))
