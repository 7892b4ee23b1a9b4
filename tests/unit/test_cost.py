"""The cost of eq. 9-13 and the constraints on the flown path: hand-worked cases, and every term
against a plain-loop reference that derives the flight with trigonometry (the kernels use
vector algebra), for random headings, moving threats, fixed tracks and unused waypoints."""

import math
from dataclasses import replace as dc_replace

import numpy as np
import pytest

from planner_service.planning.cost import breakdown, evaluate, model_of
from planner_service.planning.flight import (
    SPLIT_SWEEP_RAD,
    TURN_CHORDS,
    FlownPath,
    flown_paths,
)
from planner_service.planning.problem import (
    TIER_CRITICAL,
    TIER_SEPARATION,
    TIER_THREAT,
    TIER_TURN,
    FixedTrack,
    HorizonProblem,
    Limits,
)
from swarm_common.zones import Airspace, CircleZone, PolygonZone
from tests.unit.horizon import LIMITS, R_TURN, problem

# The float64 kernels compile (~40 s) on their first call: one worker pays that, not each.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("cost-float64")]

# --- hand-worked cases -----------------------------------------------------------------------


def test_straight_path_has_zero_yaw_and_length_of_ot():
    p = problem([[0, 0]], [[10, 0]])
    b = breakdown(p, np.zeros((1, 4)))
    assert b.yaw_cost == pytest.approx(0.0, abs=1e-12)
    assert b.max_sweep_deg == pytest.approx(0.0, abs=1e-9)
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


def test_the_path_flies_on_after_t_to_the_end_of_the_lookahead():
    # T is 4 km out (20 s at 0.2 km/s); within the 30 s look-ahead the UAV flies on 2 km past
    # it, through a threat 1 km beyond T that the polyline itself never comes near.
    p = problem([[0, 0]], [[4, 0]], threats=[[5, 0]], radius=[0.5], missile=[0.0])
    b = breakdown(p, np.zeros((1, 4)))
    assert b.min_threat_distance_km == pytest.approx(0.0, abs=1e-9)
    assert b.violations["threat"] > 0
    short = problem([[0, 0]], [[4, 0]], threats=[[5, 0]], radius=[0.5], missile=[0.0],
                    lookahead_s=20.0)  # fmt: skip
    assert breakdown(short, np.zeros((1, 4))).min_threat_distance_km == pytest.approx(1.0)


def test_a_heading_off_the_path_flies_an_arc_of_the_turn_radius():
    # Heading north, target 10 km east: the vehicle turns right on a circle of radius R
    # centred at (R, 0) until it points at P_1, and arrives at P_1 heading along the tangent.
    p = problem([[0, 0]], [[10, 0]], headings=[math.pi / 2])
    flight = flown_paths(np.zeros((1, 4)), *_packed(p))[0]
    p1 = np.array([2.0, 0.0])
    centre = np.array([R_TURN, 0.0])
    a = np.array(flight.vertices[1])
    assert np.linalg.norm(a - centre) == pytest.approx(R_TURN)
    tangent = p1 - a
    assert float(tangent @ (a - centre)) == pytest.approx(0.0, abs=1e-9)  # tangent at A
    for t in np.linspace(0.0, flight.durations[0], 9):
        x, y = flight.position_at(float(t))
        assert math.hypot(x - centre[0], y - centre[1]) == pytest.approx(R_TURN)
    arrival_deg = math.degrees(math.atan2(tangent[1], tangent[0]))  # east-south-east
    b = breakdown(p, np.zeros((1, 4)))
    assert b.max_sweep_deg >= 90.0 - arrival_deg - 1e-6  # the first leg's arc (later ones less)
    assert flight.sweeps[0] == pytest.approx(math.radians(90.0 - arrival_deg))
    assert flight.headings[1] == pytest.approx((tangent / np.linalg.norm(tangent)).tolist())
    # Eq. 1 is the paper's, on the plan: a straight polyline has no turn, whatever is flown.
    assert b.max_yaw_deg == pytest.approx(0.0, abs=1e-5)


def test_a_waypoint_behind_within_two_turn_radii_cannot_be_reached():
    # Heading west, P_1 0.8 km east: the sim passes such a waypoint by (sim.world.OwnUav).
    p = problem([[0, 0]], [[4, 0]], headings=[math.pi])
    b = breakdown(p, np.zeros((1, 4)))
    # The first leg alone misses by 2R - 0.8 km (the legs after it, flown from where the
    # model's arc left the vehicle, may miss too).
    assert b.violations["reach"] >= 2 * R_TURN - 0.8 - 1e-9
    assert b.worst is not None and b.worst[0] == "reach"
    assert b.tiers[TIER_CRITICAL] > 0


@pytest.mark.parametrize(
    ("case", "constraint", "tier"),
    [
        ("yaw", "yaw", TIER_TURN),
        ("segment", "segment", TIER_TURN),
        ("threat", "threat", TIER_THREAT),
        ("missile", "missile", TIER_CRITICAL),
        ("separation", "separation", TIER_SEPARATION),
        ("keepout", "keepout", TIER_SEPARATION),
        ("boundary", "boundary", TIER_THREAT),
        ("zone", "zone", TIER_THREAT),
    ],
)
def test_each_constraint_alone_makes_a_plan_infeasible(case, constraint, tier):
    offsets = np.zeros((1, 4))
    kwargs: dict = {}
    origins, targets = [[0.0, 0.0]], [[10.0, 0.0]]
    if case == "yaw":
        offsets[0, 1] = 1.5  # P1 (2,0) -> P2 (4,1.5): a 37 deg turn at P1
    elif case == "segment":
        origins, targets = [[0.0, 0.0]], [[2.4, 0.0]]  # m_v = 3, steps of 0.6 km
        kwargs["limits"] = Limits(LIMITS.max_yaw_rad, 0.7, 1.0, 10.0, R_TURN)
        kwargs["lookahead_s"] = 10.0  # no run-on past T out of the area
    elif case == "threat":
        kwargs.update(threats=[[5.0, 2.5]], missile=[2.0])
    elif case == "missile":
        kwargs.update(threats=[[5.0, 1.5]], radius=[0.0], missile=[2.0])
    elif case == "separation":
        origins, targets = [[0.0, 0.0], [0.0, 0.5]], [[10.0, 0.0], [10.0, 0.5]]
        offsets = np.zeros((2, 4))
    elif case == "keepout":
        kwargs.update(threats=[[5.0, 1.0]], radius=[0.0], missile=[0.0], keepout=[1.5])
    elif case == "boundary":
        origins, targets = [[9.0, -5.0]], [[9.0, 5.0]]
        offsets[0] = [-1.5, -1.5, -1.5, -1.5]  # all four waypoints at x = 10.5
        kwargs["limits"] = Limits(math.radians(90), 0.5, 1.0, 10.0, R_TURN)
        kwargs["lookahead_s"] = 1.0
    elif case == "zone":
        kwargs["airspaces"] = (Airspace((PolygonZone(((4.0, -0.5), (6.0, -0.5), (5.0, 0.5))),)),)
    b = breakdown(problem(origins, targets, **kwargs), offsets)
    assert not b.feasible
    assert b.violations[constraint] > 0
    assert all(v == 0 for k, v in b.violations.items() if k != constraint), b.violations
    assert b.tiers[tier] > 0 and sum(b.tiers) == pytest.approx(b.tiers[tier])


