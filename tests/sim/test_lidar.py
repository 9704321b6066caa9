"""Lidar ray casting against analytic scenes and against MuJoCo's own rays."""

from __future__ import annotations

from functools import lru_cache

import mujoco
import numpy as np
import pytest

from sim.lidar import (
    KIND_DYNAMIC,
    KIND_ROCK,
    KIND_STRUCTURE,
    KIND_TERRAIN,
    Box,
    Lidar,
    LidarPattern,
    Sphere,
    pose_from_mount,
    terrain_height_tri,
    yaw_rotation,
)
from tests.scenes import lunar
from worlds.generators import LunarConfig
from worlds.generators import lunar as lunar_world
from worlds.terrain import HeightGrid, Rock, Structure, World

EXACT = LidarPattern(range_noise=0.0, dropout=0.0)


def flat_world(size: float = 20.0, res: float = 0.2, z: float = 0.0, **kw) -> World:
    n = int(round(size / res)) + 1
    return World("flat", 0, HeightGrid(np.full((n, n), z), res, (-size / 2, -size / 2)), **kw)


def _by_azimuth(scan) -> dict[int, float]:
    """Ranges keyed by azimuth in whole degrees [0, 360)."""
    az = np.rad2deg(np.arctan2(scan.directions[:, 1], scan.directions[:, 0]))
    keys = np.round(az).astype(int) % 360
    return dict(zip(keys.tolist(), scan.ranges.tolist(), strict=True))


def test_plane_ranges_match_geometry() -> None:
    lidar = Lidar(flat_world(), EXACT)
    h = 0.6
    scan = lidar.scan([0.3, -0.2, h], np.eye(3), np.random.default_rng(0))
    elev = np.arcsin(scan.directions[:, 2])
    down = elev < -1e-6
    expected = h / np.sin(-elev[down])
    reachable = expected <= EXACT.max_range
    assert scan.hit[down][reachable].all()
    np.testing.assert_allclose(scan.ranges[down][reachable], expected[reachable], atol=1e-3)
    assert not scan.hit[~down].any()  # level and upward rays over a plane see nothing
    np.testing.assert_allclose(scan.points[:, 2], 0.0, atol=1e-3)
    assert (scan.kind[scan.hit] == KIND_TERRAIN).all()


def test_box_at_known_distance() -> None:
    # Ground far below so only the box can be hit by level rays.
    world = flat_world(z=-50.0, structures=(Structure("wall", (4.0, 0.0, 0.0), (0.5, 2, 1)),))
    pattern = LidarPattern(channels=1, vfov=(0.0, 0.0), h_samples=360, range_noise=0, dropout=0)
    scan = Lidar(world, pattern).scan([0, 0, 0], np.eye(3), np.random.default_rng(0))
    az = np.arctan2(scan.directions[:, 1], scan.directions[:, 0])
    front = np.abs(az) < np.arctan2(2.0, 3.5) - 0.01
    np.testing.assert_allclose(scan.ranges[front], 3.5 / np.cos(az[front]), atol=1e-9)
    assert not scan.hit[np.abs(az) > np.pi / 2].any()


def test_rotated_box_and_sphere() -> None:
    world = flat_world(
        z=-50.0,
        rocks=(Rock((0.0, 5.0, 0.0), 0.5),),
        structures=(Structure("b", (-3.0, 0.0, 0.0), (0.5, 0.5, 1.0), yaw=np.pi / 4),),
    )
    pattern = LidarPattern(channels=1, vfov=(0.0, 0.0), h_samples=4, range_noise=0, dropout=0)
    scan = Lidar(world, pattern).scan([0, 0, 0], np.eye(3), np.random.default_rng(0))
    r = _by_azimuth(scan)
    assert not np.isfinite(r[0])  # +x: nothing
    assert r[90] == pytest.approx(4.5, abs=1e-9)  # +y: the sphere
    assert r[180] == pytest.approx(3.0 - 0.5 * np.sqrt(2), abs=1e-9)  # -x: the box corner
    assert not np.isfinite(r[270])
    assert sorted(scan.kind[scan.hit].tolist()) == [KIND_ROCK, KIND_STRUCTURE]


def test_dynamic_obstacles_are_per_scan() -> None:
    world = flat_world(z=-50.0)
    pattern = LidarPattern(channels=1, vfov=(0.0, 0.0), h_samples=4, range_noise=0, dropout=0)
    lidar = Lidar(world, pattern)
    rng = np.random.default_rng(0)
    other = Sphere((3.0, 0.0, 0.0), 0.4)
    body = Box((0.0, -2.0, 0.0), (0.5, 0.3, 0.2))
    with_robots = lidar.scan([0, 0, 0], np.eye(3), rng, spheres=[other], boxes=[body])
    r = _by_azimuth(with_robots)
    assert r[0] == pytest.approx(2.6)
    assert r[270] == pytest.approx(1.7)
    assert set(with_robots.kind[with_robots.hit].tolist()) == {KIND_DYNAMIC}
    assert len(with_robots.points_except(KIND_DYNAMIC)) == 0
    without = lidar.scan([0, 0, 0], np.eye(3), rng)
    assert not without.hit.any()


