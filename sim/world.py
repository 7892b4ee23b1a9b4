"""World model: point-mass aircraft, enemy patrols and waypoint following.

The world is what the offline ``simulate`` runner and the SITL share. It knows nothing of the
planner: it flies whatever waypoints it is given, under a turn-rate limit, at constant speed.

Frame and units: local ENU in km, headings in radians counter-clockwise from +x (the paper's),
time in seconds of simulated time.
"""

from __future__ import annotations

import enum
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


class Steering(enum.Enum):
    """How an own UAV flies: the autopilot-neutral behaviour behind its flight mode."""

    MISSION = "mission"  # its uploaded waypoints (PX4 AUTO.MISSION, ArduPlane AUTO)
    LOITER = "loiter"  # circles where it was told to hold (PX4 Hold, ArduPlane LOITER)
    RTL = "rtl"  # flies to its launch point, then circles there
    STRAIGHT = "straight"  # holds its heading: a manual mode with the sticks centred


@dataclass(frozen=True)
class Orbit:
    """A loiter circle, flown clockwise (PX4 and ArduPlane loiter clockwise by default)."""

    x_km: float
    y_km: float
    radius_km: float


@dataclass
class OwnUav(Aircraft):
    """An own UAV flying a list of waypoints under a turn-rate limit, or as its mode says.

    The mission (``mission``, ``current``) is kept whatever the steering: a mission uploaded in
    another mode is flown, from its current item, once the steering is MISSION again, as PX4 and
    ArduPilot resume. Nothing here changes the steering by itself.

    A fixed-wing cannot stop, so to hold (LOITER, and RTL once home) it turns at once, clockwise,
    at the rate V / R with R = max(V / turn rate, ``loiter_radius_km``): it flies a circle of
    radius R *through* the point where it was told to hold, centred R to its right. It never
    leaves that circle, so it stays within 2R of the hold point (1.91 km at 200 m/s and 12 deg/s;
    PX4's NAV_LOITER_RAD 80 m and ArduPlane's WP_LOITER_RAD 60 m are below the turn radius). This
    is exact from the first tick; centring the circle on the hold point instead would need an
    entry manoeuvre beyond R, since the vehicle starts at the centre.
    """

    target: str = ""
    turn_rate_rps: float = math.radians(12.0)
    mission: list[tuple[float, float]] = field(default_factory=list)
    current: int = 0
    done: bool = False  # its strike is done
    loiter_radius_km: float = 0.0  # the autopilot's loiter radius setting (see the class doc)
    steering: Steering = Steering.MISSION
    orbit: Orbit | None = None  # the circle it flies while holding (LOITER, RTL at home)
    launch: tuple[float, float] = field(init=False)  # where it started: RTL flies back here
    _opening: bool = field(default=False, init=False, repr=False)  # RTL: home too close abeam

    def __post_init__(self) -> None:
        self.launch = (self.x_km, self.y_km)

    @property
    def turn_radius_km(self) -> float:
        return self.speed_kmps / self.turn_rate_rps

    @property
    def orbit_radius_km(self) -> float:
        return max(self.turn_radius_km, self.loiter_radius_km)

    def set_mission(self, waypoints: list[tuple[float, float]], current: int = 0) -> None:
        self.mission = list(waypoints)
        self.current = min(max(current, 0), len(self.mission))

    def hunt(self, target: str) -> None:
        """Hunt ``target`` from now on (the planner's assignment, under auto; "": it holds). A
        UAV given a new target is hunting again: its strike on the old one is behind it."""
        if target != self.target:
            self.target = target
            self.done = False

    def set_steering(self, steering: Steering) -> None:
        """Enter a mode's behaviour (again): LOITER holds here, RTL starts for home."""
        self.steering = steering
        self.orbit = self._orbit_here() if steering is Steering.LOITER else None
        self._opening = False

    def _orbit_here(self) -> Orbit:
        r = self.orbit_radius_km
        h = self.heading_rad
        return Orbit(self.x_km + r * math.sin(h), self.y_km - r * math.cos(h), r)

    def steer(self, dt: float) -> int | None:
        """Fly one step as the steering says; return the mission index reached, if any."""
        if self.steering is Steering.MISSION:
            return self._steer_mission(dt)
        if not self.alive:
            return None  # down: it no longer turns either
        if self.steering is Steering.RTL and self.orbit is None:
            self._steer_home(dt)
        elif self.orbit is not None:
            self._circle(dt)
        self.advance(dt)
        return None

    def _steer_mission(self, dt: float) -> int | None:
        """Turn toward the current waypoint, advance, and return the index reached, if any."""
        reached = None
        if self.current < len(self.mission):
            wx, wy = self.mission[self.current]
            dx, dy = wx - self.x_km, wy - self.y_km
            dist = math.hypot(dx, dy)
            error = wrap_pi(math.atan2(dy, dx) - self.heading_rad)
            # A waypoint inside the turn circle behind us cannot be reached: count it as passed
            # instead of orbiting it, as fixed-wing autopilots do.
            unreachable = abs(error) > math.pi / 2 and dist < 2.0 * self.turn_radius_km
            if dist <= ACCEPTANCE_RADIUS_KM or unreachable:
                reached = self.current
                self.current += 1
            else:
                self._turn_by(error, dt)
        self.advance(dt)
        return reached

    def _steer_home(self, dt: float) -> None:
        """RTL: fly to the launch point at the turn limit; once there, circle through it."""
        hx, hy = self.launch
        if math.hypot(hx - self.x_km, hy - self.y_km) <= ACCEPTANCE_RADIUS_KM:
            self.orbit = self._orbit_here()
            self._circle(dt)
            return
        error = wrap_pi(math.atan2(hy - self.y_km, hx - self.x_km) - self.heading_rad)
        # Home must not be skipped like a waypoint, and chasing a point inside the turn circle
        # on the side we turn to circles it for ever: hold the heading until it is clear of that
        # circle by a margin (hysteresis: at the boundary itself turn and hold would alternate
        # and orbit home at 2R), then turn; the circle then passes the margin from home.
        gap = self._gap_to_turn_circle(hx, hy, left=error > 0)
        self._opening = gap < ACCEPTANCE_RADIUS_KM if self._opening else gap < 0.0
        if not self._opening:
            self._turn_by(error, dt)

    def _gap_to_turn_circle(self, x: float, y: float, left: bool) -> float:
        """How far (x, y) lies outside the turn circle on one side; negative inside it."""
        r = self.turn_radius_km
        side = 1.0 if left else -1.0
        cx = self.x_km - side * r * math.sin(self.heading_rad)
        cy = self.y_km + side * r * math.cos(self.heading_rad)
        return math.hypot(x - cx, y - cy) - r

    def _circle(self, dt: float) -> None:
        """One step of the clockwise orbit: a constant turn at V / R (within the limit)."""
        assert self.orbit is not None
        self.heading_rad = wrap_pi(self.heading_rad - self.speed_kmps / self.orbit.radius_km * dt)

    def _turn_by(self, error: float, dt: float) -> None:
        limit = self.turn_rate_rps * dt
        self.heading_rad = wrap_pi(self.heading_rad + max(-limit, min(limit, error)))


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