# --- no-fly zones (issue 12) -------------------------------------------------------------------

# A non-convex exclusion polygon (a V whose notch opens toward the UAV) across the direct line
# from (0, 0) to (10, 0): no vertex lies on the line's far side of the notch, only edges cross.
NOTCH = PolygonZone(((4.0, -2.0), (6.0, -2.0), (6.0, 2.0), (4.0, 2.0), (5.0, 0.3)))


@pytest.mark.parametrize(
    "zone",
    [NOTCH, CircleZone(5.0, 0.0, 1.5),
     PolygonZone(((4.0, -3.0), (4.1, -3.0), (4.1, 3.0), (4.0, 3.0)))],  # a wall, no vertex near
)
def test_a_plan_through_a_zone_is_infeasible_and_one_around_it_is_not(zone):
    p = problem([[0.0, 0.0]], [[10.0, 0.0]], airspaces=(Airspace((zone,)),), lookahead_s=1.0,
                limits=Limits(math.radians(60), 0.5, 1.0, 10.0, R_TURN))  # fmt: skip
    through = breakdown(p, np.zeros((1, 4)))
    assert through.violations["zone"] > 0 and through.worst is not None
    assert through.worst[0] == "zone" and through.tiers[TIER_THREAT] > 0
    assert through.min_zone_km < 0
    around = breakdown(p, np.array([[2.0, 4.0, 4.0, 2.0]]))
    assert around.violations["zone"] == 0, around.violations
    assert around.min_zone_km > p.zone_margin_km
    # graded: half way out is less violated than straight through
    half = breakdown(p, np.array([[1.0, 2.0, 2.0, 1.0]]))
    assert 0 < half.violations["zone"] < through.violations["zone"] or half.violations["zone"] == 0


def test_an_inclusion_zone_holds_the_path_inside():
    # Allowed: the disc of radius 6 km about (5, 0); a path bulging 4 km north leaves it there.
    inside = Airspace((CircleZone(5.0, 0.0, 6.0, inclusion=True),))
    p = problem([[0.0, 0.0]], [[10.0, 0.0]], airspaces=(inside,), lookahead_s=1.0,
                limits=Limits(math.radians(60), 0.5, 1.0, 10.0, R_TURN))  # fmt: skip
    assert breakdown(p, np.zeros((1, 4))).violations["zone"] == 0
    out = breakdown(p, np.array([[2.0, 6.0, 6.0, 2.0]]))
    assert out.violations["zone"] > 0 and out.min_zone_km < 0
    # A UAV no airspace holds is not constrained by it.
    free = problem([[0.0, 0.0]], [[10.0, 0.0]], airspaces=(inside,), lookahead_s=1.0,
                   airspace_mask=np.zeros((1, 1), bool),
                   limits=Limits(math.radians(60), 0.5, 1.0, 10.0, R_TURN))  # fmt: skip
    assert breakdown(free, np.array([[2.0, 6.0, 6.0, 2.0]])).violations["zone"] == 0


def test_a_feasible_zone_plan_keeps_the_sampled_flight_out():
    # Random headings and plans: wherever the term says 0, the flight sampled every 0.05 s
    # (arcs as flown, not as chords) stays out of the exclusions and inside the inclusions.
    rng = np.random.default_rng(7)
    from swarm_common.zones import clearance_km

    air = ZONES[0]
    checked = 0
    for _ in range(40):
        heading = rng.uniform(-math.pi, math.pi, 1)
        p = problem([[-9.0, -2.0]], [[8.0, 3.0]], headings=heading, airspaces=(air,),
                    lookahead_s=60.0)  # fmt: skip
        offsets = rng.uniform(-5, 5, size=(1, 4))
        b = breakdown(p, offsets)
        flight = flown_paths(offsets, *_packed(p))[0]
        worst = min(clearance_km(air, *flight.position_at(float(t)))
                    for t in np.arange(0.0, 60.0, 0.05))  # fmt: skip
        if b.violations["zone"] == 0:
            checked += 1
            assert worst >= p.zone_margin_km - 1e-6
        if worst < 0:
            assert b.violations["zone"] > 0
    assert checked >= 3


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
    b = breakdown(problem(origins, targets, lookahead_s=60.0), np.zeros((2, 4)))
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


def test_threats_out_of_reach_within_the_lookahead_are_left_out():
    # Reach at H = 30 s, UAV and threat both at 0.2 km/s: 3 + 0.4 * 30 = 15 km.
    vel = [[0.2, 0.0], [0.2, 0.0]]
    p = problem([[0, 0]], [[10, 0]], threats=[[0, 14.9], [0, 15.1]], threat_vel=vel)
    assert p.disc_lists.mask.tolist() == [[True]]
    assert p.disc_lists.y.tolist() == [[14.9]]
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
    assert b4.violations == b1.violations


