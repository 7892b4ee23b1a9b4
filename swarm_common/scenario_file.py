"""The scenario file: its pydantic models (shape, ranges, rules between keys), JSON Schema and
reading into ``swarm_common.scenario``'s dataclasses.

Imported only where a file is read (``load_scenario``), not by every user of the dataclasses:
pydantic and the models' build cost a few hundred ms of start-up, which a planning child
process has no use for. The models' docstrings are the JSON Schema's descriptions (an editor's
hover text).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, StringConstraints, model_validator

from swarm_common.geo import GeoPoint, to_local
from swarm_common.scenario import (
    DEFAULT_REASSIGN_GAIN_S,
    Algorithm,
    Assignment,
    EnemySpec,
    GeoOrigin,
    OwnSpec,
    PlannerParams,
    Rules,
    Scenario,
    default_turn_rate_dps,
)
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
from swarm_common.zones import (
    Airspace,
    CircleZone,
    PolygonZone,
    Zone,
    polygon_edges,
    self_intersection,
    signed_distance,
)


def read_scenario(path: str | Path) -> Scenario:
    """``swarm_common.scenario.load_scenario``: the file read, validated and converted."""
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
    separation_growth_kmps: Number = Field(_P.separation_growth_kmps, ge=0, le=1)
    """The planned clearance beyond d_min grows this much per second ahead."""
    zone_margin_km: Number = Field(_P.zone_margin_km, ge=0, le=10)
    """Planned clearance from the no-fly zones' edges (no_fly:)."""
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


class CircleSection(Section):
    """A circle: {x_km, y_km, radius_km} in the local frame, or {lat_deg, lon_deg, radius_m}."""

    x_km: Number | None = None
    y_km: Number | None = None
    radius_km: Number | None = Field(None, gt=0)
    lat_deg: Number | None = Field(None, ge=-89, le=89)
    lon_deg: Number | None = Field(None, ge=-180, le=180)
    radius_m: Number | None = Field(None, gt=0)

    @model_validator(mode="after")
    def _one_frame(self) -> CircleSection:
        local = (self.x_km, self.y_km, self.radius_km)
        geo = (self.lat_deg, self.lon_deg, self.radius_m)
        if any(v is not None for v in local) and any(v is not None for v in geo):
            raise invalid("", "give x_km, y_km, radius_km or lat_deg, lon_deg, radius_m, not both")
        keys = ("x_km", "y_km", "radius_km") if any(v is not None for v in local) or not any(
            v is not None for v in geo) else ("lat_deg", "lon_deg", "radius_m")  # fmt: skip
        for key in keys:
            if getattr(self, key) is None:
                raise invalid(key, "is required")
        return self


class GeoVertex(Section):
    """A polygon vertex as WGS84 latitude and longitude."""

    lat_deg: Number = Field(ge=-89, le=89)
    lon_deg: Number = Field(ge=-180, le=180)


Vertex = Annotated[
    tuple[Number, Number] | GeoVertex,
    reason_for_any_error("must be [x_km, y_km] (finite numbers) or {lat_deg, lon_deg}"),
]


