"""The service's configuration: ``config/planner.yaml`` -> typed, validated dataclasses.

The file's shape and rules are pydantic models (``ConfigFile`` and its sections, at the end),
which also give its JSON Schema (``planner-service schema config``).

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
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, model_validator

from swarm_common.scenario import (
    Algorithm,
    Altitude,
    Assignment,
    GeoOrigin,
    HalfWidth,
    Icao,
    OriginSection,
    PlannerParams,
    PlannerSection,
    Rules,
    RulesSection,
    Speed,
    Sysid,
    TurnRate,
    assignment_problem,
    default_turn_rate_dps,
    identity_problem,
    load_scenario,
)
from swarm_common.signing import KeyFileError, Signing, load_key
from swarm_common.yamlfields import (
    ConfigError,
    Flag,
    Number,
    Section,
    Text,
    Whole,
    invalid,
    json_schema,
    load_yaml_mapping,
    validate,
)

LINK_MODES = ("udpin", "udpout")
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
    return validate(ConfigFile, load_yaml_mapping(path), path).config(Path(path))


def config_schema() -> dict[str, Any]:
    """The JSON Schema of planner.yaml (``planner-service schema config``)."""
    return json_schema(
        ConfigFile,
        "planner-service configuration",
        "The daemon's links, identity, vehicles, planner and limits (config/planner.yaml).",
    )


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


# --- the file ----------------------------------------------------------------------------------
# The models below are planner.yaml's shape and rules; ConfigFile.config turns one into the
# dataclasses above, reading the files it names (planner.scenario, signing.key_file). Their
# docstrings are the JSON Schema's descriptions.


def _endpoint_text(text: str) -> str:
    parse_endpoint(text)  # its ValueError says why
    return text


_LINK = LinkConfig(Endpoint("udpin", "127.0.0.1", 14550))
_TRACKS = TrackLimits()
_RECORDS = RecordsConfig(Path())
Compid = Annotated[Whole, Field(ge=1, le=255)]


class IdentitySection(Section):
    """Who the service is on the MAVLink network (a GCS-side component)."""

    sysid: Sysid = 245
    compid: Compid = 190
    """MAV_COMP_ID_MISSIONPLANNER by default; never 0."""


class LinkSection(Section):
    """One MAVLink 2 endpoint and its radio's mission-protocol timing."""

    url: Annotated[Text, AfterValidator(_endpoint_text)] = Field(
        json_schema_extra={"pattern": "^udp(in|out):.+:[0-9]+$"}
    )
    """udpin:HOST:PORT binds and answers whoever sends; udpout:HOST:PORT sends there. Loopback
    only (put mavlink-router in front of radios)."""
    mission_timeout_s: Number = Field(_LINK.mission_timeout_s, ge=0.05, le=60)
    """Wait for MISSION_REQUEST / MISSION_ACK / COMMAND_ACK (spec: 1.5)."""
    item_timeout_s: Number = Field(_LINK.item_timeout_s, ge=0.05, le=60)
    """Wait for each item on download (spec: 0.25)."""
    retries: Whole = Field(_LINK.retries, ge=0, le=100)
    """Then the transfer fails with a timeout (spec: 5)."""

    def link(self) -> LinkConfig:
        return LinkConfig(
            parse_endpoint(self.url), self.mission_timeout_s, self.item_timeout_s, self.retries
        )


class OwnUavSection(Section):
    """One of our UAVs (autopilot at sysid/compid)."""

    null_is_error = frozenset({"target"})

    id: Text
    sysid: Sysid
    target: Text | None = None
    """The enemy it hunts; required under assignment: fixed, a pin under auto."""
    compid: Compid = 1