def test_eq_13_counts_only_waypoints_both_uavs_use():
    # Issue 10 item 6: UAV 1 is 1.2 km from its target and uses one waypoint; its three unused
    # ones sit on T and must not add d_min / d terms against UAV 0's waypoints.
    origins, targets = [[0.0, 0.0], [1.0, 1.0]], [[10.0, 0.0], [2.2, 1.0]]
    p = problem(origins, targets)
    assert p.frame.waypoints_used.tolist() == [4, 1]
    pts = p.frame.decode(np.zeros((2, 4)))
    d = math.dist(pts[0, 1], pts[1, 1])  # P_01 against P_11 only
    assert breakdown(p, np.zeros((2, 4))).separation_cost == pytest.approx(0.3 * 2 * 1.0 / d)


# --- fixed tracks (issue 10 item 3) -------------------------------------------------------------


def crossing_with(track: FixedTrack) -> HorizonProblem:
    """UAV 0 flies east along y = 0 from (-5, 0); the fixed track crosses at (0, 0) at the
    same moment, 25 s in, flying north."""
    return problem([[-5.0, 0.0]], [[15.0, 0.0]], fixed=(track,))


def test_separation_sees_a_fixed_track_over_the_whole_lookahead():
    # The same straight line as two points and as a polyline of 0.5 km legs: both cross.
    y = np.arange(-5.0, 5.01, 0.5)
    dense = FixedTrack(np.zeros_like(y), y)
    sparse = FixedTrack(np.array([0.0, 0.0]), np.array([-5.0, 5.0]))
    for track in (dense, sparse):
        b = breakdown(crossing_with(track), np.zeros((1, 4)))
        assert b.min_separation_km == pytest.approx(0.0, abs=1e-9)
        assert b.violations["separation"] == pytest.approx(1.0)


def test_a_fixed_track_flies_on_past_its_end():
    # Only 1 km of polyline, ending 4 km before the crossing: flown on, it still crosses.
    short = FixedTrack(np.array([0.0, 0.0]), np.array([-5.0, -4.0]))
    assert breakdown(crossing_with(short), np.zeros((1, 4))).min_separation_km == pytest.approx(
        0.0, abs=1e-9
    )


def test_planned_paths_are_separated_after_reaching_t():
    # UAV 0 reaches T at (2, 0) after 10 s and flies on east; UAV 1 crosses (4, 0) at 20 s.
    p = problem([[0.0, 0.0], [4.0, -4.0]], [[2.0, 0.0], [4.0, 6.0]])
    b = breakdown(p, np.zeros((2, 4)))
    assert b.min_separation_km == pytest.approx(0.0, abs=1e-9)


# --- the flown model -------------------------------------------------------------------------


def _packed(p: HorizonProblem):
    m = model_of(p)
    return m.uav, m.stations, m.k


@pytest.mark.parametrize("heading_deg", [0, 10, 45, 90, 135, 170, -60, -120, 179])
def test_the_arc_stays_within_its_bulge_of_the_chord_at_equal_times(heading_deg):
    p = problem([[0.0, 0.0]], [[8.0, 3.0]], headings=[math.radians(heading_deg)])
    f = flown_paths(np.array([[1.0, -0.5, 0.3, 0.0]]), *_packed(p))[0]
    for leg, sweep in enumerate(f.sweeps):
        (ox, oy), (ax, ay) = f.vertices[2 * leg], f.vertices[2 * leg + 1]
        arc = f.durations[2 * leg]
        start = sum(f.durations[: 2 * leg])
        bulge = R_TURN * (1 - math.cos(sweep / 2))
        worst = 0.0
        for t in np.linspace(0.0, arc, 200):
            x, y = f.position_at(float(start + t))
            frac = t / arc if arc > 0 else 0.0
            cx, cy = ox + frac * (ax - ox), oy + frac * (ay - oy)
            worst = max(worst, math.hypot(x - cx, y - cy))
        assert worst <= bulge + 1e-9
        assert worst >= 0.99 * bulge  # and the bound is tight: reached at mid-arc


def test_modelled_separation_is_a_lower_bound_of_the_sampled_flight():
    rng = np.random.default_rng(5)
    origins = [[-9.8, -9.8], [9.8, -9.8], [0.0, -9.0]]
    targets = [[4.0, 4.0], [-4.0, 4.0], [0.0, 9.0]]
    for trial in range(6):
        headings = rng.uniform(-math.pi, math.pi, 3)
        p = problem(origins, targets, headings=headings, lookahead_s=60.0)
        offsets = rng.uniform(-4, 4, size=(3, 4))
        b = breakdown(p, offsets)
        flights = flown_paths(offsets, *_packed(p))
        times = np.arange(0.0, 60.0, 0.05)
        tracks = [np.array([f.position_at(float(t)) for t in times]) for f in flights]
        sampled = min(
            float(np.min(np.linalg.norm(tracks[a] - tracks[b_], axis=1)))
            for a, b_ in zip(*p.pairs, strict=True)
        )
        bulges = sum(R_TURN * (1 - math.cos(max(f.sweeps) / 2)) for f in flights)
        assert b.min_separation_km <= sampled + 1e-6, trial
        assert b.min_separation_km >= sampled - bulges - 0.4 * 0.05 - 1e-6, trial


# --- every term against a plain-loop reference ------------------------------------------------


def _cs_leg(x0, heading, p, radius):
    """One leg flown from x0 with heading (rad) to p, by trigonometry: the arc's end A, its
    sweep and bulge, the arrival heading (rad), and by how much p cannot be reached."""
    h = np.array([math.cos(heading), math.sin(heading)])
    d = p - x0
    chord = float(np.hypot(*d))
    if chord <= 1e-9:
        return x0, 0.0, 0.0, heading, 0.0
    s = 1.0 if h[0] * d[1] - h[1] * d[0] >= 0 else -1.0
    centre = x0 + s * radius * np.array([-h[1], h[0]])
    q = p - centre
    dist = float(np.hypot(*q))
    miss = radius - dist
    if h @ d < 0 and chord < 2 * radius:
        miss = max(miss, 2 * radius - chord)
    ang_t = math.atan2(q[1], q[0]) - s * math.acos(radius / max(dist, radius))
    a = centre + radius * np.array([math.cos(ang_t), math.sin(ang_t)])
    sweep = (s * (ang_t - math.atan2(*(x0 - centre)[::-1]))) % (2 * math.pi)
    if sweep > 2 * math.pi - 0.5:
        sweep = 0.0
    return a, sweep, radius * (1 - math.cos(sweep / 2)), ang_t + s * math.pi / 2, max(miss, 0.0)


