"""Scenario: the engagement of the paper's Table 1 and its constants, as typed data.

Shared by the planner, the offline runner and the SITL; it holds no behaviour beyond validation.
Frame: local ENU in km with the origin at the centre of the mission area (x east, y north).
Headings are the paper's: degrees counter-clockwise from +x.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

from pydantic import Field, StringConstraints, model_validator

from swarm_common.yamlfields import (
    Flag,
    Number,
    Section,
    Text,
    Whole,
    invalid,
    json_schema,
    load_yaml_mapping,
    reason_for_any_error,
    validate,
)

Algorithm = Literal["ifa", "fa"]
Assignment = Literal["fixed", "auto"]
ALGORITHMS: tuple[str, ...] = get_args(Algorithm)
DEFAULT_REASSIGN_GAIN_S = 5.0
"""Seconds of the engagement's bound a new assignment must gain to replace the one flown
(planning/assignment.py): about the time a 60 deg turn takes at 12 deg/s, so a swap is not
bought with less than the turn it costs, and well above the cycle-to-cycle noise of intercept
times flown on a real track (a fraction of a second at Δt = 1 s)."""


@dataclass(frozen=True)
class GeoOrigin:
    """WGS84 point that the local frame's (0, 0) sits on."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class OwnSpec:
    id: str
    sysid: int
    x_km: float
    y_km: float
    heading_deg: float
    target: str  # "" when none is given: assigned by the planner (``assignment: auto``)


@dataclass(frozen=True)
class EnemySpec:
    id: str
    sysid: int
    icao: int
    callsign: str
    x_km: float
    y_km: float
    heading_deg: float


@dataclass(frozen=True)
class Rules:
    """Constraint limits (eq. 1-6) and the referee's radii (DESIGN.md decisions 1-2)."""

    max_yaw_deg: float = 30.0
    min_segment_km: float = 0.5
    threat_radius_km: float = 3.0
    enemy_missile_range_km: float = 2.0
    strike_range_km: float = 3.0
    min_separation_km: float = 1.0


@dataclass(frozen=True)
class PlannerParams:
    """Table 2 plus the decisions DESIGN.md leaves to us; units are in the names."""

    algorithm: str = "ifa"
    waypoints: int = 4  # m
    dt_s: float = 1.0  # the RHC control horizon Δt
    population: int = 100  # n
    iterations: int = 100  # t_max
    gamma: float = 1.0  # on distances normalised to [0, 2], see firefly.py
    beta0: float = 1.0
    alpha: float = 0.05  # random step (eq. 15) as a fraction of the offset bound
    alpha_damping: float = 0.97  # alpha_k = alpha * damping**k
    subgroup_fraction: float = 0.2  # C
    d_near: float = 10.0  # per mille of offset_bound_km, RMS over waypoints (firefly.py)
    offset_bound_km: float = 10.0  # |y'_k| <= bound
    weights: tuple[float, float, float, float] = (0.2, 0.2, 0.3, 0.3)
    separation: str = "time_sync"
    lookahead_s: float = 30.0  # separation is judged this far ahead
    threat_lookahead_s: float = 30.0  # threats that cannot reach a UAV within it are left out
    threat_model: str = "constant_velocity"
    target_model: str = "intercept"  # "current" = the paper's T(t_k)
    max_lead_s: float = 120.0
    aim_margin_km: float = 1.0  # an intercept point is kept this far inside the area
    # Planned clearance beyond the threat and missile radii and beyond d_min, for what the
    # flown-path model leaves out (docs/performance.md "Tracking error").
    threat_margin_km: float = 0.1
    separation_margin_km: float = 0.1
    # For this many seconds of each plan the UAV must stay beyond an enemy's missile range of
    # wherever that enemy could be if it turned toward it now (planning/terms.escape_term).
    # None: the time the vehicle takes to turn half a circle (15 s at 12 deg/s), after which it
    # flies away from the enemy and one no faster than itself closes no more.
    escape_s: float | None = None
    hold_when_done: bool = True  # a UAV whose strike is done is planned to a holding point
    holding_radius_km: float = 5.0
    holding_margin_km: float = 2.0  # holding points are kept this far inside the area
    warm_start: bool = True
    # Independent subproblems (UAVs that cannot meet within the look-ahead) are searched apart,
    # each with a budget scaled to its dimension (planning/decompose.py), in cycles that plan at
    # least decompose_min_uavs UAVs; below it, and with false, one joint search at Table 2's
    # budget, as in the paper. Joint below 17: on the 20-scenario corpus (2-7 UAVs) the split
    # flew one pair to 0.86 km where the joint search kept 1.10 km (docs/reliability.md).
    decompose: bool = True
    decompose_min_uavs: int = 17
    # The daemon's cycle is anytime: its searches stop by this fraction of Δt (wall clock) and
    # the best plans found by then are taken (``cut short`` in the log and in status). Offline
    # runs (simulate, replay, benchmarks) plan to the full budget, reproducibly.
    deadline_fraction: float = 0.5
    # Threads the cost's kernel runs on: 2 evaluates the two halves of each population at once
    # (planning/cost.py CostModel.rows), the same results on two cores.
    threads: int = 2
    precision: str = "float32"  # of the cost's hot path; float64 for reference runs
    # Who hunts whom (planning/assignment.py): "fixed", each UAV its named target for good (the
    # paper), or "auto", assigned from the snapshot to minimise the latest intercept, then their
    # sum; a UAV with a named target keeps it. Read from the file's top level, not planner:.
    assignment: str = "fixed"
    reassign_gain_s: float = DEFAULT_REASSIGN_GAIN_S  # auto: hysteresis of a reassignment


