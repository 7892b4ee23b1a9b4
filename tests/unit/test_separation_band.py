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


@pytest.mark.parametrize(("gap_km", "growth"), [(1.2, 0.005), (1.5, 0.01), (0.8, 0.02)])
def test_the_band_grows_with_the_time_ahead_and_d_min_does_not(gap_km, growth):
    """Every cycle replans every path, so what a plan says of a UAV's position drifts from what
    it will fly the further ahead it looks (``docs/reliability.md``). Abreast for the whole
    30 s look-ahead, the least of the clearance less g t is at its end: the band then asks for
    d_min + margin + 30 g there (at most twice the margin), while the hard d_min is judged on
    the clearance alone."""
    p = replace(_abreast(gap_km), separation_growth_kmps=growth)
    b = breakdown(p, np.zeros((2, 4)))
    hard = max(D_MIN - gap_km, 0.0)
    assert b.violations["separation"] == pytest.approx(hard, abs=1e-5)
    band = max(D_MIN + MARGIN - gap_km, 0.0) - hard
    assert b.violations["separation_band"] == pytest.approx(band, abs=1e-5)  # as without
    grown = max(D_MIN + MARGIN - (gap_km - growth * p.lookahead_s), 0.0) - hard - band
    grown = min(grown, MARGIN)  # the growth adds at most the band again
    assert b.violations["separation_ahead"] == pytest.approx(grown, abs=1e-4)
    assert b.tiers[TIER_THREAT] == pytest.approx(band + grown, abs=1e-4)
    assert b.min_separation_km == pytest.approx(gap_km, abs=1e-5)


def test_a_conflict_further_ahead_asks_for_more_of_the_band():
    """Two crossings with the same miss distance (1.2 km): both cost the band alone (0.1 km),
    and the band's growth costs the later one more."""

    def crossing(delay_km: float, growth: float) -> float:
        # A flies east along y = 0, B north along x = 0 and passes 1.2 km behind A, at their
        # closest (0.849 + delay) / 0.2 s out
        limits = replace(LIMITS, min_separation_km=D_MIN + MARGIN, separation_margin_km=MARGIN)
        behind = 2.4 * np.sqrt(0.5)
        p = problem([[-delay_km, 0.0], [0.0, -delay_km - behind]], [[10.0, 0.0], [0.0, 10.0]],
                    headings=[0.0, np.pi / 2], limits=limits,
                    separation_growth_kmps=growth)  # fmt: skip
        b = breakdown(p, np.zeros((2, 4)))
        assert b.violations["separation"] == pytest.approx(0.0, abs=1e-6)
        assert b.min_separation_km == pytest.approx(1.2, abs=1e-3)
        assert b.violations["separation_band"] == pytest.approx(0.1, abs=1e-3)  # either way
        return b.violations["separation_ahead"]

    assert crossing(1.0, 0.0) == crossing(4.0, 0.0) == 0.0
    assert crossing(4.0, 0.01) > crossing(1.0, 0.01) + 0.1  # 15 s later: about 0.15 km more
    assert crossing(4.0, 0.05) == pytest.approx(MARGIN, abs=1e-6)  # at most the band again