def reference(p: HorizonProblem, offsets: np.ndarray) -> dict[str, float]:
    """Rows of one plan by plain loops: the flight by trigonometry, every term as written in
    the paper and in ``terms``' docstrings, every sum in float64."""
    lim, speed, horizon = p.limits, p.speed_kmps, p.lookahead_s
    w_yaw, w_len, w_threat, w_sep = p.weights
    radius = lim.turn_radius_km
    pts = p.frame.decode(offsets)
    used = p.frame.waypoints_used
    m = p.frame.m
    out = dict.fromkeys(
        ["yaw_cost", "length_cost", "threat_cost", "separation_cost", "reach", "missile",
         "separation", "keepout", "separation_band", "separation_ahead", "threat", "boundary",
         "yaw", "segment", "zone"], 0.0,
    )  # fmt: skip
    out.update(min_threat_km=math.inf, min_separation_km=math.inf, max_yaw_rad=0.0,
               min_segment_km=math.inf, max_coordinate_km=0.0, max_sweep_rad=0.0,
               min_zone_km=math.inf)  # fmt: skip
    flights = []
    until = []  # per UAV: its pairs are judged up to then (the strike + pair_after_strike_s)
    for v in range(p.n_uavs):
        heading = float(p.heading_rad[v])
        verts, durs, bulges, headings = [pts[v, 0]], [], [], [heading]
        c_verts, c_durs, c_pads = [pts[v, 0]], [], []  # the clearance pieces: arcs as chords
        c_legs: list[int] = []  # each arc chord's leg; -1 on tangents and the run-on
        for leg in range(m + 1):
            start, end = pts[v, leg], pts[v, leg + 1]
            a, sweep, bulge, heading_t, miss = _cs_leg(start, heading, end, radius)
            out["reach"] += miss
            out["max_sweep_rad"] = max(out["max_sweep_rad"], sweep)
            verts += [a, end]
            durs += [radius * sweep / speed, math.dist(a, end) / speed]
            bulges.append(bulge)
            side = math.copysign(1.0, math.cos(heading) * (end - start)[1]
                                 - math.sin(heading) * (end - start)[0])  # fmt: skip
            centre = start + side * radius * np.array([-math.sin(heading), math.cos(heading)])
            parts = TURN_CHORDS if leg == 0 and sweep > SPLIT_SWEEP_RAD else 1  # a wide turn
            for part in range(1, parts):
                turn = side * sweep * part / parts
                cos, sin = math.cos(turn), math.sin(turn)
                rot = np.array([[cos, -sin], [sin, cos]])
                c_verts.append(centre + rot @ (start - centre))
            c_verts += [a, end]
            c_durs += [durs[-2] / parts] * parts + [durs[-1]]
            c_pads += [radius * (1 - math.cos(sweep / (2 * parts)))] * parts + [0.0]
            c_legs += [leg] * parts + [-1]  # the tangent closes the leg
            if math.dist(start, end) > 1e-9:
                heading = heading_t
            headings.append(heading)
        run = max(horizon - sum(durs), 0.0)
        verts.append(verts[-1] + speed * run * np.array([math.cos(heading), math.sin(heading)]))
        durs.append(run)
        judged = _strike_time(p, v, verts, durs) + p.escape_s  # inf: never struck
        until.append(judged - p.escape_s + min(p.pair_after_strike_s, p.escape_s))
        v_t0 = np.concatenate([[0.0], np.cumsum(durs)[:-1]])
        c_verts.append(verts[-1])
        c_durs.append(run)
        c_pads.append(0.0)
        c_legs.append(-1)
        c_t0 = np.concatenate([[0.0], np.cumsum(c_durs)[:-1]])

        def pad_of(piece: int, pads=tuple(c_pads)) -> float:
            return pads[piece]

        flights.append((c_verts, c_durs, c_t0, pad_of))
        # the no-fly zones of every airspace that holds the UAV, on the clearance pieces
        pieces = [(c_verts[i], c_verts[i] + _flown(c_t0[i], c_durs[i], judged)
                   * (c_verts[i + 1] - c_verts[i]), c_pads[i]) for i in range(len(c_durs))
                  if not (c_legs[i] >= 0 and c_durs[i] <= 0.0) and c_t0[i] < judged]  # fmt: skip
        for a, airspace in enumerate(p.airspaces):
            if p.held[v, a]:
                excess, clear = _zone_reference(airspace, pieces, p.zone_margin_km)
                out["zone"] += excess
                out["min_zone_km"] = min(out["min_zone_km"], clear)
        # eq. 1, 10 on the plan's polyline: chord P_i-1 P_i to chord P_i P_i+1
        for i in range(1, int(used[v]) + 1):
            incoming = math.atan2(*(pts[v, i] - pts[v, i - 1])[::-1])
            outgoing = math.atan2(*(pts[v, i + 1] - pts[v, i])[::-1])
            turn = abs((outgoing - incoming + math.pi) % (2 * math.pi) - math.pi)
            out["yaw_cost"] += w_yaw * turn
            out["yaw"] += max(turn - lim.max_yaw_rad, 0.0)
            out["max_yaw_rad"] = max(out["max_yaw_rad"], turn)
        # eq. 2, 11 on the paper's segments, the length as flown
        for i in range(int(used[v]) + 1):
            chord = math.dist(pts[v, i], pts[v, i + 1])
            out["length_cost"] += w_len * (durs[2 * i] + durs[2 * i + 1]) * speed
            if used[v] > 0:
                out["segment"] += max(lim.min_segment_km - chord, 0.0)
                out["min_segment_km"] = min(out["min_segment_km"], chord)
        # eq. 3: every arc's two ends padded with its bulge, up to the last leg in use
        for leg in range(int(used[v]) + 1):
            for at in (2 * leg, 2 * leg + 1):
                if v_t0[at] >= judged:
                    continue  # reached after the strike: never flown
                for c in verts[at]:
                    padded = abs(c) + bulges[leg]
                    out["boundary"] += max(padded - lim.area_half_width_km, 0.0)
                    out["max_coordinate_km"] = max(out["max_coordinate_km"], padded)
        # eq. 4, 5, 12 against every disc that applies
        dl = p.disc_lists
        for j in range(dl.count):
            if not dl.mask[v, j]:
                continue
            pos, vel = np.array([dl.x[v, j], dl.y[v, j]]), np.array([dl.vx[v, j], dl.vy[v, j]])
            leg_d = [math.inf] * (m + 1)  # the nearest over each leg (its arc and tangent)
            tangent = 0
            for i in range(len(c_durs)):
                if c_legs[i] >= 0 and c_durs[i] <= 0.0:
                    continue  # an arc flown for no time: the point the tangent starts from
                leg = c_legs[i] if c_legs[i] >= 0 else tangent
                if c_legs[i] < 0:
                    tangent += 1
                if c_t0[i] >= judged:
                    continue  # flown after the strike
                start = c_verts[i] - (pos + vel * c_t0[i])
                seg = (c_verts[i + 1] - c_verts[i]) - vel * c_durs[i]
                ss = max(float(seg @ seg), 1e-9)
                u = min(max(-float(start @ seg) / ss, 0.0), _flown(c_t0[i], c_durs[i], judged))
                dd = float(np.hypot(*(start + u * seg))) - c_pads[i]
                if leg <= m:
                    leg_d[leg] = min(leg_d[leg], dd)
                for name in ("missile", "threat"):  # a radius of 0: not in it
                    r = getattr(dl, f"{name}_km")[v, j]
                    out[name] += max(r - dd, 0.0) if r > 0 else 0.0
                if dl.keepout_km[v, j] > 0:
                    _split(out, "keepout", dl.keepout_km[v, j], dd, lim.separation_margin_km)
                if dl.threat_km[v, j] > 0:
                    out["min_threat_km"] = min(out["min_threat_km"], dd)
                if dl.keepout_km[v, j] > 0:
                    clear = dd - dl.keepout_km[v, j] + lim.min_separation_km
                    out["min_separation_km"] = min(out["min_separation_km"], clear)
            if dl.threat_km[v, j] > 0:
                for i in range(int(used[v]) + 1):
                    dd = leg_d[i]
                    out["threat_cost"] += w_threat * dl.threat_km[v, j] / max(dd, 1e-9)
    # eq. 6 at equal time (or at equal index, the paper's literal form), and eq. 13
    growth = p.separation_growth_kmps
    for a, b in zip(*p.pairs, strict=True):
        near = ahead = math.inf
        va, da, ta, ba = flights[a]
        vb, db, tb, bb = flights[b]
        if p.separation == "same_index":
            shared = min(int(used[a]), int(used[b]))
            near = min((math.dist(pts[a, i], pts[b, i]) for i in range(1, shared + 1)),
                       default=math.inf)  # fmt: skip
            da = []  # no windows
        for i in range(len(da)):
            for j in range(len(db)):
                lo = max(ta[i], tb[j])
                hi = min(ta[i] + da[i], tb[j] + db[j], horizon, until[a], until[b])
                if hi < lo:
                    continue
                pads = ba(i) + bb(j)
                near = min(near, _window(va, da, ta, i, vb, db, tb, j, lo, hi) - pads)
                late = _window(va, da, ta, i, vb, db, tb, j, lo, hi, growth) - pads
                ahead = min(ahead, late)
        if p.separation == "same_index":
            ahead = near
        _split(out, "separation", lim.min_separation_km, near, lim.separation_margin_km, ahead)
        out["min_separation_km"] = min(out["min_separation_km"], near)
    for f_index, track in enumerate(p.fixed):
        for a, f in zip(*p.fixed_pairs, strict=True):
            if f != f_index:
                continue
            near = ahead = math.inf
            va, da, ta, ba = flights[a]
            fv, fd, ft = _fixed_pieces(track, speed, horizon)
            for i in range(len(da)):
                for j in range(len(fd)):
                    lo = max(ta[i], ft[j])
                    hi = min(ta[i] + da[i], ft[j] + fd[j], horizon, until[a])
                    if hi < lo:
                        continue
                    near = min(near, _window(va, da, ta, i, fv, fd, ft, j, lo, hi) - ba(i))
                    late = _window(va, da, ta, i, fv, fd, ft, j, lo, hi, growth) - ba(i)
                    ahead = min(ahead, late)
            _split(out, "separation", lim.min_separation_km, near, lim.separation_margin_km,
                   ahead)  # fmt: skip
            out["min_separation_km"] = min(out["min_separation_km"], near)
    for a in range(p.n_uavs):
        for b in range(a + 1, p.n_uavs):
            for i in range(1, min(int(used[a]), int(used[b])) + 1):
                dd = max(math.dist(pts[a, i], pts[b, i]), 1e-9)
                out["separation_cost"] += 2 * w_sep * lim.min_separation_km / dd
    out["cost"] = sum(out[k] for k in ("yaw_cost", "length_cost", "threat_cost",
                                        "separation_cost"))  # fmt: skip
    return out