@dataclass(frozen=True)
class Scenario:
    name: str
    area_half_width_km: float
    speed_mps: float
    enemy_speed_mps: float
    course_change_s: float
    altitude_m: float
    max_time_s: float
    turn_rate_dps: float
    origin: GeoOrigin
    rules: Rules
    own: tuple[OwnSpec, ...]
    enemies: tuple[EnemySpec, ...]
    planner: PlannerParams = field(default_factory=PlannerParams)
    source: str = ""

    @property
    def assignment(self) -> str:
        return self.planner.assignment

    def enemy_index(self, enemy_id: str) -> int:
        for i, e in enumerate(self.enemies):
            if e.id == enemy_id:
                return i
        raise KeyError(enemy_id)

    @property
    def target_indices(self) -> tuple[int, ...]:
        """Under auto, -1 for a UAV without a named target."""
        return tuple(self.enemy_index(o.target) if o.target else -1 for o in self.own)


def default_turn_rate_dps(rules: Rules, speed_mps: float) -> float:
    """Turn rate at which a turn of Δφ_max takes exactly one minimum segment S_min.

    30 deg per 500 m at 200 m/s gives 30 / (500 / 200) = 12 deg/s, so a vehicle flying it can
    never exceed eq. 1 over any S_min of flown track.
    """
    return rules.max_yaw_deg * speed_mps / (rules.min_segment_km * 1000.0)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML; errors name the file, the key and the reason."""
    return validate(ScenarioFile, load_yaml_mapping(path), path).scenario(path)


def scenario_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file (``planner-service schema scenario``)."""
    return json_schema(
        ScenarioFile,
        "swarm-planner scenario",
        "An engagement: area, aircraft, rules and planner parameters (config/scenario-*.yaml).",
    )


def assignment_problem(
    assignment: str, gain_given: bool, targets: Sequence[str | None], enemy_ids: Collection[str]
) -> tuple[str, str] | None:
    """(key, reason) of the first fault of who hunts whom, in a scenario or planner.yaml.

    ``reassign_gain_s`` only under auto. Under fixed every UAV names a target (``own[i].target``)
    and no enemy has two hunters (the paper pairs them); under auto a UAV without a target (None)
    is assigned by the planner, and two UAVs may be pinned to one enemy. A named target is a
    known enemy."""
    if gain_given and assignment != "auto":
        return "reassign_gain_s", "applies only under assignment: auto"
    assigned: set[str] = set()
    for i, target in enumerate(targets):
        key = f"own[{i}].target"
        if target is None:
            if assignment == "fixed":
                return key, "is required under assignment: fixed (or set assignment: auto)"
            continue
        if target not in enemy_ids:
            return key, f"no enemy has id {target!r}"
        if target in assigned and assignment == "fixed":
            return key, f"{target!r} is assigned twice (allowed only under assignment: auto)"
        assigned.add(target)
    return None


