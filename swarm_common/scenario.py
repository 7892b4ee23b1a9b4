"""Scenario: the engagement of the paper's Table 1 and its constants, as typed data.

Shared by the planner, the offline runner and the SITL; it holds no behaviour beyond validation.
Frame: local ENU in km with the origin at the centre of the mission area (x east, y north).
Headings are the paper's: degrees counter-clockwise from +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from swarm_common.yamlfields import ConfigError, Fields, load_yaml_mapping

ALGORITHMS = ("ifa", "fa")
SEPARATION_MODES = ("time_sync", "same_index")
THREAT_MODELS = ("static", "constant_velocity")
TARGET_MODELS = ("current", "intercept")
PRECISIONS = ("float32", "float64")
ASSIGNMENTS = ("fixed", "auto")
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
    f = Fields(load_yaml_mapping(path), path)
    half = f.number("area_half_width_km", lo=0.0, lo_open=True, hi=1000.0)
    speed = f.number("speed_mps", lo=0.0, lo_open=True, hi=2000.0)
    rules = _read_rules(f.section("rules", required=False))
    origin = read_origin(f.section("origin"))
    assignment, gain = read_assignment(f, "fixed", DEFAULT_REASSIGN_GAIN_S)
    own = tuple(_read_own(s, half, assignment) for s in f.sections("own"))
    enemies = tuple(_read_enemy(s, half) for s in f.sections("enemies"))
    planner = _read_planner(f.section("planner", required=False))
    planner = replace(planner, assignment=assignment, reassign_gain_s=gain)
    patrol = f.section("enemy_patrol", required=False)
    enemy_speed = patrol.number("speed_mps", speed, lo=0.0, hi=2000.0)
    course_change = patrol.number("course_change_s", 50.0, lo=0.0, lo_open=True)
    patrol.reject_unknown()
    scenario = Scenario(
        name=f.string("name", Path(path).stem),
        area_half_width_km=half,
        speed_mps=speed,
        enemy_speed_mps=enemy_speed,
        course_change_s=course_change,
        altitude_m=f.number("altitude_m", 1000.0, lo=0.0, hi=20000.0),
        max_time_s=f.number("max_time_s", 300.0, lo=0.0, lo_open=True),
        turn_rate_dps=f.number(
            "turn_rate_dps", default_turn_rate_dps(rules, speed), lo=0.0, lo_open=True, hi=360.0
        ),
        origin=origin,
        rules=rules,
        own=own,
        enemies=enemies,
        planner=planner,
        source=str(path),
    )
    f.reject_unknown()
    _check_identities(scenario, path)
    return scenario


def _read_rules(f: Fields) -> Rules:
    d = Rules()
    rules = Rules(
        max_yaw_deg=f.number("max_yaw_deg", d.max_yaw_deg, lo=0.0, lo_open=True, hi=180.0),
        min_segment_km=f.number("min_segment_km", d.min_segment_km, lo=0.0),
        threat_radius_km=f.number("threat_radius_km", d.threat_radius_km, lo=0.0),
        enemy_missile_range_km=f.number("enemy_missile_range_km", d.enemy_missile_range_km, lo=0.0),
        strike_range_km=f.number("strike_range_km", d.strike_range_km, lo=0.0, lo_open=True),
        min_separation_km=f.number("min_separation_km", d.min_separation_km, lo=0.0),
    )
    f.reject_unknown()
    return rules


def read_origin(f: Fields) -> GeoOrigin:
    origin = GeoOrigin(
        lat_deg=f.number("lat_deg", lo=-89.0, hi=89.0),
        lon_deg=f.number("lon_deg", lo=-180.0, hi=180.0),
        alt_m=f.number("alt_m", 0.0, lo=-500.0, hi=10000.0),
    )
    f.reject_unknown()
    return origin


def _read_position(f: Fields, half: float) -> tuple[float, float, float]:
    x = f.number("x_km", lo=-half, hi=half)
    y = f.number("y_km", lo=-half, hi=half)
    heading = f.number("heading_deg", lo=-360.0, hi=360.0)
    return x, y, heading


def read_assignment(f: Fields, default: str, default_gain_s: float) -> tuple[str, float]:
    """Top-level ``assignment`` (fixed | auto) and ``reassign_gain_s`` (auto only)."""
    assignment = f.string("assignment", default, choices=ASSIGNMENTS)
    if f.has("reassign_gain_s") and assignment != "auto":
        raise f.error("reassign_gain_s", "applies only under assignment: auto")
    gain = f.number("reassign_gain_s", default_gain_s, lo=0.0, hi=600.0)
    return assignment, gain


def read_target(f: Fields, assignment: str) -> str:
    """``own[i].target``: required under fixed; under auto optional (it pins the UAV)."""
    if assignment == "fixed" and not f.has("target"):
        raise f.error("target", "is required under assignment: fixed (or set assignment: auto)")
    return f.string("target") if f.has("target") else ""


def _read_own(f: Fields, half: float, assignment: str) -> OwnSpec:
    x, y, h = _read_position(f, half)
    spec = OwnSpec(
        id=f.string("id"),
        sysid=f.integer("sysid", lo=1, hi=255),
        x_km=x,
        y_km=y,
        heading_deg=h,
        target=read_target(f, assignment),
    )
    f.reject_unknown()
    return spec


def _read_enemy(f: Fields, half: float) -> EnemySpec:
    x, y, h = _read_position(f, half)
    enemy_id = f.string("id")
    spec = EnemySpec(
        id=enemy_id,
        sysid=f.integer("sysid", lo=1, hi=255),
        icao=f.integer("icao", lo=1, hi=0xFFFFFF),
        callsign=f.string("callsign", enemy_id[:8]),
        x_km=x,
        y_km=y,
        heading_deg=h,
    )
    if len(spec.callsign) > 8:
        raise f.error("callsign", "must be at most 8 characters (ADSB_VEHICLE.callsign)")
    f.reject_unknown()
    return spec


def _read_planner(f: Fields) -> PlannerParams:
    d = PlannerParams()
    weights = d.weights
    if f.has("weights"):
        raw = f._raw("weights", d.weights)
        if (
            not isinstance(raw, list | tuple)
            or len(raw) != 4
            or not all(isinstance(w, int | float) and not isinstance(w, bool) for w in raw)
            or any(w < 0 or not math.isfinite(w) for w in raw)
        ):
            raise f.error("weights", "must be a list of four non-negative numbers (eq. 9)")
        weights = (float(raw[0]), float(raw[1]), float(raw[2]), float(raw[3]))
    params = PlannerParams(
        algorithm=f.string("algorithm", d.algorithm, choices=ALGORITHMS),
        waypoints=f.integer("waypoints", d.waypoints, lo=1, hi=32),
        dt_s=f.number("dt_s", d.dt_s, lo=0.0, lo_open=True, hi=60.0),
        population=f.integer("population", d.population, lo=2, hi=10000),
        iterations=f.integer("iterations", d.iterations, lo=1, hi=100000),
        gamma=f.number("gamma", d.gamma, lo=0.0),
        beta0=f.number("beta0", d.beta0, lo=0.0, hi=1.0),
        alpha=f.number("alpha", d.alpha, lo=0.0, hi=1.0),
        alpha_damping=f.number("alpha_damping", d.alpha_damping, lo=0.0, lo_open=True, hi=1.0),
        subgroup_fraction=f.number("subgroup_fraction", d.subgroup_fraction, lo=0.0, hi=1.0),
        d_near=f.number("d_near", d.d_near, lo=0.0, hi=2000.0),
        offset_bound_km=f.number("offset_bound_km", d.offset_bound_km, lo=0.0, lo_open=True),
        weights=weights,
        separation=f.string("separation", d.separation, choices=SEPARATION_MODES),
        lookahead_s=f.number("lookahead_s", d.lookahead_s, lo=0.0, lo_open=True),
        threat_lookahead_s=f.number(
            "threat_lookahead_s", d.threat_lookahead_s, lo=0.0, lo_open=True
        ),
        threat_model=f.string("threat_model", d.threat_model, choices=THREAT_MODELS),
        target_model=f.string("target_model", d.target_model, choices=TARGET_MODELS),
        max_lead_s=f.number("max_lead_s", d.max_lead_s, lo=0.0),
        aim_margin_km=f.number("aim_margin_km", d.aim_margin_km, lo=0.0),
        threat_margin_km=f.number("threat_margin_km", d.threat_margin_km, lo=0.0, hi=10.0),
        separation_margin_km=f.number(
            "separation_margin_km", d.separation_margin_km, lo=0.0, hi=10.0
        ),
        escape_s=f.number("escape_s", lo=0.0, hi=60.0) if f.has("escape_s") else None,
        hold_when_done=f.boolean("hold_when_done", d.hold_when_done),
        holding_radius_km=f.number("holding_radius_km", d.holding_radius_km, lo=0.0, lo_open=True),
        holding_margin_km=f.number("holding_margin_km", d.holding_margin_km, lo=0.0),
        warm_start=f.boolean("warm_start", d.warm_start),
        decompose=f.boolean("decompose", d.decompose),
        decompose_min_uavs=f.integer("decompose_min_uavs", d.decompose_min_uavs, lo=1),
        deadline_fraction=f.number(
            "deadline_fraction", d.deadline_fraction, lo=0.0, lo_open=True, hi=1.0
        ),
        threads=f.integer("threads", d.threads, lo=1, hi=2),
        precision=f.string("precision", d.precision, choices=PRECISIONS),
    )
    f.reject_unknown()
    return params


def _check_identities(s: Scenario, path: str | Path) -> None:
    seen: dict[str, str] = {}
    sysids: dict[int, str] = {}
    groups: tuple[tuple[str, tuple[OwnSpec | EnemySpec, ...]], ...] = (
        ("own", s.own),
        ("enemies", s.enemies),
    )
    for group, items in groups:
        for i, item in enumerate(items):
            key = f"{group}[{i}]"
            if item.id in seen:
                raise ConfigError(path, f"{key}.id", f"duplicate id {item.id!r}")
            if item.sysid in sysids:
                raise ConfigError(
                    path, f"{key}.sysid", f"sysid {item.sysid} already used by {sysids[item.sysid]}"
                )
            seen[item.id] = key
            sysids[item.sysid] = item.id
    check_assignment(
        path, [o.target for o in s.own], {e.id for e in s.enemies}, s.planner.assignment
    )


def check_assignment(
    path: str | Path, targets: list[str], enemy_ids: set[str], assignment: str = "fixed"
) -> None:
    """Every named target (``own[i].target``) is a known enemy; under fixed, no enemy twice
    (one hunter each, as the paper pairs them). Under auto a UAV without a target ("") is
    assigned by the planner, and two UAVs may be pinned to one enemy."""
    assigned: set[str] = set()
    for i, target in enumerate(targets):
        if not target and assignment == "auto":
            continue
        if target not in enemy_ids:
            raise ConfigError(path, f"own[{i}].target", f"no enemy has id {target!r}")
        if target in assigned and assignment == "fixed":
            raise ConfigError(
                path,
                f"own[{i}].target",
                f"{target!r} is assigned twice (allowed only under assignment: auto)",
            )
        assigned.add(target)


def read_rules(f: Fields) -> Rules:
    """A ``rules:`` section, validated as in a scenario file (for the service's config)."""
    return _read_rules(f)


def read_planner_params(f: Fields) -> PlannerParams:
    """A ``planner:`` section, validated as in a scenario file (for the service's config)."""
    return _read_planner(f)
