"""An independent judge: the engagement's verdict recomputed from the truth log alone.

It reads the JSON lines the SITL wrote (``sim/truth.py``) and applies the referee's rules
(``sim/referee.py``, DESIGN.md decisions 1 and 9) to the flown tracks, without the sim's objects
or its own strike/end events: a strike when an own UAV is within ``strike_range_km`` of its target
while that target is still flying; a UAV lost inside ``enemy_missile_range_km`` of an enemy
still flying; the end when all strikes are done, a UAV is lost, or ``max_time_s`` is reached.
Constraint violations are counted as episodes (entering the violated state), as the referee counts
them: threat (eq. 5), separation (eq. 6), boundary (eq. 3) on the flown tracks, and yaw on the
plans: a ``mission_accepted`` whose items turn by more than ``max_yaw_deg`` between consecutive
items, or have a leg shorter than ``min_segment_km`` (eq. 1-2), is one yaw violation.

No-fly zones and geofences, as the referee judges them: at each tick a UAV is held to the
scenario's ``no_fly`` airspace (from the scenario record, when it has zones) and to the airspaces
of the last ``fence`` event of its vehicle (from the next tick on, as the SITL's referee asks
``Vehicle.fence_held`` every tick). A ``no_fly`` episode (with its depth, ``worst``, and its start
and end) while it is in an exclusion zone or outside the inclusions of one of them, one
airspace's apart from another's (``no_fly``, or ``UAVn:airspaceK``: K the airspace's place among
those the UAV is held to), and ``zone_clearance_km``: each zone's least clearance flown. As the
referee's, ``violations`` has a ``no_fly`` count only where some UAV is held to an airspace (at
the start, or once one is entered): a log without zones is judged as before.

A tick is judged with the UAVs that flew at the one before, less those shot down on command at
it (a ``lost`` event ``by: kill``, which the referee applies before it judges): in the SITL a UAV
lost to a missile is already down in the state of the tick it was lost at.

The sim's own events are read too, only to say whether judge and referee agree.
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any

from swarm_common.zones import Airspace, airspace_from_dict, clearance_km, zone_clearance

VIOLATION_KINDS = ("threat", "separation", "yaw", "boundary")
YAW_TOLERANCE_DEG = 0.01
"""Truth headings are rounded to 1e-4 deg; a 25-tick window can gather 0.0025 deg of rounding.
Mission items are logged to 1e-6 km: their turns are good to well under this."""
SEGMENT_TOLERANCE_KM = 1e-4


@dataclass
class Episode:
    """One stretch of a UAV in a zone it must not be in (kind ``no_fly``), as the referee's."""

    kind: str
    ids: tuple[str, ...]  # the UAV, the airspace's label
    t_start: float
    t_end: float | None = None  # None while it lasts (or when the engagement ended in it)
    worst: float = 0.0  # deepest km into an exclusion zone, or out of the inclusions


@dataclass
class Judgement:
    outcome: str  # success | lost | timeout | running (the log ends before the engagement)
    engagement_time_s: float
    strike_time_s: dict[str, float | None]
    violations: dict[str, int]
    lost: list[str]
    min_threat_distance_km: float
    min_separation_km: float
    max_turn_deg: float
    plans_judged: int = 0
    sim_outcome: str | None = None  # the referee's "end" event, for comparison
    sim_strike_time_s: dict[str, float] = field(default_factory=dict)
    tracks: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    # As ``Verdict.zone_clearance_km``: per zone (``no_fly[i]``, ``UAV:airspaceK[i]``) the least
    # clearance flown; empty when no UAV was held to an airspace.
    zone_clearance_km: dict[str, float] = field(default_factory=dict)
    episodes: list[Episode] = field(default_factory=list)  # the no_fly ones

    @property
    def agrees_with_sim(self) -> bool:
        strikes = {k: v for k, v in self.strike_time_s.items() if v is not None}
        return self.sim_outcome == self.outcome and strikes == self.sim_strike_time_s

    def summary(self) -> dict[str, Any]:
        """The keys of the offline ``simulate`` summary that a truth log can answer."""
        return {
            "outcome": self.outcome,
            "engagement_time_s": self.engagement_time_s,
            "strike_time_s": self.strike_time_s,
            "violations": self.violations,
            "lost": self.lost,
            "min_threat_distance_km": round(self.min_threat_distance_km, 4),
            "min_separation_km": round(self.min_separation_km, 4),
            "max_turn_deg": round(self.max_turn_deg, 3),
            **self._zones(),
        }

    def _zones(self) -> dict[str, Any]:
        """With zones (as ``simulate``'s summary): each one's least clearance, and the episodes."""
        zones = self.zone_clearance_km
        if not zones:
            return {}
        return {
            "min_zone_km": round(min(zones.values()), 4),
            "zone_clearance_km": {k: round(x, 4) for k, x in zones.items()},
            "no_fly_episodes": [
                {"kind": e.kind, "ids": list(e.ids), "t_start": e.t_start, "t_end": e.t_end,
                 "worst": round(e.worst, 4)}
                for e in self.episodes
            ],
        }  # fmt: skip


