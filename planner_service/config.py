"""The service's configuration: ``config/planner.yaml`` -> typed, validated dataclasses.

Validated whole at start, before any socket is opened; every error names the file, the dotted key
and the reason (``swarm_common.yamlfields.ConfigError``), and ``planner-service run`` exits 2 on it.
The planner's rules and parameters may come from a scenario file (``planner.scenario``), so that the
daemon flies with exactly the parameters the offline runs were measured with; keys given inline
under ``planner:`` override the scenario's.
"""

from __future__ import annotations

import ipaddress
import logging
from dataclasses import dataclass, replace
from pathlib import Path

from swarm_common.scenario import (
    GeoOrigin,
    PlannerParams,
    Rules,
    check_assignment,
    default_turn_rate_dps,
    load_scenario,
    read_assignment,
    read_origin,
    read_planner_params,
    read_rules,
    read_target,
)
from swarm_common.signing import KeyFileError, Signing, load_key
from swarm_common.yamlfields import ConfigError, Fields, load_yaml_mapping

FLAVOURS = ("px4", "generic", "ardupilot")
LINK_MODES = ("udpin", "udpout")
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
DEFAULT_CONTROL_SOCKET = "/run/planner-service/control.sock"
DEFAULT_WEB_PORT = 8470


@dataclass(frozen=True)
class Endpoint:
    """``udpin:HOST:PORT`` binds HOST:PORT and answers whoever sends; ``udpout`` sends to it."""

    mode: str
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


@dataclass(frozen=True)
class LinkConfig:
    """One MAVLink endpoint and the mission-protocol timing its radio allows."""

    endpoint: Endpoint
    mission_timeout_s: float = 1.5  # MISSION_COUNT / ACK / COMMAND_ACK wait (spec default)
    item_timeout_s: float = 0.25  # item wait on download (spec default)
    retries: int = 5


@dataclass(frozen=True)
class Identity:
    sysid: int = 245
    compid: int = 190  # MAV_COMP_ID_MISSIONPLANNER; never 0


@dataclass(frozen=True)
class OwnUavConfig:
    id: str
    sysid: int
    target: str  # "" under assignment: auto when none is named (the planner assigns one)
    compid: int = 1  # MAV_COMP_ID_AUTOPILOT1


@dataclass(frozen=True)
class EnemyConfig:
    id: str
    sysid: int | None  # GLOBAL_POSITION_INT from this system
    icao: int | None  # ADSB_VEHICLE with this ICAO address


@dataclass(frozen=True)
class TrackLimits:
    own_silent_s: float = 3.5  # QGC's link-loss time: the UAV leaves the plan
    # Vehicle seconds. An enemy report this old is fresh: strikes are seen on fresh tracks
    # only (two ADS-B squitters at 2 Hz, or 15 GLOBAL_POSITION_INT at 10 Hz, may be lost).
    enemy_fresh_s: float = 1.5
    # Vehicle seconds a silent enemy is flown on, its radius growing by V x age (4 km at 200
    # m/s); then it is lost: held where predicted as a no-go region, reported, never dropped.
    enemy_coast_s: float = 20.0
    # Vehicle seconds the first plan waits, from the first own UAV heard, for every vehicle to
    # be heard; then it plans with
    # what it has (at least one own UAV), naming the missing ones in every cycle's warning:
    # a daemon (re)started after an enemy was struck never hears it, and waited for good.
    first_reports_wait_s: float = 10.0
    max_speed_mps: float = 1000.0  # reports faster than this are wild values


MIN_CYCLE_TIMEOUT_WALL_S = 3.0
"""PlannerConfig.cycle_timeout_wall_s never goes below this: a plan's compute time does not shrink
when a SITL runs faster. Plans take 20-50 ms on a quiet machine; next to a speed-4 SITL on the
shared 2-core machine at load 8-11 they took 0.6-2.0 s, where 3 Δt is only 0.75 s of wall clock.
(At time scale 1 and Δt = 1 s the default, 3 Δt, is this anyway.)"""


