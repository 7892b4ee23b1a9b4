"""A real browser on the live map: headless Chromium via chromedriver, and a demo to point it at.

What works on this kind of machine (the shared browser notes): Debian's ``chromium``
and ``chromium-driver`` driven by selenium with ``--headless=new --no-sandbox --disable-gpu``.
``chromium --dump-dom`` does not: it never returns while the page holds its event stream open.

Used by the browser test (``tests/integration/test_live_map_browser.py``), by
``python -m bench.screenshot`` and by ``python -m bench.e2e --web-client chromium``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
INSTALL_HINT = (
    "the live map's browser checks need Debian's chromium and chromium-driver: "
    "`apt-get install -y chromium chromium-driver` (as root; .ci/run does it), "
    "and selenium (`pip install -e '.[dev]'`)"
)
CHROMIUM_ARGS = (
    "--headless=new",
    "--no-sandbox",  # as root in CI
    "--disable-gpu",
    "--disable-extensions",
    "--no-first-run",
    "--disable-background-networking",  # nothing fetched from elsewhere
)
DEMO_URL_TIMEOUT_S = 90.0
DEMO = [sys.executable, "-c", "import sys; from planner_service.cli import main; sys.exit(main())"]


class BrowserMissing(RuntimeError):
    """Chromium, chromedriver or selenium is not installed: the message says how to fix it."""


def _binary(default: str, name: str) -> str:
    path = default if os.access(default, os.X_OK) else shutil.which(name)
    if path is None:
        raise BrowserMissing(f"{name} not found: {INSTALL_HINT}")
    return path


@contextlib.contextmanager
def headless_chromium(width: int = 1400, height: int = 900) -> Iterator[Any]:
    """A selenium WebDriver on headless Chromium, console messages kept; quit on exit."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service as DriverService
    except ImportError:
        raise BrowserMissing(f"selenium is not installed: {INSTALL_HINT}") from None
    options = webdriver.ChromeOptions()
    options.binary_location = _binary(CHROMIUM, "chromium")
    for arg in CHROMIUM_ARGS:
        options.add_argument(arg)
    options.add_argument(f"--window-size={width},{height}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver_service = DriverService(executable_path=_binary(CHROMEDRIVER, "chromedriver"))
    driver = webdriver.Chrome(options=options, service=driver_service)
    try:
        yield driver
    finally:
        driver.quit()


@contextlib.contextmanager
def demo_with_live_map(extra: Sequence[str] = ()) -> Iterator[tuple[str, subprocess.Popen[str]]]:
    """``planner-service demo --web 0`` as a process (daemon, SITL, HTTP: all real, on loopback):
    yields the printed URL and the process; interrupted like Ctrl-C on exit (the demo then stops
    its SITL), killed if it does not stop."""
    proc = subprocess.Popen(
        [*DEMO, "demo", "--web", "0", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        yield _read_url(proc), proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(30.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()


def _read_url(proc: subprocess.Popen[str]) -> str:
    assert proc.stdout is not None
    deadline = time.monotonic() + DEMO_URL_TIMEOUT_S
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the demo exited ({proc.wait()}) before printing its live map URL")
        if line.startswith("live map: "):
            # The rest of its output is not read: drain it so the demo never blocks on a pipe.
            _drain(proc)
            return line.removeprefix("live map: ").strip()
    raise RuntimeError("the demo printed no live map URL")


def _drain(proc: subprocess.Popen[str]) -> None:
    import threading

    def run() -> None:
        assert proc.stdout is not None
        with contextlib.suppress(ValueError, OSError):
            for _ in proc.stdout:
                pass

    threading.Thread(target=run, name="demo-stdout", daemon=True).start()


def wait_for(driver: Any, css: str, count: int, timeout_s: float = 60.0) -> list[Any]:
    """The elements matching ``css`` once there are at least ``count`` of them."""
    from selenium.webdriver.common.by import By

    deadline = time.monotonic() + timeout_s
    while True:
        found = driver.find_elements(By.CSS_SELECTOR, css)
        if len(found) >= count or time.monotonic() > deadline:
            return list(found)
        time.sleep(0.1)


def cycle_shown(driver: Any) -> int | None:
    """The cycle number the page shows (None before its first state)."""
    from selenium.webdriver.common.by import By

    text = driver.find_element(By.CSS_SELECTOR, "[data-cycle]").text.strip()
    return int(text) if text.isdigit() else None


def console_errors(driver: Any) -> list[dict[str, Any]]:
    """Console messages of level SEVERE since the last call (a missing favicon is one)."""
    return [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]


def save_screenshot(driver: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not driver.save_screenshot(str(path)):
        raise RuntimeError(f"chromium could not write {path}")
