import math

import numpy as np
import pytest

from planner_service.planning.intercept import aim_point, first_reach, fold, intercept_time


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


def test_aim_point_matches_the_closed_form_in_open_space():
    x, y = aim_point((0.0, 0.0), (5.0, 8.0), (0.0, -0.2), 0.2, 3.0, 100.0, 120.0)
    assert (x, y) == pytest.approx((5.0, 8.0 - 0.2 * 80.0 / 4.4), abs=1e-6)
    tau = first_reach((-9.8, -9.8), (4.0, 4.0), (-0.2, 0.0), 0.2, 3.0, 10.0, 120.0)
    assert tau == pytest.approx(371.88 / 6.72, abs=1e-6)


def test_a_fleeing_target_is_met_after_it_turns_at_the_edge():
    # Equal speeds, target running east toward the edge at x = 10: no open-space intercept.
    assert intercept_time((5.0, 0.0), (0.2, 0.0), 0.2, 3.0) is None
    tau = first_reach((0.0, 0.0), (5.0, 0.0), (0.2, 0.0), 0.2, 3.0, 10.0, 120.0)
    # It reflects at t = 25 s (x = 10) and comes back: 2 * 10 - (5 + 0.2 t) = 0.2 t + 3.
    assert tau == pytest.approx(30.0, abs=1e-6)
    assert aim_point((0.0, 0.0), (5.0, 0.0), (0.2, 0.0), 0.2, 3.0, 10.0, 120.0) == pytest.approx(
        (9.0, 0.0), abs=1e-6
    )


def test_aim_point_is_kept_inside_and_falls_back_to_the_target():
    aim = aim_point((0.0, 0.0), (9.5, 0.0), (0.0, 0.2), 0.2, 3.0, 10.0, 120.0, aim_half_width=9.0)
    assert max(abs(aim[0]), abs(aim[1])) <= 9.0
    # Out of reach within the look-ahead: aim at the target itself.
    assert aim_point((0.0, 0.0), (5.0, 0.0), (0.2, 0.0), 0.2, 3.0, 100.0, 10.0) == (5.0, 0.0)


def test_fold_reflects_into_the_area():
    assert fold(np.array([11.0, -12.0, 25.0, 3.0]), 10.0).tolist() == [9.0, -8.0, -5.0, 3.0]