def _flown(t0: float, dur: float, judged: float) -> float:
    """The fraction of a piece flown before the UAV's judged time."""
    return min(max((judged - t0) / max(dur, 1e-30), 0.0), 1.0)


def _strike_time(p: HorizonProblem, v: int, verts, durs) -> float:
    """The first time the flown path (the arcs as chords, as ``flight`` judges the strike) is
    within strike range of the target flown on at its velocity; inf when never, or not hunting.
    By bisection on each piece where the distance first drops below the range."""
    if p.strike_target is None or p.strike_target[v, 4] <= 0.0:
        return math.inf
    gx, gy, gvx, gvy, reach = p.strike_target[v]
    t = 0.0
    for i, d in enumerate(durs):
        a, b = verts[i], verts[i + 1]

        def gap(tau, a=a, b=b, d=d, t=t):
            at = a + (b - a) * (tau / d if d > 0 else 0.0)
            return math.hypot(at[0] - gx - gvx * (t + tau), at[1] - gy - gvy * (t + tau))

        if gap(0.0) <= reach:
            return t
        if d > 1e-12:
            # the relative motion is straight: the distance is convex in tau, least at its CPA
            w = (b - a) / d - np.array([gvx, gvy])
            r0 = a - np.array([gx, gy]) - np.array([gvx, gvy]) * t
            cpa = min(max(-float(r0 @ w) / max(float(w @ w), 1e-30), 0.0), d)
            if gap(cpa) <= reach:
                lo, hi = 0.0, cpa
                for _ in range(80):
                    mid = (lo + hi) / 2
                    lo, hi = (lo, mid) if gap(mid) <= reach else (mid, hi)
                return t + hi
        t += d
    return math.inf


