"""Ground-truth log: JSON lines, one record per line, flushed as it goes.

Records (issue 3): first ``scenario`` (the rules and who is who; ``no_fly``, when the scenario
has zones: its airspace, ``{"zones":[..]}`` as in a ``fence`` event), then ``state`` at every
world tick (10 per sim second: position and paper-convention heading of every aircraft), and
``event`` records (strike, lost, mission_accepted, mission_rejected, mode, fence, end). A
``strike`` names who struck whom: ``{"event":"strike","id":"UAV0","target":"ENEMY2"}``; a
``lost`` names what took it: ``"by"`` an enemy's id, or ``"kill"`` for a UAV shot down on
command (``--kill``). An engagement is judged from this file, never from the planner's belief.
``mission_accepted`` carries ``items``: the mission the vehicle now holds, [x_km, y_km] in the
local frame (ArduPilot's home excluded), so that the plans are judged too (eq. 1-2).

Every own UAV starts in its mission mode; a ``mode`` event marks each change after that:
``{"type":"event","t":..,"event":"mode","id":"UAV1","mode":"LOITER","mission":false,
"by_sysid":245,"by_compid":190}`` (``mode`` a swarm_common.flight_modes name, ``mission`` whether
that mode flies the uploaded mission, ``by_*`` who asked), so that a judge can tell when each UAV
was the operator's. ``t`` is the last tick before the change: the mode flies from the next one.

A ``fence`` event marks each change of the geofence a vehicle holds (MAV_MISSION_TYPE_FENCE):
``{"event":"fence","id":"UAV0","airspaces":[{"zones":[{"vertices_km":[[x,y],..],"inclusion":true},
{"x_km":..,"y_km":..,"radius_km":..,"inclusion":false}]}]}``: the airspaces (swarm_common.zones)
the fence holds the UAV to from then on, in the local frame, under its autopilot's inclusion rule
(``Vehicle.fence_airspaces``); empty when cleared.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import IO

from sim.world import TICK_S, Aircraft, wrap_pi
from swarm_common.scenario import Scenario


class TruthLog:
    def __init__(self, path: str | Path) -> None:
        self._file: IO[str] = open(path, "w", encoding="utf-8")  # noqa: SIM115 - closed in close()

    def _write(self, record: dict[str, object]) -> None:
        self._file.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._file.flush()

    def scenario(self, s: Scenario) -> None:
        r = s.rules
        self._write(
            {
                "type": "scenario",
                "threat_radius_km": r.threat_radius_km,
                "enemy_missile_range_km": r.enemy_missile_range_km,
                "strike_range_km": r.strike_range_km,
                "min_separation_km": r.min_separation_km,
                "max_yaw_deg": r.max_yaw_deg,
                "min_segment_km": r.min_segment_km,
                "speed_mps": s.speed_mps,
                "max_time_s": s.max_time_s,
                "tick_s": TICK_S,
                "area_half_width_km": s.area_half_width_km,
                "assignment": s.planner.assignment,  # auto: a target "" is the planner's
                "own": [{"id": o.id, "sysid": o.sysid, "target": o.target} for o in s.own],
                "enemies": [{"id": e.id, "sysid": e.sysid} for e in s.enemies],
                # the scenario's no-fly zones (swarm_common.zones), local km; only if any
                **({"no_fly": asdict(s.no_fly)} if s.no_fly else {}),
            }
        )

    def state(self, t: float, aircraft: Sequence[Aircraft]) -> None:
        self._write(
            {
                "type": "state",
                "t": round(t, 3),
                "aircraft": [
                    {
                        "id": a.id,
                        "side": a.side,
                        "x_km": round(a.x_km, 6),
                        "y_km": round(a.y_km, 6),
                        "heading_deg": round(math.degrees(wrap_pi(a.heading_rad)), 4),
                        "alive": a.alive,
                    }
                    for a in aircraft
                ],
            }
        )

    def event(self, t: float, event: str, id: str | None, **detail: object) -> None:
        self._write({"type": "event", "t": round(t, 3), "event": event, "id": id, **detail})

    def mode(
        self, t: float, id: str, mode: str, mission: bool, by_sysid: int, by_compid: int
    ) -> None:
        self.event(t, "mode", id, mode=mode, mission=mission, by_sysid=by_sysid,
                   by_compid=by_compid)  # fmt: skip

    def close(self) -> None:
        self._file.close()