def identity_problem(
    groups: Sequence[tuple[str, Sequence[Any]]], taken: Mapping[int, str] | None = None
) -> tuple[str, str] | None:
    """(key, reason) of the first id, sysid or ICAO address used twice across ``(group, items)``
    (items with ``id``, ``sysid`` and maybe ``icao``; None for none); ``taken``: sysids already
    used, by whom. The first use is named."""
    ids: set[str] = set()
    sysids: dict[int, str] = dict(taken or {})
    icaos: set[int] = set()
    for group, items in groups:
        for i, item in enumerate(items):
            key = f"{group}[{i}]"
            if item.id in ids:
                return f"{key}.id", f"duplicate id {item.id!r}"
            ids.add(item.id)
            if item.sysid is not None:
                if item.sysid in sysids:
                    used = f"sysid {item.sysid} already used by {sysids[item.sysid]}"
                    return f"{key}.sysid", used
                sysids[item.sysid] = f"{key} ({item.id})"
            icao = getattr(item, "icao", None)
            if icao is not None:
                if icao in icaos:
                    return f"{key}.icao", f"duplicate ICAO address {icao:#x}"
                icaos.add(icao)
    return None


# --- the file ----------------------------------------------------------------------------------
# The models below are the scenario file's shape and rules; load_scenario turns one into the
# dataclasses above. Their docstrings are the JSON Schema's descriptions (an editor's hover text).

Sysid = Annotated[Whole, Field(ge=1, le=255)]
Icao = Annotated[Whole, Field(ge=1, le=0xFFFFFF)]
Heading = Annotated[Number, Field(ge=-360, le=360)]
Speed = Annotated[Number, Field(gt=0, le=2000)]
HalfWidth = Annotated[Number, Field(gt=0, le=1000)]
Altitude = Annotated[Number, Field(ge=0, le=20000)]
TurnRate = Annotated[Number, Field(gt=0, le=360)]
Callsign = Annotated[str, StringConstraints(strict=True, min_length=1, max_length=8)]
Weights = Annotated[
    tuple[
        Annotated[Number, Field(ge=0)],
        Annotated[Number, Field(ge=0)],
        Annotated[Number, Field(ge=0)],
        Annotated[Number, Field(ge=0)],
    ],
    reason_for_any_error("must be a list of four non-negative numbers (eq. 9)"),
]

_R = Rules()
_P = PlannerParams()


class RulesSection(Section):
    """The constraint limits (eq. 1-6) and the referee's radii."""

    max_yaw_deg: Number = Field(_R.max_yaw_deg, gt=0, le=180)
    """Eq. 1: the largest heading change between two segments (deg)."""
    min_segment_km: Number = Field(_R.min_segment_km, ge=0)
    """Eq. 2: S_min, the shortest segment."""
    threat_radius_km: Number = Field(_R.threat_radius_km, ge=0)
    """Eq. 5: r_j, the planning margin around enemies that are not the UAV's target."""
    enemy_missile_range_km: Number = Field(_R.enemy_missile_range_km, ge=0)
    """Assumption 4: an own UAV inside it is lost."""
    strike_range_km: Number = Field(_R.strike_range_km, gt=0)
    """Assumption 4: a target within it is struck."""
    min_separation_km: Number = Field(_R.min_separation_km, ge=0)
    """Eq. 6: d_min between own UAVs."""

    def rules(self) -> Rules:
        return Rules(**dict(self))


class OriginSection(Section):
    """The WGS84 point under the local frame's (0, 0)."""

    lat_deg: Number = Field(ge=-89, le=89)
    lon_deg: Number = Field(ge=-180, le=180)
    alt_m: Number = Field(0.0, ge=-500, le=10000)
    """Metres, the height of (0, 0) and of the missions' home."""

    def origin(self) -> GeoOrigin:
        return GeoOrigin(**dict(self))


