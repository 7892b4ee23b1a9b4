"""Scenario: the engagement of the paper's Table 1 and its constants, as typed data.

Shared by the planner, the offline runner and the SITL; it holds no behaviour. The file's
models, its validation and its JSON Schema are ``swarm_common.scenario_file`` (``load_scenario``).
Frame: local ENU in km with the origin at the centre of the mission area (x east, y north).
Headings are the paper's: degrees counter-clockwise from +x.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, get_args

from swarm_common.zones import Airspace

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
    # flown-path model leaves out (docs/performance.md "Tracking error"); beyond d_min also
    # room for a crossing pair to give way as the geometry shifts (docs/reliability.md).
    threat_margin_km: float = 0.1
    separation_margin_km: float = 0.3
    separation_growth_kmps: float = 0.03
    # Planned clearance from the no-fly zones' edges (planning/terms.zone_term), for the same
    # reasons: latency and the waypoint acceptance radius (docs/performance.md).
    zone_margin_km: float = 0.1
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
    no_fly: Airspace = field(default_factory=Airspace)  # the file's ``no_fly:`` zones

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
    from swarm_common.scenario_file import read_scenario  # pydantic only where files are read

    return read_scenario(path)
