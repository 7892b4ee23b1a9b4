"""The cost of eq. 9-13 and the constraints, by hand-worked cases and against a plain loop."""

import math

import numpy as np
import pytest

from planner_service.planning.cost import HorizonProblem, Limits, breakdown, evaluate
from planner_service.planning.equal_step import EqualStepFrame

LIMITS = Limits(
    max_yaw_rad=math.radians(30), min_segment_km=0.5, min_separation_km=1.0, area_half_width_km=10
)


def problem(origins, targets, headings=None, threats=(), threat_vel=None, mask=None, **kw):
    origins, targets = np.asarray(origins, float), np.asarray(targets, float)
    frame = EqualStepFrame.build(origins, targets, kw.pop("m", 4), LIMITS.min_segment_km)
    if headings is None:
        d = targets - origins
        headings = np.arctan2(d[:, 1], d[:, 0])
    threats = np.asarray(threats, float).reshape(-1, 2)
    n, k = len(origins), len(threats)
    return HorizonProblem(
        frame=frame,
        heading_rad=np.asarray(headings, float),
        threat_pos=threats,
        threat_vel=np.zeros((k, 2)) if threat_vel is None else np.asarray(threat_vel, float),
        threat_radius_km=np.full(k, 3.0),
        threat_mask=np.ones((n, k), bool) if mask is None else np.asarray(mask, bool),
        limits=kw.pop("limits", LIMITS),
        speed_kmps=0.2,
        precision=kw.pop("precision", "float64"),
        **kw,
    )


def test_straight_path_has_zero_yaw_and_length_of_ot():
    p = problem([[0, 0]], [[10, 0]])
    b = breakdown(p, np.zeros((1, 4)))
    assert b.yaw_cost == pytest.approx(0.0, abs=1e-12)
    assert b.length_cost == pytest.approx(0.2 * 10.0)
    assert b.feasible
    assert b.cost == pytest.approx(2.0)


def test_known_threat_distance_and_cost_eq_4_12():
    # Threat 4 km left of the middle of a straight 10 km path: closest approach 4 km.
    p = problem([[0, 0]], [[10, 0]], threats=[[5, 4]])
    b = breakdown(p, np.zeros((1, 4)))
    assert b.min_threat_distance_km == pytest.approx(4.0)
    # Foot points: segments [0,2],[2,4] end nearest at x=2 and 4, [4,6] has the foot at 5, ...
    d = [math.hypot(3, 4), math.hypot(1, 4), 4.0, math.hypot(1, 4), math.hypot(3, 4)]
    assert b.threat_cost == pytest.approx(0.3 * sum(3.0 / x for x in d))
    assert b.feasible


def test_threat_beyond_segment_end_uses_the_end_point():
    p = problem([[0, 0]], [[10, 0]], threats=[[14, 0]], threat_lookahead_s=1e6)
    assert breakdown(p, np.zeros((1, 4))).min_threat_distance_km == pytest.approx(4.0)


@pytest.mark.parametrize(
    ("case", "constraint"),
    [
        ("yaw", "yaw"),
        ("initial_turn", "yaw"),
        ("segment", "segment"),
        ("threat", "threat"),
        ("separation", "separation"),
        ("boundary", "boundary"),
    ],
)
def test_each_constraint_alone_makes_a_plan_infeasible(case, constraint):
    offsets = np.zeros((1, 4))
    kwargs: dict = {}
    origins, targets = [[0.0, 0.0]], [[10.0, 0.0]]
    if case == "yaw":
        offsets[0, 1] = 1.5  # P1 (2,0) -> P2 (4,1.5): a 37 deg turn at P1
    elif case == "initial_turn":
        kwargs["headings"] = [math.radians(90)]
    elif case == "segment":
        origins, targets = [[0.0, 0.0]], [[2.4, 0.0]]  # m_v = 3, steps of 0.6 km
        offsets[0, :3] = [0.0, 0.0, 0.0]
        kwargs["limits"] = Limits(LIMITS.max_yaw_rad, 0.7, 1.0, 10.0)
    elif case == "threat":
        kwargs["threats"] = [[5.0, 2.0]]
    elif case == "separation":
        origins, targets = [[0.0, 0.0], [0.0, 0.5]], [[10.0, 0.0], [10.0, 0.5]]
        offsets = np.zeros((2, 4))
    elif case == "boundary":
        origins, targets = [[8.0, 0.0]], [[8.0, 6.0]]
        offsets[0] = [-2.4, -2.4, -2.4, -2.4]  # all four waypoints at x = 10.4
        kwargs["limits"] = Limits(math.radians(90), 0.5, 1.0, 10.0)
    b = breakdown(problem(origins, targets, **kwargs), offsets)
    assert not b.feasible
    assert b.violations[constraint] > 0
    assert all(v == 0 for k, v in b.violations.items() if k != constraint), b.violations


