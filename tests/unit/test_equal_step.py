import numpy as np

from planner_service.planning.equal_step import EqualStepFrame


def frame(m: int = 4, s_min: float = 0.5) -> EqualStepFrame:
    origin = np.array([[-9.8, -9.8], [9.8, -9.8], [0.0, 0.0]])
    target = np.array([[4.0, 4.0], [-4.0, 4.0], [3.0, 0.0]])
    return EqualStepFrame.build(origin, target, m, s_min)


def test_zero_offsets_lie_on_ot_at_equal_steps():
    f = frame()
    points = f.decode(np.zeros((f.n_uavs, f.m)))
    for v in range(2):
        o, t = f.origin[v], f.target[v]
        expected = [o + (t - o) * k / 5 for k in range(6)]
        np.testing.assert_allclose(points[v], expected, atol=1e-12)


def test_offset_is_perpendicular_distance_from_ot():
    f = frame()
    offsets = np.zeros((f.n_uavs, f.m))
    offsets[0, 1] = 2.5
    points = f.decode(offsets)
    o, t, p = f.origin[0], f.target[0], points[0, 2]
    u = (t - o) / np.linalg.norm(t - o)
    rel = p - o
    assert np.isclose(u[0] * rel[1] - u[1] * rel[0], 2.5)  # left of OT (eq. 20: y' > 0)
    assert np.isclose(rel @ u, 2 * np.linalg.norm(t - o) / 5)


def test_encode_decode_round_trip_on_a_population():
    f = frame()
    rng = np.random.default_rng(3)
    offsets = rng.uniform(-10, 10, size=(7, f.n_uavs, f.m))
    offsets[:, ~f.active] = 0.0
    points = f.decode(offsets)
    np.testing.assert_allclose(f.encode(points[..., 1:-1, :]), offsets, atol=1e-9)


def test_short_ot_uses_fewer_waypoints_decision_8():
    f = frame()
    # |OT| = 3 km, S_min = 0.5 km: m_v = floor(3 / 0.5) - 1 = 5, capped at m = 4.
    assert list(f.waypoints_used) == [4, 4, 4]
    short = EqualStepFrame.build(np.array([[0.0, 0.0]]), np.array([[1.6, 0.0]]), 4, 0.5)
    assert list(short.waypoints_used) == [2]  # floor(1.6 / 0.5) - 1
    points = short.decode(np.full((1, 4), 3.0))
    np.testing.assert_allclose(points[0, 3:], [[1.6, 0.0]] * 3)  # unused ones sit on T
    np.testing.assert_allclose(points[0, 1], [1.6 / 3, 3.0])


def test_project_path_recovers_offsets_of_the_same_frame():
    f = frame()
    offsets = np.array([[1.0, 2.0, -1.0, 0.5], [0.0, -3.0, 1.0, 2.0], [0.2, 0.1, 0.0, -0.1]])
    points = f.decode(offsets)
    for v in range(f.n_uavs):
        np.testing.assert_allclose(f.project_path(v, points[v]), offsets[v], atol=1e-9)