class EnemySection(Section):
    """An enemy, tracked by GLOBAL_POSITION_INT from a sysid and/or ADSB_VEHICLE by ICAO."""

    null_is_error = frozenset({"sysid", "icao"})

    id: Text
    sysid: Sysid | None = None
    icao: Icao | None = None
    """ICAO address, e.g. 0xE0A001."""

    @model_validator(mode="after")
    def _tracked(self) -> EnemySection:
        if self.sysid is None and self.icao is None:
            raise invalid(
                "id", "an enemy needs a sysid (GLOBAL_POSITION_INT) or an icao (ADSB_VEHICLE)"
            )
        return self


class ServicePlannerSection(Section):
    """A scenario file for rules and parameters, with inline overrides."""

    null_is_error = frozenset({"scenario", "rules", "params", "algorithm", "cycle_timeout_s"})

    scenario: Text | None = None
    """Its rules, speed, area, altitude, turn rate and planner: section; relative to this file."""
    speed_mps: Speed | None = None
    area_half_width_km: HalfWidth | None = None
    altitude_m: Altitude | None = None
    """Mission item z, metres above home."""
    rules: RulesSection | None = None
    """Replaces the scenario's rules: section."""
    params: PlannerSection | None = None
    """Replaces the scenario's planner: section."""
    algorithm: Algorithm | None = None
    seed: Whole = Field(1, ge=0)
    """The optimiser's random stream."""
    upload_tolerance_m: Number = Field(25.0, ge=0, le=10000)
    """A plan whose waypoints all moved less than this is not re-uploaded."""
    cycle_timeout_s: Number | None = Field(None, gt=0, le=600)
    """Vehicle seconds a cycle's plan may take before the planning process is replaced;
    default 3 x dt_s, never under 3 s of wall clock."""
    turn_rate_dps: TurnRate | None = None

    @model_validator(mode="after")
    def _base(self) -> ServicePlannerSection:
        if self.scenario is None:
            for key in ("speed_mps", "area_half_width_km", "altitude_m"):
                if getattr(self, key) is None:
                    raise invalid(key, "is required when no scenario file is named (scenario:)")
        return self

    def planner(self, config_path: Path) -> PlannerConfig:
        """The scenario file (if named) gives the base; inline keys override it."""
        if self.scenario is not None:
            s = load_scenario(config_path.parent / self.scenario)  # its errors name its file
            base = PlannerConfig(
                s.rules, s.planner, s.speed_mps, s.area_half_width_km, s.altitude_m,
                turn_rate_dps=s.turn_rate_dps,
            )  # fmt: skip
        else:
            assert self.speed_mps and self.area_half_width_km and self.altitude_m is not None
            base = PlannerConfig(
                Rules(),
                PlannerParams(),
                self.speed_mps,
                self.area_half_width_km,
                self.altitude_m,
                turn_rate_dps=default_turn_rate_dps(Rules(), self.speed_mps),
            )
        params = base.params
        if self.params is not None:  # as today: a params: section starts from the defaults
            params = self.params.params(PlannerParams.assignment, PlannerParams.reassign_gain_s)
        if self.algorithm is not None:
            params = replace(params, algorithm=self.algorithm)
        return PlannerConfig(
            rules=base.rules if self.rules is None else self.rules.rules(),
            params=params,
            speed_mps=_given(self.speed_mps, base.speed_mps),
            area_half_width_km=_given(self.area_half_width_km, base.area_half_width_km),
            altitude_m=_given(self.altitude_m, base.altitude_m),
            seed=self.seed,
            upload_tolerance_m=self.upload_tolerance_m,
            cycle_timeout_s=self.cycle_timeout_s,
            turn_rate_dps=_given(self.turn_rate_dps, base.turn_rate_dps),
        )


def _given(value: float | None, default: float) -> float:
    return default if value is None else value