class PlannerSection(Section):
    """Table 2 and the decisions DESIGN.md leaves open; units are in the names."""

    null_is_error = frozenset({"escape_s"})

    algorithm: Algorithm = "ifa"
    """ifa: the improved firefly algorithm; fa: the plain one."""
    waypoints: Whole = Field(_P.waypoints, ge=1, le=32)
    """m, waypoints per UAV and plan (Table 2's D)."""
    dt_s: Number = Field(_P.dt_s, gt=0, le=60)
    """The RHC control horizon Δt: one snapshot, plan and upload per Δt."""
    population: Whole = Field(_P.population, ge=2, le=10000)
    """n, fireflies."""
    iterations: Whole = Field(_P.iterations, ge=1, le=100000)
    """t_max."""
    gamma: Number = Field(_P.gamma, ge=0)
    """Light absorption, on distances normalised to [0, 2]."""
    beta0: Number = Field(_P.beta0, ge=0, le=1)
    """Attractiveness at distance 0."""
    alpha: Number = Field(_P.alpha, ge=0, le=1)
    """Random step (eq. 15) as a fraction of the offset bound."""
    alpha_damping: Number = Field(_P.alpha_damping, gt=0, le=1)
    """alpha_k = alpha * alpha_damping**k."""
    subgroup_fraction: Number = Field(_P.subgroup_fraction, ge=0, le=1)
    """C, the subgroup fraction of the improved algorithm."""
    d_near: Number = Field(_P.d_near, ge=0, le=2000)
    """Per mille of offset_bound_km, RMS over waypoints."""
    offset_bound_km: Number = Field(_P.offset_bound_km, gt=0)
    """|y'_k| <= bound."""
    weights: Weights = _P.weights
    """Eq. 9's four cost weights."""
    separation: Literal["time_sync", "same_index"] = "time_sync"
    lookahead_s: Number = Field(_P.lookahead_s, gt=0)
    """Separation is judged this far ahead."""
    threat_lookahead_s: Number = Field(_P.threat_lookahead_s, gt=0)
    """Threats that cannot reach a UAV within it are left out."""
    threat_model: Literal["static", "constant_velocity"] = "constant_velocity"
    target_model: Literal["current", "intercept"] = "intercept"
    """current: the paper's T(t_k); intercept: where the target can be met."""
    max_lead_s: Number = Field(_P.max_lead_s, ge=0)
    aim_margin_km: Number = Field(_P.aim_margin_km, ge=0)
    """An intercept point is kept this far inside the area."""
    threat_margin_km: Number = Field(_P.threat_margin_km, ge=0, le=10)
    """Planned clearance beyond the threat and missile radii."""
    separation_margin_km: Number = Field(_P.separation_margin_km, ge=0, le=10)
    """Planned clearance beyond d_min."""
    escape_s: Number | None = Field(None, ge=0, le=60)
    """Seconds of each plan clear of an enemy's reach if it turned now; default: half a turn."""
    hold_when_done: Flag = _P.hold_when_done
    """A UAV whose strike is done is planned to a holding point."""
    holding_radius_km: Number = Field(_P.holding_radius_km, gt=0)
    holding_margin_km: Number = Field(_P.holding_margin_km, ge=0)
    """Holding points are kept this far inside the area."""
    warm_start: Flag = _P.warm_start
    decompose: Flag = _P.decompose
    """Independent subproblems searched apart (planning/decompose.py)."""
    decompose_min_uavs: Whole = Field(_P.decompose_min_uavs, ge=1)
    """... in cycles planning at least this many UAVs (one joint search below)."""
    deadline_fraction: Number = Field(_P.deadline_fraction, gt=0, le=1)
    """The daemon's searches stop by this fraction of dt_s (anytime)."""
    threads: Whole = Field(_P.threads, ge=1, le=2)
    """The cost kernel's threads (the same results on either)."""
    precision: Literal["float32", "float64"] = "float32"
    """Of the cost's hot path; float64 for reference runs."""

    def params(self, assignment: str, reassign_gain_s: float) -> PlannerParams:
        return PlannerParams(**dict(self), assignment=assignment, reassign_gain_s=reassign_gain_s)


class PatrolSection(Section):
    """How the enemies fly (assumption 5)."""

    speed_mps: Number | None = Field(None, ge=0, le=2000)
    """Default: the scenario's speed_mps."""
    course_change_s: Number = Field(50.0, gt=0)
    """Seconds between an enemy's course changes."""


class _Placed(Section):
    id: Text
    sysid: Sysid
    """MAVLink system id, unique across own and enemies."""
    x_km: Number
    """East of the origin, within ±area_half_width_km."""
    y_km: Number
    """North of the origin, within ±area_half_width_km."""
    heading_deg: Heading
    """Counter-clockwise from east (the paper's)."""