@dataclass(frozen=True)
class PlannerConfig:
    rules: Rules
    params: PlannerParams
    speed_mps: float
    area_half_width_km: float
    altitude_m: float  # mission item z, metres above home (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    seed: int = 1
    upload_tolerance_m: float = 25.0  # a plan whose waypoints all moved less is not re-uploaded
    # Vehicle seconds, like dt_s; None is 3 x dt_s. What it bounds is how far the vehicles fly on
    # their last mission behind a hung planner, so it scales with time_scale as Δt does and one
    # file fits the aircraft and the rehearsal. 3 Δt: a plan takes 20-50 ms against Δt = 1 s,
    # and an RHC plan several Δt old is worth little anyway.
    cycle_timeout_s: float | None = None
    turn_rate_dps: float = 12.0  # the vehicles' turn-rate limit (planning/flight.py)
    # (UAV, enemy) named in own[i].target: under auto the UAVs that keep their target.
    pins: tuple[tuple[str, str], ...] = ()

    def cycle_timeout_wall_s(self, dt_s: float, time_scale: float) -> float:
        """The wall-clock wait for a cycle's plan before the planning process is replaced."""
        vehicle_s = 3.0 * dt_s if self.cycle_timeout_s is None else self.cycle_timeout_s
        return max(vehicle_s / time_scale, MIN_CYCLE_TIMEOUT_WALL_S)


@dataclass(frozen=True)
class RecordsConfig:
    """Flight records (``records.py``): a .tlog of every packet and a JSON-lines planner log per
    run in ``dir``; a tlog reaching ``max_mb`` goes on in a new file; the newest ``keep`` tlog
    files are kept."""

    dir: Path
    keep: int = 20
    max_mb: float = 64.0


@dataclass(frozen=True)
class WebConfig:
    """``web:``: the read-only live map (``planner_service.web``), off when the section is absent.

    Loopback only unless ``allow_remote``: the page shows where every aircraft is, and the
    server has no authentication (it is read-only, but positions are sensitive)."""

    host: str = "127.0.0.1"
    port: int = DEFAULT_WEB_PORT  # 0: any free port (tests, the demo)
    allow_remote: bool = False

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"


@dataclass(frozen=True)
class Config:
    path: str
    identity: Identity
    links: tuple[LinkConfig, ...]
    autopilot_flavour: str
    origin: GeoOrigin
    own: tuple[OwnUavConfig, ...]
    enemies: tuple[EnemyConfig, ...]
    planner: PlannerConfig
    dt_s: float
    tracks: TrackLimits
    control_socket: Path
    log_level: str
    time_scale: float = 1.0  # vehicle seconds per wall second: 1 for aircraft, --speed for SITL
    signing: Signing | None = None  # MAVLink 2 signing on every link (key read at load time)
    records: RecordsConfig | None = None  # flight records; None: none kept
    web: WebConfig | None = None  # the live map; None: not served

    @property
    def home_at_seq0(self) -> bool:
        return self.autopilot_flavour == "ardupilot"

    @property
    def log_level_number(self) -> int:
        return int(logging.getLevelName(self.log_level))


