"""One RHC subproblem as data: the cycle's geometry, what the paths must keep clear of, limits.

Everything here is fixed for one planning cycle and known before the optimiser runs: the
equal-step frames of the planned UAVs (eq. 19-21), their current headings, the discs they must
keep out of, the aircraft they are not planning for, the constraint limits and the weights of
eq. 9. The broad phases (which pairs and which discs can matter at all within the look-ahead)
are computed here once per cycle, exactly: they drop only what cannot interact whatever the plan.

Discs generalise the paper's threat circles (eq. 5). Each has a position and a velocity (an
enemy flown on at constant velocity, DESIGN.md decision 7; a static disc has zero velocity) and
one radius per constraint it takes part in:
- ``missile_km``: inside it an own UAV is shot down (an enemy's missile range, grown by the
  track's uncertainty): the most severe constraint tier;
- ``keepout_km``: an own aircraft the planner does not command, held in a loiter (its circle plus
  d_min): the separation tier;
- ``threat_km``: eq. 5's r_j (the planning radius, plus margin and uncertainty): the threat tier,
  and the r_j of eq. 12's cost.
A radius of 0 leaves the disc out of that constraint.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from planner_service.planning.equal_step import BoolArray, EqualStepFrame, FloatArray
from swarm_common.zones import Airspace

TIER_NAMES = ("reach+missile", "separation", "escape", "threat+area", "turn+segment")
"""Constraint tiers, most severe first (Deb's rule applied tier by tier), in the order of what
they cost in flight: a plan that can not be flown as modelled or enters a missile range (a loss,
as predicted), then own separation (d_min broken, as flown), then no escape from an enemy that
would turn toward the UAV now (a loss, if it did), then eq. 5's threat radius and the area,
then the turn and minimum-segment limits that the vehicle absorbs by turning later."""
TIER_CRITICAL, TIER_SEPARATION, TIER_ESCAPE, TIER_THREAT, TIER_TURN = range(5)
N_TIERS = len(TIER_NAMES)


@dataclass(frozen=True)
class Limits:
    max_yaw_rad: float  # eq. 1
    min_segment_km: float  # eq. 2
    min_separation_km: float  # eq. 6, d_min, plus the separation margin
    area_half_width_km: float  # eq. 3
    turn_radius_km: float = 0.0  # V / turn rate of the vehicles; 0: they turn on the spot
    # The part of min_separation_km above the hard d_min: judged a tier lower (terms), so the
    # margin never outranks an enemy's reach.
    separation_margin_km: float = 0.0


@dataclass(frozen=True)
class Discs:
    """Circles the flown paths must stay out of (see the module docstring), K of them."""

    pos: FloatArray  # (K, 2) km, now
    vel: FloatArray  # (K, 2) km/s
    missile_km: FloatArray  # (K,)
    keepout_km: FloatArray  # (K,)
    threat_km: FloatArray  # (K,) r_j of eq. 5 and 12
    mask: BoolArray  # (N, K): disc k applies to planned UAV v

    @classmethod
    def none(cls, n_uavs: int) -> Discs:
        z = np.zeros((0, 2))
        return cls(z, z, np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((n_uavs, 0), bool))

    @property
    def reach_km(self) -> FloatArray:
        """The largest radius of each disc: the one its broad phase must allow for."""
        return np.maximum(np.maximum(self.missile_km, self.keepout_km), self.threat_km)


@dataclass(frozen=True)
class FixedTrack:
    """An aircraft kept separated from but not optimised (a silent UAV, one under the operator,
    one whose strike is done and is not planned): its polyline, flown from t = 0 at the common
    speed. Past its end it flies on along its last leg."""

    x: FloatArray  # (Q,)
    y: FloatArray  # (Q,)


@dataclass(frozen=True)
class HorizonProblem:
    """One RHC subproblem: geometry of the cycle plus constraint limits and weights."""

    frame: EqualStepFrame
    heading_rad: FloatArray  # (N,) current heading at O, paper convention
    discs: Discs
    limits: Limits
    speed_kmps: float
    weights: tuple[float, float, float, float] = (0.2, 0.2, 0.3, 0.3)
    separation: str = "time_sync"
    lookahead_s: float = 30.0  # separation look-ahead
    threat_lookahead_s: float = 30.0  # discs' look-ahead (they do not give way)
    offset_bound_km: float = 10.0
    escape_s: float = 0.0  # seconds judged against enemies turning toward us now (terms)
    pair_after_strike_s: float = 0.0  # own separation judged this long after a strike (terms)
    separation_growth_kmps: float = 0.0  # the band above d_min grows this much per second ahead
    fixed: tuple[FixedTrack, ...] = field(default_factory=tuple)
    precision: str = "float64"
    # (N, 5): each UAV's hunted target now (x, y km, vx, vy km/s) and its strike range (0: not
    # hunting): its path is judged only until the strike (``flight``). None: nobody hunts.
    strike_target: FloatArray | None = None
    # (N,) the subproblem of each UAV, 0 .. G-1, when independent subproblems are searched
    # together (``decompose``: the cost keeps a cost and tiers per subproblem). None: one.
    group_of: np.ndarray | None = None
    # The airspaces the planned UAVs are held to (no-fly zones, fences; each distinct one once)
    # and (N, A) which of them holds which UAV (``terms.zone_term``); none: no zone constraint.
    airspaces: tuple[Airspace, ...] = ()
    airspace_mask: BoolArray | None = None
    zone_margin_km: float = 0.1  # planned clearance from the zones' edges
    # What the cost derives from the rest on first use (its packed model): one cycle's data.
    # Never passed in, so never shared: a problem made with ``dataclasses.replace`` (another
    # strike target, a part of the swarm) starts empty and packs its own model.
    cache: dict[str, object] = field(default_factory=dict, init=False, compare=False, repr=False)

    @property
    def n_uavs(self) -> int:
        return self.frame.n_uavs

    @property
    def group(self) -> np.ndarray:
        return np.zeros(self.n_uavs, dtype=int) if self.group_of is None else self.group_of

    @property
    def held(self) -> BoolArray:
        """(N, A): airspace a holds planned UAV v."""
        if self.airspace_mask is None:
            return np.ones((self.n_uavs, len(self.airspaces)), dtype=bool)
        return self.airspace_mask

    @property
    def dimension(self) -> int:
        return self.frame.n_uavs * self.frame.m

    @cached_property
    def disc_lists(self) -> DiscLists:
        return DiscLists.build(self)

    @cached_property
    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Unordered pairs (a, b) of planned UAVs to separate at equal time.

        Broad phase for ``time_sync``: two UAVs now further apart than d_min + 2 V H cannot
        close to d_min within the look-ahead H, whatever the plan, so the pair is dropped for
        this cycle (exact, not an approximation).
        """
        a, b = np.triu_indices(self.n_uavs, k=1)
        if self.separation == "time_sync":
            o = self.frame.origin
            keep = np.hypot(*(o[a] - o[b]).T) <= self._reach_km
            a, b = a[keep], b[keep]
        return a, b

    @cached_property
    def spacing_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Unordered pairs (a, b) of planned UAVs in eq. 13's spread cost: every pair, as in the
        paper, within each subproblem (``group``). Independent subproblems searched together
        leave out the pairs between them (UAVs that cannot meet within the look-ahead): a soft
        incentive to spread that the joint search keeps, and which kept the closest approach of
        one generated scenario at 1.10 km where without it a pair flew to 0.51 km."""
        a, b = np.triu_indices(self.n_uavs, k=1)
        same = self.group[a] == self.group[b]
        return a[same], b[same]

    @cached_property
    def fixed_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Pairs (planned UAV a, fixed track f) to separate, by the same broad phase."""
        a, f = (x.ravel() for x in np.meshgrid(np.arange(self.n_uavs), np.arange(len(self.fixed))))
        if self.separation == "time_sync" and self.fixed:
            start = np.array([[t.x[0], t.y[0]] for t in self.fixed])
            keep = np.hypot(*(self.frame.origin[a] - start[f]).T) <= self._reach_km
            a, f = a[keep], f[keep]
        return a, f

    @property
    def _reach_km(self) -> float:
        return self.limits.min_separation_km + 2.0 * self.speed_kmps * self.lookahead_s

    @cached_property
    def index_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """All unordered pairs of aircraft with a planned UAV, for eq. 13's cost term (and the
        ``same_index`` constraint): b >= N is fixed track b - N."""
        a, b = np.triu_indices(self.n_uavs + len(self.fixed), k=1)
        keep = a < self.n_uavs
        return a[keep], b[keep]


@dataclass(frozen=True)
class DiscLists:
    """Each UAV's own discs, padded to the same count K' (padding has every radius 0): (N, K')."""

    x: FloatArray
    y: FloatArray
    vx: FloatArray
    vy: FloatArray
    missile_km: FloatArray
    keepout_km: FloatArray
    threat_km: FloatArray
    mask: BoolArray

    @property
    def count(self) -> int:
        return int(self.mask.shape[1])

    @classmethod
    def build(cls, p: HorizonProblem) -> DiscLists:
        """Broad phase: a disc now further from a UAV than its radius + (V + |v_k|) H cannot
        reach it within the look-ahead H whatever the plan, so it is left out of that UAV's
        terms this cycle (at the paper's t = 0 every threat is within reach: 15 km at 30 s)."""
        d, n_uavs = p.discs, p.n_uavs
        gap = np.hypot(
            p.frame.origin[:, None, 0] - d.pos[None, :, 0],
            p.frame.origin[:, None, 1] - d.pos[None, :, 1],
        ).reshape(n_uavs, -1)
        speed = np.hypot(d.vel[:, 0], d.vel[:, 1])
        reach = d.reach_km + (p.speed_kmps + speed) * p.threat_lookahead_s
        applies = d.mask & (gap <= reach[None, :])
        count = int(applies.sum(axis=1).max()) if applies.size else 0
        idx = np.zeros((n_uavs, count), dtype=int)
        mask = np.zeros((n_uavs, count), dtype=bool)
        for v in range(n_uavs):
            ks = np.flatnonzero(applies[v])
            idx[v, : ks.size], mask[v, : ks.size] = ks, True

        def take(values: FloatArray) -> FloatArray:
            if not count:
                return np.zeros((n_uavs, 0))
            return np.where(mask, values[idx], 0.0)

        return cls(
            x=take(d.pos[:, 0]),
            y=take(d.pos[:, 1]),
            vx=take(d.vel[:, 0]),
            vy=take(d.vel[:, 1]),
            missile_km=take(d.missile_km),
            keepout_km=take(d.keepout_km),
            threat_km=take(d.threat_km),
            mask=mask,
        )
