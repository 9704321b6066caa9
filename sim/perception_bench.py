"""Perception benchmark on the ESRIC-sized lunar world: lidar, mapping, rocks, planning.

``bench_perception()`` drives one robot's sensor over a lawnmower path across the arena
(2 Hz scans at 1 m/s: one scan every 0.5 m, sensor 0.6 m above ground) and measures every
stage of the perception stack on the way, plus its accuracy against ground truth:

* ``rays_per_s``, ``scan_ms`` — the default lidar pattern (16×180, 7 m);
* ``map_update_ms`` — one scan into the 0.2 m map, traversability included;
* ``map_rms_m`` — height error on observed ground cells (``map_rms_obstacle_m``: cells
  on or next to rocks/structures, scored apart);
* ``recall``, ``false_positives_per_100m2`` — rock candidates vs rocks ≥ 0.2 m within 5 m
  of the path (crater rims, habitat and lander included);
* ``plan_ms`` — a distance field plus path over the whole arena on a 0.25 m grid;
* and the budget: ms per simulated second for 3 robots, and its share of a loop at 12×.

Run: ``python -m sim.perception_bench``.
"""

from __future__ import annotations

import json
import time

import numpy as np

from autonomy.frontiers import find_targets
from autonomy.mapping import GridMap, GridSpec
from autonomy.mapshare import MapShare
from autonomy.pathplan import GridPathCost, distance_field
from autonomy.rocks import RockTracker, evaluate_candidates
from autonomy.seeding import stream
from sim.lidar import Lidar, LidarPattern, yaw_rotation
from sim.perception_budget import Timer, budget_ms_per_sim_s, loop_share
from worlds.generators import make_world
from worlds.terrain import World

SENSOR_HEIGHT = 0.6


def lawnmower(world: World, spacing: float = 7.0, step: float = 0.5) -> np.ndarray:
    """A boustrophedon path over the arena's bounding box, ``step`` apart, (N, 2)."""
    poly = world.arena_polygon()
    x0, y0 = poly.min(axis=0) + 2.5
    x1, y1 = poly.max(axis=0) - 2.5
    pts = []
    for k, y in enumerate(np.arange(y0, y1 + 1e-9, spacing)):
        xs = np.arange(x0, x1 + 1e-9, step)
        pts.append(np.stack([xs if k % 2 == 0 else xs[::-1], np.full(xs.size, y)], axis=1))
        if y + spacing <= y1 + 1e-9:  # the turn to the next lane
            ys = np.arange(y + step, y + spacing, step)
            xe = xs[-1] if k % 2 == 0 else xs[0]
            pts.append(np.stack([np.full(ys.size, xe), ys], axis=1))
    return np.concatenate(pts)


def obstacle_cells(world: World, x: np.ndarray, y: np.ndarray, margin: float) -> np.ndarray:
    """Cells (centres x, y) on or within ``margin`` of a rock or a structure (ground truth)."""
    near = np.zeros(x.shape, dtype=bool)
    for r in world.rocks:
        near |= np.hypot(x - r.center[0], y - r.center[1]) < r.radius + margin
    for s in world.structures:
        c, sn = np.cos(s.yaw), np.sin(s.yaw)
        dx, dy = x - s.center[0], y - s.center[1]
        u, v = c * dx + sn * dy, -sn * dx + c * dy
        near |= (np.abs(u) < s.half_size[0] + margin) & (np.abs(v) < s.half_size[1] + margin)
    return near


