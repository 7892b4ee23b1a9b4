"""What one RHC cycle sees: own and enemy states at one instant, in the local frame (km, rad)."""

from __future__ import annotations

from dataclasses import dataclass

from swarm_common.zones import Airspace

TRACK_FRESH, TRACK_COASTING, TRACK_LOST = "fresh", "coasting", "lost"


@dataclass(frozen=True)
class Loiter:
    """The circle an aircraft is held on (centre and radius, km)."""

    x_km: float
    y_km: float
    radius_km: float


@dataclass(frozen=True)
class OwnState:
    id: str
    x_km: float
    y_km: float
    heading_rad: float  # paper convention: counter-clockwise from +x
    target: str
    done: bool = False  # its strike is done
    heard: bool = True  # False: link silent; kept separated from, not planned for
    # When not planned for: the polyline (km) it is expected to fly from now, e.g. the rest of
    # the mission it holds; None: straight on along its heading.
    predicted_path: tuple[tuple[float, float], ...] | None = None
    # Not None: the operator holds it in this flight mode (not its mission mode). It is never
    # planned for or uploaded to, and the others keep clear of it: of ``loiter`` when it
    # circles, else of its path straight on.
    operator_mode: str | None = None
    loiter: Loiter | None = None
    # The airspaces it is held to, each on its own (outside all of its exclusions and, if it
    # has inclusions, inside one): the scenario's no-fly zones, the fence the vehicle holds.
    airspaces: tuple[Airspace, ...] = ()
    # Its last report is fresh (tracks.enemy_fresh_s, as an enemy's): only then is its position
    # evidence of a strike. A UAV still heard but flown on from an older report is planned for,
    # but a dead-reckoned position strikes nothing (``rhc.is_done``).
    fresh: bool = True

    @property
    def commanded(self) -> bool:
        """Ours to plan for: heard, and flying its mission (not held by the operator)."""
        return self.heard and self.operator_mode is None


@dataclass(frozen=True)
class EnemyState:
    id: str
    x_km: float
    y_km: float
    vx_kmps: float = 0.0
    vy_kmps: float = 0.0
    alive: bool = True  # False only once struck on evidence (``rhc.is_done``)
    # How far it may be from (x, y): 0 for a fresh report; for a track flown on without
    # reports, as far as it could have gone while silent (DESIGN.md "Safety model").
    uncertainty_km: float = 0.0
    track: str = TRACK_FRESH  # fresh | coasting (flown on, radius growing) | lost

    @property
    def fresh(self) -> bool:
        return self.track == TRACK_FRESH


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