class TracksSection(Section):
    """When a track is silent, fresh, coasting or lost."""

    own_silent_s: Number = Field(_TRACKS.own_silent_s, ge=0.1, le=600)
    """A UAV not heard for this long leaves the plan (QGC's link-loss time)."""
    enemy_fresh_s: Number = Field(_TRACKS.enemy_fresh_s, gt=0, le=60)
    """Vehicle s: an enemy report this old is fresh (only then is a strike seen)."""
    enemy_coast_s: Number = Field(_TRACKS.enemy_coast_s, le=600)
    """Vehicle s (>= enemy_fresh_s): a silent enemy is flown on, then held as lost."""
    first_reports_wait_s: Number = Field(_TRACKS.first_reports_wait_s, ge=0, le=3600)
    """Vehicle s the first plan waits, from the first own UAV heard, for every vehicle."""
    max_speed_mps: Number = Field(_TRACKS.max_speed_mps, ge=1, le=10000)
    """Position reports faster than this are wild values and are rejected."""

    @model_validator(mode="before")
    @classmethod
    def _renamed(cls, data: Any) -> Any:
        if isinstance(data, dict) and "enemy_extrapolate_s" in data:
            raise invalid(
                "enemy_extrapolate_s",
                "replaced by enemy_fresh_s and enemy_coast_s: a silent enemy is no longer dropped "
                "(it coasts, then is held as a lost track)",
            )
        return data

    @model_validator(mode="after")
    def _coast_after_fresh(self) -> TracksSection:
        if self.enemy_coast_s < self.enemy_fresh_s:
            raise invalid(
                "enemy_coast_s",
                f"must be >= {self.enemy_fresh_s:g} (enemy_fresh_s), got {self.enemy_coast_s:g}",
            )
        return self

    def limits(self) -> TrackLimits:
        return TrackLimits(**dict(self))


class SigningSection(Section):
    """MAVLink 2 signing on every link; no key_file, no signing."""

    key_file: Text | None = None
    """The shared 32-byte key (mode 0600); relative to this file."""
    require: Flag = True
    """Drop unsigned packets (true) or only sign ours (false)."""

    @model_validator(mode="after")
    def _key(self) -> SigningSection:
        if self.key_file is None and "require" in self.model_fields_set:
            raise invalid("require", "needs signing.key_file (the shared 32-byte key)")
        return self

    def signing(self, config_path: Path) -> Signing | None:
        if self.key_file is None:
            return None
        try:
            key = load_key(config_path.parent / self.key_file)
        except KeyFileError as exc:
            raise ConfigError(config_path, "signing.key_file", str(exc)) from None
        return Signing(key, require=self.require)


class RecordsSection(Section):
    """Flight records (a .tlog and a planner log per run); no dir, none kept."""

    dir: Text | None = None
    """Where they go; relative to this file."""
    keep: Whole = Field(_RECORDS.keep, ge=1, le=100000)
    """Tlog files kept (the oldest deleted as a new one starts)."""
    max_mb: Number = Field(_RECORDS.max_mb, ge=0.01, le=1e6)
    """A tlog this big goes on in <run>.part2.tlog, ..."""

    @model_validator(mode="after")
    def _dir(self) -> RecordsSection:
        if self.dir is None:
            for key in ("keep", "max_mb"):
                if key in self.model_fields_set:
                    raise invalid(key, "needs records.dir (where the flight records go)")
        return self

    def records(self, config_path: Path) -> RecordsConfig | None:
        if self.dir is None:
            return None
        return RecordsConfig(config_path.parent / self.dir, self.keep, self.max_mb)


class WebSection(Section):
    """The read-only live map; off when the section is absent."""

    listen: Text = f"127.0.0.1:{DEFAULT_WEB_PORT}"
    """HOST:PORT (port 0: any free one); loopback only unless allow_remote (no authentication)."""
    allow_remote: Flag = False
    """Serve a non-loopback address too (the page shows where every aircraft is)."""

    @model_validator(mode="after")
    def _listen(self) -> WebSection:
        try:
            parse_listen(self.listen, allow_remote=self.allow_remote)
        except ValueError as exc:
            raise invalid("listen", str(exc)) from None
        return self

    def web(self) -> WebConfig:
        host, port = parse_listen(self.listen, allow_remote=self.allow_remote)
        return WebConfig(host, port, self.allow_remote)


