"""Property-based tests (hypothesis) of the 2D-equal-step frame and the cost of eq. 9-13.

Invariants over random small swarms (1-3 UAVs, 1-5 waypoints, 0-3 threats, random headings,
offsets and limits):
- decode/encode: decode gives O .. T with every waypoint on its line L_k; encode(decode(y)) = y
  on the waypoints in use (0 elsewhere);
- finite outputs for finite inputs (cost, violation, every breakdown term);
- the violation is zero exactly when every constraint holds, judged by ``breakdown``'s margins,
  and each constraint's own violation is positive exactly when its margin is broken.

Deterministic: ``derandomize=True`` (examples derived from the test itself, no example
database), bounded ``max_examples`` so the file runs in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from planner_service.planning.cost import HorizonProblem, Limits, breakdown, evaluate
from planner_service.planning.equal_step import EqualStepFrame
from planner_service.planning.problem import N_TIERS, Discs

PROPERTY = settings(
    derandomize=True,
    max_examples=150,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
BAND = 1e-6  # margins this close to a limit are left out: rounding may fall either side

coord = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
offset = st.floats(-6.0, 6.0, allow_nan=False, allow_infinity=False)
# Small offsets and headings along OT too, so that feasible plans are drawn often enough.
plan_offset = st.one_of(st.just(0.0), st.floats(-0.2, 0.2), offset)


@dataclass(frozen=True)
class Case:
    problem: HorizonProblem
    offsets: np.ndarray  # (N, m)


@st.composite
def frames(draw: st.DrawFn) -> tuple[EqualStepFrame, int]:
    n = draw(st.integers(1, 3))
    m = draw(st.integers(1, 5))
    origin = np.array([[draw(coord), draw(coord)] for _ in range(n)])
    target = np.array([[draw(coord), draw(coord)] for _ in range(n)])
    min_seg = draw(st.sampled_from([0.0, 0.5, 2.0]))
    return EqualStepFrame.build(origin, target, m, min_seg), m


@st.composite
def cases(draw: st.DrawFn) -> Case:
    frame, m = draw(frames())
    n = frame.n_uavs
    # Keep O and T apart: a zero-length OT has no direction at all.
    assume(bool(np.all(np.hypot(*(frame.target - frame.origin).T) > 0.05)))
    k = draw(st.integers(0, 3))
    threats = np.array([[draw(coord), draw(coord)] for _ in range(k)]).reshape(k, 2)
    moving = draw(st.booleans())
    vel = np.array(
        [[draw(st.floats(-0.3, 0.3)), draw(st.floats(-0.3, 0.3))] for _ in range(k)]
    ).reshape(k, 2)
    radius = draw(st.floats(0.2, 4.0))
    mask = np.array(
        [[draw(st.booleans()) for _ in range(k)] for _ in range(n)], dtype=bool
    ).reshape(n, k)
    limits = Limits(
        max_yaw_rad=math.radians(draw(st.floats(5.0, 120.0))),
        min_segment_km=draw(st.sampled_from([0.0, 0.1, 0.5, 1.0])),
        min_separation_km=draw(st.floats(0.1, 3.0)),
        area_half_width_km=draw(st.floats(5.0, 15.0)),
        turn_radius_km=draw(st.sampled_from([0.0, 0.2, 0.955])),
    )
    missile = draw(st.floats(0.0, radius))
    problem = HorizonProblem(
        frame=frame,
        heading_rad=np.arctan2(*(frame.target - frame.origin).T[::-1])
        if draw(st.booleans())
        else np.array([draw(st.floats(-math.pi, math.pi)) for _ in range(n)]),
        discs=Discs(
            pos=threats,
            vel=vel if moving else np.zeros((k, 2)),
            missile_km=np.full(k, missile),
            keepout_km=np.zeros(k),
            threat_km=np.full(k, radius),
            mask=mask,
        ),
        limits=limits,
        speed_kmps=0.2,
        separation=draw(st.sampled_from(["time_sync", "same_index"])),
    )
    offsets = np.array([[draw(plan_offset) for _ in range(m)] for _ in range(n)])
    return Case(problem, offsets)


# --- equal_step ----------------------------------------------------------------------------


@PROPERTY
@given(frames(), st.data())
def test_decode_puts_waypoints_on_their_lines(
    fm: tuple[EqualStepFrame, int], data: st.DataObject
) -> None:
    frame, m = fm
    y = np.array([[data.draw(offset) for _ in range(m)] for _ in range(frame.n_uavs)])
    pts = frame.decode(y)
    assert pts.shape == (frame.n_uavs, m + 2, 2)
    assert np.all(np.isfinite(pts))
    np.testing.assert_allclose(pts[:, 0], frame.origin, atol=1e-12)
    np.testing.assert_allclose(pts[:, -1], frame.target, atol=1e-12)
    # In the rotated frame of eq. 20 the k-th waypoint sits at x'_k = along[k].
    dx = pts[:, 1:-1, 0] - frame.origin[:, 0:1]
    dy = pts[:, 1:-1, 1] - frame.origin[:, 1:2]
    x_rot = frame.cos[:, None] * dx + frame.sin[:, None] * dy
    np.testing.assert_allclose(x_rot, frame.along, atol=1e-9)


@PROPERTY
@given(frames(), st.data())
def test_encode_inverts_decode(fm: tuple[EqualStepFrame, int], data: st.DataObject) -> None:
    frame, m = fm
    y = np.array([[data.draw(offset) for _ in range(m)] for _ in range(frame.n_uavs)])
    back = frame.encode(frame.decode(y)[:, 1:-1])
    np.testing.assert_allclose(back, np.where(frame.active, y, 0.0), atol=1e-9)
    # and a batch of swarms at once, as the optimiser decodes a population
    batch = np.stack([y, -y, 2 * y])
    np.testing.assert_allclose(
        frame.encode(frame.decode(batch)[..., 1:-1, :]),
        np.where(frame.active, batch, 0.0),
        atol=1e-9,
    )


@PROPERTY
@given(frames())
def test_waypoints_in_use_are_equal_steps(fm: tuple[EqualStepFrame, int]) -> None:
    frame, _ = fm
    dist = np.hypot(*(frame.target - frame.origin).T)
    used = frame.waypoints_used
    for v in range(frame.n_uavs):
        expected = np.arange(1, used[v] + 1) * dist[v] / (used[v] + 1)
        np.testing.assert_allclose(frame.along[v, : used[v]], expected, atol=1e-12)
        assert np.all(frame.active[v, : used[v]]) and not np.any(frame.active[v, used[v] :])


# --- cost ----------------------------------------------------------------------------------


@PROPERTY
@given(cases())
def test_finite_inputs_give_finite_outputs(case: Case) -> None:
    population = np.stack([case.offsets, -case.offsets, np.zeros_like(case.offsets)])
    ev = evaluate(case.problem, population)
    assert ev.cost.shape == (3,) and ev.violation.shape == (N_TIERS, 3)
    assert np.all(np.isfinite(ev.cost)) and np.all(np.isfinite(ev.violation))
    assert np.all(ev.violation >= 0.0)
    b = breakdown(case.problem, case.offsets)
    for value in (b.cost, b.violation, b.yaw_cost, b.length_cost, b.threat_cost):
        assert math.isfinite(value)
    assert all(math.isfinite(v) and v >= 0.0 for v in b.violations.values())
    # breakdown and evaluate agree on the same plan (summation order may differ by population)
    assert math.isclose(b.cost, ev.cost[0], rel_tol=1e-9)
    assert math.isclose(b.violation, ev.total_violation[0], rel_tol=1e-9, abs_tol=1e-12)


def _margins(case: Case) -> dict[str, float]:
    """Each constraint's margin from breakdown: > 0 satisfied, < 0 broken (km or rad)."""
    b = breakdown(case.problem, case.offsets)
    lim, discs = case.problem.limits, case.problem.discs
    radius = float(discs.threat_km[0]) if discs.threat_km.size else 0.0
    missile = float(discs.missile_km[0]) if discs.missile_km.size else 0.0
    return {
        "yaw": lim.max_yaw_rad - math.radians(b.max_yaw_deg),
        "segment": b.min_segment_km - lim.min_segment_km,
        "threat": b.min_threat_distance_km - radius,
        "missile": b.min_threat_distance_km - missile if missile > 0 else math.inf,
        "separation": b.min_separation_km - lim.min_separation_km,
        "boundary": lim.area_half_width_km - b.max_abs_coordinate_km,
    }


@PROPERTY
@given(cases())
def test_violation_is_zero_exactly_when_every_constraint_holds(case: Case) -> None:
    # Decision 8: a UAV whose target is closer than 2 S_min flies straight at it with no
    # waypoint, and that one segment is exempt from S_min; breakdown's min_segment_km still
    # reports it, so such swarms are left out here.
    f, lim = case.problem.frame, case.problem.limits
    assume(lim.min_segment_km == 0.0 or int(f.waypoints_used.min()) > 0)
    margins = _margins(case)
    assume(all(abs(v) > BAND for v in margins.values() if math.isfinite(v)))
    b = breakdown(case.problem, case.offsets)
    # Reach (the flown model's precondition) has no distance margin to compare with here.
    assume(b.violations["reach"] == 0.0)
    event("feasible" if b.feasible else "infeasible")
    assert (b.violation == 0.0) == all(v > 0 for v in margins.values())
    assert b.feasible == (b.violation == 0.0)
    for name, margin in margins.items():
        assert (b.violations[name] > 0.0) == (margin < 0.0), (name, margin, b.violations)