def _winding(ring, q) -> bool:
    """Inside by the winding number (the kernel uses the even-odd rule)."""
    total = 0.0
    for i in range(len(ring)):
        a, b = np.subtract(ring[i], q), np.subtract(ring[(i + 1) % len(ring)], q)
        total += math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b))
    return abs(total) > math.pi


def _to_edge(q, a, b) -> float:
    a, b, q = np.asarray(a), np.asarray(b), np.asarray(q)
    ab = b - a
    u = 0.0 if ab @ ab == 0 else min(max(float((q - a) @ ab / (ab @ ab)), 0.0), 1.0)
    return float(np.hypot(*(q - a - u * ab)))


def _zone_reference(airspace, pieces, margin) -> tuple[float, float]:
    """``terms.zone_term``'s docstring by plain loops, for one airspace and one UAV's pieces
    (A, B, pad): the violation summed and the least clearance (within ZONE_NEAR_KM)."""
    total, least = 0.0, math.inf
    inclusions = [z for z in airspace.zones if z.inclusion]
    for a, b, pad in pieces:
        a, b = np.asarray(a, float), np.asarray(b, float)
        best, clear = math.inf, -math.inf
        for z in airspace.zones:
            measure = _circle_ref(z, a, b) if isinstance(z, CircleZone) else _polygon_ref(z, a, b)
            if z.inclusion:
                best = min(best, max(measure + margin + pad, 0.0))
                clear = max(clear, -measure - pad)
            else:
                total += max(margin + pad - measure, 0.0)
                least = min(least, measure - pad)
        if inclusions:
            total += best
            least = min(least, clear)
    return total, least


def _circle_ref(z, a, b) -> float:
    c = np.array([z.x_km, z.y_km])
    if z.inclusion:
        return max(float(np.hypot(*(a - c))), float(np.hypot(*(b - c)))) - z.radius_km
    return _to_edge(c, a, b) - z.radius_km


def _polygon_ref(z, a, b) -> float:
    ring = [np.asarray(q, float) for q in z.vertices_km]
    edges = [(ring[i], ring[(i + 1) % len(ring)]) for i in range(len(ring))]
    crossings = []
    for p0, p1 in edges:
        m = np.column_stack([b - a, p0 - p1])
        if abs(np.linalg.det(m)) > 1e-9:
            s, t = np.linalg.solve(m, p0 - a)
            if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
                crossings.append(float(s))

    def boundary(q) -> float:
        return min(_to_edge(q, p0, p1) for p0, p1 in edges)

    def signed(q) -> float:
        return -boundary(q) if _winding(ring, q) else boundary(q)

    a_in, b_in = _winding(ring, a), _winding(ring, b)
    if crossings:
        near = 0.0
    else:
        near = min(min(_to_edge(a, p0, p1), _to_edge(b, p0, p1), _to_edge(p0, a, b),
                       _to_edge(p1, a, b)) for p0, p1 in edges)  # fmt: skip
    # M: the middle of the stretch inside (exclusion) or outside (inclusion)
    a_end, b_end = a_in != z.inclusion, b_in != z.inclusion
    lo = 0.0 if a_end else min(crossings, default=math.inf)
    hi = 1.0 if b_end else max(crossings, default=-math.inf)
    s = min(max(0.5 * (lo + hi), 0.0), 1.0) if math.isfinite(lo + hi) else (
        0.0 if lo == math.inf and hi == -math.inf else (1.0 if lo + hi > 0 else 0.0))
    mid = a + s * (b - a)
    if z.inclusion:
        if crossings:
            return max(signed(a), signed(b), signed(mid), 0.0)
        return -near if a_in else max(boundary(a), boundary(b))
    if not crossings and not a_in:
        return near
    return -max([0.0, *(boundary(q) for q in (a, b, mid) if _winding(ring, q))])


def _window(va, da, ta, i, vb, db, tb, j, lo, hi, growth=0.0) -> float:
    """Closest approach of piece i of a and piece j of b over [lo, hi], by dense sampling of
    the relative motion's closed form: a straight line, so its distance is convex in t. With
    ``growth``: the least of the distance less growth x t (convex too)."""

    def at(v, d, t0, k, t):
        f = 0.0 if d[k] <= 0 else (t - t0[k]) / d[k]
        return v[k] + f * (v[k + 1] - v[k])

    def gap(t):
        return float(np.hypot(*(at(va, da, ta, i, t) - at(vb, db, tb, j, t)))) - growth * t

    lo_t, hi_t = lo, hi
    for _ in range(100):  # golden-section search on a convex function
        m1, m2 = lo_t + (hi_t - lo_t) * 0.382, lo_t + (hi_t - lo_t) * 0.618
        if gap(m1) < gap(m2):
            hi_t = m2
        else:
            lo_t = m1
    return min(gap(lo), gap(hi), gap(0.5 * (lo_t + hi_t)))


