"""Link dropouts: one own UAV's radio goes silent for a while in sim time, both directions.

``--dropout SYSID:START_S:DURATION_S`` models a UAV flying out of radio range: it keeps flying its
mission (the aircraft does not know the ground lost it), sends nothing and hears nothing while the
dropout lasts, then is heard again. The sim's own referee and truth log are not affected.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from sim.link import Route
from sim.vehicle import Transmit


@dataclass(frozen=True)
class Dropout:
    sysid: int
    start_s: float
    duration_s: float

    def silent(self, sysid: int, t: float) -> bool:
        return sysid == self.sysid and self.start_s <= t < self.start_s + self.duration_s


def parse_dropout(text: str) -> Dropout:
    """``SYSID:START_S:DURATION_S``; raises ValueError saying what is wrong."""
    parts = text.split(":")
    if len(parts) != 3:
        raise ValueError(f"{text!r}: expected SYSID:START_S:DURATION_S, e.g. 2:20:15")
    try:
        sysid, start, duration = int(parts[0]), float(parts[1]), float(parts[2])
    except ValueError:
        raise ValueError(
            f"{text!r}: SYSID is a whole number, START_S and DURATION_S numbers"
        ) from None
    if not 1 <= sysid <= 255:
        raise ValueError(f"{text!r}: sysid must be 1..255")
    if not (start >= 0.0 and duration > 0.0) or start == float("inf"):
        raise ValueError(f"{text!r}: START_S must be >= 0 and DURATION_S > 0")
    return Dropout(sysid, start, duration)


def silenced(dropouts: Sequence[Dropout], sysid: int, t: float) -> bool:
    return any(d.silent(sysid, t) for d in dropouts)


class GatedTransmit:
    """A vehicle's way out to the links, closed while its dropout lasts."""

    def __init__(self, inner: Transmit, is_open: Callable[[], bool]) -> None:
        self._inner = inner
        self._is_open = is_open
        self.suppressed = 0

    def broadcast(self, data: bytes) -> None:
        if self._is_open():
            self._inner.broadcast(data)
        else:
            self.suppressed += 1

    def reply(self, data: bytes, route: Route) -> None:
        if self._is_open():
            self._inner.reply(data, route)
        else:
            self.suppressed += 1
