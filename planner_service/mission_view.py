"""Missions as ``planner-service missions`` prints them: table, JSON, or QGC WPL 110 text.

One shape for both sources, the daemon's record of what it uploaded (control socket) and what the
vehicles hold (downloaded over the mission protocol), so that the two dumps compare line by line.
WPL 110 (QGroundControl / Mission Planner / MAVProxy ``wp load``): a ``QGC WPL 110`` header, then
one tab-separated line per item: seq, current, frame, command, param1-4, lat, lon, alt,
autocontinue. Items keep the seq the vehicle uses (ArduPilot: home at 0).
"""

from __future__ import annotations

import datetime
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from planner_service.mavlink.mission_client import MissionItemInt
from swarm_common.mavlink import from_deg_e7


@dataclass(frozen=True)
class ItemView:
    seq: int
    current: int
    frame: int
    command: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    autocontinue: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0

    @classmethod
    def of(cls, it: MissionItemInt) -> ItemView:
        return cls(
            it.seq, it.current, it.frame, it.command, from_deg_e7(it.x), from_deg_e7(it.y),
            round(it.z, 3), it.autocontinue, it.param1, it.param2, it.param3, it.param4,
        )  # fmt: skip


@dataclass(frozen=True)
class VehicleMission:
    id: str | None
    sysid: int
    source: str  # "service" (as uploaded) | "vehicle" (as downloaded)
    items: tuple[ItemView, ...]
    cycle: int | None = None
    uploaded_at: str | None = None  # ISO 8601 UTC
    ack: str | None = None
    current_set: bool | None = None
    target: str | None = None  # the enemy it hunts now (the service's answer only)


def from_service(data: list[dict[str, Any]]) -> list[VehicleMission]:
    """The control socket's ``missions`` answer."""
    out = []
    for v in data:
        m = v["mission"]
        target = v.get("target")
        if m is None:
            out.append(VehicleMission(v["id"], v["sysid"], "service", (), target=target))
            continue
        items = tuple(ItemView.of(MissionItemInt(**it)) for it in m["items"])
        out.append(
            VehicleMission(
                v["id"], v["sysid"], "service", items, m["cycle"],
                _iso(m["uploaded_at_unix"]), m["ack"], m["current_set"], target,
            )
        )  # fmt: skip
    return out


def from_vehicle(sysid: int, items: Sequence[MissionItemInt]) -> VehicleMission:
    return VehicleMission(None, sysid, "vehicle", tuple(ItemView.of(it) for it in items))


def _iso(unix: float) -> str:
    return datetime.datetime.fromtimestamp(unix, datetime.UTC).isoformat(timespec="milliseconds")


def as_json(missions: Sequence[VehicleMission]) -> str:
    return json.dumps([asdict(m) for m in missions], indent=2)


def as_table(missions: Sequence[VehicleMission]) -> str:
    lines = []
    for m in missions:
        name = m.id or "-"
        head = f"{name} (sysid {m.sysid}), {len(m.items)} items"
        if m.target is not None:
            head += f", hunting {m.target}"
        if m.source == "service":
            if m.uploaded_at is None:
                head += ", nothing uploaded yet"
            else:
                head += f", cycle {m.cycle}, uploaded {m.uploaded_at}, ACK {m.ack}"
                head += "" if m.current_set else ", set-current NOT confirmed"
        else:
            head += ", downloaded from the vehicle"
        lines.append(head)
        if m.items:
            lines.append(f"  {'seq':>3} {'cur':>3} {'frame':>5} {'cmd':>4} "
                         f"{'lat':>12} {'lon':>12} {'alt m':>8}")  # fmt: skip
        for it in m.items:
            lines.append(
                f"  {it.seq:>3} {it.current:>3} {it.frame:>5} {it.command:>4} "
                f"{it.lat_deg:>12.7f} {it.lon_deg:>12.7f} {it.alt_m:>8.1f}"
            )
    return "\n".join(lines)


def as_wpl(m: VehicleMission) -> str:
    lines = ["QGC WPL 110"]
    for it in m.items:
        fields = (
            it.seq, it.current, it.frame, it.command,
            _g(it.param1), _g(it.param2), _g(it.param3), _g(it.param4),
            f"{it.lat_deg:.7f}", f"{it.lon_deg:.7f}", f"{it.alt_m:.3f}", it.autocontinue,
        )  # fmt: skip
        lines.append("\t".join(str(f) for f in fields))
    return "\n".join(lines) + "\n"


def _g(x: float) -> str:
    return f"{x:.8g}"
