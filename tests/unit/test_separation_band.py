"""The separation margin is a band above d_min judged with the threat radii and the area, not
with d_min itself: inside d_min is a collision course, inside the band a lost margin, and a
lost margin must never outrank an enemy's reach (the escape tier, above threat+area)."""

from dataclasses import replace

import numpy as np
import pytest

from planner_service.planning.cost import breakdown
from planner_service.planning.problem import TIER_ESCAPE, TIER_SEPARATION, TIER_THREAT
from tests.unit.horizon import LIMITS, problem

D_MIN, MARGIN = 1.0, 0.3


def _abreast(gap_km: float):
    """Two UAVs flying east side by side ``gap_km`` apart, straight to their targets."""
    limits = replace(LIMITS, min_separation_km=D_MIN + MARGIN, separation_margin_km=MARGIN)
    return problem([[-5.0, 0.0], [-5.0, gap_km]], [[5.0, 0.0], [5.0, gap_km]],
                   headings=[0.0, 0.0], limits=limits)  # fmt: skip


@pytest.mark.parametrize(
    ("gap_km", "hard", "band"),
    [(1.5, 0.0, 0.0), (1.2, 0.0, 0.1), (1.0, 0.0, 0.3), (0.8, 0.2, 0.3)],
)
def test_a_pair_inside_the_margin_is_judged_a_tier_below_d_min(gap_km, hard, band):
    b = breakdown(_abreast(gap_km), np.zeros((2, 4)))
    assert b.tiers[TIER_SEPARATION] == pytest.approx(hard, abs=1e-5)
    assert b.violations["separation"] == pytest.approx(hard, abs=1e-5)
    assert b.violations["separation_band"] == pytest.approx(band, abs=1e-5)
    assert b.tiers[TIER_THREAT] == pytest.approx(band, abs=1e-5)
    assert b.min_separation_km == pytest.approx(gap_km, abs=1e-5)


def test_the_margin_ranks_below_escape():
    assert TIER_SEPARATION < TIER_ESCAPE < TIER_THREAT