def load_config(path: str | Path) -> Config:
    """Read and validate the service configuration; raises ConfigError."""
    f = Fields(load_yaml_mapping(path), path)
    identity = _read_identity(f.section("identity", required=False))
    links = tuple(_read_link(s) for s in f.sections("links"))
    origin = read_origin(f.section("origin"))
    planner = _read_planner(f.section("planner"), Path(path))
    # Top-level as in a scenario file; absent, the scenario's (planner.scenario), else fixed.
    params = planner.params
    assignment, gain = read_assignment(f, params.assignment, params.reassign_gain_s)
    own = tuple(_read_own(s, assignment) for s in f.sections("own"))
    enemies = tuple(_read_enemy(s) for s in f.sections("enemies"))
    planner = replace(
        planner,
        params=replace(params, assignment=assignment, reassign_gain_s=gain),
        pins=tuple((u.id, u.target) for u in own if u.target),
    )
    tracks = _read_tracks(f.section("tracks", required=False))
    config = Config(
        path=str(path),
        identity=identity,
        links=links,
        autopilot_flavour=f.string("autopilot_flavour", "px4", choices=FLAVOURS),
        origin=origin,
        own=own,
        enemies=enemies,
        planner=planner,
        dt_s=f.number("dt_s", planner.params.dt_s, lo=0.05, hi=60.0),
        tracks=tracks,
        control_socket=Path(f.string("control_socket", DEFAULT_CONTROL_SOCKET)),
        log_level=f.string("log_level", "INFO", choices=LOG_LEVELS),
        time_scale=f.number("time_scale", 1.0, lo=0.0, lo_open=True, hi=1000.0),
        signing=_read_signing(f.section("signing", required=False), Path(path)),
        records=_read_records(f.section("records", required=False), Path(path)),
        web=_read_web(f.section("web")) if f.has("web") else None,
    )
    f.reject_unknown()
    _check_identities(config, path)
    return config


def _address(
    host: str, port_text: str, lowest_port: int
) -> tuple[ipaddress.IPv4Address | ipaddress.IPv6Address, int]:
    """HOST (an IP address or localhost, IPv6 in brackets or not) and PORT parsed; ValueError
    says why. Port 0 (any free one) only with ``lowest_port`` 0."""
    host = "127.0.0.1" if host == "localhost" else host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"port {port_text!r} is not a number") from None
    if not lowest_port <= port <= 65535:
        hint = " (0: any free port)" if lowest_port == 0 else ""
        raise ValueError(f"port must be {lowest_port}..65535{hint}, got {port}")
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(f"{host!r} is not an IP address (or localhost)") from None
    return ip, port


def parse_endpoint(text: str) -> Endpoint:
    """``udpin:HOST:PORT`` or ``udpout:HOST:PORT`` with a loopback HOST; ValueError says why."""
    mode, sep, rest = text.partition(":")
    host, sep2, port_text = rest.rpartition(":")
    if mode not in LINK_MODES or not sep or not sep2 or not host:
        raise ValueError(f"expected udpin:HOST:PORT or udpout:HOST:PORT, got {text!r}")
    ip, port = _address(host, port_text, lowest_port=1)
    if not ip.is_loopback:
        # The daemon runs next to ground control; radios and routers sit behind mavlink-router.
        raise ValueError(f"{host} is not a loopback address (127.0.0.0/8, ::1)")
    return Endpoint(mode, str(ip), port)


def _read_identity(f: Fields) -> Identity:
    identity = Identity(
        sysid=f.integer("sysid", 245, lo=1, hi=255),
        compid=f.integer("compid", 190, lo=1, hi=255),
    )
    f.reject_unknown()
    return identity


def _read_link(f: Fields) -> LinkConfig:
    url = f.string("url")
    try:
        endpoint = parse_endpoint(url)
    except ValueError as exc:
        raise f.error("url", str(exc)) from None
    d = LinkConfig(endpoint)
    link = LinkConfig(
        endpoint=endpoint,
        mission_timeout_s=f.number("mission_timeout_s", d.mission_timeout_s, lo=0.05, hi=60.0),
        item_timeout_s=f.number("item_timeout_s", d.item_timeout_s, lo=0.05, hi=60.0),
        retries=f.integer("retries", d.retries, lo=0, hi=100),
    )
    f.reject_unknown()
    return link


def _read_own(f: Fields, assignment: str) -> OwnUavConfig:
    uav = OwnUavConfig(
        id=f.string("id"),
        sysid=f.integer("sysid", lo=1, hi=255),
        target=read_target(f, assignment),
        compid=f.integer("compid", 1, lo=1, hi=255),
    )
    f.reject_unknown()
    return uav