def test_min_and_max_range() -> None:
    world = flat_world(z=-50.0, rocks=(Rock((0.2, 0.0, 0.0), 0.05), Rock((0.0, 8.0, 0.0), 0.5)))
    pattern = LidarPattern(channels=1, vfov=(0.0, 0.0), h_samples=4, range_noise=0, dropout=0)
    scan = Lidar(world, pattern).scan([0, 0, 0], np.eye(3), np.random.default_rng(0))
    r = _by_azimuth(scan)
    assert not np.isfinite(r[0])  # 0.15 m: inside min_range (the robot's own body)
    assert not np.isfinite(r[90])  # 7.5 m: beyond max_range


def test_noise_and_dropouts_come_from_the_generator() -> None:
    world = flat_world()
    pattern = LidarPattern(range_noise=0.02, dropout=0.1)
    lidar = Lidar(world, pattern)
    a = lidar.scan([0, 0, 0.6], np.eye(3), np.random.default_rng(7))
    b = lidar.scan([0, 0, 0.6], np.eye(3), np.random.default_rng(7))
    np.testing.assert_array_equal(a.ranges, b.ranges)
    exact = Lidar(world, EXACT).scan([0, 0, 0.6], np.eye(3), np.random.default_rng(0))
    kept = a.hit & exact.hit
    err = a.ranges[kept] - exact.ranges[kept]
    assert 0.015 < err.std() < 0.025
    assert abs(err.mean()) < 0.005
    lost = 1 - a.hit.sum() / exact.hit.sum()
    assert 0.05 < lost < 0.15
    assert not (a.hit & ~exact.hit).any()


def test_pose_from_mount_pitch_looks_down() -> None:
    o, r = pose_from_mount([1, 2, 0.5], yaw_rotation(np.pi / 2), [0.3, 0, 0.1], np.deg2rad(20))
    np.testing.assert_allclose(o, [1.0, 2.3, 0.6], atol=1e-12)
    fwd = r @ np.array([1.0, 0, 0])
    assert fwd[2] == pytest.approx(-np.sin(np.deg2rad(20)))
    assert fwd[1] > 0.9  # still heading +y


def _hfield_model(grid: HeightGrid, world: World) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A MuJoCo model with the grid as a heightfield, plus the world's rocks and boxes."""
    h = grid.heights
    ny, nx = h.shape
    lo, hi = float(h.min()), float(h.max())
    spec = mujoco.MjSpec()
    sx, sy = grid.size
    spec.add_hfield(
        name="terrain", nrow=ny, ncol=nx, size=[sx / 2, sy / 2, hi - lo, 0.5],
        userdata=((h - lo) / (hi - lo)).ravel().tolist(),
    )
    cx, cy = grid.center
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain",
                            pos=[cx, cy, lo])
    for r in world.rocks:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=r.center,
                                size=[r.radius, 0, 0])
    for s in world.structures:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=s.center, size=s.half_size,
                                quat=[np.cos(s.yaw / 2), 0, 0, np.sin(s.yaw / 2)])
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def _rough_grid(seed: int, n: int = 41, res: float = 0.25) -> HeightGrid:
    rng = np.random.default_rng(seed)
    x = np.arange(n) * res
    xx, yy = np.meshgrid(x, x)
    h = 0.4 * np.sin(xx / 1.7 + rng.uniform(0, 6)) * np.cos(yy / 2.3) + rng.normal(0, 0.01, (n, n))
    return HeightGrid(h, res, (-(n - 1) * res / 2, -(n - 1) * res / 2))


def test_triangulation_matches_mujoco_vertical_rays() -> None:
    grid = _rough_grid(1)
    model, data = _hfield_model(grid, World("t", 0, grid))
    rng = np.random.default_rng(3)
    geomid = np.zeros(1, np.int32)
    pts = rng.uniform(-4.5, 4.5, (300, 2))
    ours = terrain_height_tri(grid, pts[:, 0], pts[:, 1])
    top = 5.0
    theirs = [top - mujoco.mj_ray(model, data, np.array([x, y, top]), np.array([0, 0, -1.0]),
                                  None, 1, -1, geomid) for x, y in pts]
    np.testing.assert_allclose(ours, theirs, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1])
