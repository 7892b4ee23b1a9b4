"""This tree's planner against another revision's, alternated in one run: speed ratios.

    python -m bench.ab --base REV [--rounds 3] [--seeds 30] [--engagement-seeds 1 2] [--json PATH]

The machine is shared and its speed moves by up to 1.5x between quiet and busy periods, so a
figure is only compared with one measured beside it. REV (a commit, tag or branch) is checked
out into a temporary ``git worktree``; then, ``--rounds`` times, base and head each run the same
measurement in a fresh subprocess (same interpreter and installed packages, only the code
differs), alternating which goes first:

- ``cycle``: ``RhcPlanner(seed).step`` of the paper scenario's t = 0 snapshot, one fresh planner
  per seed (``--seeds``), median wall ms; the first step of a process (imports, JIT caches) is
  not counted;
- ``engagement``: the median plan time of an offline engagement (``run_engagement``), per seed;
- ``kernel``: one fused cost evaluation (``cost.evaluate``) of a population of 100 random plans
  (offsets uniform within the bound, seeded) of the same t = 0 snapshot, median over 200 calls
  per seed, in ms; the kernel alone, without the search around it.

Prints one line per measurement to stderr and a table of medians over the rounds and the ratio
head / base to stdout. A ratio under 1 means this tree is faster.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = "config/scenario-paper.yaml"
TIMEOUT_S = 1800.0
KINDS = ("cycle", "kernel", "engagement")

# Runs inside the measured tree, so it uses only what both old and new planners have.
PROBE = r"""
import json, sys, time, logging
logging.disable(logging.WARNING)
try:
    from planner_service.runtime import tune_for_planning
    tune_for_planning()
except ImportError:
    pass  # older trees set their process state on import
from planner_service.planning.rhc import RhcPlanner, build_problem
from planner_service.planning import cost
from planner_service.simulate import run_engagement, snapshot_of
from sim.world import World
from swarm_common.scenario import load_scenario
kind, seeds = sys.argv[1], [int(s) for s in sys.argv[2].split(",")]
sc = load_scenario(sys.argv[3])
def planner(seed):
    return RhcPlanner(sc.rules, sc.planner, sc.speed_mps, sc.area_half_width_km, seed=seed)
out = []
if kind == "cycle":
    snap = snapshot_of(World(sc, 1))
    planner(0).step(snap)  # warm-up, not counted
    for seed in seeds:
        p = planner(seed)
        t = time.perf_counter()
        p.step(snap)
        out.append((time.perf_counter() - t) * 1000.0)
elif kind == "kernel":
    import numpy as np
    snap = snapshot_of(World(sc, 1))
    problem = build_problem(snap, list(snap.own), sc.rules, sc.planner, sc.speed_mps / 1000.0,
                            sc.area_half_width_km)
    bound = sc.planner.offset_bound_km
    for seed in seeds:
        rng = np.random.default_rng(seed)
        offsets = rng.uniform(-bound, bound, size=(100, problem.n_uavs, problem.frame.m))
        cost.evaluate(problem, offsets)  # compiled and cached before timing
        calls = []
        for _ in range(200):
            t = time.perf_counter()
            cost.evaluate(problem, offsets)
            calls.append((time.perf_counter() - t) * 1000.0)
        calls.sort()
        out.append(calls[len(calls) // 2])
else:
    for seed in seeds:
        out.append(run_engagement(sc, seed=seed).plan_time_ms()["median"])
print(json.dumps(out))
"""


@dataclass(frozen=True)
class Measurement:
    tree: str  # "base" or "head"
    kind: str  # one of KINDS
    round: int
    values_ms: list[float]

    @property
    def median_ms(self) -> float:
        return statistics.median(self.values_ms)


def _measure(tree: Path, kind: str, seeds: Sequence[int]) -> list[float]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-c", PROBE, kind, ",".join(map(str, seeds)), str(tree / SCENARIO)],
        cwd=tree, env=env, capture_output=True, text=True, timeout=TIMEOUT_S, check=False,
    )  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(f"{tree}: {kind} failed:\n{done.stderr.strip()[-2000:]}")
    return [float(v) for v in json.loads(done.stdout.strip().splitlines()[-1])]


def _worktree(rev: str, into: Path) -> Path:
    tree = into / "base"
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), rev],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return tree


def run(
    base_rev: str, rounds: int, seeds: int, engagement_seeds: Sequence[int]
) -> list[Measurement]:
    results: list[Measurement] = []
    with tempfile.TemporaryDirectory(prefix="bench-ab-") as tmp:
        base = _worktree(base_rev, Path(tmp))
        try:
            for r in range(rounds):
                order = [("base", base), ("head", ROOT)]
                if r % 2:
                    order.reverse()
                for kind, kind_seeds in (
                    ("cycle", list(range(1, seeds + 1))),
                    ("kernel", list(range(1, min(seeds, 5) + 1))),
                    ("engagement", list(engagement_seeds)),
                ):
                    for name, tree in order:
                        m = Measurement(name, kind, r, _measure(tree, kind, kind_seeds))
                        print(f"round {r + 1}/{rounds} {kind:10s} {name}: median "
                              f"{m.median_ms:.1f} ms", file=sys.stderr, flush=True)  # fmt: skip
                        results.append(m)
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                check=False, capture_output=True,
            )  # fmt: skip
    return results


def table(results: Sequence[Measurement]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for kind in KINDS:
        base = statistics.median(
            m.median_ms for m in results if m.kind == kind and m.tree == "base"
        )
        head = statistics.median(
            m.median_ms for m in results if m.kind == kind and m.tree == "head"
        )
        out[kind] = {"base_ms": round(base, 2), "head_ms": round(head, 2),
                     "ratio": round(head / base, 3)}  # fmt: skip
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.ab", description=__doc__.split("\n\n")[0])
    p.add_argument("--base", required=True, help="the revision to compare with (commit, tag)")
    p.add_argument("--rounds", type=int, default=3, help="alternations of base and head")
    p.add_argument("--seeds", type=int, default=30, help="planner seeds per cycle measurement")
    p.add_argument("--engagement-seeds", type=int, nargs="+", default=[1, 2])
    p.add_argument("--json", type=Path, help="write every measurement and the table here")
    args = p.parse_args(argv)
    if args.rounds < 1 or args.seeds < 1:
        p.error("--rounds and --seeds must be at least 1")
    results = run(args.base, args.rounds, args.seeds, args.engagement_seeds)
    summary = table(results)
    print(f"{'measurement':12s} {'base ms':>9s} {'head ms':>9s} {'head/base':>9s}")
    for kind, row in summary.items():
        print(f"{kind:12s} {row['base_ms']:9.1f} {row['head_ms']:9.1f} {row['ratio']:9.3f}")
    if args.json is not None:
        doc = {"base": args.base, "table": summary, "runs": [asdict(m) for m in results]}
        args.json.write_text(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