def _read_enemy(f: Fields) -> EnemyConfig:
    enemy = EnemyConfig(
        id=f.string("id"),
        sysid=f.integer("sysid", lo=1, hi=255) if f.has("sysid") else None,
        icao=f.integer("icao", lo=1, hi=0xFFFFFF) if f.has("icao") else None,
    )
    if enemy.sysid is None and enemy.icao is None:
        raise f.error(
            "id", "an enemy needs a sysid (GLOBAL_POSITION_INT) or an icao (ADSB_VEHICLE)"
        )
    f.reject_unknown()
    return enemy


def _read_planner(f: Fields, config_path: Path) -> PlannerConfig:
    """The scenario file (if named) gives the base; inline keys override it."""
    if f.has("scenario"):
        scenario_path = config_path.parent / f.string("scenario")
        s = load_scenario(scenario_path)  # its own errors name the scenario file
        base = PlannerConfig(
            s.rules, s.planner, s.speed_mps, s.area_half_width_km, s.altitude_m,
            turn_rate_dps=s.turn_rate_dps,
        )  # fmt: skip
    else:
        speed = f.number("speed_mps", lo=0.0, lo_open=True, hi=2000.0)
        base = PlannerConfig(
            Rules(),
            PlannerParams(),
            speed_mps=speed,
            area_half_width_km=f.number("area_half_width_km", lo=0.0, lo_open=True, hi=1000.0),
            altitude_m=f.number("altitude_m", lo=0.0, hi=20000.0),
            turn_rate_dps=default_turn_rate_dps(Rules(), speed),
        )
    rules = read_rules(f.section("rules")) if f.has("rules") else base.rules
    params = read_planner_params(f.section("params")) if f.has("params") else base.params
    if f.has("algorithm"):
        params = replace(params, algorithm=f.string("algorithm", choices=("ifa", "fa")))
    planner = PlannerConfig(
        rules=rules,
        params=params,
        speed_mps=f.number("speed_mps", base.speed_mps, lo=0.0, lo_open=True, hi=2000.0),
        area_half_width_km=f.number(
            "area_half_width_km", base.area_half_width_km, lo=0.0, lo_open=True, hi=1000.0
        ),
        altitude_m=f.number("altitude_m", base.altitude_m, lo=0.0, hi=20000.0),
        seed=f.integer("seed", 1, lo=0),
        upload_tolerance_m=f.number("upload_tolerance_m", 25.0, lo=0.0, hi=10000.0),
        cycle_timeout_s=f.number("cycle_timeout_s", lo=0.0, lo_open=True, hi=600.0)
        if f.has("cycle_timeout_s")
        else None,
        turn_rate_dps=f.number("turn_rate_dps", base.turn_rate_dps, lo=0.0, lo_open=True, hi=360.0),
    )
    f.reject_unknown()
    return planner


def _read_signing(f: Fields, config_path: Path) -> Signing | None:
    """``signing: {key_file, require}``; no section (or no key_file) means no signing."""
    if not f.has("key_file"):
        if f.has("require"):
            raise f.error("require", "needs signing.key_file (the shared 32-byte key)")
        f.reject_unknown()
        return None
    key_file = config_path.parent / f.string("key_file")
    require = f.boolean("require", True)
    f.reject_unknown()
    try:
        key = load_key(key_file)
    except KeyFileError as exc:
        raise f.error("key_file", str(exc)) from None
    return Signing(key, require=require)


def _read_records(f: Fields, config_path: Path) -> RecordsConfig | None:
    """``records: {dir, keep, max_mb}``; no section (or no dir) means no records. A relative
    dir is relative to the configuration file."""
    if not f.has("dir"):
        for key in ("keep", "max_mb"):
            if f.has(key):
                raise f.error(key, "needs records.dir (where the flight records go)")
        f.reject_unknown()
        return None
    d = RecordsConfig(Path())
    records = RecordsConfig(
        dir=config_path.parent / f.string("dir"),
        keep=f.integer("keep", d.keep, lo=1, hi=100000),
        max_mb=f.number("max_mb", d.max_mb, lo=0.01, hi=1e6),
    )
    f.reject_unknown()
    return records


