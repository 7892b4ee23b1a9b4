"""``bench.plan_drift`` on the paper's engagement: a plan holds for the cycle it is flown (the
flown-path model's tracking error, metres) and drifts the further ahead it looks, since every
cycle replans every UAV (what ``planner.separation_growth_kmps`` is derived from)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.plan_drift import drift
from tests.integration.conftest import PAPER

pytestmark = pytest.mark.slow


def test_a_plan_holds_for_its_cycle_and_drifts_further_ahead() -> None:
    out = drift((str(PAPER), 1))
    assert len(out[1]) > 100 and len(out[20]) > 50
    assert np.percentile(out[1], 99) < 0.01  # one cycle ahead: within 10 m
    p50 = [float(np.median(out[t])) for t in (5, 10, 20)]
    assert p50[0] < p50[1] < p50[2]
    assert p50[2] > 0.05  # 20 s ahead the replans have moved it more than 50 m
