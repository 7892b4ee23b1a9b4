"""Referee: the engagement rules and the constraint checks, judged on flown tracks.

Rules (DESIGN.md decisions 1 and 9): a strike when an own UAV has its live target within
``strike_range_km`` (the target then stops); an own UAV is lost inside a live enemy's
``enemy_missile_range_km``; the engagement ends when all strikes are done or a UAV is lost.

Constraint checks, each counted as episodes (a UAV entering the violated state):
- threat: an own UAV within ``threat_radius_km`` of a live enemy that is not its target (eq. 5);
- separation: two own UAVs closer than ``min_separation_km`` (eq. 6, at equal time);
- yaw: a heading change above ``max_yaw_deg`` within any ``min_segment_km`` of track (eq. 1-2);
- boundary: an own UAV outside the mission area (eq. 3).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from itertools import pairwise

from sim.world import TICK_S, Event, World, wrap_pi

VIOLATION_KINDS = ("threat", "separation", "yaw", "boundary")
YAW_TOLERANCE_DEG = 1e-6


@dataclass
class Verdict:
    outcome: str  # "success" | "lost" | "timeout" | "running"
    engagement_time_s: float
    strike_time_s: dict[str, float | None]
    violations: dict[str, int]
    min_threat_distance_km: float
    min_separation_km: float
    max_turn_deg: float
    lost: list[str] = field(default_factory=list)


class Referee:
    """Watches a World tick by tick and keeps the score."""

    def __init__(self, world: World) -> None:
        self.world = world
        s = world.scenario
        self.rules = s.rules
        self.strike_time: dict[str, float | None] = {u.id: None for u in world.own}
        self.lost: list[str] = []
        self.outcome = "running"
        self.end_time = 0.0
        self.violations = dict.fromkeys(VIOLATION_KINDS, 0)
        self._in_violation: set[tuple[str, ...]] = set()
        self.min_threat_distance_km = math.inf
        self.min_separation_km = math.inf
        self.max_turn_deg = 0.0
        window = max(1, round(s.rules.min_segment_km * 1000.0 / s.speed_mps / TICK_S))
        self._headings = {u.id: deque([u.heading_rad], maxlen=window + 1) for u in world.own}

    @property
    def ended(self) -> bool:
        return self.outcome != "running"

    def judge(self) -> list[Event]:
        """Apply the rules to the world as it is now; call once after every tick."""
        if self.ended:
            return []
        w, t, events = self.world, self.world.t, []
        for uav in w.own:
            target = w.enemy(uav.target)
            in_range = uav.distance_to(target) <= self.rules.strike_range_km
            if not uav.done and target.alive and in_range:
                uav.done = True
                target.alive = False
                self.strike_time[uav.id] = round(t, 3)
                events.append(Event(t, "strike", uav.id, {"target": target.id}))
        for uav in w.own:
            for enemy in w.enemies:
                if enemy.alive and uav.distance_to(enemy) <= self.rules.enemy_missile_range_km:
                    self.lost.append(uav.id)
                    events.append(Event(t, "lost", uav.id, {"by": enemy.id}))
                    break
        self._check_constraints()
        if self.lost:
            self._end("lost", t, events)
        elif all(u.done for u in w.own):
            self._end("success", t, events)
        elif t + 1e-9 >= w.scenario.max_time_s:
            self._end("timeout", t, events)
        return events

    def _end(self, outcome: str, t: float, events: list[Event]) -> None:
        self.outcome = outcome
        self.end_time = t
        events.append(Event(t, "end", "", {"outcome": outcome}))

    def _flag(self, key: tuple[str, ...], violated: bool) -> None:
        if violated and key not in self._in_violation:
            self.violations[key[0]] += 1
            self._in_violation.add(key)
        elif not violated:
            self._in_violation.discard(key)

    def _check_constraints(self) -> None:
        w, r = self.world, self.rules
        half = w.scenario.area_half_width_km
        for uav in w.own:
            for enemy in w.enemies:
                if enemy.alive and enemy.id != uav.target:
                    d = uav.distance_to(enemy)
                    self.min_threat_distance_km = min(self.min_threat_distance_km, d)
                    self._flag(("threat", uav.id, enemy.id), d < r.threat_radius_km)
            outside = abs(uav.x_km) > half or abs(uav.y_km) > half
            self._flag(("boundary", uav.id), outside)
            self._headings[uav.id].append(uav.heading_rad)
            turn = abs(math.degrees(self._unwrapped_window(uav.id)))
            self.max_turn_deg = max(self.max_turn_deg, turn)
            self._flag(("yaw", uav.id), turn > r.max_yaw_deg + YAW_TOLERANCE_DEG)
        for i, a in enumerate(w.own):
            for b in w.own[i + 1 :]:
                d = a.distance_to(b)
                self.min_separation_km = min(self.min_separation_km, d)
                self._flag(("separation", a.id, b.id), d < r.min_separation_km)

    def _unwrapped_window(self, uav_id: str) -> float:
        """Net heading change over the last S_min of track (turns add up, wiggles cancel)."""
        hist = list(self._headings[uav_id])
        return sum(wrap_pi(cur - prev) for prev, cur in pairwise(hist))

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
        )
