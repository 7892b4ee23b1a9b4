"""Random engagement scenarios: ``python -m bench.scenarios --count N --seed S --out DIR``.

Writes N scenario files that ``swarm_common.scenario.load_scenario`` accepts, each a geometry the
paper's symmetric Table 1 never shows: 2 to 8 own UAVs, as many assigned enemies plus 0 to 3
unassigned ones (threats that are never struck), areas of 20 to 40 km, random headings, the
own UAVs near one edge or anywhere, and in half of the files crossing assignments (the own UAVs
ordered along one axis hunt targets ordered the other way, so their paths must cross). The rules
are the paper's. The same seed writes the same files.

With ``--no-fly``, each file also gets 0 to 3 exclusion zones (``no_fly:``): circles of 0.8 to
2 km, and star-shaped polygons of 5 to 8 vertices, convex (one radius) or not (radii from half
to all of it), each centre inside the area and every zone ``ZONE_CLEAR_KM`` or more from every
own UAV's start. Zones are drawn from a stream of their own (the seed, the file's index), so the
layouts are those of the same seed without the option.

A scenario is only written if it is fair: no own UAV starts within ``MIN_OWN_ENEMY_KM`` of an
enemy (inside 2 km it would be lost at t = 0, inside 3 km it would start in a threat radius) or
within ``MIN_OWN_OWN_KM`` of another own UAV, and every aircraft starts ``EDGE_MARGIN_KM`` or more
inside the area, so that a UAV heading straight out can still turn back inside it.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from swarm_common.scenario import load_scenario

MIN_OWN_ENEMY_KM = 6.0
MIN_OWN_OWN_KM = 2.5
EDGE_MARGIN_KM = 1.5
NEAR_EDGE_DEPTH_KM = 3.0  # "near an edge": within this of it (and EDGE_MARGIN_KM inside)
ORIGIN = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}
RULES = {
    "max_yaw_deg": 30.0,
    "min_segment_km": 0.5,
    "threat_radius_km": 3.0,
    "enemy_missile_range_km": 2.0,
    "strike_range_km": 3.0,
    "min_separation_km": 1.0,
}
TRIES = 200
ZONE_CLEAR_KM = 3.0
"""Every zone this far or more from every own UAV's start: a UAV heading straight at one can
still turn away (a reversal takes 2R = 1.9 km at 200 m/s and 12 deg/s)."""
ZONE_STREAM = 0x20F1


@dataclass(frozen=True)
class Layout:
    half_km: float
    own: np.ndarray  # (N, 2) km
    own_heading_deg: np.ndarray
    enemies: np.ndarray  # (K, 2) km
    enemy_heading_deg: np.ndarray
    targets: list[int]  # own i hunts enemy targets[i]
    placement: str  # "edge" | "anywhere"
    crossing: bool


def random_layout(rng: np.random.Generator) -> Layout:
    """One fair layout: rejection-sampled until every distance rule holds."""
    for _ in range(TRIES):
        n_own = int(rng.integers(2, 9))
        n_enemy = n_own + int(rng.integers(0, 4))
        half = float(rng.uniform(10.0, 20.0))
        placement = "edge" if rng.random() < 0.5 else "anywhere"
        own = _own_positions(rng, n_own, half, placement)
        if own is None:
            continue
        enemies = _enemy_positions(rng, n_enemy, half, own)
        if enemies is None:
            continue
        crossing = bool(rng.random() < 0.5)
        targets = _assignment(rng, own, enemies, crossing)
        return Layout(
            half_km=half,
            own=own,
            own_heading_deg=rng.uniform(-180.0, 180.0, n_own),
            enemies=enemies,
            enemy_heading_deg=rng.uniform(-180.0, 180.0, n_enemy),
            targets=targets,
            placement=placement,
            crossing=crossing,
        )
    raise RuntimeError("no fair layout found; the distance rules are too tight")


def _own_positions(
    rng: np.random.Generator, n: int, half: float, placement: str
) -> np.ndarray | None:
    inner = half - EDGE_MARGIN_KM
    points: list[np.ndarray] = []
    edge = int(rng.integers(4))  # 0 west, 1 east, 2 south, 3 north
    for _ in range(TRIES):
        if placement == "edge":
            along = rng.uniform(-inner, inner)
            depth = inner - rng.uniform(0.0, NEAR_EDGE_DEPTH_KM - EDGE_MARGIN_KM)
            sign = -1.0 if edge in (0, 2) else 1.0
            p = np.array([sign * depth, along]) if edge < 2 else np.array([along, sign * depth])
        else:
            p = rng.uniform(-inner, inner, 2)
        if all(np.hypot(*(p - q)) >= MIN_OWN_OWN_KM for q in points):
            points.append(p)
            if len(points) == n:
                return np.array(points)
    return None


def _enemy_positions(
    rng: np.random.Generator, n: int, half: float, own: np.ndarray
) -> np.ndarray | None:
    inner = half - EDGE_MARGIN_KM
    points: list[np.ndarray] = []
    for _ in range(TRIES * 5):
        p = rng.uniform(-inner, inner, 2)
        if np.min(np.hypot(*(own - p).T)) >= MIN_OWN_ENEMY_KM:
            points.append(p)
            if len(points) == n:
                return np.array(points)
    return None


def _assignment(
    rng: np.random.Generator, own: np.ndarray, enemies: np.ndarray, crossing: bool
) -> list[int]:
    """Own i -> enemy index. Crossing: own sorted along the axis they spread most on, the chosen
    targets sorted the opposite way along it, so neighbouring UAVs swap sides."""
    chosen = rng.choice(len(enemies), size=len(own), replace=False)
    if not crossing:
        return [int(j) for j in chosen]
    axis = int(np.argmax(np.ptp(own, axis=0)))
    own_order = np.argsort(own[:, axis])
    target_order = chosen[np.argsort(-enemies[chosen, axis])]
    targets = [0] * len(own)
    for i, j in zip(own_order, target_order, strict=True):
        targets[int(i)] = int(j)
    return targets


def random_zones(rng: np.random.Generator, layout: Layout) -> list[dict[str, object]]:
    """0 to 3 exclusion zones clear of the own UAVs' starts (module docstring), as ``no_fly:``
    items."""
    inner = layout.half_km - EDGE_MARGIN_KM
    zones: list[dict[str, object]] = []
    wanted = int(rng.integers(0, 4))
    for _ in range(TRIES):
        if len(zones) == wanted:
            break
        centre = rng.uniform(-inner, inner, 2)
        size = float(rng.uniform(0.8, 2.0))
        kind = rng.integers(3)  # circle, convex polygon, non-convex polygon
        if kind == 0:
            ring = None
            reach = size
        else:
            n = int(rng.integers(5, 9))
            angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
            radii = np.full(n, size) if kind == 1 else size * rng.uniform(0.5, 1.0, n)
            if kind == 2:
                radii[int(rng.integers(n))] = 0.4 * size  # at least one deep notch
            ring = centre + np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
            reach = float(radii.max())
        if np.min(np.hypot(*(layout.own - centre).T)) < reach + ZONE_CLEAR_KM:
            continue
        if ring is None:
            zones.append({"circle": {"x_km": round(float(centre[0]), 3),
                                     "y_km": round(float(centre[1]), 3),
                                     "radius_km": round(size, 3)}})  # fmt: skip
        else:
            zones.append({"polygon": [[round(float(x), 3), round(float(y), 3)] for x, y in ring]})
    return zones


def scenario_document(layout: Layout, name: str) -> dict[str, object]:
    """The YAML mapping of one scenario (the shape ``load_scenario`` reads)."""
    own = [
        {
            "id": f"UAV{i}",
            "sysid": i + 1,
            "x_km": round(float(p[0]), 3),
            "y_km": round(float(p[1]), 3),
            "heading_deg": round(float(h), 1),
            "target": f"ENEMY{layout.targets[i]}",
        }
        for i, (p, h) in enumerate(zip(layout.own, layout.own_heading_deg, strict=True))
    ]
    enemies = [
        {
            "id": f"ENEMY{j}",
            "sysid": 101 + j,
            "icao": 0xE0A001 + j,
            "callsign": f"ENEMY{j}",
            "x_km": round(float(p[0]), 3),
            "y_km": round(float(p[1]), 3),
            "heading_deg": round(float(h), 1),
        }
        for j, (p, h) in enumerate(zip(layout.enemies, layout.enemy_heading_deg, strict=True))
    ]
    return {
        "name": name,
        "area_half_width_km": round(layout.half_km, 3),
        "speed_mps": 200.0,
        "altitude_m": 1000.0,
        # Larger areas take longer to cross, and a target running away at equal speed is only
        # caught after it turns: 30 s per km of half-width (the paper's 10 km: 300 s).
        "max_time_s": round(30.0 * layout.half_km),
        "origin": dict(ORIGIN),
        "rules": dict(RULES),
        "enemy_patrol": {"course_change_s": 50.0},
        "own": own,
        "enemies": enemies,
    }


def write_corpus(count: int, seed: int, out: Path, no_fly: bool = False) -> list[Path]:
    """Write ``count`` scenarios to ``out`` (created); returns their paths. ``no_fly``: with
    random exclusion zones (module docstring)."""
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    width = max(3, len(str(count - 1)))
    paths = []
    for k in range(count):
        layout = random_layout(rng)
        name = f"gen-s{seed}-{k:0{width}d}"
        doc = scenario_document(layout, name)
        stream = np.random.default_rng([seed, k, ZONE_STREAM])
        zones = random_zones(stream, layout) if no_fly else []
        if zones:
            doc["no_fly"] = zones
        comment = (
            f"# bench.scenarios --seed {seed}: {len(layout.own)} v {len(layout.enemies)} "
            f"({len(layout.enemies) - len(layout.own)} unassigned), {2 * layout.half_km:.1f} km "
            f"area, own {layout.placement}, {'crossing' if layout.crossing else 'random'} "
            "assignment" + (f", {len(zones)} no-fly zones" if no_fly else "") + "\n"
        )
        path = out / f"{name}.yaml"
        path.write_text(comment + yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
        load_scenario(path)  # every file written is one the loader accepts
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m bench.scenarios",
        description="Write random, fair engagement scenarios (deterministic per seed).",
    )
    p.add_argument("--count", type=int, required=True, help="how many scenario files")
    p.add_argument("--seed", type=int, required=True, help="seed of the generator")
    p.add_argument("--out", type=Path, required=True, help="directory to write them to")
    p.add_argument("--no-fly", action="store_true",
                   help="add 0-3 random exclusion zones (circles, polygons) clear of the starts")
    args = p.parse_args(argv)
    if args.count < 1:
        p.error("--count must be >= 1")
    paths = write_corpus(args.count, args.seed, args.out, args.no_fly)
    print(f"wrote {len(paths)} scenarios to {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