def test_time_sync_sees_a_crossing_that_same_index_misses():
    # Two UAVs crossing at the same moment at (5, 0): same-index waypoints are 2 km apart.
    origins = [[0.0, 0.0], [5.0, -5.0]]
    targets = [[10.0, 0.0], [5.0, 5.0]]
    sync = breakdown(
        problem(origins, targets, separation="time_sync", lookahead_s=30.0), np.zeros((2, 4))
    )
    same = breakdown(problem(origins, targets, separation="same_index"), np.zeros((2, 4)))
    assert sync.min_separation_km == pytest.approx(0.0, abs=1e-9)
    assert same.min_separation_km > 1.0
    assert sync.violations["separation"] > 0 and same.violations["separation"] == 0


def test_time_sync_does_not_flag_paths_that_cross_at_different_times():
    # B reaches the crossing point 25 s after A has passed it.
    origins, targets = [[0.0, 0.0], [5.0, -10.0]], [[10.0, 0.0], [5.0, 10.0]]
    b = breakdown(problem(origins, targets, lookahead_s=1e6), np.zeros((2, 4)))
    assert b.violations["separation"] == 0
    # Relative position (0.2t - 5, 10 - 0.2t) is closest at 0.2t = 7.5: 2.5 * sqrt(2) km.
    assert b.min_separation_km == pytest.approx(2.5 * math.sqrt(2), rel=1e-6)


def test_lookahead_limits_the_time_sync_check():
    # The closest approach above happens at t = 37.5 s; a 30 s look-ahead stops at (1, 4) km.
    origins, targets = [[0.0, 0.0], [5.0, -10.0]], [[10.0, 0.0], [5.0, 10.0]]
    b = breakdown(problem(origins, targets, lookahead_s=30.0), np.zeros((2, 4)))
    assert b.min_separation_km == pytest.approx(math.hypot(1.0, 4.0), rel=1e-6)


def test_pairs_too_far_apart_to_meet_within_the_lookahead_are_not_checked():
    # Reach at the default 30 s: 1 + 2 * 0.2 * 30 = 13 km.
    far = problem([[0.0, 0.0], [0.0, 13.5]], [[10.0, 0.0], [10.0, 13.5]])
    near = problem([[0.0, 0.0], [0.0, 12.5]], [[10.0, 0.0], [10.0, 12.5]])
    assert far.pairs[0].size == 0 and near.pairs[0].size == 1
    assert far.index_pairs[0].size == 1  # eq. 13's cost term still sees every pair


def test_threats_out_of_reach_within_the_lookahead_are_left_out():
    # Reach at H = 30 s, UAV and threat both at 0.2 km/s: 3 + 0.4 * 30 = 15 km.
    vel = [[0.2, 0.0], [0.2, 0.0]]
    p = problem([[0, 0]], [[10, 0]], threats=[[0, 14.9], [0, 15.1]], threat_vel=vel)
    assert p.threat_lists.mask.tolist() == [[True]]
    assert p.threat_lists.y.tolist() == [[14.9]]
    far = problem([[0, 0]], [[10, 0]], threats=[[0, 15.1]], threat_vel=vel[:1])
    assert breakdown(far, np.zeros((1, 4))).threat_cost == 0.0


def test_moving_threat_is_met_where_it_will_be():
    # Static threat far off the path; moving at 0.1 km/s it crosses the path when the UAV does.
    p_static = problem([[0, 0]], [[10, 0]], threats=[[5, -2.5]])
    p_moving = problem([[0, 0]], [[10, 0]], threats=[[5, -2.5]], threat_vel=[[0.0, 0.1]])
    assert breakdown(p_static, np.zeros((1, 4))).min_threat_distance_km == pytest.approx(2.5)
    assert breakdown(p_moving, np.zeros((1, 4))).min_threat_distance_km < 0.1


