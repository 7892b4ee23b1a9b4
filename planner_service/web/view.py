"""What the live map shows, as plain JSON-ready data: one cycle's state plus the recent past.

Built only while a page is connected (``hub``), once per cycle, from the cycle's ``CycleRecord``,
the missions the vehicles hold and a short history of earlier cycles. Every message is the whole
state (not a delta), so that a page opened late, or one whose older messages were dropped because
it read slowly, is right as soon as it reads one.

Positions are in the planning frame (km east and north of ``origin``), rounded to metres;
headings are compass degrees (clockwise from north), as a map reader expects.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Set
from dataclasses import dataclass
from typing import Any

from planner_service.config import Config
from planner_service.planning.cost import PlanBreakdown
from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot
from planner_service.service import CycleRecord
from planner_service.uploader import MissionRecord
from swarm_common.geo import LocalPoint, compass_deg_from_math, to_geodetic

KM_DIGITS = 3  # metres
TRAIL_POINTS = 120
"""Points of each aircraft's trail sent (one per cycle): two minutes at Δt = 1 s."""


@dataclass(frozen=True)
class Margins:
    """How far the plan in force stays inside each limit (positive: clear of it; None: nothing
    within the look-ahead to be near)."""

    threat_km: float | None  # closest planned approach to an enemy minus the threat radius
    separation_km: float | None  # closest planned approach between own UAVs minus d_min
    turn_deg: float | None  # the turn limit minus the sharpest planned turn

    @classmethod
    def of(cls, b: PlanBreakdown | None, config: Config) -> Margins:
        if b is None:
            return cls(None, None, None)
        rules = config.planner.rules
        return cls(
            _finite(b.min_threat_distance_km - rules.threat_radius_km),
            _finite(b.min_separation_km - rules.min_separation_km),
            _finite(rules.max_yaw_deg - b.max_yaw_deg),
        )


@dataclass(frozen=True)
class HistoryEntry:
    """What the map keeps of a past cycle (cheap to keep: references and three floats)."""

    cycle: int
    t_s: float
    snapshot: Snapshot
    margins: Margins


@dataclass(frozen=True)
class Event:
    """A strike seen, or a track lost / coasting / silent, as it happened (vehicle time)."""

    t_s: float
    kind: str  # strike | enemy-coasting | enemy-lost | uav-silent | operator
    id: str


