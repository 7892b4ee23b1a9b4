"""Referee: the engagement rules and the constraint checks, judged on flown tracks.

Rules (DESIGN.md decisions 1 and 9): a strike when an own UAV has its live target within
``strike_range_km`` (the target then stops); an own UAV is lost inside a live enemy's
``enemy_missile_range_km``; the engagement ends when all strikes are done or a UAV is lost.
A UAV's target is whatever ``OwnUav.target`` says at that tick: the scenario's under
``assignment: fixed``, the planner's current assignment under ``auto`` (the runner hands it on),
and under ``auto`` all strikes are done when every enemy is struck. A UAV shot down on command
(``kill``, ``sim/kill.py``) is lost without ending the engagement: the others fight on, and a
wreck neither strikes, nor is threatened, nor keeps separation.

Constraint checks on the flown tracks, each counted as episodes (a UAV entering the violated
state, with when it began and its worst in ``episodes``):
- threat: an own UAV within ``threat_radius_km`` of a live enemy that is not its target (eq. 5);
- separation: two own UAVs closer than ``min_separation_km`` (eq. 6, at equal time);
- boundary: an own UAV outside the mission area (eq. 3);
- no_fly: an own UAV inside an exclusion zone, or outside the inclusion zones, of an airspace it
  is held to (``swarm_common.zones``: the scenario's ``no_fly:``, a vehicle's fence), with its
  depth (km, ``worst``) and duration; one airspace's episodes apart from another's. The kind
  (and its count in ``violations``) appears only where some UAV is held to an airspace, so a
  scenario without zones is judged as before. ``zone_clearance_km``: the flown tracks' least
  clearance from each zone (outside an exclusion, inside an inclusion; negative: in it).
And on the plans (eq. 1-2 constrain the plan, and a vehicle turning at its limit cannot show a
broken yaw limit on its track): every mission a vehicle accepts (``judge_mission``) counts as
one ``yaw`` violation when a turn between consecutive mission items exceeds ``max_yaw_deg`` or
a leg between items is shorter than ``min_segment_km``. The first leg, from wherever the vehicle
was when the plan was made, and the turn at the first item are not in the mission: the planner
judges those. A mission of one item (decision 8's lone O -> T) has neither.

The pairwise checks (missile range, threat radius, separation) run on numpy distance matrices and
call ``_flag`` only for the pairs that are violated now or have an episode open, in the order the
pairs were always checked (UAV by UAV, then enemy; separation pair by pair): at 64 v 64 the
Python loop over every pair took about 20 ms of every 0.1 s tick of the SITL.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np

from sim.world import TICK_S, Aircraft, Event, OwnUav, World, wrap_pi
from swarm_common.zones import Airspace, clearance_km, zone_clearance

AirspacesOf = Callable[[str], tuple[Airspace, ...]]
"""The airspaces a UAV (by id) is held to now: the scenario's no-fly zones, its fence."""

VIOLATION_KINDS = ("threat", "separation", "yaw", "boundary")
YAW_TOLERANCE_DEG = 0.01  # mission items are degE7 (1 cm): their turns are good to ~1e-5 deg
SEGMENT_TOLERANCE_KM = 1e-4


@dataclass
class Episode:
    """One stretch of a broken constraint on the flown tracks (or one broken plan, for yaw)."""

    kind: str  # threat | separation | boundary | yaw | no_fly
    ids: tuple[str, ...]  # the UAV(s), and the enemy for threat, the airspace for no_fly
    t_start: float
    t_end: float | None = None  # None while it lasts
    worst: float = 0.0  # threat/separation: closest approach km; boundary: furthest out km;
    # no_fly: deepest km (into an exclusion zone, or out of the inclusions);
    # yaw: the largest turn (deg) of the plan, or its shortest leg (km) when that broke S_min


def plan_breaks_limits(
    items: list[tuple[float, float]], max_yaw_deg: float, min_segment_km: float
) -> tuple[bool, float, float]:
    """(broken, largest turn deg, shortest leg km) between consecutive mission items."""
    turns, legs = [], []
    for (x0, y0), (x1, y1) in pairwise(items):
        legs.append(math.hypot(x1 - x0, y1 - y0))
    for (x0, y0), (x1, y1), (x2, y2) in zip(items, items[1:], items[2:], strict=False):
        a = math.atan2(y1 - y0, x1 - x0)
        b = math.atan2(y2 - y1, x2 - x1)
        turns.append(abs(math.degrees(wrap_pi(b - a))))
    turn, leg = max(turns, default=0.0), min(legs, default=math.inf)
    broken = turn > max_yaw_deg + YAW_TOLERANCE_DEG or leg < min_segment_km - SEGMENT_TOLERANCE_KM
    return broken, turn, leg