def test_unused_waypoints_add_no_cost():
    # 1.2 km to go: with S_min = 0.5 km the UAV uses one waypoint of four (decision 8), and
    # its plan must cost exactly what the same path costs posed with m = 1.
    near_target = dict(origins=[[0, 0]], targets=[[1.2, 0]], threats=[[0.6, 3.5]])
    four, one = problem(**near_target), problem(**near_target, m=1)
    assert four.frame.waypoints_used[0] == 1
    offsets = np.array([[0.3, 0.0, 0.0, 0.0]])
    b4, b1 = breakdown(four, offsets), breakdown(one, offsets[:, :1])
    assert b4.threat_cost == pytest.approx(b1.threat_cost, rel=1e-12) and b1.threat_cost > 0
    assert b4.cost == pytest.approx(b1.cost, rel=1e-12)
    assert b4.violation == b1.violation


def reference_cost(p: HorizonProblem, offsets: np.ndarray) -> tuple[float, float]:
    """Eq. 9-13 with plain loops, same-index separation; threats at T_j + v_j t while the UAV
    flies at the common speed from t = 0; fixed tracks' points at the same indices."""
    pts = p.frame.decode(offsets)
    fixed = [np.column_stack([f.x, f.y]) for f in p.fixed]
    n_uavs, q = pts.shape[0], pts.shape[1]
    yaw = length = threat = sep = 0.0
    viol = 0.0
    for v in range(n_uavs):
        heads = [
            math.atan2(pts[v, i + 1, 1] - pts[v, i, 1], pts[v, i + 1, 0] - pts[v, i, 0])
            for i in range(q - 1)
        ]
        turns = [
            abs((heads[i + 1] - heads[i] + math.pi) % (2 * math.pi) - math.pi) for i in range(q - 2)
        ]
        yaw += sum(turns)
        first = abs((heads[0] - p.heading_rad[v] + math.pi) % (2 * math.pi) - math.pi)
        viol += sum(max(0.0, t - p.limits.max_yaw_rad) for t in [*turns, first])
        flown = 0.0
        for i in range(q - 1):
            a, b = pts[v, i], pts[v, i + 1]
            s = math.dist(a, b)
            length += s
            viol += max(0.0, p.limits.min_segment_km - s)
            t_a, t_b = flown / p.speed_kmps, (flown + s) / p.speed_kmps
            flown += s
            for j, t in enumerate(p.threat_pos):
                if not p.threat_mask[v, j]:
                    continue
                # Relative to the moving threat the UAV flies from a_rel to b_rel.
                a_rel = a - (t + p.threat_vel[j] * t_a)
                b_rel = b - (t + p.threat_vel[j] * t_b)
                ab = b_rel - a_rel
                u = min(max(-float(a_rel @ ab) / float(ab @ ab), 0.0), 1.0)
                d = float(np.hypot(*(a_rel + u * ab)))
                threat += 3.0 / d
                viol += max(0.0, 3.0 - d)
        for i in range(1, q - 1):
            for c in pts[v, i]:
                viol += max(0.0, abs(c) - p.limits.area_half_width_km)
    for v in range(n_uavs):
        for u in range(n_uavs):
            if u != v:
                d = [math.dist(pts[v, i], pts[u, i]) for i in range(1, q - 1)]
                sep += sum(p.limits.min_separation_km / x for x in d)
                if u > v:
                    viol += max(0.0, p.limits.min_separation_km - min(d))
        for track in fixed:
            d = [math.dist(pts[v, i], track[i]) for i in range(1, q - 1)]
            sep += 2 * sum(p.limits.min_separation_km / x for x in d)  # (v, f) and (f, v)
            viol += max(0.0, p.limits.min_separation_km - min(d))
    return 0.2 * yaw + 0.2 * length + 0.3 * threat + 0.3 * sep, viol