def frame_view(config: Config) -> dict[str, Any]:
    """The fixed part: the planning frame, its geodetic origin and the rules' radii."""
    o, r = config.origin, config.planner.rules
    return {
        "half_width_km": config.planner.area_half_width_km,
        "origin": {"lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "alt_m": o.alt_m},
        "altitude_m": config.planner.altitude_m,
        "threat_radius_km": r.threat_radius_km,
        "missile_range_km": r.enemy_missile_range_km,
        "strike_range_km": r.strike_range_km,
        "min_separation_km": r.min_separation_km,
        "max_yaw_deg": r.max_yaw_deg,
        "dt_s": config.dt_s,
        "time_scale": config.time_scale,
    }


def cycle_view(
    record: CycleRecord,
    config: Config,
    held: Mapping[str, MissionRecord | None],
    busy: Set[str],
    history: Iterable[HistoryEntry],
    events: Iterable[Event],
) -> dict[str, Any]:
    """The whole state the page draws after ``record``'s cycle."""
    m, snap = record.metrics, record.snapshot
    past = list(history)
    trails = _trails(past)
    margins = Margins.of(record.plan.breakdown, config)
    rules, grow = config.planner.rules, config.planner.params.threat_margin_km
    return {
        "cycle": m.cycle,
        "t_s": m.t_s,
        "started_unix": m.started_unix,
        "frame": frame_view(config),
        "own": [
            {
                "id": u.id,
                **_position(u.x_km, u.y_km, config),
                "heading_deg": round(compass_deg_from_math(u.heading_rad), 1),
                "target": u.target,
                "done": u.done,
                "heard": u.heard,
                "operator": u.operator_mode,
                "trail": trails.get(u.id, []),
            }
            for u in snap.own
        ],
        "enemies": [
            {
                "id": e.id,
                **_position(e.x_km, e.y_km, config),
                "heading_deg": None
                if e.vx_kmps == e.vy_kmps == 0.0
                else round(compass_deg_from_math(math.atan2(e.vy_kmps, e.vx_kmps)), 1),
                "alive": e.alive,
                "track": e.track,
                # The radii the planner keeps clear of (rhc._discs): grown by the track's age.
                "threat_km": round(rules.threat_radius_km + grow + e.uncertainty_km, 3),
                "missile_km": round(rules.enemy_missile_range_km + grow + e.uncertainty_km, 3),
                "trail": trails.get(e.id, []),
            }
            for e in snap.enemies
        ],
        "plans": _plans(record, held, config),
        "metrics": {
            "plan_ms": m.plan_ms,
            "upload_ms": m.upload_ms,
            "cost": m.cost,
            "violation": m.violation,
            "feasible": m.feasible,
            "planned": m.planned,
            "uploaded": m.uploaded,
            "unchanged": m.unchanged,
            "pending": m.pending,
            "failed": m.failed,
            "retries": m.retries,
            "overrun_ms": m.overrun_ms,
        },
        "margins": _margins_view(margins),
        "uploads": _uploads(record, busy),
        "events": [{"t_s": e.t_s, "kind": e.kind, "id": e.id} for e in events],
        "history": [
            [h.cycle, h.t_s, h.margins.threat_km, h.margins.separation_km, h.margins.turn_deg]
            for h in past
        ],
    }


def _plans(
    record: CycleRecord, held: Mapping[str, MissionRecord | None], config: Config
) -> list[dict[str, Any]]:
    """Per UAV the plan in force: the mission its vehicle accepted, else (none accepted yet)
    this cycle's plan for it."""
    planned = {p.id: p for p in record.plan.plans}
    targets = {u.id: u.target for u in config.own}
    out = []
    for uid in targets:
        mission = held.get(uid)
        plan = planned.get(uid)
        if mission is not None:
            points, cycle, source = mission.waypoints_km, mission.cycle, "vehicle"
        elif plan is not None:
            points, cycle, source = plan.waypoints, record.metrics.cycle, "planned"
        else:
            continue
        out.append(
            {
                "id": uid,
                "target": targets[uid],
                "cycle": cycle,
                "source": source,
                "holding": plan.holding if plan is not None else False,
                "waypoints": [[_km(x), _km(y)] for x, y in points],
            }
        )
    return out


def _uploads(record: CycleRecord, busy: Set[str]) -> dict[str, str]:
    """Per planned UAV what became of this cycle's upload: its outcome, else still going, else
    not sent (the plan moved less than the tolerance, or the operator holds the vehicle)."""
    outcomes = {o.uav_id: o.status for o in record.outcomes}
    return {
        p.id: outcomes.get(p.id, "pending" if p.id in busy else "unchanged")
        for p in record.plan.plans
    }


def _trails(history: list[HistoryEntry]) -> dict[str, list[list[float]]]:
    trails: dict[str, list[list[float]]] = {}
    for h in history[-TRAIL_POINTS:]:
        aircraft: list[OwnState | EnemyState] = [*h.snapshot.own, *h.snapshot.enemies]
        for a in aircraft:
            trails.setdefault(a.id, []).append([_km(a.x_km), _km(a.y_km)])
    return trails


def _margins_view(m: Margins) -> dict[str, float | None]:
    return {"threat_km": m.threat_km, "separation_km": m.separation_km, "turn_deg": m.turn_deg}


def _position(x_km: float, y_km: float, config: Config) -> dict[str, float]:
    g = to_geodetic(LocalPoint(x_km, y_km, config.planner.altitude_m), config.origin)
    return {
        "x_km": _km(x_km),
        "y_km": _km(y_km),
        "lat_deg": round(g.lat_deg, 6),
        "lon_deg": round(g.lon_deg, 6),
    }


def _km(v: float) -> float:
    return round(float(v), KM_DIGITS)


def _finite(v: float) -> float | None:
    return round(float(v), 3) if math.isfinite(v) else None