def parse_listen(text: str, *, allow_remote: bool = False) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6) -> (host, port); ValueError says why. A host that
    is not loopback is refused unless ``allow_remote``."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"expected HOST:PORT, e.g. 127.0.0.1:{DEFAULT_WEB_PORT}, got {text!r}")
    ip, port = _address(host, port_text, lowest_port=0)
    if not ip.is_loopback and not allow_remote:
        raise ValueError(
            f"{host} is not a loopback address: the live map has no authentication; set "
            "web.allow_remote: true to serve it there anyway"
        )
    return str(ip), port


def _read_web(f: Fields) -> WebConfig:
    allow_remote = f.boolean("allow_remote", False)
    listen = f.string("listen", f"127.0.0.1:{DEFAULT_WEB_PORT}")
    try:
        host, port = parse_listen(listen, allow_remote=allow_remote)
    except ValueError as exc:
        raise f.error("listen", str(exc)) from None
    f.reject_unknown()
    return WebConfig(host, port, allow_remote)


def _read_tracks(f: Fields) -> TrackLimits:
    if f.has("enemy_extrapolate_s"):
        raise f.error(
            "enemy_extrapolate_s",
            "replaced by enemy_fresh_s and enemy_coast_s: a silent enemy is no longer dropped "
            "(it coasts, then is held as a lost track)",
        )
    d = TrackLimits()
    fresh = f.number("enemy_fresh_s", d.enemy_fresh_s, lo=0.0, lo_open=True, hi=60.0)
    limits = TrackLimits(
        own_silent_s=f.number("own_silent_s", d.own_silent_s, lo=0.1, hi=600.0),
        enemy_fresh_s=fresh,
        enemy_coast_s=f.number("enemy_coast_s", d.enemy_coast_s, lo=fresh, hi=600.0),
        first_reports_wait_s=f.number(
            "first_reports_wait_s", d.first_reports_wait_s, lo=0.0, hi=3600.0
        ),
        max_speed_mps=f.number("max_speed_mps", d.max_speed_mps, lo=1.0, hi=10000.0),
    )
    f.reject_unknown()
    return limits


def _check_identities(c: Config, path: str | Path) -> None:
    ids: set[str] = set()
    sysids: dict[int, str] = {c.identity.sysid: "identity.sysid"}
    icaos: set[int] = set()
    entries: list[tuple[str, str, int | None]] = [
        *((f"own[{i}]", u.id, u.sysid) for i, u in enumerate(c.own)),
        *((f"enemies[{i}]", e.id, e.sysid) for i, e in enumerate(c.enemies)),
    ]
    for key, ident, sysid in entries:
        if ident in ids:
            raise ConfigError(path, f"{key}.id", f"duplicate id {ident!r}")
        ids.add(ident)
        if sysid is not None:
            if sysid in sysids:
                raise ConfigError(
                    path, f"{key}.sysid", f"sysid {sysid} already used by {sysids[sysid]}"
                )
            sysids[sysid] = key
    for i, e in enumerate(c.enemies):
        if e.icao is not None:
            if e.icao in icaos:
                raise ConfigError(path, f"enemies[{i}].icao", f"duplicate ICAO address {e.icao:#x}")
            icaos.add(e.icao)
    check_assignment(
        path, [u.target for u in c.own], {e.id for e in c.enemies}, c.planner.params.assignment
    )
    seen: set[Endpoint] = set()
    for i, link in enumerate(c.links):
        if link.endpoint in seen:
            raise ConfigError(path, f"links[{i}].url", f"{link.endpoint} is listed twice")
        seen.add(link.endpoint)
