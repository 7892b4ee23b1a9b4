"""Who hunts whom under ``assignment: auto``: own UAVs matched to enemies from the snapshot.

Intercept times. For UAV i at O_i with heading ψ_i and enemy j at p_j moving at v_j, the time to
strike is estimated as the time to turn onto the bearing of the intercept point plus the first
time a UAV flying straight from O_i can have the enemy within strike range R (``intercept.py``,
the aim the planner flies):

    τ_ij = |wrap(bearing(O_i -> p_j(τ*)) - ψ_i)| / ω + τ*,
    τ* = min{τ : |p_j(τ) - O_i| <= V τ + R}

with ω the turn rate (a fixed-wing pointed away needs 15 s at 12 deg/s before it closes at all).
No root within the look-ahead H: τ* = H + |p_j - O_i| / V (later than any reachable one).

The engagement's bound. An assignment a (UAV -> enemy) is scored lexicographically by

    B(a) = max_j min_{i: a(i)=j} τ_ij     (the latest intercept over the swarm)
    S(a) = Σ_i τ_{i,a(i)}                 (then their sum)

With n UAVs and m candidate enemies, k = min(n, m) of them are first matched one to one
minimising (B, S): the bottleneck θ* is the least entry θ of τ for which a full matching of k
pairs exists among the entries <= θ (binary search over the sorted distinct entries; a
matching exists iff ``linear_sum_assignment`` on τ with the entries > θ raised to
Β = 1 + k max τ picks none of them: any matching using one costs >= Β, one within θ less);
then the min-sum matching on that masked matrix is the least S among matchings with B = θ*.
Min-sum alone is not enough: for τ = [[1, 5], [5, 8]] it picks 1 + 8 (B = 8) over 5 + 5 (B = 5).

More UAVs than enemies (n > m): the n - m spare UAVs also hunt, one at a time each the enemy
whose best intercept is latest, by the spare that reaches it first, up to MAX_HUNTERS (3) on
an enemy. They do not hold while there is room: the bound is a min over an enemy's hunters, so
a second hunter on the latest one can only bring the end of the engagement forward, and it is
there when the first hunter is lost or blocked. Spares beyond that hold: measured on random
8 v 10 engagements under auto, six UAVs on the last enemy broke d_min among themselves and
ran out of the area around it. Their separation is the planner's (eq. 6), as for any pair.
Fewer UAVs than enemies (n < m): the k UAVs take k enemies; a UAV whose target is struck is free
again, and the next solve (a strike is an event) gives it one of those left.

Who is in the pool: commanded UAVs (heard and flying their mission: the planner never assigns
a vehicle it does not command) that are not pinned (``own[i].target`` named in the file: the
UAV keeps it until it is struck). Candidates: live enemies whose track is not lost and that no
commanded pinned UAV hunts. A coasting (silent) track stays a candidate at its flown-on
position: silence is unknown, not gone, and is never taken for a strike. A lost track is
deprioritised: left out of the matching (a UAV aimed at it could only hold), but never struck,
and a UAV with no other candidate keeps it.

Committed UAVs. A UAV closing on its target, near enough that the target could come within its
threat radius r before the UAV could turn away (within ``escape_s``, at the closing rate ċ):

    d_ij - ċ_ij escape_s <= r

keeps that target, outside the matching, like a pinned one. Taken off it, its target is at
once a threat it is inside the escape reach of (the planner judges every live enemy but a
UAV's own target as one): measured, a reassignment 4 km from an oncoming target broke the
missile tier in the next plan and lost the UAV 4.5 s later.

When: solved again on an event (the pool or the candidates changed: a strike, a loss, a track
gained or lost, a UAV silent, taken or given back by the operator; or a UAV's current target is
no longer a candidate), and otherwise adopted only if it gains more than ``reassign_gain_s`` on
B, or ties B and gains that much on S: the intercept estimates wobble with every turn, and a
swap costs a turn.

Pure: no I/O, no clock. The current assignment is read from the snapshot (``OwnState.target``,
what the snapshot's maker last handed the vehicles), so a fresh planner takes over the flown
one; only the last event signature is kept here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from planner_service.planning.equal_step import FloatArray
from planner_service.planning.intercept import first_reach, predicted_position
from planner_service.planning.snapshot import TRACK_LOST, EnemyState, OwnState, Snapshot

HORIZON_S = 600.0
"""Look-ahead of the intercept times: longer than any engagement (max_time_s is 300 s)."""
TIE_S = 1e-6
MAX_HUNTERS = 3
"""Hunters on one enemy at most (module docstring): a second one is there when the first is
lost or blocked; more crowd the target, where they must keep d_min from each other. Three,
not two: the paper's engagement with UAV1 shot down ends with three UAVs on the last enemy,
and holding the third broke eq. 1 in more plans (seeds 1-20: 23 plans in 4 seeds, against 2
in 2 with three hunters)."""

Pair = tuple[int, int]


@dataclass(frozen=True)
class Assignment:
    """The assignment the cycle plans with, and why it is the one."""

    targets: tuple[tuple[str, str], ...]  # (UAV, enemy) for every UAV with a target
    pinned: tuple[str, ...]  # UAVs keeping their named target
    bound_s: float | None  # B of the pool's assignment (None: nothing to match)
    total_s: float | None  # S
    reason: str  # "event" | "gain" | "kept" | "none"
    committed: tuple[str, ...] = ()  # UAVs kept on the target closing on them (docstring)

    def target_of(self, uav_id: str) -> str | None:
        return next((e for u, e in self.targets if u == uav_id), None)


def bottleneck_pairs(times: FloatArray) -> list[Pair]:
    """The k = min(n, m) one-to-one pairs minimising (B, S) (module docstring)."""
    n, m = times.shape
    if n == 0 or m == 0:
        return []
    values = np.unique(times)
    lo, hi = 0, len(values) - 1  # the largest entry always admits a full matching
    while lo < hi:
        mid = (lo + hi) // 2
        if _within(times, float(values[mid])) is not None:
            hi = mid
        else:
            lo = mid + 1
    pairs = _within(times, float(values[lo]))
    assert pairs is not None
    return pairs


def _within(times: FloatArray, theta: float) -> list[Pair] | None:
    """The min-sum full matching using only entries <= θ, or None when there is none."""
    # Imported here, not at the top: rhc.py imports this module, and scipy brings its own
    # OpenBLAS (a thread pool per process, seconds of import under load) into every planning
    # process and the daemon, which under fixed never match anything.
    from scipy.optimize import linear_sum_assignment

    k = min(times.shape)
    big = 1.0 + k * float(times.max())
    masked = np.where(times <= theta, times, big)
    rows, cols = linear_sum_assignment(masked)
    if np.any(masked[rows, cols] >= big):
        return None
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True)]


def with_spares(times: FloatArray, pairs: Sequence[Pair]) -> list[Pair]:
    """The unmatched UAVs (n > m) added one by one to the enemy whose best intercept is
    latest, each time the spare that reaches it first; at most MAX_HUNTERS on an enemy, the
    spares left over hold."""
    out = list(pairs)
    spare = sorted(set(range(times.shape[0])) - {i for i, _ in pairs})
    best = {j: float(times[i, j]) for i, j in pairs}
    hunters = dict.fromkeys(best, 1)
    while spare and best:
        latest = max(best, key=lambda j: (best[j], -j))
        i = min(spare, key=lambda r: (float(times[r, latest]), r))
        spare.remove(i)
        out.append((i, latest))
        best[latest] = min(best[latest], float(times[i, latest]))
        hunters[latest] += 1
        if hunters[latest] >= MAX_HUNTERS:
            del best[latest]
    return out


def score(times: FloatArray, pairs: Sequence[Pair]) -> tuple[float, float]:
    """(B, S) of an assignment given as pairs (module docstring)."""
    best: dict[int, float] = {}
    for i, j in pairs:
        best[j] = min(best.get(j, math.inf), float(times[i, j]))
    return (max(best.values(), default=0.0), sum(float(times[i, j]) for i, j in pairs))


def solve(times: FloatArray) -> list[Pair]:
    """The bottleneck-then-sum assignment, spares included."""
    return with_spares(times, bottleneck_pairs(times))


def better(current: tuple[float, float], best: tuple[float, float], gain_s: float) -> bool:
    """Worth a reassignment: B gains more than the hysteresis, or ties and S does."""
    d_bound, d_total = current[0] - best[0], current[1] - best[1]
    return d_bound > gain_s or (abs(d_bound) <= TIE_S and d_total > gain_s)


def intercept_times(
    own: Sequence[OwnState],
    enemies: Sequence[EnemyState],
    speed_kmps: float,
    reach_km: float,
    half_width_km: float,
    turn_rate_rps: float,
) -> FloatArray:
    """τ_ij (module docstring), (len(own), len(enemies)) seconds."""
    out = np.empty((len(own), len(enemies)))
    for i, u in enumerate(own):
        for j, e in enumerate(enemies):
            out[i, j] = _intercept_time(u, e, speed_kmps, reach_km, half_width_km, turn_rate_rps)
    return out


def _intercept_time(
    u: OwnState,
    e: EnemyState,
    speed_kmps: float,
    reach_km: float,
    half_width_km: float,
    turn_rate_rps: float,
) -> float:
    origin, pos, vel = (u.x_km, u.y_km), (e.x_km, e.y_km), (e.vx_kmps, e.vy_kmps)
    tau = first_reach(origin, pos, vel, speed_kmps, reach_km, half_width_km, HORIZON_S)
    if tau is None:
        return HORIZON_S + math.hypot(e.x_km - u.x_km, e.y_km - u.y_km) / speed_kmps
    if tau == 0.0:
        return 0.0
    px, py = predicted_position(pos, vel, np.array(tau), half_width_km)
    bearing = math.atan2(float(py) - u.y_km, float(px) - u.x_km)
    turn = abs((bearing - u.heading_rad + math.pi) % (2.0 * math.pi) - math.pi)
    return turn / turn_rate_rps + tau


@dataclass(frozen=True)
class Signature:
    """What an event changes: who can be assigned, and to what."""

    pool: frozenset[str]
    candidates: frozenset[str]


class Assigner:
    """Rewrites each snapshot's targets to the current auto assignment (module docstring)."""

    def __init__(
        self,
        pins: dict[str, str],
        gain_s: float,
        speed_kmps: float,
        reach_km: float,
        half_width_km: float,
        turn_rate_dps: float,
        threat_km: float = 0.0,
        escape_s: float = 0.0,
    ) -> None:
        self.pins = {u: t for u, t in pins.items() if t}
        self.threat_km = threat_km  # r, with the planner's margin (0: nobody is committed)
        self.escape_s = escape_s
        self.gain_s = gain_s
        self.speed_kmps = speed_kmps
        self.reach_km = reach_km
        self.half_width_km = half_width_km
        self.turn_rate_rps = math.radians(turn_rate_dps)
        self.signature: Signature | None = None
        self.last: Assignment | None = None

    def assign(self, snapshot: Snapshot) -> tuple[Snapshot, Assignment]:
        """The snapshot with every commanded UAV's target (and done flag) as assigned now."""
        by_id = {e.id: e for e in snapshot.enemies}
        pinned = [u for u in snapshot.own if u.commanded and self._pinned_live(u, by_id)]
        held = {self.pins[u.id] for u in pinned}
        pool = [u for u in snapshot.own if u.commanded and u not in pinned]
        candidates = [
            e for e in snapshot.enemies if e.alive and e.track != TRACK_LOST and e.id not in held
        ]
        signature = Signature(frozenset(u.id for u in pool), frozenset(e.id for e in candidates))
        committed = [u for u in pool if self._committed(u, by_id)]
        kept = {u.target for u in committed}
        chosen, bound, total, reason = self._choose(
            [u for u in pool if u not in committed],
            [e for e in candidates if e.id not in kept],
            signature,
        )
        self.signature = signature
        targets = {u.id: self.pins[u.id] for u in pinned}
        targets.update({u.id: u.target for u in committed})
        targets.update(chosen)
        targets.update(_over_the_cap(pool, targets))
        own = tuple(_retarget(u, targets.get(u.id)) for u in snapshot.own)
        assignment = Assignment(
            targets=tuple((u.id, targets.get(u.id, u.target)) for u in own if
                          targets.get(u.id, u.target)),
            pinned=tuple(u.id for u in pinned),
            bound_s=bound,
            total_s=total,
            reason=reason,
            committed=tuple(u.id for u in committed),
        )  # fmt: skip
        self.last = assignment
        return replace(snapshot, own=own), assignment

    def _pinned_live(self, u: OwnState, by_id: dict[str, EnemyState]) -> bool:
        """Keeps its named target: named, and that target not struck (lost tracks included:
        a fixed target stays fixed, and its UAV holds as under fixed)."""
        pin = self.pins.get(u.id)
        return pin is not None and pin in by_id and by_id[pin].alive

    def _committed(self, u: OwnState, by_id: dict[str, EnemyState]) -> bool:
        """Closing on its live, tracked target so near that, taken off it, the target could be
        within the threat radius before the UAV turned away (module docstring)."""
        e = by_id.get(u.target)
        if e is None or not e.alive or e.track == TRACK_LOST or u.done:
            return False
        rx, ry = e.x_km - u.x_km, e.y_km - u.y_km
        d = math.hypot(rx, ry)
        vx = e.vx_kmps - self.speed_kmps * math.cos(u.heading_rad)
        vy = e.vy_kmps - self.speed_kmps * math.sin(u.heading_rad)
        closing = -(rx * vx + ry * vy) / max(d, 1e-9)
        return d - max(closing, 0.0) * self.escape_s <= self.threat_km

    def _choose(
        self, pool: list[OwnState], candidates: list[EnemyState], signature: Signature
    ) -> tuple[dict[str, str], float | None, float | None, str]:
        if not pool or not candidates:
            return {}, None, None, "none"
        times = intercept_times(pool, candidates, self.speed_kmps, self.reach_km,
                                self.half_width_km, self.turn_rate_rps)  # fmt: skip
        best = solve(times)
        best_score = score(times, best)
        index = {e.id: j for j, e in enumerate(candidates)}
        current = [(i, index[u.target]) for i, u in enumerate(pool) if u.target in index]
        event = signature != self.signature or len(current) < len(best)
        if not event:
            current_score = score(times, current)
            if not better(current_score, best_score, self.gain_s):
                return _named(pool, candidates, current), *current_score, "kept"
        return _named(pool, candidates, best), *best_score, "event" if event else "gain"


def _over_the_cap(pool: Sequence[OwnState], targets: dict[str, str]) -> dict[str, str]:
    """Pool UAVs the solve gave nothing (no candidate left) that would stay on an enemy
    already hunted by MAX_HUNTERS: they hold ("") instead of crowding it."""
    count: dict[str, int] = {}
    for t in targets.values():
        count[t] = count.get(t, 0) + 1
    out = {}
    for u in pool:
        if u.id in targets or not u.target:
            continue
        if count.get(u.target, 0) >= MAX_HUNTERS:
            out[u.id] = ""
        else:
            count[u.target] = count.get(u.target, 0) + 1
    return out


def _named(
    pool: Sequence[OwnState], candidates: Sequence[EnemyState], pairs: Sequence[Pair]
) -> dict[str, str]:
    return {pool[i].id: candidates[j].id for i, j in pairs}


def _retarget(u: OwnState, target: str | None) -> OwnState:
    """A UAV given a new target is hunting again (its strike on the old one is behind it)."""
    if target is None or target == u.target:
        return u
    return replace(u, target=target, done=False)