def test_scan_agrees_with_mj_ray(seed: int) -> None:
    grid = _rough_grid(seed)
    world = World(
        "t", seed, grid,
        rocks=(Rock((2.0, 1.0, 0.1), 0.3), Rock((-1.5, -2.0, 0.0), 0.2)),
        structures=(Structure("hab", (-2.5, 2.5, 0.3), (0.6, 0.4, 0.8), 0.5),),
    )
    model, data = _hfield_model(grid, world)
    lidar = Lidar(world, EXACT)
    origin = np.array([0.2, -0.1, float(grid.height_at(0.2, -0.1)) + 0.6])
    scan = lidar.scan(origin, yaw_rotation(0.3), np.random.default_rng(0))
    geomid = np.zeros(1, np.int32)
    ref = np.array([mujoco.mj_ray(model, data, origin, d, None, 1, -1, geomid)
                    for d in scan.directions])
    ref = np.where((ref >= 0) & (ref <= EXACT.max_range) & (ref >= EXACT.min_range), ref, np.inf)
    both = np.isfinite(ref) & scan.hit
    agree = (np.isfinite(ref) == scan.hit)
    agree[both] = np.abs(ref[both] - scan.ranges[both]) < 0.01
    assert scan.hit.sum() > 500
    assert agree.mean() >= 0.99, f"agreement {agree.mean():.4f}"


# -- the fast terrain march against the dense reference ----------------------------------

#: Patterns the fast march must get exactly right: the mission lidar (16 x 180, 6 m),
#: the steep near-field depth pattern (missions.runner.NEAR_FIELD, marched at 0.1 m) and
#: one fanning over almost every elevation (steep and level rays, up and down).
_MARCH_PATTERNS = (
    (LidarPattern(16, (np.deg2rad(-25.0), np.deg2rad(5.0)), 180, max_range=6.0), 0.2),
    (LidarPattern(8, (np.deg2rad(-65.0), np.deg2rad(-25.0)), 72, max_range=3.0), 0.1),
    (LidarPattern(25, (np.deg2rad(-90.0), np.deg2rad(90.0)), 48, max_range=7.0), 0.2),
)


@lru_cache(maxsize=1)
def _esric_world() -> World:
    """The ESRIC scenario's lunar world (missions/scenarios/esric.yaml: seed 1, 0.2 m grid)."""
    return lunar_world(1, LunarConfig(resolution=0.2, science_fraction=0.3))


def _spiky_world(origin: tuple[float, float] = (-7.3, 3.1)) -> World:
    """Rough terrain with single-sample spikes and pits, 0.25 m grid (3-cell tiles), off
    the origin by default: the worst case for the coarse pass's height bound."""
    rng = np.random.default_rng(5)
    n, res = 81, 0.25
    h = rng.normal(0.0, 0.05, (n, n))
    spikes = rng.random((n, n)) < 0.02
    h[spikes] += rng.uniform(-1.0, 1.5, spikes.sum())
    return World("spiky", 0, HeightGrid(h, res, origin))


