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

import pytest

from bench.browser import (
    BrowserMissing,
    console_errors,
    cycle_shown,
    demo_with_live_map,
    headless_chromium,
    save_screenshot,
    wait_for,
)

SPEED = "2"  # slow enough for a loaded 2-core CI machine, fast enough to see cycles advance
OWN, ENEMIES = 4, 4  # the paper's demo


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
