"""Track store: own and enemy positions from GLOBAL_POSITION_INT and ADSB_VEHICLE, with age,
and each own vehicle's flight mode from its HEARTBEAT.

Own UAVs report GLOBAL_POSITION_INT from their sysid; enemies either GLOBAL_POSITION_INT from a
configured sysid or ADSB_VEHICLE with a configured ICAO address (whoever relays it). Both feed one
track per enemy.

Reports in order (UDP reorders and duplicates): per source, a GLOBAL_POSITION_INT older than the
last one taken (by ``time_boot_ms``) is dropped and counted; a jump back of more than
``REBOOT_JUMP_S``, or any report after that long a silence, is the source rebooting and is taken.
An ADSB_VEHICLE's age is its ``tslc`` (time since the receiver last heard the aircraft), and one
older than the ADS-B report held is dropped the same way.

``snapshot(now)`` gives the planner one consistent instant: every track is flown on at its last
velocity to ``now`` (reports arrive at different times), and a UAV silent beyond ``own_silent_s``
is marked not heard (it leaves the plan; the others keep clear of it). A silent enemy is never
dropped, and silence is never taken for a strike (DESIGN.md "Safety model"). Its track is
- fresh while its last report is at most ``enemy_fresh_s`` old (only then can a strike be seen);
- coasting after that: flown on at its last velocity, with an uncertainty that grows at the
  speed at which it could have gone anywhere else, V × age, V the larger of its speed and ours;
- lost after ``enemy_coast_s``: held where it was predicted then, with that uncertainty, as a
  no-go region, and reported, until it is heard again.
Wild values (latitude beyond ±90, unknown heading, invalid ADS-B fields, impossible speeds,
unknown sources) are rejected and counted, never raised: bad input must not stop the daemon.

An own vehicle's HEARTBEAT (from its autopilot, compid 1) gives its flight mode
(``swarm_common.flight_modes``): a vehicle not in its mission mode, or whose mode is not known
yet, is the operator's (``own_mode``): never uploaded to, and planned around.

Ages are wall-clock seconds (the link's time); distances flown while extrapolating use vehicle
time, ``age * time_scale`` (1 for aircraft, the SITL's ``--speed`` when it runs faster).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Collection
from dataclasses import dataclass, field

from planner_service.config import Config
from planner_service.planning.snapshot import (
    TRACK_COASTING,
    TRACK_FRESH,
    TRACK_LOST,
    EnemyState,
    Loiter,
    OwnState,
    Snapshot,
)
from swarm_common import flight_modes, geo
from swarm_common.mavlink import INT32_MAX, UINT16_MAX, Message, from_deg_e7, mavlink2
from swarm_common.zones import Airspace

log = logging.getLogger(__name__)

ADSB_NEEDED = (
    mavlink2.ADSB_FLAGS_VALID_COORDS
    | mavlink2.ADSB_FLAGS_VALID_HEADING
    | mavlink2.ADSB_FLAGS_VALID_VELOCITY
)
REBOOT_JUMP_S = 5.0
"""A source whose time_boot_ms goes back by more than this (vehicle seconds) has rebooted:
reordering on a link is well under a second."""
LOITER_MODES = frozenset({"LOITER", "HOLD", "CIRCLE", "RTL", "GUIDED"})
"""Modes in which a fixed-wing circles: planned around as a circle (RTL from its first report:
it may be home already)."""
TURN_SMOOTHING = 0.3
"""Weight of the newest heading rate in the running estimate of a vehicle's turn rate."""
STEADY_TURN_FRACTION = 0.5
"""A vehicle turning at least this fraction of the turn-rate limit is taken to be circling."""
UNKNOWN_MODE = "UNKNOWN"


@dataclass
class Track:
    id: str
    x_km: float
    y_km: float
    heading_rad: float
    vx_kmps: float
    vy_kmps: float
    heard_at: float  # monotonic seconds the report stands for (receipt, less ADS-B's tslc)
    source: str  # "GLOBAL_POSITION_INT" | "ADSB_VEHICLE"
    reports: int = 1
    turn_rate_rps: float = 0.0  # running estimate of its heading rate (vehicle time)

    def age_s(self, now: float) -> float:
        return now - self.heard_at


@dataclass(frozen=True)
class VehicleMode:
    mode: flight_modes.FlightMode
    heard_at: float


@dataclass(frozen=True)
class TrackAge:
    id: str
    age_s: float | None  # None: never heard
    source: str | None
    reports: int


