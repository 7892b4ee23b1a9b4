"""Subproblems for the benchmark: the paper's t = 0 cycle and deterministic NvN layouts.

NvN layouts tile the paper's 20 x 20 km engagement (Table 1, config/scenario-paper.yaml): each
tile holds 4 own UAVs near its corners, heading for the tile's centre, and 4 enemies at
(±4, ±4) km from it with the paper's pinwheel headings and speed. UAV i of a tile is assigned
the tile's enemy i (the paper's one-to-one, diagonally-crossing assignment). Tiles fill a
ceil(sqrt(N / 4))² grid row by row, and the square area grows with the grid, so the density
of aircraft per km² is the paper's wherever there are tiles (the ``density_vs_paper`` field
says how much of the area the tiles cover).

Own UAVs sit ``corner_km`` (default 9 km) from their tile's centre instead of the paper's
9.8 km so that UAVs of neighbouring tiles start 2 km apart, above d_min = 1 km.

Whether a layout admits a feasible plan is checked by the benchmark (``planner.feasibility``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner_service.planning.snapshot import EnemyState, OwnState, Snapshot
from planner_service.simulate import snapshot_of
from sim.world import World
from swarm_common.scenario import Scenario

TILE_HALF_KM = 10.0
UAVS_PER_TILE = 4


@dataclass(frozen=True)
class Layout:
    """One t = 0 snapshot and the square area it lives in."""

    name: str
    snapshot: Snapshot
    area_half_width_km: float
    tiles: int
    grid_side: int

    @property
    def density_vs_paper(self) -> float:
        """Aircraft per km² relative to the paper's 8 aircraft in 20 x 20 km."""
        return self.tiles / float(self.grid_side * self.grid_side)


def paper_layout(scenario: Scenario, seed: int = 1) -> Layout:
    """The scenario's own t = 0 snapshot, as the simulator would report it."""
    snap = snapshot_of(World(scenario, seed))
    return Layout(scenario.name, snap, scenario.area_half_width_km, 1, 1)


def tiled_layout(
    n_uavs: int, template: Scenario, corner_km: float = 9.0, enemy_speed_mps: float | None = None
) -> Layout:
    """N vs N made of N / 4 copies of the template's 4v4 tile (N must be a multiple of 4).

    Positions are taken from the template relative to its centre; UAV corners are pulled in to
    ``corner_km``. Enemy velocity is the template's enemy speed along each enemy's heading.
    """
    if n_uavs <= 0 or n_uavs % UAVS_PER_TILE:
        raise ValueError(f"n_uavs must be a positive multiple of {UAVS_PER_TILE}, got {n_uavs}")
    if len(template.own) != UAVS_PER_TILE or len(template.enemies) != UAVS_PER_TILE:
        raise ValueError("the template must be a 4v4 scenario")
    tiles = n_uavs // UAVS_PER_TILE
    side = math.ceil(math.sqrt(tiles))
    half = TILE_HALF_KM * side
    speed = (template.enemy_speed_mps if enemy_speed_mps is None else enemy_speed_mps) / 1000.0
    own: list[OwnState] = []
    enemies: list[EnemyState] = []
    for t in range(tiles):
        cx = -half + TILE_HALF_KM * (2 * (t % side) + 1)
        cy = -half + TILE_HALF_KM * (2 * (t // side) + 1)
        for o in template.own:
            scale = corner_km / max(abs(o.x_km), abs(o.y_km), 1e-9)
            own.append(
                OwnState(
                    id=f"T{t}-{o.id}",
                    x_km=cx + o.x_km * scale,
                    y_km=cy + o.y_km * scale,
                    heading_rad=math.radians(o.heading_deg),
                    target=f"T{t}-{o.target}",
                )
            )
        for e in template.enemies:
            h = math.radians(e.heading_deg)
            enemies.append(
                EnemyState(
                    id=f"T{t}-{e.id}",
                    x_km=cx + e.x_km,
                    y_km=cy + e.y_km,
                    vx_kmps=speed * math.cos(h),
                    vy_kmps=speed * math.sin(h),
                )
            )
    snap = Snapshot(0.0, tuple(own), tuple(enemies))
    return Layout(f"tiled-{n_uavs}v{n_uavs}", snap, half, tiles, side)


def tiled_scenario(
    n_uavs: int,
    template: Scenario,
    planner: dict[str, object] | None = None,
    corner_km: float = 9.0,
    rules: dict[str, float] | None = None,
) -> dict[str, object]:
    """``tiled_layout`` as a scenario document (the YAML ``load_scenario`` reads), for the SITL
    and the daemon: own UAVs get sysids 1..N, enemies 101..100 + N (so N <= 100 keeps both
    below the daemon's 245 and within 255), ICAO addresses 0xE0A001.., callsigns of at most the
    8 characters ADSB_VEHICLE carries. ``planner`` and ``rules``: keys of those sections to
    override (e.g. a smaller population and iteration budget). The turn rate is written out,
    so that a looser ``max_yaw_deg`` does not make the aircraft turn faster."""
    if n_uavs > 100:
        raise ValueError(f"at most 100 UAVs a side fit the sysid plan, got {n_uavs}")
    layout = tiled_layout(n_uavs, template, corner_km)
    own = [
        {
            "id": o.id,
            "sysid": i + 1,
            "x_km": round(o.x_km, 6),
            "y_km": round(o.y_km, 6),
            "heading_deg": round(math.degrees(o.heading_rad), 6),
            "target": o.target,
        }
        for i, o in enumerate(layout.snapshot.own)
    ]
    enemies = [
        {
            "id": e.id,
            "sysid": 101 + i,
            "icao": 0xE0A001 + i,
            "callsign": f"E{i // UAVS_PER_TILE}-{i % UAVS_PER_TILE}",
            "x_km": round(e.x_km, 6),
            "y_km": round(e.y_km, 6),
            "heading_deg": round(math.degrees(math.atan2(e.vy_kmps, e.vx_kmps)), 6),
        }
        for i, e in enumerate(layout.snapshot.enemies)
    ]
    p = template.planner
    section: dict[str, object] = {
        "algorithm": p.algorithm,
        "waypoints": p.waypoints,
        "dt_s": p.dt_s,
        "population": p.population,
        "iterations": p.iterations,
        **(planner or {}),
    }
    r, o = template.rules, template.origin
    return {
        "name": f"{layout.name}",
        "area_half_width_km": layout.area_half_width_km,
        "speed_mps": template.speed_mps,
        "altitude_m": template.altitude_m,
        "max_time_s": template.max_time_s,
        "turn_rate_dps": template.turn_rate_dps,
        "origin": {"lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "alt_m": o.alt_m},
        "rules": {
            "max_yaw_deg": r.max_yaw_deg,
            "min_segment_km": r.min_segment_km,
            "threat_radius_km": r.threat_radius_km,
            "enemy_missile_range_km": r.enemy_missile_range_km,
            "strike_range_km": r.strike_range_km,
            "min_separation_km": r.min_separation_km,
            **(rules or {}),
        },
        "enemy_patrol": {
            "speed_mps": template.enemy_speed_mps,
            "course_change_s": template.course_change_s,
        },
        "own": own,
        "enemies": enemies,
        "planner": section,
    }
