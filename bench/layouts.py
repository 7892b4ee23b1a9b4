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