@pytest.mark.parametrize("moving", [False, True], ids=["static", "moving+fixed"])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_vectorised_cost_equals_plain_loop_reference(precision, moving):
    from planner_service.planning.cost import FixedTrack

    origins = [[-9.8, -9.8], [9.8, -9.8], [9.8, 9.8], [-9.8, 9.8]]
    targets = [[4.0, 4.0], [-4.0, 4.0], [-4.0, -4.0], [4.0, -4.0]]
    threats = targets
    mask = ~np.eye(4, dtype=bool)
    p = problem(
        origins,
        targets,
        headings=np.radians([45, 135, 225, 315]),
        threats=threats,
        mask=mask,
        separation="same_index",
        precision=precision,
        threat_lookahead_s=1e6,  # every threat in reach: the reference has no broad phase
        threat_vel=[[0.1, 0.0], [0.0, -0.15], [-0.05, 0.05], [0.0, 0.0]] if moving else None,
        fixed=(FixedTrack(np.linspace(-5, 5, 7), np.linspace(0, 3, 7)),) if moving else (),
    )
    rng = np.random.default_rng(11)
    offsets = rng.uniform(-10, 10, size=(25, 4, 4))
    offsets[:5] *= 0.05  # some nearly straight, mostly infeasible through the threats
    ev = evaluate(p, offsets)
    rtol = 1e-10 if precision == "float64" else 2e-4
    for k in range(len(offsets)):
        cost, viol = reference_cost(p, offsets[k])
        assert ev.cost[k] == pytest.approx(cost, rel=rtol)
        assert ev.violation[k] == pytest.approx(
            viol, rel=rtol, abs=1e-4 if precision == "float32" else 1e-9
        )


def test_cpa_never_exceeds_densely_sampled_distance():
    origins = [[-9.8, -9.8], [9.8, -9.8], [0.0, -9.0]]
    targets = [[4.0, 4.0], [-4.0, 4.0], [0.0, 9.0]]
    p = problem(origins, targets, lookahead_s=1e6)
    rng = np.random.default_rng(5)
    offsets = rng.uniform(-5, 5, size=(10, 3, 4))
    pts = p.frame.decode(offsets)
    from planner_service.planning.cost import _Paths

    sep = _Paths(p, offsets).separation_distance()  # (P, n)
    for k in range(len(offsets)):
        tracks = [_sample(pts[k, v], 0.2, 0.05) for v in range(3)]
        for pair, (a, b) in enumerate(zip(*p.pairs, strict=True)):
            n = min(len(tracks[a]), len(tracks[b]))
            sampled = np.min(np.linalg.norm(tracks[a][:n] - tracks[b][:n], axis=1))
            assert sep[pair, k] <= sampled + 1e-9
            assert sep[pair, k] >= sampled - 0.2 * 0.05 * 2  # within one sample's relative motion


def _sample(path: np.ndarray, speed: float, dt: float) -> np.ndarray:
    seg = np.diff(path, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    s = np.arange(0.0, cum[-1], speed * dt)
    return np.column_stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])])


@pytest.mark.parametrize("separation", ["time_sync", "same_index"])
def test_fused_evaluation_equals_the_sum_of_its_terms(separation):
    from planner_service.planning.cost import FixedTrack, cost_terms

    origins = [[-9.8, -9.8], [-8.0, -9.0], [2.0, 2.0]]
    targets = [[4.0, 4.0], [-6.0, 4.0], [3.2, 2.4]]  # the third is close: fewer waypoints
    fixed = (FixedTrack(np.array([-9.0, -9.0]), np.array([-9.5, 5.0])),)
    p = problem(
        origins, targets, threats=[[-4, -4], [4, -4], [-4, 4]], separation=separation,
        fixed=fixed,
    )  # fmt: skip
    assert not p.frame.active.all() and p.pairs[0].size > 0
    offsets = np.random.default_rng(2).uniform(-6, 6, size=(30, 3, 4))
    fused, terms = evaluate(p, offsets), cost_terms(p, offsets)
    np.testing.assert_allclose(fused.cost, terms.cost, rtol=1e-12)
    np.testing.assert_allclose(fused.violation, terms.violation, rtol=1e-12, atol=1e-12)
    assert (fused.violation > 0).all() and np.ptp(fused.violation) > 1.0