class OwnSection(_Placed):
    """One of our UAVs."""

    null_is_error = frozenset({"target"})

    target: Text | None = None
    """The enemy it hunts; required under assignment: fixed, a pin under auto."""


class EnemySection(_Placed):
    """One enemy aircraft."""

    icao: Icao
    """Its ADS-B (ADSB_VEHICLE) ICAO address, e.g. 0xE0A001."""
    callsign: Callsign | None = None
    """At most 8 characters (ADSB_VEHICLE.callsign); default: the id's first 8."""


class ScenarioFile(Section):
    """A scenario file. Frame: local ENU in km, origin at the centre of the area."""

    name: Text | None = None
    """Default: the file's name without .yaml."""
    area_half_width_km: HalfWidth
    """The mission area is ±this in x and y."""
    speed_mps: Speed
    """Every aircraft's speed, ours and theirs (assumption 2)."""
    altitude_m: Altitude = 1000.0
    """The one flight level, metres above the origin (assumption 1)."""
    max_time_s: Number = Field(300.0, gt=0)
    """The referee ends an engagement still running then as a timeout."""
    turn_rate_dps: TurnRate | None = None
    """Default: max_yaw_deg x speed / min_segment (a turn of Δφ_max takes one S_min)."""
    origin: OriginSection
    rules: RulesSection = Field(default_factory=RulesSection)
    enemy_patrol: PatrolSection = Field(default_factory=PatrolSection)
    assignment: Assignment = "fixed"
    """fixed: each UAV its named target for good (the paper); auto: assigned each cycle."""
    reassign_gain_s: Number = Field(DEFAULT_REASSIGN_GAIN_S, ge=0, le=600)
    """Under auto: seconds of the engagement's bound a new assignment must gain."""
    own: tuple[OwnSection, ...] = Field(min_length=1)
    enemies: tuple[EnemySection, ...] = Field(min_length=1)
    planner: PlannerSection = Field(default_factory=PlannerSection)

    @model_validator(mode="after")
    def _whole_file(self) -> ScenarioFile:
        half = self.area_half_width_km
        for group, items in (("own", self.own), ("enemies", self.enemies)):
            for i, item in enumerate(items):
                for axis in ("x_km", "y_km"):
                    v = getattr(item, axis)
                    if abs(v) > half:
                        bound = f"<= {half:g}" if v > 0 else f">= {-half:g}"
                        raise invalid(f"{group}[{i}].{axis}", f"must be {bound}, got {v:g}"
                                      " (inside ±area_half_width_km)")  # fmt: skip
        problem = identity_problem((("own", self.own), ("enemies", self.enemies))) or (
            assignment_problem(
                self.assignment,
                "reassign_gain_s" in self.model_fields_set,
                [o.target for o in self.own],
                {e.id for e in self.enemies},
            )
        )
        if problem:
            raise invalid(*problem)
        return self

    def scenario(self, path: str | Path) -> Scenario:
        rules = self.rules.rules()
        turn_rate = self.turn_rate_dps
        patrol = self.enemy_patrol
        return Scenario(
            name=self.name or Path(path).stem,
            area_half_width_km=self.area_half_width_km,
            speed_mps=self.speed_mps,
            enemy_speed_mps=self.speed_mps if patrol.speed_mps is None else patrol.speed_mps,
            course_change_s=patrol.course_change_s,
            altitude_m=self.altitude_m,
            max_time_s=self.max_time_s,
            turn_rate_dps=default_turn_rate_dps(rules, self.speed_mps)
            if turn_rate is None
            else turn_rate,
            origin=self.origin.origin(),
            rules=rules,
            own=tuple(
                OwnSpec(o.id, o.sysid, o.x_km, o.y_km, o.heading_deg, o.target or "")
                for o in self.own
            ),
            enemies=tuple(
                EnemySpec(
                    e.id, e.sysid, e.icao, e.callsign or e.id[:8], e.x_km, e.y_km, e.heading_deg
                )
                for e in self.enemies
            ),
            planner=self.planner.params(self.assignment, self.reassign_gain_s),
            source=str(path),
        )
