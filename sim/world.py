"""World model: point-mass aircraft, enemy patrols and waypoint following.

The world is what the offline ``simulate`` runner and the SITL share. It knows nothing of the
planner: it flies whatever waypoints it is given, under a turn-rate limit, at constant speed.

Frame and units: local ENU in km, headings in radians counter-clockwise from +x (the paper's),
time in seconds of simulated time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from swarm_common.scenario import Scenario

TICK_S = 0.1
"""Integration step; the truth log and GLOBAL_POSITION_INT run at this rate (10 Hz)."""

ACCEPTANCE_RADIUS_KM = 0.1


def wrap_pi(a: float) -> float:
    """Angle folded into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class Aircraft:
    id: str
    side: str  # "own" | "enemy"
    x_km: float
    y_km: float
    heading_rad: float
    speed_kmps: float
    alive: bool = True

    @property
    def vx_kmps(self) -> float:
        return self.speed_kmps * math.cos(self.heading_rad) if self.alive else 0.0

    @property
    def vy_kmps(self) -> float:
        return self.speed_kmps * math.sin(self.heading_rad) if self.alive else 0.0

    def advance(self, dt: float) -> None:
        if self.alive:
            self.x_km += self.vx_kmps * dt
            self.y_km += self.vy_kmps * dt

    def distance_to(self, other: Aircraft) -> float:
        return math.hypot(self.x_km - other.x_km, self.y_km - other.y_km)


@dataclass
class OwnUav(Aircraft):
    """An own UAV flying a list of waypoints under a turn-rate limit."""

    target: str = ""
    turn_rate_rps: float = math.radians(12.0)
    mission: list[tuple[float, float]] = field(default_factory=list)
    current: int = 0
    done: bool = False  # its strike is done

    def set_mission(self, waypoints: list[tuple[float, float]], current: int = 0) -> None:
        self.mission = list(waypoints)
        self.current = min(max(current, 0), len(self.mission))

    def steer(self, dt: float) -> int | None:
        """Turn toward the current waypoint, advance, and return the seq reached, if any."""
        reached = None
        if self.current < len(self.mission):
            wx, wy = self.mission[self.current]
            dx, dy = wx - self.x_km, wy - self.y_km
            dist = math.hypot(dx, dy)
            error = wrap_pi(math.atan2(dy, dx) - self.heading_rad)
            turn_radius = self.speed_kmps / self.turn_rate_rps
            # A waypoint inside the turn circle behind us cannot be reached: count it as passed
            # instead of orbiting it, as fixed-wing autopilots do.
            unreachable = abs(error) > math.pi / 2 and dist < 2.0 * turn_radius
            if dist <= ACCEPTANCE_RADIUS_KM or unreachable:
                reached = self.current
                self.current += 1
            else:
                limit = self.turn_rate_rps * dt
                self.heading_rad = wrap_pi(self.heading_rad + max(-limit, min(limit, error)))
        self.advance(dt)
        return reached


@dataclass
class Event:
    t: float
    kind: str  # "strike" | "lost" | "reached" | "end"
    id: str
    detail: dict[str, object] = field(default_factory=dict)


class World:
    """Aircraft, patrols and the clock; `step` advances one tick and returns what happened."""

    def __init__(self, scenario: Scenario, seed: int) -> None:
        self.scenario = scenario
        self.t = 0.0
        self._ticks = 0
        self._rng = np.random.default_rng(seed)
        own_speed = scenario.speed_mps / 1000.0
        self.own = [
            OwnUav(
                id=o.id,
                side="own",
                x_km=o.x_km,
                y_km=o.y_km,
                heading_rad=wrap_pi(math.radians(o.heading_deg)),
                speed_kmps=own_speed,
                target=o.target,
                turn_rate_rps=math.radians(scenario.turn_rate_dps),
            )
            for o in scenario.own
        ]
        self.enemies = [
            Aircraft(
                id=e.id,
                side="enemy",
                x_km=e.x_km,
                y_km=e.y_km,
                heading_rad=wrap_pi(math.radians(e.heading_deg)),
                speed_kmps=scenario.enemy_speed_mps / 1000.0,
            )
            for e in scenario.enemies
        ]
        self._enemy_by_id = {e.id: e for e in self.enemies}
        self._next_course_change = scenario.course_change_s

    def enemy(self, enemy_id: str) -> Aircraft:
        return self._enemy_by_id[enemy_id]

    @property
    def aircraft(self) -> list[Aircraft]:
        return [*self.own, *self.enemies]

    def step(self, dt: float = TICK_S) -> list[Event]:
        """Advance every aircraft by one tick; report waypoints reached."""
        events: list[Event] = []
        self._ticks += 1
        self.t = self._ticks * dt
        for uav in self.own:
            seq = uav.steer(dt)
            if seq is not None:
                events.append(Event(self.t, "reached", uav.id, {"seq": seq}))
        for enemy in self.enemies:
            enemy.advance(dt)
            self._reflect(enemy)
        if self.t + 1e-9 >= self._next_course_change:
            self._next_course_change += self.scenario.course_change_s
            for enemy in self.enemies:
                # Drawn for every enemy, alive or not, so a strike does not shift the others'
                # random courses: the same seed gives the same patrols in every run.
                heading = float(self._rng.uniform(-math.pi, math.pi))
                if enemy.alive:
                    enemy.heading_rad = heading
        return events

    def _reflect(self, a: Aircraft) -> None:
        """Patrols stay inside the area: mirror position and course at the boundary."""
        half = self.scenario.area_half_width_km
        if abs(a.x_km) > half:
            a.x_km = math.copysign(2 * half, a.x_km) - a.x_km
            a.heading_rad = wrap_pi(math.pi - a.heading_rad)
        if abs(a.y_km) > half:
            a.y_km = math.copysign(2 * half, a.y_km) - a.y_km
            a.heading_rad = wrap_pi(-a.heading_rad)