class ConfigFile(Section):
    """planner.yaml. Units are in the key names; times are wall-clock seconds unless said."""

    null_is_error = frozenset({"web"})

    identity: IdentitySection = Field(default_factory=IdentitySection)
    links: tuple[LinkSection, ...] = Field(min_length=1)
    autopilot_flavour: Literal["px4", "generic", "ardupilot"] = "px4"
    """px4, generic: the first waypoint is seq 0; ardupilot: seq 0 is home."""
    origin: OriginSection
    own: tuple[OwnUavSection, ...] = Field(min_length=1)
    enemies: tuple[EnemySection, ...] = Field(min_length=1)
    planner: ServicePlannerSection
    assignment: Assignment | None = None
    """As in a scenario file; default: the named scenario's, else fixed."""
    reassign_gain_s: Number | None = Field(None, ge=0, le=600)
    """As in a scenario file (auto only); default: the named scenario's."""
    dt_s: Number | None = Field(None, ge=0.05, le=60)
    """The RHC control horizon Δt; default: the planner parameters' dt_s."""
    tracks: TracksSection = Field(default_factory=TracksSection)
    control_socket: Text = DEFAULT_CONTROL_SOCKET
    """AF_UNIX, mode 0600, for planner-service status and missions."""
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = "INFO"
    time_scale: Number = Field(1.0, gt=0, le=1000)
    """Vehicle seconds per wall second: 1 for aircraft; uav-sim's --speed for a SITL."""
    signing: SigningSection = Field(default_factory=SigningSection)
    records: RecordsSection = Field(default_factory=RecordsSection)
    web: WebSection | None = None

    @model_validator(mode="after")
    def _identities(self) -> ConfigFile:
        problem = identity_problem(
            (("own", self.own), ("enemies", self.enemies)),
            taken={self.identity.sysid: "identity.sysid"},
        )
        if problem:
            raise invalid(*problem)
        seen: set[Endpoint] = set()
        for i, link in enumerate(self.links):
            endpoint = parse_endpoint(link.url)
            if endpoint in seen:
                raise invalid(f"links[{i}].url", f"{endpoint} is listed twice")
            seen.add(endpoint)
        return self

    def config(self, path: Path) -> Config:
        planner = self.planner.planner(path)
        params = planner.params
        # Top-level as in a scenario file; absent, the scenario's (planner.scenario), else fixed.
        assignment = self.assignment or params.assignment
        problem = assignment_problem(
            assignment,
            self.reassign_gain_s is not None,
            [u.target for u in self.own],
            {e.id for e in self.enemies},
        )
        if problem:
            raise ConfigError(path, *problem)
        gain = _given(self.reassign_gain_s, params.reassign_gain_s)
        own = tuple(OwnUavConfig(u.id, u.sysid, u.target or "", u.compid) for u in self.own)
        planner = replace(
            planner,
            params=replace(params, assignment=assignment, reassign_gain_s=gain),
            pins=tuple((u.id, u.target) for u in own if u.target),
        )
        return Config(
            path=str(path),
            identity=Identity(self.identity.sysid, self.identity.compid),
            links=tuple(link.link() for link in self.links),
            autopilot_flavour=self.autopilot_flavour,
            origin=self.origin.origin(),
            own=own,
            enemies=tuple(EnemyConfig(e.id, e.sysid, e.icao) for e in self.enemies),
            planner=planner,
            dt_s=_given(self.dt_s, params.dt_s),
            tracks=self.tracks.limits(),
            control_socket=Path(self.control_socket),
            log_level=self.log_level,
            time_scale=self.time_scale,
            signing=self.signing.signing(path),
            records=self.records.records(path),
            web=None if self.web is None else self.web.web(),
        )
