"""systemd's notify protocol (sd_notify(3)), written out: a datagram to ``$NOTIFY_SOCKET``.

A dozen lines, so no dependency: the message is ``KEY=VALUE`` lines on an AF_UNIX datagram socket;
an address starting with ``@`` is in the abstract namespace. ``WATCHDOG_USEC`` (set by systemd when
the unit has ``WatchdogSec=``) is the deadline for ``WATCHDOG=1``; pinging at half of it is what
sd_watchdog_enabled(3) recommends. Without ``NOTIFY_SOCKET`` every call does nothing.
"""

from __future__ import annotations

import os
import socket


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
