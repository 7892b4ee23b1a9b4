"""One cycle's problem split where UAVs cannot interact (large swarms), and put back together.

The swarm couples only through pairs of planned UAVs: eq. 6's separation constraint, over the
pairs the separation broad phase keeps (``HorizonProblem.pairs``: two UAVs now further apart
than d_min + 2 V H cannot close to d_min within the look-ahead H, whatever the plan), and eq.
13's spread cost, over every pair. Every other term of eq. 9 and every other constraint is a sum
over UAVs of what that UAV's own path does (its turns and segments, the discs, the fixed tracks,
the area). So over the connected components g of the broad phase's pair graph, tier by tier

    V = Σ_g V_g   and   F = Σ_g F_g + w_d Σ_{v, u in different components} Σ_i d_min / d_vui:

every constraint splits exactly, and the cost up to eq. 13's terms between UAVs that cannot
meet within the look-ahead (a soft incentive to spread, small at 13 km and more), which the
components leave out. A component is searched alone, in D_g = N_g m dimensions instead of
D = N m, with its own ranking, so one UAV's unavoidable threat no longer decides the selection
of every other UAV's offsets.

Budget. Table 2's budget (n fireflies, t_max iterations) is the paper's for its 4 UAVs, D = 16.
A component of dimension D_g gets n_g = n s fireflies with s = sqrt(D_g / 16), never fewer than
``MIN_POPULATION`` (nor than n), and t_max,g = t_max max(s, 1) iterations: a larger component
gets both (its evaluations grow as D_g, the paper's number per dimension), a smaller one keeps
the paper's iterations, which cost little more once components are searched side by side and
which the turn limit needs (at t_max s the paper's 20 seeds had 15 turn-infeasible plans, 6 of
them with a feasible plan a 10x search finds, against 10 and 4 with the joint search).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from planner_service.planning.equal_step import EqualStepFrame, FloatArray
from planner_service.planning.firefly import FireflySettings, OptimResult
from planner_service.planning.problem import Discs, HorizonProblem

REFERENCE_UAVS = 4
"""The paper's swarm (Table 1): the size Table 2's budget was set for."""
MIN_POPULATION = 20


def interaction_groups(problem: HorizonProblem) -> tuple[np.ndarray, ...]:
    """The connected components of the broad phase's pair graph: planned-UAV indices, each
    sorted, the components in the order of their first UAV."""
    parent = list(range(problem.n_uavs))

    def root(v: int) -> int:
        while parent[v] != v:
            parent[v] = parent[parent[v]]
            v = parent[v]
        return v

    for a, b in zip(*problem.pairs, strict=True):
        ra, rb = root(int(a)), root(int(b))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([root(v) for v in range(problem.n_uavs)], dtype=int)
    return tuple(np.flatnonzero(roots == r) for r in np.unique(roots))


def subproblem(
    problem: HorizonProblem, members: np.ndarray, group_of: np.ndarray | None = None
) -> HorizonProblem:
    """The part of ``problem`` that concerns the planned UAVs ``members``: their frame rows,
    headings, discs, strike targets and airspaces (no-fly zones); the fixed tracks (aircraft
    not planned) stay, and the broad phases run again on the part. ``group_of``: the part's
    UAVs' subproblems, when several independent ones are searched together on it."""
    f = problem.frame
    rows = np.asarray(members, dtype=int)
    frame = EqualStepFrame(
        f.origin[rows], f.target[rows], f.cos[rows], f.sin[rows], f.along[rows], f.active[rows]
    )
    d = problem.discs
    discs = Discs(d.pos, d.vel, d.missile_km, d.keepout_km, d.threat_km, d.mask[rows])
    strike = None if problem.strike_target is None else problem.strike_target[rows]
    held = problem.held[rows]  # the part's UAVs keep their own airspaces
    return replace(problem, frame=frame, heading_rad=problem.heading_rad[rows], discs=discs,
                   strike_target=strike, group_of=group_of, airspace_mask=held)  # fmt: skip


def group_settings(settings: FireflySettings, dimension: int, m: int) -> FireflySettings:
    """The budget of a component of ``dimension`` D_g (see the module docstring)."""
    scale = math.sqrt(dimension / float(REFERENCE_UAVS * m))
    n, t_max = settings.population, settings.iterations
    return replace(
        settings,
        population=max(min(MIN_POPULATION, n), round(n * scale)),
        iterations=round(t_max * max(scale, 1.0)),
    )


def combined_result(
    parts: Sequence[tuple[np.ndarray, OptimResult]], n_uavs: int, m: int
) -> OptimResult:
    """The components' results as one for the whole swarm: each block of offsets in its UAVs'
    places, cost and every tier summed (module docstring), evaluations summed, and the
    best-so-far histories summed (a shorter one held at its last value)."""
    x = np.zeros((n_uavs, m))
    for members, r in parts:
        x[members] = r.x.reshape(len(members), m)
    length = max(len(r.history_cost) for _, r in parts)

    def history(values: Sequence[FloatArray]) -> FloatArray:
        return np.sum([np.pad(v, (0, length - len(v)), mode="edge") for v in values], axis=0)

    results = [r for _, r in parts]
    return OptimResult(
        x=x.ravel(),
        cost=float(sum(r.cost for r in results)),
        violation=np.sum([r.violation for r in results], axis=0),
        evaluations=sum(r.evaluations for r in results),
        history_cost=history([r.history_cost for r in results]),
        history_violation=history([r.history_violation for r in results]),
        reinitialised=sum(r.reinitialised for r in results),
        iterations=max(r.iterations for r in results),
        cut_short=any(r.cut_short for r in results),
    )
