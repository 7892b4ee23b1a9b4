"""A screenshot of the live map for the README: headless Chromium on a running demo.

    python -m bench.screenshot [--out docs/img/live-map.png] [--at-s 45] [--speed 4]

Starts ``planner-service demo --web 0`` (daemon, SITL and HTTP, all on loopback), loads the
page, waits until it shows vehicle time ``--at-s`` (mid-engagement: trails, plans and a few
margins in the chart) and saves the window as PNG.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from bench.browser import (
    BrowserMissing,
    console_errors,
    demo_with_live_map,
    headless_chromium,
    save_screenshot,
    wait_for,
)

ROOT = Path(__file__).resolve().parent.parent
WAIT_LIMIT_S = 180.0


def main(argv: list[str] | None = None) -> int:
    doc = (__doc__ or "").split("\n")[0]
    p = argparse.ArgumentParser(prog="python -m bench.screenshot", description=doc)
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "live-map.png")
    p.add_argument("--at-s", type=float, default=45.0, help="vehicle time to shoot at")
    p.add_argument("--speed", default="4", help="the demo's sim speed-up")
    p.add_argument("--size", default="1400x860", help="window WxH")
    args = p.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    try:
        with headless_chromium(width, height) as driver, demo_with_live_map(
            ["--speed", args.speed, "--quiet"]
        ) as (url, _):
            driver.get(url)
            wait_for(driver, "[data-plan-for]", 4)
            deadline = time.monotonic() + WAIT_LIMIT_S
            while _shown_t(driver) < args.at_s and time.monotonic() < deadline:
                time.sleep(0.1)
            save_screenshot(driver, args.out)
            errors = console_errors(driver)
    except BrowserMissing as exc:
        print(f"bench.screenshot: {exc}", file=sys.stderr)
        return 2
    print(f"{args.out} written ({url}, t = {args.at_s:g} s)")
    if errors:
        print(f"console errors: {errors}", file=sys.stderr)
        return 1
    return 0


def _shown_t(driver: Any) -> float:
    from selenium.webdriver.common.by import By

    text = driver.find_element(By.ID, "t").text
    try:
        return float(text)
    except ValueError:
        return -1.0


if __name__ == "__main__":
    sys.exit(main())