class NoFlySection(Section):
    """One zone: a circle or a polygon; an exclusion (no-fly) zone unless inclusion: true."""

    name: Text | None = None
    """For messages; default: no_fly[i]."""
    inclusion: Flag = False
    """true: the UAVs must stay inside it (or inside another inclusion zone), as a fence."""
    circle: CircleSection | None = None
    polygon: tuple[Vertex, ...] | None = None
    """Vertices in order, at least 3, not closed (the last joins the first), not crossing."""

    @model_validator(mode="after")
    def _one_shape(self) -> NoFlySection:
        if (self.circle is None) == (self.polygon is None):
            raise invalid("", "give exactly one of circle: or polygon:")
        if self.polygon is not None and len(self.polygon) < 3:
            raise invalid("polygon", f"needs at least 3 vertices, got {len(self.polygon)}")
        return self

    def zone(self, origin: GeoOrigin) -> Zone:
        def local(lat: float, lon: float) -> tuple[float, float]:
            p = to_local(GeoPoint(lat, lon, origin.alt_m), origin)
            return (p.x_km, p.y_km)

        c = self.circle
        if c is not None:
            if c.lat_deg is not None and c.lon_deg is not None and c.radius_m is not None:
                x, y = local(c.lat_deg, c.lon_deg)
                return CircleZone(x, y, c.radius_m / 1000.0, self.inclusion)
            assert c.x_km is not None and c.y_km is not None and c.radius_km is not None
            return CircleZone(c.x_km, c.y_km, c.radius_km, self.inclusion)
        assert self.polygon is not None
        ring = tuple(
            local(q.lat_deg, q.lon_deg) if isinstance(q, GeoVertex) else (q[0], q[1])
            for q in self.polygon
        )
        return PolygonZone(ring, self.inclusion)


def zone_problem(zone: Zone, half: float) -> tuple[str, str] | None:
    """(key below the zone's, reason) of what makes one zone unusable: a polygon's repeated
    vertex (a closing one too), its crossing edges, no area; a zone wholly outside the area."""
    if isinstance(zone, PolygonZone):
        ring = zone.vertices_km
        for j, q in enumerate(ring):
            for i in range(j):
                if math.dist(ring[i], q) < 1e-9:
                    if i == 0 and j == len(ring) - 1:
                        return (f"polygon[{j}]", "repeats the first vertex: leave it out (the "
                                "last vertex joins the first)")  # fmt: skip
                    return f"polygon[{j}]", f"repeats vertex {i}"
        crossing = self_intersection(ring)
        if crossing is not None:
            a, b = crossing
            n = len(ring)
            return (f"polygon[{b}]", f"edge {b}-{(b + 1) % n} crosses edge {a}-{(a + 1) % n}: a "
                    "polygon must not intersect itself")  # fmt: skip
        area = 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in polygon_edges(ring)))
        if area < 1e-9:
            return "polygon", "has no area (its vertices are on one line)"
        xs, ys = [x for x, _ in ring], [y for _, y in ring]
        key = "polygon"
    else:
        r = zone.radius_km
        xs, ys = [zone.x_km - r, zone.x_km + r], [zone.y_km - r, zone.y_km + r]
        key = "circle"
    if min(xs) >= half or max(xs) <= -half or min(ys) >= half or max(ys) <= -half:
        return key, f"lies wholly outside the area (±{half:g} km)"
    return None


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
    no_fly: tuple[NoFlySection, ...] = ()
    """Zones the UAVs must keep out of (and, with inclusion: true, inside), as a geofence."""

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
        zones = self.zones()
        for i, zone in enumerate(zones):
            fault = zone_problem(zone, half)
            if fault:
                raise invalid(f"no_fly[{i}].{fault[0]}", fault[1])
        for j, o in enumerate(self.own):
            start = self._start_problem(zones, o.x_km, o.y_km)
            if start:
                raise invalid(f"own[{j}]", start)
        return self

    def zones(self) -> tuple[Zone, ...]:
        origin = self.origin.origin()
        return tuple(z.zone(origin) for z in self.no_fly)

    def _start_problem(self, zones: tuple[Zone, ...], x: float, y: float) -> str | None:
        """Why a UAV cannot start at (x, y): inside an exclusion zone, or outside every
        inclusion zone (a plan could never be feasible)."""
        for i, (z, spec) in enumerate(zip(zones, self.no_fly, strict=True)):
            if not z.inclusion and signed_distance(z, x, y) <= 0.0:
                return f"starts inside exclusion zone {spec.name or f'no_fly[{i}]'}"
        inclusions = [z for z in zones if z.inclusion]
        if inclusions and all(signed_distance(z, x, y) > 0.0 for z in inclusions):
            return "starts outside every inclusion zone of no_fly"
        return None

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
            no_fly=Airspace(self.zones()),
        )
