"""The live map in a real browser: headless Chromium on the page of a running demo.

``planner-service demo --web 0`` runs as a process: the daemon against the bundled SITL over
loopback UDP, and the live map over real HTTP. Chromium (through chromedriver and selenium) loads
the page and the test reads the DOM through its stable hooks. Without Chromium the test fails,
saying how to install it: it never skips itself into green.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Any

import pytest
from selenium.webdriver.common.action_chains import ActionChains

from bench.browser import (
    BrowserMissing,
    console_errors,
    cycle_shown,
    demo_with_live_map,
    headless_chromium,
    save_screenshot,
    wait_for,
)
from swarm_common.geo import LocalPoint, to_geodetic
from swarm_common.scenario import load_scenario
from tests.integration.conftest import PAPER

SPEED = "2"  # slow enough for a loaded 2-core CI machine, fast enough to see cycles advance
OWN, ENEMIES = 4, 4  # the paper's demo


@pytest.mark.slow
def test_live_map_in_headless_chromium(tmp_path: Path) -> None:
    with contextlib.ExitStack() as stack:
        try:
            driver = stack.enter_context(headless_chromium())
        except BrowserMissing as exc:
            pytest.fail(str(exc), pytrace=False)
        url, demo = stack.enter_context(demo_with_live_map(["--speed", SPEED, "--quiet"]))
        driver.get(url)
        aircraft = wait_for(driver, "[data-aircraft-id]", OWN + ENEMIES)
        sides = sorted(a.get_attribute("data-side") for a in aircraft)
        assert sides == ["enemy"] * ENEMIES + ["own"] * OWN, sides
        ids = {a.get_attribute("data-aircraft-id") for a in aircraft}
        assert ids == {f"UAV{i}" for i in range(OWN)} | {f"ENEMY{i}" for i in range(ENEMIES)}
        plans = wait_for(driver, "[data-plan-for]", OWN)
        assert {p.get_attribute("data-plan-for") for p in plans} == {f"UAV{i}" for i in range(OWN)}
        for p in plans:  # each draws its waypoints, from where its UAV is
            points = p.find_element("css selector", "polyline").get_attribute("points")
            assert len(points.split()) >= 2, points
        assert len(driver.find_elements("css selector", "circle.threat")) == ENEMIES
        _check_coordinates(driver)
        first = cycle_shown(driver)
        assert first is not None
        time.sleep(3.0)
        later = cycle_shown(driver)
        assert later is not None and later > first, (first, later)
        assert demo.poll() is None, "the demo ended during the test"
        save_screenshot(driver, tmp_path / "live-map.png")
        assert (tmp_path / "live-map.png").stat().st_size > 10_000
        errors = console_errors(driver)
        assert not errors, errors


def _check_coordinates(driver: Any) -> None:
    """Under the cursor: km and geodetic degrees, the latter as the daemon's own conversion."""
    svg = driver.find_element("css selector", "#map")
    ActionChains(driver).move_to_element_with_offset(svg, 40, -60).perform()
    text = driver.find_element("css selector", "#hover").text
    assert "km" in text and "°" in text, text
    origin = load_scenario(PAPER).origin  # the demo's
    got = driver.execute_script(
        "return enuToGeodetic(3000, -4000, 0, arguments[0])",
        {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m},
    )
    want = to_geodetic(LocalPoint(3.0, -4.0, 0.0), origin)
    assert abs(got["lat"] - want.lat_deg) < 1e-8 and abs(got["lon"] - want.lon_deg) < 1e-8
