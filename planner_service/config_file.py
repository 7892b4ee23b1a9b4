"""planner.yaml: its pydantic models (shape, ranges, rules between keys), JSON Schema and reading
into ``planner_service.config``'s dataclasses, with the files it names (``planner.scenario``,
``signing.key_file``).

Imported only where the file is read (``load_config``): the planning child processes import
the dataclasses and need neither pydantic nor the models. The models' docstrings are the JSON
Schema's descriptions.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, ConfigDict, Field, model_validator

from planner_service.config import (
    DEFAULT_CONTROL_SOCKET,
    DEFAULT_WEB_PORT,
    Config,
    Endpoint,
    EnemyConfig,
    FenceConfig,
    Identity,
    LinkConfig,
    OwnUavConfig,
    PlannerConfig,
    RecordsConfig,
    TrackLimits,
    WebConfig,
    parse_endpoint,
    parse_listen,
)
from swarm_common.scenario import (
    Algorithm,
    Assignment,
    PlannerParams,
    Rules,
    default_turn_rate_dps,
    load_scenario,
)
from swarm_common.scenario_file import (
    Altitude,
    HalfWidth,
    Icao,
    OriginSection,
    PlannerSection,
    RulesSection,
    Speed,
    Sysid,
    TurnRate,
    assignment_problem,
    identity_problem,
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


def read_config(path: str | Path) -> Config:
    """``planner_service.config.load_config``: the file read, validated and converted."""
    return validate(ConfigFile, load_yaml_mapping(path), path).config(Path(path))


def config_schema() -> dict[str, Any]:
    """The JSON Schema of planner.yaml (``planner-service schema config``)."""
    return json_schema(
        ConfigFile,
        "planner-service configuration",
        "The daemon's links, identity, vehicles, planner and limits (config/planner.yaml).",
    )


def _endpoint_text(text: str) -> str:
    parse_endpoint(text)  # its ValueError says why
    return text


_LINK = LinkConfig(Endpoint("udpin", "127.0.0.1", 14550))
_TRACKS = TrackLimits()
_FENCE = FenceConfig()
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

    model_config = ConfigDict(json_schema_extra={"anyOf": [{"required": ["sysid"]},
                                                           {"required": ["icao"]}]})  # fmt: skip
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

    model_config = ConfigDict(json_schema_extra={"anyOf": [
        {"required": ["scenario"]}, {"required": ["speed_mps", "area_half_width_km", "altitude_m"]}
    ]})  # fmt: skip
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
                turn_rate_dps=s.turn_rate_dps, no_fly=s.no_fly,
            )  # fmt: skip
        else:
            # _base made sure of them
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
            no_fly=base.no_fly,
        )


def _given(value: float | None, default: float) -> float:
    return default if value is None else value


class TracksSection(Section):
    """When a track is silent, fresh, coasting or lost."""

    own_silent_s: Number = Field(_TRACKS.own_silent_s, ge=0.1, le=600)
    """A UAV not heard for this long leaves the plan (QGC's link-loss time)."""
    enemy_fresh_s: Number = Field(_TRACKS.enemy_fresh_s, gt=0, le=60)
    """Vehicle s: a report this old, ours or an enemy's, is fresh (only then is a strike seen)."""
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


class FenceSection(Section):
    """Reading each vehicle's geofence (MAV_MISSION_TYPE_FENCE), wall-clock seconds."""

    refresh_s: Number = Field(_FENCE.refresh_s, ge=1, le=3600)
    """Re-read each vehicle's fence this often (no change signal we can decode exists)."""
    retry_min_s: Number = Field(_FENCE.retry_min_s, gt=0, le=600)
    """A failed read is retried after this, doubling up to retry_max_s."""
    retry_max_s: Number = Field(_FENCE.retry_max_s, gt=0, le=3600)
    """The longest wait between retries of a failed read."""
    max_distance_km: Number = Field(_FENCE.max_distance_km, gt=0, le=20000)
    """A fence with a point further than this from the origin is refused (the last is kept)."""

    @model_validator(mode="after")
    def _retry_order(self) -> FenceSection:
        if self.retry_max_s < self.retry_min_s:
            raise invalid("retry_max_s", f"must be >= {self.retry_min_s:g} (retry_min_s)")
        return self

    def fence(self) -> FenceConfig:
        return FenceConfig(**dict(self))


class SigningSection(Section):
    """MAVLink 2 signing on every link; no key_file, no signing."""

    model_config = ConfigDict(json_schema_extra={"dependentRequired": {"require": ["key_file"]}})

    key_file: Text | None = None
    """The shared 32-byte key (mode 0600); relative to this file."""
    require: Flag = True
    """True: unsigned packets are dropped; false: accepted (badly signed ones never are)."""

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

    model_config = ConfigDict(
        json_schema_extra={"dependentRequired": {"keep": ["dir"], "max_mb": ["dir"]}}
    )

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
    fence: FenceSection = Field(default_factory=FenceSection)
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
            fence=self.fence.fence(),
        )
