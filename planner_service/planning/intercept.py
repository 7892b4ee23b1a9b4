"""Where to aim: the target's position now (the paper) or where it can first be struck.

The paper ends every path at the target's current position T(t_k), which under RHC is pure
pursuit. At equal speeds (assumption 2) pure pursuit of a crossing target ends in a tail chase
that closes slowly or not at all, so by default the planner aims at the intercept point:
the target's position at the first time τ at which a UAV flying straight at speed V from O can
be within strike range R of a target moving at constant velocity v from p:

    |p + v τ - O| = V τ + R
    (|v|² - V²) τ² + 2 (q·v - V R) τ + (|q|² - R²) = 0,    q = p - O

(linear in τ when |v| = V). With no root (a faster target running away) it aims at p.
"""

from __future__ import annotations

import math


def intercept_time(
    q: tuple[float, float], v: tuple[float, float], speed: float, reach: float
) -> float | None:
    """Smallest τ >= 0 solving the equation above, or None when the target cannot be reached."""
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


def aim_point(
    origin: tuple[float, float],
    target: tuple[float, float],
    target_vel: tuple[float, float],
    speed: float,
    reach: float,
    half_width: float,
    max_lead_s: float,
) -> tuple[float, float]:
    """The intercept point, led by at most ``max_lead_s`` and kept inside the area."""
    q = (target[0] - origin[0], target[1] - origin[1])
    tau = intercept_time(q, target_vel, speed, reach)
    if tau is None:
        return target
    tau = min(tau, max_lead_s)
    x = target[0] + target_vel[0] * tau
    y = target[1] + target_vel[1] * tau
    return (min(max(x, -half_width), half_width), min(max(y, -half_width), half_width))
