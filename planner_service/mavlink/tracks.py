"""Track store: own and enemy positions from GLOBAL_POSITION_INT and ADSB_VEHICLE, with age.

Own UAVs report GLOBAL_POSITION_INT from their sysid; enemies either GLOBAL_POSITION_INT from a
configured sysid or ADSB_VEHICLE with a configured ICAO address (whoever relays it). Both feed one
track per enemy; the newest report wins.

``snapshot(now)`` gives the planner one consistent instant: every track is flown on at its last
velocity to ``now`` (reports arrive at different times), a UAV silent beyond ``own_silent_s`` is
marked not heard (it leaves the plan; the others keep clear of it), and an enemy silent beyond
``enemy_extrapolate_s`` is dropped with a warning. Wild values (latitude beyond ±90, unknown
heading, invalid ADS-B fields, impossible speeds, unknown sources) are rejected and counted, never
raised: bad input must not stop the daemon.

Ages are wall-clock seconds (the link's time); distances flown while extrapolating use vehicle
time, ``age * time_scale`` (1 for aircraft, the SITL's ``--speed`` when it runs faster).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, field

from planner_service.config import Config
from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot
from swarm_common import geo
from swarm_common.mavlink import INT32_MAX, UINT16_MAX, Message, from_deg_e7, mavlink2

log = logging.getLogger(__name__)

ADSB_NEEDED = (
    mavlink2.ADSB_FLAGS_VALID_COORDS
    | mavlink2.ADSB_FLAGS_VALID_HEADING
    | mavlink2.ADSB_FLAGS_VALID_VELOCITY
)


@dataclass
class Track:
    id: str
    x_km: float
    y_km: float
    heading_rad: float
    vx_kmps: float
    vy_kmps: float
    heard_at: float  # monotonic seconds of the last accepted report
    source: str  # "GLOBAL_POSITION_INT" | "ADSB_VEHICLE"
    reports: int = 1

    def age_s(self, now: float) -> float:
        return now - self.heard_at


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
    extrapolated_enemies: tuple[str, ...]  # older than one report period, flown on
    dropped_enemies: tuple[str, ...]
    never_heard: tuple[str, ...]


@dataclass
class TrackStore:
    config: Config
    own: dict[str, Track] = field(default_factory=dict)
    enemies: dict[str, Track] = field(default_factory=dict)
    rejected: Counter[str] = field(default_factory=Counter)
    accepted: int = 0
    _dropped: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        c = self.config
        self._own_by_sysid = {u.sysid: u.id for u in c.own}
        self._enemy_by_sysid = {e.sysid: e.id for e in c.enemies if e.sysid is not None}
        self._enemy_by_icao = {e.icao: e.id for e in c.enemies if e.icao is not None}
        self._targets = {u.id: u.target for u in c.own}
        self._max_speed_kmps = c.tracks.max_speed_mps / 1000.0

    # --- reports in -------------------------------------------------------------------------

    def on_message(self, msg: Message, now: float) -> None:
        kind = msg.get_type()
        try:
            if kind == "GLOBAL_POSITION_INT":
                self._on_global_position_int(msg, now)
            elif kind == "ADSB_VEHICLE":
                self._on_adsb_vehicle(msg, now)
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
        track = self._track(
            enemy_id,
            int(msg.lat),
            int(msg.lon),
            int(msg.altitude) / 1000.0,
            heading,
            speed_kmps * math.cos(heading),
            speed_kmps * math.sin(heading),
            now,
            "ADSB_VEHICLE",
        )
        if track is not None:
            self._store(self.enemies, track)

    def _track(
        self,
        track_id: str,
        lat_e7: int,
        lon_e7: int,
        alt_m: float,
        heading: float | None,
        vx_kmps: float,
        vy_kmps: float,
        now: float,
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
        return Track(track_id, p.x_km, p.y_km, heading, vx_kmps, vy_kmps, now, source)

    def _store(self, tracks: dict[str, Track], track: Track) -> None:
        old = tracks.get(track.id)
        if old is not None:
            track.reports = old.reports + 1
        tracks[track.id] = track
        self.accepted += 1
        if track.id in self._dropped:
            self._dropped.discard(track.id)
            log.warning("%s: reporting again, track restored", track.id)

    # --- what the planner sees -------------------------------------------------------------

    def all_heard(self) -> bool:
        """Every own UAV and every enemy reported at least once: the first plan can start."""
        return len(self.own) == len(self.config.own) and len(self.enemies) == len(
            self.config.enemies
        )

    def snapshot(self, now: float, t_s: float, done: set[str]) -> tuple[Snapshot, SnapshotReport]:
        """All tracks at one instant ``now``; ``done`` UAVs are marked done, their targets dead."""
        limits = self.config.tracks
        scale = self.config.time_scale
        own: list[OwnState] = []
        silent: list[str] = []
        never: list[str] = []
        for u in self.config.own:
            tr = self.own.get(u.id)
            if tr is None:
                never.append(u.id)
                continue
            age = tr.age_s(now)
            heard = age <= limits.own_silent_s
            if not heard:
                silent.append(u.id)
            x, y = tr.x_km + tr.vx_kmps * age * scale, tr.y_km + tr.vy_kmps * age * scale
            own.append(OwnState(u.id, x, y, tr.heading_rad, u.target, u.id in done, heard))
        struck = {self._targets[u] for u in done}
        enemies: list[EnemyState] = []
        flown_on: list[str] = []
        dropped: list[str] = []
        for e in self.config.enemies:
            tr = self.enemies.get(e.id)
            if tr is None:
                never.append(e.id)
                continue
            age = tr.age_s(now)
            if age > limits.enemy_extrapolate_s:
                dropped.append(e.id)
                if e.id not in self._dropped:
                    self._dropped.add(e.id)
                    log.warning("%s: silent for %.1f s, track dropped", e.id, age)
                continue
            if age > 1.0:
                flown_on.append(e.id)
            x, y = tr.x_km + tr.vx_kmps * age * scale, tr.y_km + tr.vy_kmps * age * scale
            alive = e.id not in struck
            enemies.append(
                EnemyState(
                    e.id, x, y, tr.vx_kmps if alive else 0.0, tr.vy_kmps if alive else 0.0, alive
                )
            )
        report = SnapshotReport(tuple(silent), tuple(flown_on), tuple(dropped), tuple(never))
        return Snapshot(t_s, tuple(own), tuple(enemies)), report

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