@dataclass(frozen=True)
class SnapshotReport:
    """What the snapshot left out or guessed, for the log and the status command."""

    silent_own: tuple[str, ...]
    coasting_enemies: tuple[str, ...]  # silent beyond enemy_fresh_s: flown on, radius growing
    lost_enemies: tuple[str, ...]  # silent beyond enemy_coast_s: held where last predicted
    never_heard: tuple[str, ...]
    operator: tuple[tuple[str, str], ...] = ()  # (UAV, its mode): the operator's, not ours


@dataclass
class TrackStore:
    config: Config
    own: dict[str, Track] = field(default_factory=dict)
    enemies: dict[str, Track] = field(default_factory=dict)
    modes: dict[str, VehicleMode] = field(default_factory=dict)
    rejected: Counter[str] = field(default_factory=Counter)
    accepted: int = 0
    _lost: set[str] = field(default_factory=set)
    _boot_ms: dict[tuple[int, int], tuple[int, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        c = self.config
        self._own_by_sysid = {u.sysid: u.id for u in c.own}
        self._enemy_by_sysid = {e.sysid: e.id for e in c.enemies if e.sysid is not None}
        self._enemy_by_icao = {e.icao: e.id for e in c.enemies if e.icao is not None}
        self._targets = {u.id: u.target for u in c.own}
        self._max_speed_kmps = c.tracks.max_speed_mps / 1000.0
        self._own_speed_kmps = c.planner.speed_mps / 1000.0
        self._turn_rate_rps = math.radians(c.planner.turn_rate_dps)

    # --- reports in -------------------------------------------------------------------------

    def on_message(self, msg: Message, now: float) -> None:
        kind = msg.get_type()
        try:
            if kind == "GLOBAL_POSITION_INT":
                self._on_global_position_int(msg, now)
            elif kind == "ADSB_VEHICLE":
                self._on_adsb_vehicle(msg, now)
            elif kind == "HEARTBEAT":
                self._on_heartbeat(msg, now)
        except (TypeError, ValueError, OverflowError):
            # Off the wire every field is an int, but a message built in-process (or a future
            # dialect) may carry NaN or None: still a rejected report, never an exception.
            self._reject("malformed_fields")

    def _reject(self, reason: str) -> None:
        self.rejected[reason] += 1

    def _on_global_position_int(self, msg: Message, now: float) -> None:
        sysid = int(msg.get_srcSystem())
        own_id = self._own_by_sysid.get(sysid)
        enemy_id = self._enemy_by_sysid.get(sysid)
        if own_id is None and enemy_id is None:
            self._reject("unknown_sysid")
            return
        if int(msg.get_srcComponent()) != 1 and own_id is not None:
            self._reject("not_autopilot")  # a companion computer's estimate is not the vehicle's
            return
        if int(msg.hdg) == UINT16_MAX or not 0 <= int(msg.hdg) < 36000:
            self._reject("unknown_heading")
            return
        if not self._in_order((sysid, int(msg.get_srcComponent())), int(msg.time_boot_ms), now):
            return
        vn_kmps, ve_kmps = int(msg.vx) / 1e5, int(msg.vy) / 1e5  # cm/s north/east
        track = self._track(
            own_id or enemy_id or "",
            int(msg.lat),
            int(msg.lon),
            int(msg.alt) / 1000.0,
            geo.math_from_compass_cdeg(int(msg.hdg)),
            ve_kmps,
            vn_kmps,
            now,
            "GLOBAL_POSITION_INT",
        )
        if track is not None:
            self._store(self.own if own_id is not None else self.enemies, track)

    def _in_order(self, source: tuple[int, int], boot_ms: int, now: float) -> bool:
        """Per source, reports by time_boot_ms: an older one is dropped and counted; a reboot
        (a large jump back, or a report after a long silence) starts the source's clock anew."""
        last = self._boot_ms.get(source)
        if last is not None:
            last_ms, last_at = last
            silence = (now - last_at) * self.config.time_scale
            back = last_ms - boot_ms
            if 0 < back <= 1000 * REBOOT_JUMP_S and silence <= REBOOT_JUMP_S:
                self._reject("out_of_order")
                return False
        self._boot_ms[source] = (boot_ms, now)
        return True

    def _on_adsb_vehicle(self, msg: Message, now: float) -> None:
        enemy_id = self._enemy_by_icao.get(int(msg.ICAO_address))
        if enemy_id is None:
            self._reject("unknown_icao")
            return
        flags = int(msg.flags)
        if flags & ADSB_NEEDED != ADSB_NEEDED or INT32_MAX in (int(msg.lat), int(msg.lon)):
            self._reject("adsb_fields_invalid")
            return
        if int(msg.heading) >= 36000:
            self._reject("unknown_heading")
            return
        heading = geo.math_from_compass_cdeg(int(msg.heading))
        assert heading is not None
        speed_kmps = int(msg.hor_velocity) / 1e5
        # tslc: seconds since the receiver last heard the aircraft (vehicle time).
        heard_at = now - int(msg.tslc) / self.config.time_scale
        held = self.enemies.get(enemy_id)
        if held is not None and held.source == "ADSB_VEHICLE" and heard_at < held.heard_at:
            self._reject("out_of_order")
            return
        track = self._track(
            enemy_id,
            int(msg.lat),
            int(msg.lon),
            int(msg.altitude) / 1000.0,
            heading,
            speed_kmps * math.cos(heading),
            speed_kmps * math.sin(heading),
            heard_at,
            "ADSB_VEHICLE",
        )
        if track is not None:
            self._store(self.enemies, track)

    def _on_heartbeat(self, msg: Message, now: float) -> None:
        own_id = self._own_by_sysid.get(int(msg.get_srcSystem()))
        if own_id is None or int(msg.get_srcComponent()) != 1:
            return  # enemies' and ground stations' heartbeats say nothing of our vehicles
        mode = flight_modes.decode(
            int(msg.autopilot), int(msg.base_mode), int(msg.custom_mode), int(msg.type)
        )
        old = self.modes.get(own_id)
        if old is None or old.mode != mode:
            log.log(
                logging.INFO if mode.mission else logging.WARNING,
                "%s: flight mode %s%s", own_id, mode.name,
                "" if mode.mission else ": the operator's, not commanded, planned around",
            )  # fmt: skip
        self.modes[own_id] = VehicleMode(mode, now)

    def _track(
        self,
        track_id: str,
        lat_e7: int,
        lon_e7: int,
        alt_m: float,
        heading: float | None,
        vx_kmps: float,
        vy_kmps: float,
        heard_at: float,
        source: str,
    ) -> Track | None:
        lat, lon = from_deg_e7(lat_e7), from_deg_e7(lon_e7)
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            self._reject("position_out_of_range")
            return None
        if heading is None or not all(map(math.isfinite, (heading, vx_kmps, vy_kmps, alt_m))):
            self._reject("not_finite")
            return None
        if math.hypot(vx_kmps, vy_kmps) > self._max_speed_kmps:
            self._reject("speed_out_of_range")
            return None
        p = geo.to_local(geo.GeoPoint(lat, lon, alt_m), self.config.origin)
        # A report hundreds of km away is a different aircraft or a broken GPS, not a threat.
        limit = 10.0 * self.config.planner.area_half_width_km
        if abs(p.x_km) > limit or abs(p.y_km) > limit:
            self._reject("far_outside_area")
            return None
        return Track(track_id, p.x_km, p.y_km, heading, vx_kmps, vy_kmps, heard_at, source)

    def _store(self, tracks: dict[str, Track], track: Track) -> None:
        old = tracks.get(track.id)
        if old is not None:
            track.reports = old.reports + 1
            dt = (track.heard_at - old.heard_at) * self.config.time_scale
            if 0.0 < dt <= 2.0:
                rate = _wrap(track.heading_rad - old.heading_rad) / dt
                track.turn_rate_rps = old.turn_rate_rps + TURN_SMOOTHING * (
                    rate - old.turn_rate_rps
                )
        tracks[track.id] = track
        self.accepted += 1
        if track.id in self._lost:
            self._lost.discard(track.id)
            log.warning("%s: reporting again, track restored", track.id)

    # --- what the planner sees -------------------------------------------------------------

    def all_heard(self) -> bool:
        """Every own UAV (its position and its HEARTBEAT, so its mode is known) and every enemy
        reported at least once: the first plan can start."""
        own = len(self.own) == len(self.config.own) == len(self.modes)
        return own and len(self.enemies) == len(self.config.enemies)

    def own_mode(self, uav_id: str) -> str | None:
        """The operator's mode holding this UAV; None when it flies its mission (ours)."""
        held = self.modes.get(uav_id)
        if held is None:
            return UNKNOWN_MODE  # no HEARTBEAT yet: not known to be in its mission mode
        return None if held.mode.mission else held.mode.name

    def snapshot(
        self,
        now: float,
        t_s: float,
        done: set[str],
        targets: dict[str, str] | None = None,
        struck: Collection[str] = (),
    ) -> tuple[Snapshot, SnapshotReport]:
        """All tracks at one instant ``now``; ``done`` UAVs are marked done, their targets dead.
        ``targets`` (auto): whom each UAV hunts now, over the file's; ``struck``: enemies struck
        on evidence (auto: by whoever hunted them), dead too."""
        hunted = {**self._targets, **(targets or {})}
        limits = self.config.tracks
        scale = self.config.time_scale
        own: list[OwnState] = []
        silent: list[str] = []
        never: list[str] = []
        operator: list[tuple[str, str]] = []
        for u in self.config.own:
            tr = self.own.get(u.id)
            if tr is None or u.id not in self.modes:
                never.append(u.id if tr is None else f"{u.id} (HEARTBEAT)")
            if tr is None:
                continue
            age = tr.age_s(now)
            heard = age <= limits.own_silent_s
            if not heard:
                silent.append(u.id)
            x, y = tr.x_km + tr.vx_kmps * age * scale, tr.y_km + tr.vy_kmps * age * scale
            mode = self.own_mode(u.id)
            if mode is not None:
                operator.append((u.id, mode))
            loiter = self._loiter(tr, x, y) if mode in LOITER_MODES else None
            fresh = age * scale <= limits.enemy_fresh_s  # vehicle s, as an enemy's
            own.append(OwnState(u.id, x, y, tr.heading_rad, hunted[u.id], u.id in done, heard,
                                operator_mode=mode, loiter=loiter,
                                airspaces=self._airspaces(u.id), fresh=fresh))  # fmt: skip
        struck = {hunted[u] for u in done} | set(struck)
        enemies: list[EnemyState] = []
        coasting: list[str] = []
        lost: list[str] = []
        for e in self.config.enemies:
            tr = self.enemies.get(e.id)
            if tr is None:
                never.append(e.id)
                continue
            state = self._enemy(tr, e.id in struck, now)
            if state.track == TRACK_COASTING:
                coasting.append(e.id)
            elif state.track == TRACK_LOST:
                lost.append(e.id)
                if e.id not in self._lost:
                    self._lost.add(e.id)
                    log.warning(
                        "%s: silent for %.1f s, track lost: held where predicted, %.1f km "
                        "uncertain, until heard again", e.id, tr.age_s(now), state.uncertainty_km,
                    )  # fmt: skip
            enemies.append(state)
        report = SnapshotReport(
            tuple(silent), tuple(coasting), tuple(lost), tuple(never), tuple(operator)
        )
        return Snapshot(t_s, tuple(own), tuple(enemies)), report

    def _airspaces(self, uav_id: str) -> tuple[Airspace, ...]:
        """The airspaces a UAV is held to: the scenario's no-fly zones (if any)."""
        no_fly = self.config.planner.no_fly
        return (no_fly,) if no_fly else ()

    def _enemy(self, tr: Track, struck: bool, now: float) -> EnemyState:
        """An enemy's track flown on to now: fresh, coasting or lost (module docstring)."""
        limits, scale = self.config.tracks, self.config.time_scale
        if struck:
            return EnemyState(tr.id, tr.x_km, tr.y_km, alive=False)
        age = max(tr.age_s(now), 0.0) * scale  # vehicle seconds
        coast = limits.enemy_coast_s
        flown = min(age, coast)
        x, y = tr.x_km + tr.vx_kmps * flown, tr.y_km + tr.vy_kmps * flown
        uncertainty = max(math.hypot(tr.vx_kmps, tr.vy_kmps), self._own_speed_kmps) * flown
        if age > coast:
            return EnemyState(tr.id, x, y, 0.0, 0.0, True, uncertainty, TRACK_LOST)
        state = TRACK_FRESH if age <= limits.enemy_fresh_s else TRACK_COASTING
        return EnemyState(tr.id, x, y, tr.vx_kmps, tr.vy_kmps, True, uncertainty, state)

    def _loiter(self, tr: Track, x: float, y: float) -> Loiter:
        """The circle a vehicle held by the operator flies: from its steady turn when it shows
        one (centre inside the turn, radius V / ω), else any circle of the turn radius through
        where it is: a disc of twice that radius around it."""
        speed = math.hypot(tr.vx_kmps, tr.vy_kmps)
        rate = tr.turn_rate_rps
        if speed > 0.0 and abs(rate) >= STEADY_TURN_FRACTION * self._turn_rate_rps:
            r = speed / abs(rate)
            side = math.copysign(1.0, rate)  # counter-clockwise: the centre is on the left
            h = tr.heading_rad
            return Loiter(tr.x_km - side * r * math.sin(h), tr.y_km + side * r * math.cos(h), r)
        return Loiter(x, y, 2.0 * self._own_speed_kmps / self._turn_rate_rps)

    def ages(self, now: float) -> list[TrackAge]:
        out = []
        for ident in [*(u.id for u in self.config.own), *(e.id for e in self.config.enemies)]:
            tr = self.own.get(ident) or self.enemies.get(ident)
            out.append(
                TrackAge(
                    ident,
                    None if tr is None else round(tr.age_s(now), 3),
                    None if tr is None else tr.source,
                    0 if tr is None else tr.reports,
                )
            )
        return out


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