@dataclass
class _State:
    t: float
    pos: dict[str, tuple[float, float]]
    heading_deg: dict[str, float]
    alive: dict[str, bool] = field(default_factory=dict)  # own UAVs down (lost, killed): False


class TruthJudge:
    def __init__(self, scenario: dict[str, Any]) -> None:
        self.s = scenario
        self.own = [o["id"] for o in scenario["own"]]
        self.target = {o["id"]: o["target"] for o in scenario["own"]}
        # Under auto the truth holds no assignment for a UAV without a named target: as the
        # referee (sim/referee.py), its strike is on the nearest live enemy.
        self.auto = scenario.get("assignment", "fixed") == "auto"
        self.enemies = [e["id"] for e in scenario["enemies"]]
        self.done: set[str] = set()
        self.struck: set[str] = set()
        self.strike_time: dict[str, float | None] = dict.fromkeys(self.own)
        self.lost: list[str] = []
        self.outcome = "running"
        self.t = 0.0
        self.end_time = 0.0
        self.violations = dict.fromkeys(VIOLATION_KINDS, 0)
        self.plans_judged = 0
        self._in_violation: set[tuple[str, ...]] = set()
        self.min_threat = math.inf
        self.min_sep = math.inf
        self.max_turn = 0.0
        window = max(
            1,
            round(scenario["min_segment_km"] * 1000.0 / scenario["speed_mps"] / scenario["tick_s"]),
        )
        self._window = window
        self._headings: dict[str, deque[float]] = {}
        self.no_fly = airspace_from_dict(scenario.get("no_fly") or {})
        self.fence: dict[str, tuple[Airspace, ...]] = {}
        self.zone_clearance: dict[str, float] = {}
        self.episodes: list[Episode] = []
        self._open: dict[tuple[str, str], Episode] = {}
        self._alive: dict[str, bool] = {}
        self.killed: set[str] = set()  # shot down on command (``lost`` ``by: kill``)
        if self.no_fly and self.own:  # as the referee: the kind is there when a UAV is held
            self.violations["no_fly"] = 0

    def set_fence(self, uav: str, airspaces: list[dict[str, Any]]) -> None:
        """A ``fence`` event: the airspaces the vehicle holds the UAV to from the next tick on."""
        self.fence[uav] = tuple(airspace_from_dict(a) for a in airspaces)

    def kill(self, uav: str, t: float) -> None:
        """A ``lost`` event ``by: kill``: as the referee's ``kill``, the wreck's episodes end."""
        if self.outcome != "running":
            return
        self.killed.add(uav)
        for key in [k for k in self._open if k[0] == uav]:
            self._close(key, t)

    def airspaces_of(self, uav: str) -> tuple[Airspace, ...]:
        """As the SITL's runner gives its referee: the scenario's zones, then the fence."""
        return ((self.no_fly,) if self.no_fly else ()) + self.fence.get(uav, ())

    def first(self, st: _State) -> None:
        self._headings = {u: deque([st.heading_deg[u]], maxlen=self._window + 1) for u in self.own}
        self._alive = dict(st.alive)

    def _flying(self, st: _State) -> list[str]:
        """The UAVs the referee judged at this tick: those flying at the last one, less those
        shot down on command now (a kill comes before the referee's judgement, a loss after
        it: a UAV lost at this tick is already down in its state, and was judged flying)."""
        flying = [u for u in self.own if self._alive.get(u, True) and u not in self.killed]
        self._alive = dict(st.alive)
        return flying

    def judge(self, st: _State) -> None:
        if self.outcome != "running":
            return
        s, t = self.s, st.t
        self.t = t
        flying = self._flying(st)
        for u in flying:
            tgt = self._hunted(u, st)
            if tgt is None or u in self.done or tgt in self.struck:
                continue
            if _dist(st.pos[u], st.pos[tgt]) <= s["strike_range_km"]:
                self.struck.add(tgt)
                if not self.auto:
                    self.done.add(u)
                if self.strike_time[u] is None:
                    self.strike_time[u] = round(t, 3)
        for u in flying:
            for e in self.enemies:
                if (
                    e not in self.struck
                    and _dist(st.pos[u], st.pos[e]) <= s["enemy_missile_range_km"]
                ):
                    self.lost.append(u)
                    break
        self._constraints(st, flying)
        if self.lost:
            self._end("lost", t)
        elif self._all_struck():
            self._end("success", t)
        elif t + 1e-9 >= s["max_time_s"]:
            self._end("timeout", t)

    def _all_struck(self) -> bool:
        if self.auto:
            return len(self.struck) == len(self.enemies)
        return len(self.done) == len(self.own)

    def _hunted(self, u: str, st: _State) -> str | None:
        if self.target[u]:
            return str(self.target[u])
        live = [e for e in self.enemies if e not in self.struck]
        if not self.auto or not live:
            return None
        return min(live, key=lambda e: _dist(st.pos[u], st.pos[e]))

    def _end(self, outcome: str, t: float) -> None:
        self.outcome, self.end_time = outcome, t

    def _flag(self, key: tuple[str, ...], violated: bool) -> None:
        if violated and key not in self._in_violation:
            self.violations[key[0]] += 1
            self._in_violation.add(key)
        elif not violated:
            self._in_violation.discard(key)

    def plan(self, items: list[list[float]]) -> None:
        """Eq. 1-2 on the items of an accepted mission (local km, home excluded)."""
        if self.outcome != "running":
            return
        self.plans_judged += 1
        s = self.s
        legs = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in pairwise(items)]
        turns = [
            abs(_wrap_deg(math.degrees(math.atan2(c[1] - b[1], c[0] - b[0])
                                       - math.atan2(b[1] - a[1], b[0] - a[0]))))
            for a, b, c in zip(items, items[1:], items[2:], strict=False)
        ]  # fmt: skip
        if (
            max(turns, default=0.0) > s["max_yaw_deg"] + YAW_TOLERANCE_DEG
            or min(legs, default=math.inf) < s["min_segment_km"] - SEGMENT_TOLERANCE_KM
        ):
            self.violations["yaw"] += 1

    def _constraints(self, st: _State, flying: list[str]) -> None:
        s = self.s
        half = s["area_half_width_km"]
        for u in flying:
            for e in self.enemies:
                # Under auto a UAV with no named target hunts them all (_hunted).
                hunted = e == self.target[u] or (self.auto and not self.target[u])
                if e not in self.struck and not hunted:
                    d = _dist(st.pos[u], st.pos[e])
                    self.min_threat = min(self.min_threat, d)
                    self._flag(("threat", u, e), d < s["threat_radius_km"])
            x, y = st.pos[u]
            self._flag(("boundary", u), abs(x) > half or abs(y) > half)
            self._zones(u, x, y, st.t)
            hist = self._headings[u]
            hist.append(st.heading_deg[u])
            turn = abs(sum(_wrap_deg(b - a) for a, b in pairwise(hist)))
            self.max_turn = max(self.max_turn, turn)
        for i, a in enumerate(flying):
            for b in flying[i + 1 :]:
                d = _dist(st.pos[a], st.pos[b])
                self.min_sep = min(self.min_sep, d)
                self._flag(("separation", a, b), d < s["min_separation_km"])

    def _zones(self, u: str, x: float, y: float, t: float) -> None:
        """The referee's ``_check_zones``: every airspace the UAV is held to now."""
        for k, airspace in enumerate(self.airspaces_of(u)):
            if not airspace:
                continue
            label = "no_fly" if airspace == self.no_fly else f"{u}:airspace{k}"
            for i, zone in enumerate(airspace.zones):
                name = f"{label}[{i}]"
                self.zone_clearance[name] = min(self.zone_clearance.get(name, math.inf),
                                                zone_clearance(zone, x, y))  # fmt: skip
            allowed_by = clearance_km(airspace, x, y)
            key = (u, label)
            episode = self._open.get(key)
            if allowed_by < 0.0 and episode is None:
                self.violations["no_fly"] = self.violations.get("no_fly", 0) + 1
                episode = self._open[key] = Episode("no_fly", key, round(t, 3), None, -allowed_by)
                self.episodes.append(episode)
            elif allowed_by < 0.0 and episode is not None:
                episode.worst = max(episode.worst, -allowed_by)
            elif episode is not None:
                self._close(key, t)

    def _close(self, key: tuple[str, str], t: float) -> None:
        self._open.pop(key).t_end = round(t, 3)


