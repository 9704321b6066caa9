"""Shared scenes for the perception tests: worlds, robot paths and the scans along them."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sim.lidar import Lidar, LidarPattern, LidarScan, yaw_rotation
from sim.perception_bench import obstacle_cells  # noqa: F401  (ground truth, one definition)
from worlds.generators import make_world
from worlds.terrain import World

SENSOR_HEIGHT = 0.6


@lru_cache(maxsize=4)
def lunar(seed: int = 0) -> World:
    """The ESRIC-sized lunar world (cached: generation takes ~0.2 s)."""
    return make_world("lunar", seed)


def polyline(waypoints: list[tuple[float, float]], spacing: float = 0.5) -> np.ndarray:
    """Points every ``spacing`` metres along a polyline, (N, 2)."""
    out = []
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(int(np.ceil(np.linalg.norm(b - a) / spacing)), 1)
        out.append(a + (b - a) * (np.arange(n)[:, None] / n))
    out.append(np.asarray(waypoints[-1], float)[None])
    return np.concatenate(out)


def scans_along(
    world: World,
    path: np.ndarray,
    seed: int = 0,
    pattern: LidarPattern | None = None,
) -> list[LidarScan]:
    """One scan per path point, sensor 0.6 m above ground, heading along the path."""
    lidar = Lidar(world, pattern or LidarPattern())
    rng = np.random.default_rng(seed)
    scans = []
    for i, (x, y) in enumerate(path):
        d = path[min(i + 1, len(path) - 1)] - path[max(i - 1, 0)]
        yaw = float(np.arctan2(d[1], d[0]))
        o = np.array([x, y, world.ground_height(x, y) + SENSOR_HEIGHT])
        scans.append(lidar.scan(o, yaw_rotation(yaw), rng, time=0.5 * i))
    return scans


def physics_spec(terrain: str = "flat", seed: int = 0) -> tuple[object, World]:
    """A fresh ``MjSpec`` with the mission scene's contact options (docs/design.md §4.1:
    2 ms implicitfast, elliptic cones, impratio 10) and a terrain, for the physics tests of
    one robot; (spec, world)."""
    import mujoco

    from worlds.generators import make_terrain
    from worlds.mujoco_terrain import add_terrain

    world = make_terrain(terrain, seed)
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    add_terrain(spec, world)
    return spec, world
