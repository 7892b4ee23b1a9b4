"""What one RHC cycle sees: own and enemy states at one instant, in the local frame (km, rad)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class OwnState:
    id: str
    x_km: float
    y_km: float
    heading_rad: float  # paper convention: counter-clockwise from +x
    target: str
    done: bool = False  # its strike is done (or its target is gone)
    heard: bool = True  # False: link silent; kept separated from, not planned for
    # When not planned for: the polyline (km) it is expected to fly from now, e.g. the rest of
    # the mission it holds; None: straight on along its heading.
    predicted_path: tuple[tuple[float, float], ...] | None = None


@dataclass(frozen=True)
class EnemyState:
    id: str
    x_km: float
    y_km: float
    vx_kmps: float = 0.0
    vy_kmps: float = 0.0
    alive: bool = True


@dataclass(frozen=True)
class Snapshot:
    t_s: float
    own: tuple[OwnState, ...]
    enemies: tuple[EnemyState, ...]

    def enemy(self, enemy_id: str) -> EnemyState | None:
        for e in self.enemies:
            if e.id == enemy_id:
                return e
        return None