def _split(out: dict[str, float], name: str, limit: float, near: float, band: float,
           ahead: float | None = None) -> None:  # fmt: skip
    """A clearance short of ``limit``: inside limit - band under ``name``, the band above it
    under ``separation_band``; for own pairs what the band's growth with the time ahead adds
    (``ahead``: the least clearance less that growth) under ``separation_ahead``."""
    hard = max(limit - band - near, 0.0)
    out[name] += hard
    out["separation_band"] += max(limit - near, 0.0) - hard
    if ahead is not None:
        grown = max(limit - ahead, 0.0) - max(limit - near, 0.0)
        out["separation_ahead"] += min(max(grown, 0.0), band)  # at most the band again


def _fixed_pieces(track: FixedTrack, speed: float, horizon: float):
    pts = [np.array([x, y]) for x, y in zip(track.x, track.y, strict=True)]
    verts, durs = [pts[0]], []
    for q in pts[1:]:
        if math.dist(verts[-1], q) > 1e-9:
            durs.append(math.dist(verts[-1], q) / speed)
            verts.append(q)
    t = sum(durs)
    last = verts[-1] - verts[-2] if len(verts) > 1 else np.zeros(2)
    unit = last / np.hypot(*last) if np.hypot(*last) > 0 else np.zeros(2)
    run = max(horizon - t, 0.0)
    verts.append(verts[-1] + unit * speed * run)
    durs.append(run)
    return verts, durs, np.concatenate([[0.0], np.cumsum(durs)[:-1]])


ZONES = (
    Airspace((
        CircleZone(-2.0, -6.0, 1.5),
        PolygonZone(((1.0, -1.0), (3.0, -1.5), (3.5, 1.0), (1.5, 1.5))),  # convex
        # non-convex: a U open to the north
        PolygonZone(((-6.0, 0.0), (-2.0, 0.0), (-2.0, 4.0), (-3.0, 4.0), (-3.0, 1.0),
                     (-5.0, 1.0), (-5.0, 4.0), (-6.0, 4.0))),
    )),
    Airspace((  # inclusions: an L-shaped polygon, or a circle
        PolygonZone(((-11.0, -11.0), (11.0, -11.0), (11.0, 0.0), (0.0, 0.0), (0.0, 11.0),
                     (-11.0, 11.0)), inclusion=True),
        CircleZone(4.0, 4.0, 5.0, inclusion=True),
        CircleZone(6.0, -6.0, 1.0),
    )),
)  # fmt: skip


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("separation", ["time_sync", "same_index"])
def test_every_term_equals_the_plain_loop_reference(precision, separation):
    rng = np.random.default_rng(11)
    origins = [[-9.8, -9.8], [-8.0, -9.0], [2.0, 2.0], [6.0, -3.0]]
    targets = [[4.0, 4.0], [-6.0, 4.0], [3.2, 2.4], [-2.0, -5.0]]  # the third: fewer waypoints
    threats = [[-4.0, -4.0], [4.0, -4.0], [-4.0, 4.0], [0.0, 0.0]]
    headings = rng.uniform(-math.pi, math.pi, 4)
    headings[2] = math.atan2(0.4, 1.2)  # UAV2 heads for its T: met by the third fixed track
    p = problem(
        origins, targets, headings=headings, threats=threats,
        threat_vel=[[0.1, 0.0], [0.0, -0.15], [-0.05, 0.05], [0.0, 0.0]],
        mask=~np.eye(4, dtype=bool), missile=[2.0, 2.0, 2.0, 0.0], keepout=[0, 0, 0, 1.5],
        radius=[3.0, 3.0, 3.0, 0.0], separation=separation, precision=precision,
        threat_lookahead_s=1e6, limits=dc_replace(LIMITS, separation_margin_km=0.3),
        fixed=(FixedTrack(np.linspace(-5, 5, 7), np.linspace(0, 3, 7)),
               FixedTrack(np.array([1.0]), np.array([-1.0])),
               # head-on to UAV2's straight path, met 10 s out: after UAV2's strike window
               FixedTrack(np.array([5.8, -2.0]), np.array([3.26, 0.66]))),
        airspaces=ZONES, airspace_mask=np.array([[1, 1], [1, 0], [0, 1], [1, 1]], bool),
        zone_margin_km=0.15,
        # Strikes cut what is judged: UAV0's target moves across its path (struck for some
        # candidates within the look-ahead, not for others), UAV1's is a few seconds ahead of
        # it, UAV2 is within strike range now, UAV3 hunts nothing. The pairs' window is the
        # shorter one (pair_after_strike_s < escape_s), as in the planner.
        strike_target=np.array([[-5.0, -8.0, -0.05, 0.1, 3.0], [-8.0, -4.5, 0.0, 0.0, 3.0],
                                [3.2, 2.4, 0.0, 0.0, 3.0], [0.0, 0.0, 0.0, 0.0, 0.0]]),
        escape_s=6.0, pair_after_strike_s=2.5, separation_growth_kmps=0.03,
    )  # fmt: skip
    assert not p.frame.active.all() and p.pairs[0].size > 0 and p.fixed_pairs[0].size > 0
    offsets = rng.uniform(-6, 6, size=(25, 4, 4))
    offsets[:5] *= 0.05  # nearly straight
    rows = model_of(p).rows(offsets).astype(float)[:, 0].copy()  # one subproblem
    unstruck = model_of(dc_replace(p, strike_target=None)).rows(offsets).astype(float)[:, 0]
    steady = model_of(dc_replace(p, separation_growth_kmps=0.0)).rows(offsets).astype(float)[:, 0]
    from planner_service.planning.terms import ROW

    # float64: atan2 is a polynomial good to 1.2e-7 rad per turn (flight.atan2).
    tol = dict(rel=1e-6, abs=1e-6) if precision == "float64" else dict(rel=2e-4, abs=2e-3)
    for c in range(len(offsets)):
        want = reference(p, offsets[c])
        for name, value in want.items():
            got = rows[ROW[name], c]
            if name == "min_zone_km":  # exact below ZONE_NEAR_KM (the broad phase)
                assert min(got, 1.0) == pytest.approx(min(value, 1.0), **tol), (c, got, value)
            elif math.isinf(value):
                assert got >= 1e29, (c, name)
            else:
                assert got == pytest.approx(value, **tol), (c, name, got, value)
    for name in ("separation", "separation_band", "keepout", "threat", "missile"):
        assert (rows[ROW[name]] > 0).any(), name  # every split is exercised
    for name in ("separation", "threat", "missile", "boundary", "zone"):
        assert (rows[ROW[name]] < unstruck[ROW[name]]).any(), name  # the strikes cut each
    assert (rows[ROW["separation_ahead"]] > 0).any() and not steady[ROW["separation_ahead"]].any()
    for name in ("separation", "separation_band"):  # the growth adds only its own tier
        assert (rows[ROW[name]] == steady[ROW[name]]).all(), name
    assert (rows[ROW["zone"]] > 0).sum() >= 5  # the zones are in play
    ev = evaluate(p, offsets)
    for tier in range(4):
        members = [c.row for c in _constraints() if c.tier == tier]
        np.testing.assert_allclose(ev.violation[tier], rows[members].sum(axis=0), rtol=1e-5)