def bench_perception(seed: int = 0, world: World | None = None, max_scans: int | None = None) -> dict:
    """Measure the perception stack on the lunar world.

    Args:
        seed: World seed (``make_world("lunar", seed)``) and noise seed.
        world: Use this world instead.
        max_scans: Stop the drive early (tests); ``None`` covers the arena.

    Returns:
        A dict of figures (keys listed in the module docstring), JSON-serializable.
    """
    world = world or make_world("lunar", seed)
    pattern = LidarPattern()
    lidar = Lidar(world, pattern)
    rng = stream(seed, "perception_bench", "lidar")
    own = GridMap.from_bounds(world.terrain.bounds)
    share = MapShare("bench", own)
    tracker = RockTracker()
    path = lawnmower(world)
    if max_scans is not None:
        path = path[:max_scans]
    t_scan, t_map, t_rocks, t_share = Timer(), Timer(), Timer(), Timer()
    bytes_out = 0
    for i, (x, y) in enumerate(path):
        d = path[min(i + 1, len(path) - 1)] - path[max(i - 1, 0)]
        yaw = float(np.arctan2(d[1], d[0]))
        origin = np.array([x, y, world.ground_height(x, y) + SENSOR_HEIGHT])
        now = 0.5 * i
        scan = t_scan.time(lambda o=origin, yw=yaw, t=now: lidar.scan(o, yaw_rotation(yw), rng, t))
        window = t_map.time(lambda s=scan: own.insert(s.points, s.origin))
        if window is not None:
            t_rocks.time(lambda w=window, t=now: tracker.update(own, w, t))
        if i % 10 == 9:  # every 5 s: fold into the merged view and make an update
            blob = t_share.time(lambda: (share.refresh_local(), share.make_update())[1])
            bytes_out += len(blob) if blob else 0
    sim_s = 0.5 * len(path)

    # Map accuracy on ground cells, obstacle cells apart.
    xc, yc = own.spec.centers()
    err = own.elevation - world.terrain.height_at(xc, yc)
    near = obstacle_cells(world, xc, yc, own.spec.resolution)
    ground = own.observed & ~near
    obst = own.observed & near
    rms = float(np.sqrt(np.mean(err[ground] ** 2)))
    rms_obst = float(np.sqrt(np.mean(err[obst] ** 2))) if obst.any() else 0.0

    # Rock candidates.
    cands = np.array([c.xy for c in tracker.candidates]).reshape(-1, 2)
    arena = own.spec.polygon_mask(world.arena_polygon())
    area = float((own.observed & arena).sum()) * own.spec.resolution**2
    rocks = evaluate_candidates(
        cands,
        np.array([r.center[:2] for r in world.rocks]).reshape(-1, 2),
        np.array([r.radius for r in world.rocks]),
        path,
        area,
    )

    # Planning: the whole arena on a 0.25 m grid (the map's cost sampled at cell centres).
    provider = GridPathCost(share.merged)
    fine = provider.fine_cost
    spec25 = GridSpec.from_bounds(world.terrain.bounds, 0.25)
    x25, y25 = spec25.centers()
    c25 = own.sample(fine, np.stack([x25.ravel(), y25.ravel()], axis=1)).reshape(spec25.shape)
    c25 = np.where(np.isnan(c25), provider.config.unknown_cost, c25)
    start = np.asarray(world.base, dtype=np.float64)
    far = world.arena_polygon().max(axis=0) - 3.0
    t_cold = time.perf_counter()
    distance_field(c25, spec25, start)
    plan_cold = 1e3 * (time.perf_counter() - t_cold)
    t_plan = Timer()
    for _ in range(5):
        t_plan.time(lambda: distance_field(c25, spec25, start).path_to(far, 0.5))
    # What the task planner pays per cycle: one coarse field + 100 goal lookups.
    goals = stream(seed, "perception_bench", "goals").uniform(start, far, (100, 2))
    t_field = Timer()
    for k in range(5):
        share.merged.version += 1  # force a fresh field each time
        t_field.time(lambda kk=k: provider.distances(start + 0.01 * kk, goals))
    # A driven-path replan: ~15 m goal, fine grid in a window.
    t_replan = Timer()
    mid = start + np.array([12.0, 9.0])
    for _ in range(5):
        t_replan.time(lambda: provider.plan(start, mid))
    t_front = Timer()
    for _ in range(3):
        t_front.time(lambda: find_targets(share.merged, arena))

    stage = {
        "scan": t_scan.mean_ms, "map": t_map.mean_ms, "rocks": t_rocks.mean_ms,
        "field": t_field.mean_ms, "replan": t_replan.mean_ms, "frontier": t_front.mean_ms,
        "share": t_share.mean_ms,
    }
    budget = budget_ms_per_sim_s(stage, robots=3)
    total_rays = pattern.n_rays * len(t_scan.samples)
    return {
        "world": f"lunar seed {world.seed}, {world.terrain.shape[1]}x{world.terrain.shape[0]} "
        f"at {world.terrain.resolution} m, {len(world.rocks)} rocks",
        "scans": len(path),
        "rays_per_s": total_rays / max(sum(t_scan.samples), 1e-12),
        "scan_ms": t_scan.median_ms,
        "map_update_ms": t_map.mean_ms,
        "rock_detect_ms": t_rocks.mean_ms,
        "map_rms_m": rms,
        "map_rms_obstacle_m": rms_obst,
        "observed_arena_fraction": float((own.observed & arena).sum() / arena.sum()),
        "recall": rocks["recall"],
        "rocks_required": rocks["n_required"],
        "candidates": rocks["n_candidates"],
        "false_positives": rocks["n_false"],
        "false_positives_per_100m2": rocks["false_positives_per_100m2"],
        "plan_ms": t_plan.median_ms,
        "plan_ms_cold": plan_cold,
        "plan_grid_cells": int(spec25.size),
        "field_ms_coarse_100_goals": t_field.median_ms,
        "replan_ms_fine_window": t_replan.median_ms,
        "frontier_ms": t_front.median_ms,
        "share_ms": t_share.mean_ms,
        "share_bytes_per_sim_s": bytes_out / sim_s,
        "budget_ms_per_sim_s_3_robots": budget,
        "budget_share_with_physics_at_12x": loop_share(budget, 12.0),
    }


if __name__ == "__main__":
    print(json.dumps(bench_perception(), indent=2))