@dataclass
class Verdict:
    outcome: str  # "success" | "lost" | "timeout" | "running"
    engagement_time_s: float
    strike_time_s: dict[str, float | None]
    violations: dict[str, int]
    min_threat_distance_km: float
    min_separation_km: float
    max_turn_deg: float  # flown, over any S_min of track (for reference: not a check)
    lost: list[str] = field(default_factory=list)  # to an enemy's missile: ends the engagement
    killed: list[str] = field(default_factory=list)  # shot down on command (sim/kill.py)
    struck_by: dict[str, str] = field(default_factory=dict)  # enemy -> the UAV that struck it
    episodes: list[Episode] = field(default_factory=list)
    plans_judged: int = 0
    # Per zone (``no_fly[i]``; another airspace's ``UAV:airspaceK[i]``), the least clearance
    # flown; empty when no UAV is held to an airspace.
    zone_clearance_km: dict[str, float] = field(default_factory=dict)


class Referee:
    """Watches a World tick by tick and keeps the score."""

    def __init__(
        self,
        world: World,
        airspaces: AirspacesOf | Mapping[str, tuple[Airspace, ...]] | None = None,
    ) -> None:
        """``airspaces``: what each own UAV is held to (a mapping by id, or a callable asked
        every tick, for fences that arrive later); default: the scenario's ``no_fly:`` for all."""
        self.world = world
        s = world.scenario
        self.rules = s.rules
        self.strike_time: dict[str, float | None] = {u.id: None for u in world.own}
        self.lost: list[str] = []
        self.killed: list[str] = []
        self.struck_by: dict[str, str] = {}
        self.auto = s.planner.assignment == "auto"
        self.outcome = "running"
        self.end_time = 0.0
        self.violations = dict.fromkeys(VIOLATION_KINDS, 0)
        self._no_fly = s.no_fly
        self.airspaces_of = _airspaces_of(airspaces, s.no_fly)
        self.zone_clearance_km: dict[str, float] = {}
        if any(self.airspaces_of(u.id) for u in world.own):
            self.violations["no_fly"] = 0
        self.episodes: list[Episode] = []
        self.plans_judged = 0
        self._open: dict[tuple[str, ...], Episode] = {}
        self.min_threat_distance_km = math.inf
        self.min_separation_km = math.inf
        self.max_turn_deg = 0.0
        window = max(1, round(s.rules.min_segment_km * 1000.0 / s.speed_mps / TICK_S))
        self._headings = {u.id: deque([u.heading_rad], maxlen=window + 1) for u in world.own}
        # The last ``window`` heading changes, each wrapped once when it comes in.
        self._turns: dict[str, deque[float]] = {u.id: deque(maxlen=window) for u in world.own}

    @property
    def ended(self) -> bool:
        return self.outcome != "running"

    def judge(self) -> list[Event]:
        """Apply the rules to the world as it is now; call once after every tick."""
        if self.ended:
            return []
        w, t, events = self.world, self.world.t, []
        flying = [u for u in w.own if u.alive]
        for uav in flying:
            target = self._hunted(uav)
            if target is None:
                continue
            in_range = uav.distance_to(target) <= self.rules.strike_range_km
            # Under auto a UAV strikes again after its first (it takes the next target); the
            # SITL is never told its new one, so its done flag must not stop it.
            if (self.auto or not uav.done) and target.alive and in_range:
                uav.done = True
                target.alive = False
                # Under auto a UAV may strike again: its first strike time is kept.
                if self.strike_time[uav.id] is None:
                    self.strike_time[uav.id] = round(t, 3)
                self.struck_by[target.id] = uav.id
                events.append(Event(t, "strike", uav.id, {"target": target.id}))
        if flying and w.enemies:
            alive = np.array([e.alive for e in w.enemies])
            hit = (_distances(flying, w.enemies) <= self.rules.enemy_missile_range_km) & alive
            for i in np.flatnonzero(hit.any(axis=1)):
                uav, enemy = flying[i], w.enemies[int(np.argmax(hit[i]))]  # the first in range
                self.lost.append(uav.id)
                events.append(Event(t, "lost", uav.id, {"by": enemy.id}))
        self._check_constraints()
        if self.lost:
            self._end("lost", t, events)
        elif self._all_struck():
            self._end("success", t, events)
        elif t + 1e-9 >= w.scenario.max_time_s:
            self._end("timeout", t, events)
        return events

    def _hunted(self, uav: OwnUav) -> Aircraft | None:
        """The enemy a strike of this UAV is credited on: its target; under auto, for a UAV
        whose target the sim is not told (the SITL: the daemon's assignment stays on the
        ground), the nearest live enemy, since every enemy is then the swarm's target."""
        if uav.target:
            return self.world.enemy(uav.target)
        live = [e for e in self.world.enemies if e.alive]
        if not self.auto or not live:
            return None
        return min(live, key=uav.distance_to)

    def _all_struck(self) -> bool:
        """Fixed: every UAV's strike done (a wreck's target stays alive: a timeout). Auto: every
        enemy struck, by whoever hunted it."""
        w = self.world
        if self.auto:
            return not any(e.alive for e in w.enemies)
        return all(u.done for u in w.own)

    def kill(self, uav_id: str) -> list[Event]:
        """Shoot one own UAV down now (``--kill``): it stops, and is recorded as lost."""
        uav = next(u for u in self.world.own if u.id == uav_id)
        if not uav.alive or self.ended:
            return []
        uav.alive = False
        self.killed.append(uav_id)
        for key in [k for k in self._open if uav_id in k[1:]]:
            self._flag(key, False)  # a wreck's episodes end with it
        return [Event(self.world.t, "lost", uav_id, {"by": "kill"})]

    def _end(self, outcome: str, t: float, events: list[Event]) -> None:
        self.outcome = outcome
        self.end_time = t
        events.append(Event(t, "end", "", {"outcome": outcome}))

    def judge_mission(self, uav_id: str, items: list[tuple[float, float]]) -> bool:
        """Eq. 1-2 on a mission the vehicle accepted (local km, home excluded); True if broken."""
        self.plans_judged += 1
        r = self.rules
        broken, turn, leg = plan_breaks_limits(items, r.max_yaw_deg, r.min_segment_km)
        if broken and not self.ended:
            self.violations["yaw"] += 1
            worst = turn if turn > r.max_yaw_deg + YAW_TOLERANCE_DEG else leg
            t = self.world.t
            self.episodes.append(Episode("yaw", (uav_id,), t, t, round(worst, 4)))
        return broken

    def _flag(self, key: tuple[str, ...], violated: bool, worst: float = 0.0) -> None:
        """Open an episode when ``key`` becomes violated, follow its worst, close it after."""
        episode = self._open.get(key)
        if violated and episode is None:
            self.violations[key[0]] = self.violations.get(key[0], 0) + 1
            episode = self._open[key] = Episode(key[0], key[1:], round(self.world.t, 3))
            episode.worst = worst
            self.episodes.append(episode)
        elif violated and episode is not None:
            closer = key[0] in ("threat", "separation")
            episode.worst = min(episode.worst, worst) if closer else max(episode.worst, worst)
        elif not violated and episode is not None:
            episode.t_end = round(self.world.t, 3)
            del self._open[key]

    def _check_constraints(self) -> None:
        w, r = self.world, self.rules
        half = w.scenario.area_half_width_km
        flying = [u for u in w.own if u.alive]
        row = {u.id: i for i, u in enumerate(flying)}
        threat = self._threat_pairs(flying)
        if threat is not None:
            d, checked = threat
            if checked.any():
                nearest = float(d[checked].min())
                self.min_threat_distance_km = min(self.min_threat_distance_km, nearest)
            violated = checked & (d < r.threat_radius_km)
            col = {e.id: j for j, e in enumerate(w.enemies)}
            for key in [k for k in self._open if k[0] == "threat"]:  # ended: closed
                a, b = row.get(key[1]), col.get(key[2])
                if a is not None and b is not None and checked[a, b] and not violated[a, b]:
                    self._flag(key, False)
        for i, uav in enumerate(flying):
            if threat is not None:
                for j in np.flatnonzero(violated[i]):
                    self._flag(("threat", uav.id, w.enemies[j].id), True, float(d[i, j]))
            out = max(abs(uav.x_km), abs(uav.y_km)) - half
            self._flag(("boundary", uav.id), out > 0.0, out)
            self._check_zones(uav)
            self._note_heading(uav)
            turn = abs(math.degrees(sum(self._turns[uav.id])))
            self.max_turn_deg = max(self.max_turn_deg, turn)
        if len(flying) < 2:
            return
        d = _distances(flying, flying)
        upper = np.triu(np.ones(d.shape, dtype=bool), 1)
        self.min_separation_km = min(self.min_separation_km, float(d[upper].min()))
        close = upper & (d < r.min_separation_km)
        for key in [k for k in self._open if k[0] == "separation"]:
            a, b = row.get(key[1]), row.get(key[2])
            if a is not None and b is not None and not close[a, b]:
                self._flag(key, False)
        for a, b in np.argwhere(close):  # row-major: the order the pairs were always judged
            self._flag(("separation", flying[a].id, flying[b].id), True, float(d[a, b]))

    def _check_zones(self, uav: OwnUav) -> None:
        """The UAV against every airspace it is held to: an episode while it is not allowed
        there, and each zone's least clearance so far."""
        for k, airspace in enumerate(self.airspaces_of(uav.id)):
            if not airspace:
                continue
            label = "no_fly" if airspace == self._no_fly else f"{uav.id}:airspace{k}"
            x, y = uav.x_km, uav.y_km
            for i, zone in enumerate(airspace.zones):
                clear = zone_clearance(zone, x, y)
                name = f"{label}[{i}]"
                self.zone_clearance_km[name] = min(self.zone_clearance_km.get(name, math.inf),
                                                   clear)  # fmt: skip
            allowed_by = clearance_km(airspace, x, y)
            self._flag(("no_fly", uav.id, label), allowed_by < 0.0, -allowed_by)

    def _threat_pairs(self, flying: list[OwnUav]) -> tuple[np.ndarray, np.ndarray] | None:
        """UAV x enemy distances, and which pairs the threat check applies to: a live enemy
        that is not the UAV's target (under auto, only for a UAV with a named target)."""
        enemies = self.world.enemies
        if not flying or not enemies:
            return None
        alive = np.array([e.alive for e in enemies])
        col = {e.id: j for j, e in enumerate(enemies)}
        target = np.array([col.get(u.target, -1) for u in flying])
        applies = np.array([bool(u.target) or not self.auto for u in flying])
        checked = alive[None, :] & (np.arange(len(enemies))[None, :] != target[:, None])
        return _distances(flying, enemies), checked & applies[:, None]

    def _note_heading(self, uav: OwnUav) -> None:
        """The net heading change over the last S_min of track (turns add up, wiggles cancel)
        is the sum of ``_turns``: each change is wrapped once, as it comes in."""
        hist = self._headings[uav.id]
        self._turns[uav.id].append(wrap_pi(uav.heading_rad - hist[-1]))
        hist.append(uav.heading_rad)

    def verdict(self) -> Verdict:
        return Verdict(
            outcome=self.outcome,
            engagement_time_s=round(self.end_time if self.ended else self.world.t, 3),
            strike_time_s=dict(self.strike_time),
            violations=dict(self.violations),
            min_threat_distance_km=self.min_threat_distance_km,
            min_separation_km=self.min_separation_km,
            max_turn_deg=self.max_turn_deg,
            lost=list(self.lost),
            killed=list(self.killed),
            struck_by=dict(self.struck_by),
            episodes=list(self.episodes),
            plans_judged=self.plans_judged,
            zone_clearance_km=dict(self.zone_clearance_km),
        )


def _airspaces_of(
    given: AirspacesOf | Mapping[str, tuple[Airspace, ...]] | None, no_fly: Airspace
) -> AirspacesOf:
    if given is None:
        every = (no_fly,) if no_fly else ()
        return lambda _uav: every
    if isinstance(given, Mapping):
        table = dict(given)
        return lambda uav: table.get(uav, ())
    return given


def _distances(a: list[OwnUav] | list[Aircraft], b: list[OwnUav] | list[Aircraft]) -> np.ndarray:
    """|a_i - b_j| in km, as ``Aircraft.distance_to`` (hypot of the differences)."""
    pa = np.array([(x.x_km, x.y_km) for x in a])
    pb = np.array([(x.x_km, x.y_km) for x in b])
    return np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
