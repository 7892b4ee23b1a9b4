import math

import pytest

from planner_service.planning.intercept import aim_point, intercept_time


def test_equal_speeds_head_on():
    # Target 10 km ahead coming straight at us: closing 0.4 km/s, strike at 3 km.
    assert intercept_time((10.0, 0.0), (-0.2, 0.0), 0.2, 3.0) == pytest.approx(7.0 / 0.4)


def test_equal_speeds_running_away_is_unreachable():
    assert intercept_time((10.0, 0.0), (0.2, 0.0), 0.2, 3.0) is None


def test_already_in_range():
    assert intercept_time((2.0, 1.0), (0.0, 0.2), 0.2, 3.0) == 0.0


def test_paper_uav0_lower_bound():
    # UAV0 (-9.8, -9.8) against ENEMY0 (4, 4) flying west at 200 m/s: 55.3 s at the earliest.
    tau = intercept_time((13.8, 13.8), (-0.2, 0.0), 0.2, 3.0)
    assert tau == pytest.approx(371.88 / 6.72, rel=1e-9)
    q = (13.8 - 0.2 * tau, 13.8)
    assert math.hypot(*q) == pytest.approx(0.2 * tau + 3.0)


def test_faster_crossing_target_quadratic_root():
    tau = intercept_time((10.0, 0.0), (-0.3, 0.1), 0.2, 1.0)
    assert tau is not None
    assert math.hypot(10.0 - 0.3 * tau, 0.1 * tau) == pytest.approx(0.2 * tau + 1.0)
    assert intercept_time((10.0, 0.0), (0.0, 0.3), 0.2, 1.0) is None  # it gets away


def test_aim_point_is_led_and_kept_inside():
    x, y = aim_point((0.0, 0.0), (5.0, 8.0), (0.0, -0.2), 0.2, 3.0, 9.0, 120.0)
    assert (x, y) == pytest.approx((5.0, 8.0 - 0.2 * 80.0 / 4.4))
    assert aim_point((0.0, 0.0), (9.5, 0.0), (0.0, 0.2), 0.2, 3.0, 9.0, 120.0) == (9.0, 9.0)
    # Unreachable: aim at the target itself.
    assert aim_point((0.0, 0.0), (5.0, 0.0), (0.2, 0.0), 0.2, 3.0, 9.0, 120.0) == (5.0, 0.0)
