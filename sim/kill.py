"""Losses on command: ``--kill SYSID:T`` shoots one own UAV down at vehicle time T.

Unlike a dropout (``dropout.py``: the radio is silent, the aircraft flies on) a kill ends the
aircraft: from the first tick at or after T it stops flying (``alive`` false in the truth log), it
stops reporting for good (nothing sent, nothing heard, as a wreck would), and the referee records
it as ``lost`` with ``"by": "kill"``. It is a loss the engagement goes on after: the referee ends
an engagement as ``lost`` only when an enemy's missile takes a UAV (``referee.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Kill:
    sysid: int
    t_s: float  # vehicle (sim) seconds

    def due(self, sysid: int, t: float) -> bool:
        # The tick's time is a float sum of 0.1 s steps: 20.000000004 must count as 20.
        return sysid == self.sysid and t + 1e-9 >= self.t_s


def parse_kill(text: str) -> Kill:
    """``SYSID:T``; raises ValueError saying what is wrong."""
    parts = text.split(":")
    if len(parts) != 2:
        raise ValueError(f"{text!r}: expected SYSID:T, e.g. 2:20")
    try:
        sysid, t = int(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"{text!r}: SYSID is a whole number, T a number of seconds") from None
    if not 1 <= sysid <= 255:
        raise ValueError(f"{text!r}: sysid must be 1..255")
    if not (t >= 0.0 and math.isfinite(t)):
        raise ValueError(f"{text!r}: T must be a finite number of seconds >= 0")
    return Kill(sysid, t)


def killed(kills: Sequence[Kill], sysid: int, t: float) -> bool:
    """Shot down at or before t (a wreck stays one)."""
    return any(k.due(sysid, t) for k in kills)


def check_kills(kills: Sequence[Kill], sysids: Sequence[int]) -> None:
    """Every kill names an own UAV of the scenario; ValueError otherwise."""
    for k in kills:
        if k.sysid not in sysids:
            known = ", ".join(map(str, sysids))
            raise ValueError(f"--kill {k.sysid}:{k.t_s:g}: no own UAV has sysid {k.sysid} "
                             f"(own sysids: {known})")  # fmt: skip