def _march_poses(world: World, rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Sensor poses that stress the march: anywhere on (and just off) the grid, low over
    its steepest ground (crater walls and rims), slightly below ground, tilted ±70°."""
    grid = world.terrain
    (x0, y0), (sx, sy) = grid.origin, grid.size
    gy, gx = np.gradient(grid.heights, grid.resolution)
    steep = np.argsort(np.hypot(gx, gy).ravel())[-max(grid.heights.size // 50, 1) :]
    poses = []
    for i in range(n):
        kind = i % 4
        if kind == 0:  # anywhere, including up to 2 m off the grid's edge
            x, y = rng.uniform(x0 - 2, x0 + sx + 2), rng.uniform(y0 - 2, y0 + sy + 2)
        else:  # over the steepest ground
            iy, ix = np.unravel_index(rng.choice(steep), grid.shape)
            x = x0 + (ix + rng.uniform(-1, 1)) * grid.resolution
            y = y0 + (iy + rng.uniform(-1, 1)) * grid.resolution
        ground = terrain_height_tri(grid, np.array([x]), np.array([y]))[0]
        ground = 0.0 if np.isnan(ground) else ground
        height = {0: rng.uniform(0.05, 1.5), 1: rng.uniform(0.02, 0.3),
                  2: rng.uniform(0.3, 0.8), 3: rng.uniform(-0.05, 0.05)}[kind]
        pitch, roll = rng.uniform(-1.2, 1.2), rng.uniform(-0.5, 0.5)
        cr, sr = np.cos(roll), np.sin(roll)
        base = yaw_rotation(rng.uniform(-np.pi, np.pi)) @ np.array(
            [[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        poses.append(pose_from_mount([x, y, ground + height], base, [0, 0, 0], pitch))
    return poses


@pytest.mark.parametrize("which", ["esric", "lunar", "spiky"])
def test_fast_march_equals_dense_reference(which: str) -> None:
    world = {"esric": _esric_world, "lunar": lunar, "spiky": _spiky_world}[which]()
    rng = np.random.default_rng(11)
    poses = _march_poses(world, rng, 48)
    hits = starts_below = 0
    for pattern, step in _MARCH_PATTERNS:
        lidar = Lidar(world, pattern, step=step)
        for k, (origin, rot) in enumerate(poses):
            dirs = lidar._dirs_sensor @ rot.T
            t_max = np.full(len(dirs), pattern.max_range)
            if k % 3 == 0:  # objects in front of some rays cut their march short
                cut = rng.random(len(dirs)) < 0.3
                t_max[cut] = rng.uniform(0.0, pattern.max_range, cut.sum())
            fast = lidar._march_terrain(origin, dirs, t_max)
            ref = lidar._march_terrain_reference(origin, dirs, t_max)
            # Same samples, same arithmetic: identical to the bit, hits and misses alike.
            np.testing.assert_array_equal(fast, ref)
            hits += int(np.isfinite(ref).sum())
            starts_below += int((ref == 0.0).sum())
    assert hits > 50_000
    assert starts_below > 0  # poses just below ground were exercised


@pytest.mark.parametrize("origin", [(-7.3, 3.1), (0.0, 0.0)])
def test_fast_clearance_equals_terrain_height_tri(origin: tuple[float, float]) -> None:
    world = _spiky_world(origin)
    grid = world.terrain
    lidar = Lidar(world)
    rng = np.random.default_rng(2)
    ny, nx = grid.shape
    # Points on sample rows/columns, on the grid's edges and just past them, and far off.
    # With the grid at the origin (and 0.25 m cells) these land exactly where meant.
    fx = np.concatenate([rng.uniform(-3, nx + 2, 4000), np.arange(-1, nx + 1),
                         [0.0, nx - 1.0, np.nextafter(0.0, -1), np.nextafter(nx - 1.0, nx)]])
    fy = rng.permutation(np.resize(np.concatenate([rng.uniform(-3, ny + 2, 2000),
                                                   np.arange(-1, ny + 1)]), fx.size))
    x = grid.origin[0] + fx * grid.resolution
    y = grid.origin[1] + fy * grid.resolution
    o = np.array([0.0, 0.0, 0.4])
    d = np.stack([x, y, rng.uniform(-1, 1, x.size)], axis=1)
    t = np.ones(x.size)  # o + d·1 = (x, y, ·) exactly
    want = lidar._clearance(o, d, t)
    got = lidar._clearance_fast(o, d[:, 0], d[:, 1], d[:, 2], t, interior=False)
    np.testing.assert_array_equal(got, want)
    assert np.isnan(want).sum() > 100 and np.isfinite(want).sum() > 1000
    inside = (fx > 0.5) & (fx < nx - 1.5) & (fy > 0.5) & (fy < ny - 1.5)
    got_in = lidar._clearance_fast(o, d[inside, 0], d[inside, 1], d[inside, 2], t[inside], True)
    np.testing.assert_array_equal(got_in, want[inside])


def test_line_of_sight_is_cut_by_walls_rocks_and_ground() -> None:
    # A wall at x = 4 (y in -2..2), a rock at (0, 4), a 1 m ridge along x = -4; targets
    # 6 m out in each direction, at the sensor's height, and one in the open.
    n = 101
    z = np.zeros((n, n))
    xs = np.linspace(-10.0, 10.0, n)
    z[:, np.abs(xs + 4.0) < 0.3] = 1.0
    world = World("los", 0, HeightGrid(z, 0.2, (-10.0, -10.0)),
                  structures=(Structure("wall", (4.0, 0.0, 0.0), (0.5, 2, 1)),),
                  rocks=(Rock((0.0, 4.0, 0.5), 0.6),))
    lidar = Lidar(world, EXACT)
    origin = [0.0, 0.0, 0.5]
    targets = np.array([[6.0, 0.0, 0.5], [0.0, 6.0, 0.5], [-6.0, 0.0, 0.5], [0.0, -6.0, 0.5]])
    np.testing.assert_array_equal(lidar.line_of_sight(origin, targets), [False, False, False, True])
    # The body's own radius: a target just behind the wall's face is still out of view,
    # one whose sphere reaches out past the wall's front face is in it.
    near = np.array([[3.8, 0.0, 0.5]])
    assert not lidar.line_of_sight(origin, np.array([[4.3, 0.0, 0.5]]), short_by=0.1)[0]
    assert lidar.line_of_sight(origin, near, short_by=0.45)[0]
    assert lidar.line_of_sight(origin, np.zeros((0, 3))).shape == (0,)