def _constraints():
    from planner_service.planning.terms import CONSTRAINTS

    return CONSTRAINTS


def test_flown_path_type_is_what_plans_carry():
    p = problem([[0.0, 0.0]], [[10.0, 0.0]])
    assert isinstance(flown_paths(np.zeros((1, 4)), *_packed(p))[0], FlownPath)


def test_escape_broad_phase_drops_only_enemies_that_add_nothing(paper):
    """``escape_term`` skips an enemy further from O than it and the UAV can close in the
    escape window (plus the chords' bulges): the rows are those of the term without the skip
    (a turn radius so large that the bound never holds), bit for bit."""
    from bench.layouts import tiled_layout
    from planner_service.planning import flight, terms
    from planner_service.planning.rhc import RhcPlanner

    scenario = paper
    layout = tiled_layout(16, scenario)
    params = dc_replace(scenario.planner, decompose=True, decompose_min_uavs=1)
    planner = RhcPlanner(scenario.rules, params, scenario.speed_mps, layout.area_half_width_km, 0)
    problem = planner._pose(layout.snapshot, planner.planned_uavs(layout.snapshot), frozenset())
    model = model_of(problem)
    n = 64
    offsets = np.random.default_rng(3).uniform(-6.0, 6.0, (n, problem.n_uavs, problem.frame.m))
    model.rows(offsets)  # flies the candidates into the scratch buffers
    buffers, _ = model.scratch(n)
    sample_x, sample_y, sample_pad, judged = buffers[13], buffers[14], buffers[15], buffers[9]
    near = model.disc[terms.D_MISSILE] > 0.0
    gap = np.hypot(model.disc[terms.D_X] - model.uav[flight.U_OX],
                   model.disc[terms.D_Y] - model.uav[flight.U_OY])  # fmt: skip
    assert (near & (gap > 14.0)).any() and (near & (gap < 10.0)).any()  # both kinds here
    out = []
    for radius in (model.k[flight.K_RADIUS], 1e6):
        k = model.k.copy()
        k[flight.K_RADIUS] = radius
        rows = np.zeros((terms.N_ROWS, model.n_groups, n), dtype=model.dtype)
        terms.escape_term(sample_x, sample_y, sample_pad, judged, model.uav, model.disc, k,
                          model.group, rows)  # fmt: skip
        out.append(rows[terms.R_ESCAPE])
    assert out[1].any()
    np.testing.assert_array_equal(out[0], out[1])


def _star(rng, convex: bool) -> PolygonZone:
    n = int(rng.integers(5, 9))
    angles = np.sort(rng.uniform(0.0, 2 * math.pi, n))
    radii = np.full(n, 2.0) if convex else rng.uniform(0.6, 2.0, n)
    return PolygonZone(tuple((float(2 * math.cos(a) * r / 2), float(2 * math.sin(a) * r / 2))
                             for a, r in zip(angles, radii, strict=True)))  # fmt: skip


@pytest.mark.parametrize("inclusion", [False, True])
def test_the_polygon_measure_is_exact_outside_and_never_optimistic(inclusion):
    """Random segments against random star polygons (convex and not): where the segment does
    not cross the boundary the measure is the exact signed clearance (sampled every 1 m), and
    where it crosses it says so (exclusion: δ <= 0; inclusion: ε >= 0), so a zero violation
    always means the segment keeps the margin."""
    from planner_service.planning import terms
    from planner_service.planning.cost import pack_zones
    from swarm_common.zones import clearance_at

    rng = np.random.default_rng(17)
    for trial in range(200):
        ring = _star(rng, convex=bool(trial % 2))
        zone = PolygonZone(ring.vertices_km, inclusion=inclusion)
        _, edges = pack_zones((Airspace((zone,)),))
        a, b = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        sd, work = np.zeros(1), np.zeros((10, 1))
        terms._polygon_measure(a[:1], a[1:], b[:1], b[1:], edges, 0, edges.shape[1], inclusion,
                               sd, work)  # fmt: skip
        f = np.linspace(0.0, 1.0, max(2, int(np.hypot(*(b - a)) * 1000) + 1))
        clear = clearance_at(Airspace((zone,)), a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
        crosses = clear.min() < 0 < clear.max()
        if inclusion:  # ε: how far out the segment gets (negative: how far inside it stays)
            if crosses:
                assert sd[0] >= 0.0, trial
            elif clear.min() > 0:  # wholly inside: exact
                assert sd[0] == pytest.approx(-clear.min(), abs=2e-3), trial
            else:  # wholly outside: at least as far out as its nearest point
                assert sd[0] >= -clear.max() - 2e-3 > 0, trial
        elif crosses or clear.max() < 0:
            assert sd[0] <= 0.0, trial
        else:  # wholly outside: the exact closest approach
            assert sd[0] == pytest.approx(clear.min(), abs=2e-3), trial
