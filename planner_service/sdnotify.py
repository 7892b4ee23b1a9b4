"""systemd's notify protocol (sd_notify(3)), written out: a datagram to ``$NOTIFY_SOCKET``.

A dozen lines, so no dependency: the message is ``KEY=VALUE`` lines on an AF_UNIX datagram socket;
an address starting with ``@`` is in the abstract namespace. ``WATCHDOG_USEC`` (set by systemd when
the unit has ``WatchdogSec=``) is the deadline for ``WATCHDOG=1``; pinging at half of it is what
sd_watchdog_enabled(3) recommends. Without ``NOTIFY_SOCKET`` every call does nothing.

``ProgressWatchdog`` decides whether to ping: only while work completes (DESIGN.md, "Safety
model": the watchdog follows completed cycles, not the event loop's liveness). A task on the event
loop pings, so a blocked loop sends nothing by construction; a loop that runs but completes no
cycle for longer than ``bound_s`` sends nothing either, and systemd restarts the daemon.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import time
from typing import Any

log = logging.getLogger(__name__)


class Notifier:
    def __init__(self, environ: dict[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET", "")
        self._address = "\0" + address[1:] if address.startswith("@") else address
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        mine = not pid or pid == str(os.getpid())
        self.watchdog_period_s = int(usec) / 2e6 if usec.isdigit() and mine else None

    @property
    def enabled(self) -> bool:
        return bool(self._address)

    def notify(self, state: str) -> bool:
        """Send ``state`` (e.g. "READY=1"); False when there is no socket or the send failed."""
        if not self._address:
            return False
        try:
            with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
                s.connect(self._address)
                s.sendall(state.encode())
        except OSError:
            return False  # systemd gone (shutdown): nothing to tell
        return True

    def ready(self, status: str = "") -> bool:
        return self.notify("READY=1" + (f"\nSTATUS={status}" if status else ""))

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def stopping(self) -> bool:
        return self.notify("STOPPING=1")


class ProgressWatchdog:
    """WATCHDOG=1 every ``notifier.watchdog_period_s`` while the last progress is at most
    ``bound_s`` old. Until ``arm`` (the first cycle starts) there is nothing to plan, and the
    loop running (this task pinging) is the progress: waiting for tracks is not a hang."""

    def __init__(self, notifier: Notifier, bound_s: float) -> None:
        self.notifier = notifier
        self.bound_s = bound_s
        self.pings = 0
        self.starved = 0  # times the pings stopped for want of progress
        self._last: float | None = None  # time.monotonic() of the last progress
        self._last_ping: float | None = None

    def arm(self, now: float) -> None:
        """Work is due from now on; the first one counts from here. Only the first call counts."""
        if self._last is None:
            self._last = now

    def progress(self, now: float) -> None:
        self._last = now

    def fresh(self, now: float) -> bool:
        return self._last is None or now - self._last <= self.bound_s

    async def run(self) -> None:
        period = self.notifier.watchdog_period_s
        assert period is not None
        feeding = True
        while True:
            now = time.monotonic()
            fresh = self.fresh(now)
            if fresh != feeding:
                feeding = fresh
                if fresh:
                    log.warning("progress again: WATCHDOG=1 resumed")
                else:
                    self.starved += 1
                    log.error(
                        "no progress for %.1f s (bound %.1f s): WATCHDOG=1 withheld, systemd "
                        "restarts the service once WatchdogSec passes without one",
                        now - (self._last or now),
                        self.bound_s,
                    )
            if fresh and self.notifier.watchdog():
                self.pings += 1
                self._last_ping = now
            await asyncio.sleep(period)

    def status(self, now: float) -> dict[str, Any]:
        enabled = self.notifier.enabled and self.notifier.watchdog_period_s is not None
        return {
            "enabled": enabled,
            "fed": enabled and self.fresh(now),  # what the next tick will do
            "progressing": self.fresh(now),
            "bound_s": round(self.bound_s, 3),
            "progress_age_s": None if self._last is None else round(now - self._last, 3),
            "pings": self.pings,
            "starved": self.starved,
            "last_ping_age_s": None if self._last_ping is None else round(now - self._last_ping, 3),
        }