def judge_truth(path: str | Path) -> Judgement:
    """Read a truth log and judge it; raises ValueError if it is not one."""
    judge: TruthJudge | None = None
    sim_outcome: str | None = None
    sim_strikes: dict[str, float] = {}
    tracks: dict[str, list[tuple[float, float, float]]] = {}
    first = True
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except ValueError as exc:
                if line.endswith("\n"):
                    raise ValueError(f"{path}:{n}: not JSON") from exc
                break  # the last line of a log whose writer was stopped mid-write
            kind = rec.get("type")
            if kind == "scenario":
                judge = TruthJudge(rec)
            elif kind == "state":
                if judge is None:
                    raise ValueError(f"{path}:{n}: state before the scenario record")
                st = _state(rec)
                for aid, (x, y) in st.pos.items():
                    tracks.setdefault(aid, []).append((st.t, x, y))
                if first:
                    judge.first(st)
                    first = False
                else:
                    judge.judge(st)
            elif kind == "event" and rec.get("event") == "mission_accepted" and judge is not None:
                judge.plan(rec.get("items", []))
            elif kind == "event" and rec.get("event") == "fence" and judge is not None:
                judge.set_fence(rec["id"], rec.get("airspaces") or [])
            elif kind == "event" and rec.get("event") == "lost" and rec.get("by") == "kill":
                if judge is not None:
                    judge.kill(rec["id"], float(rec["t"]))
            elif kind == "event" and rec.get("event") == "end":
                sim_outcome = rec.get("outcome")
            elif kind == "event" and rec.get("event") == "strike":
                sim_strikes.setdefault(rec["id"], rec["t"])  # under auto: its first
    if judge is None:
        raise ValueError(f"{path}: no scenario record: not a truth log")
    return Judgement(
        outcome=judge.outcome,
        engagement_time_s=round(judge.end_time if judge.outcome != "running" else judge.t, 3),
        strike_time_s=judge.strike_time,
        violations=judge.violations,
        lost=judge.lost,
        min_threat_distance_km=judge.min_threat,
        min_separation_km=judge.min_sep,
        max_turn_deg=judge.max_turn,
        plans_judged=judge.plans_judged,
        sim_outcome=sim_outcome,
        sim_strike_time_s=sim_strikes,
        tracks=tracks,
        zone_clearance_km=judge.zone_clearance,
        episodes=judge.episodes,
    )


def _state(rec: dict[str, Any]) -> _State:
    pos, heading, alive = {}, {}, {}
    for a in rec["aircraft"]:
        pos[a["id"]] = (float(a["x_km"]), float(a["y_km"]))
        heading[a["id"]] = float(a["heading_deg"])
        if a.get("side") == "own":
            alive[a["id"]] = bool(a.get("alive", True))
    return _State(float(rec["t"]), pos, heading, alive)


def _dist(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0
