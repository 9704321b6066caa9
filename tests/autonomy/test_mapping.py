"""Per-robot elevation / traversability mapping."""

from __future__ import annotations

import numpy as np
import pytest

from autonomy.mapping import GridMap, GridSpec, MapConfig
from sim.lidar import Lidar, LidarPattern, yaw_rotation
from tests.scenes import lunar, obstacle_cells, polyline, scans_along
from worlds.terrain import HeightGrid, Structure, World


def _plane_world(slope_deg: float = 0.0, **kw) -> World:
    res, n = 0.1, 201
    x = np.arange(n) * res - 10.0
    xx, _ = np.meshgrid(x, x)
    h = np.tan(np.deg2rad(slope_deg)) * xx
    return World("plane", 0, HeightGrid(h, res, (-10.0, -10.0)), **kw)


def _map_of(world: World, path: np.ndarray, config: MapConfig | None = None) -> GridMap:
    gmap = GridMap.from_bounds(world.terrain.bounds, config)
    for scan in scans_along(world, path):
        gmap.insert(scan.points, scan.origin)
    return gmap


def test_grid_spec_geometry() -> None:
    spec = GridSpec.from_bounds((-1.0, 2.0, 3.0, 4.0), 0.5)
    assert spec.shape == (4, 8)
    iy, ix = spec.cell_of(np.array([[-1.0, 2.0], [2.99, 3.99], [3.2, 2.1]]))
    assert iy.tolist() == [0, 3, 0] and ix.tolist() == [0, 7, 8]
    assert spec.contains_cell(iy, ix).tolist() == [True, True, False]
    np.testing.assert_allclose(spec.center_of(np.array([1]), np.array([2])), [[0.25, 2.75]])
    square = np.array([[0.0, 2.0], [1.0, 2.0], [1.0, 3.0], [0.0, 3.0]])
    assert spec.polygon_mask(square).sum() == 2 * 2


def test_unseen_is_unknown_not_flat() -> None:
    world = _plane_world()
    gmap = _map_of(world, np.array([[0.0, 0.0]]))
    x, y = gmap.spec.centers()
    seen = gmap.observed
    assert seen.sum() > 100
    # Only within the mapping range of the sensor (5 m, plus the cell's half-diagonal).
    assert np.hypot(x[seen], y[seen]).max() <= 5.0 + 0.15
    assert np.isnan(gmap.elevation[~seen]).all() and np.isnan(gmap.cost[~seen]).all()
    assert not gmap.traversable[~seen].any() and not gmap.obstacle[~seen].any()
    np.testing.assert_allclose(gmap.elevation[seen], 0.0, atol=0.02)


def test_lunar_ground_error_under_5cm() -> None:
    world = lunar(0)
    path = polyline([(6, 10), (45, 12), (45, 24), (8, 26)])
    gmap = _map_of(world, path)
    x, y = gmap.spec.centers()
    truth = world.terrain.height_at(x, y)
    err = gmap.elevation - truth
    near = obstacle_cells(world, x, y, margin=gmap.spec.resolution)
    ground = gmap.observed & ~near
    assert ground.sum() > 10_000
    rms = float(np.sqrt(np.mean(err[ground] ** 2)))
    assert rms <= 0.05, rms
    assert rms <= 0.01  # what it really achieves (~3 mm): a regression guard
    # Rock cells are scored apart: seen from one side they are far worse, as expected.
    obst = gmap.observed & near
    assert np.sqrt(np.mean(err[obst] ** 2)) > rms
    # Observed ground is nearly all traversable (the arena is gentle).
    assert gmap.traversable[ground].mean() > 0.97


def test_rocks_and_walls_are_obstacles() -> None:
    world = lunar(0)
    big = [r for r in world.rocks if r.radius >= 0.25 and 8 < r.center[0] < 44
           and 8 < r.center[1] < 44]
    assert big
    rock = big[0]
    path = polyline([(rock.center[0] - 3.0, rock.center[1] - 1.0),
                     (rock.center[0] + 3.0, rock.center[1] - 1.0)])
    gmap = _map_of(world, path)
    iy, ix = gmap.spec.cell_of(np.array([rock.center[:2]]))
    win = np.s_[iy[0] - 1 : iy[0] + 2, ix[0] - 1 : ix[0] + 2]
    assert gmap.obstacle[win].any()

    wall = _plane_world(structures=(Structure("wall", (3.0, 0.0, 0.5), (0.2, 3.0, 0.5)),))
    gmap = _map_of(wall, np.array([[0.0, 0.0], [0.5, 0.0]]))
    face = gmap.sample(gmap.obstacle.astype(float), np.array([[2.85, y] for y in (-1, 0, 1)]))
    assert (face == 1).all()
    free = gmap.sample(gmap.cost, np.array([[-3.0, 1.0], [0.0, 3.0]]))
    np.testing.assert_allclose(free, 1.0, atol=0.1)


@pytest.mark.parametrize(("slope", "traversable"), [(15.0, True), (40.0, False)])
def test_slope_limits(slope: float, traversable: bool) -> None:
    gmap = _map_of(_plane_world(slope), np.array([[0.0, 0.0]]))
    x, y = gmap.spec.centers()
    ring = gmap.observed & (np.hypot(x, y) > 1.0) & (np.hypot(x, y) < 3.0)
    assert ring.sum() > 50
    np.testing.assert_allclose(np.rad2deg(np.nanmedian(gmap.slope[ring])), slope, atol=1.5)
    assert (gmap.traversable[ring].mean() > 0.95) == traversable
    if traversable:
        assert np.nanmedian(gmap.cost[ring]) > 1.1  # slopes cost more than flat ground


def _assert_derived_equal_full_recompute(gmap: GridMap) -> None:
    layers = [gmap.elevation, gmap.slope, gmap.step, gmap.roughness, gmap.cost]
    before = [a.copy() for a in layers]
    gmap.update_derived(None)
    for a, b in zip(before, layers, strict=True):
        np.testing.assert_array_equal(a, b)


def test_incremental_update_equals_full_recompute() -> None:
    world = lunar(1)
    gmap = _map_of(world, polyline([(10, 10), (20, 14)]))
    _assert_derived_equal_full_recompute(gmap)


def test_far_points_and_out_of_bounds_points_are_ignored() -> None:
    gmap = GridMap.from_bounds((0.0, 0.0, 10.0, 10.0))
    pts = np.array([[1.0, 1.0, 0.0], [8.0, 8.0, 0.0], [-3.0, 1.0, 0.0]])
    window = gmap.insert(pts, np.array([0.5, 0.5, 0.6]))
    assert gmap.observed.sum() == 1
    assert window == (5, 6, 5, 6)
    assert gmap.insert(pts[1:], np.array([0.5, 0.5, 0.6])) is None
    assert gmap.version == 1


def test_pattern_is_configurable() -> None:
    pattern = LidarPattern(channels=8, h_samples=90, max_range=5.0)
    scan = Lidar(_plane_world(), pattern).scan([0, 0, 0.6], yaw_rotation(0.0),
                                                np.random.default_rng(0))
    assert scan.n_rays == 720
    assert np.all(scan.ranges[scan.hit] <= 5.0 + 0.05)


def _reference_insert(raw: dict[str, np.ndarray], gmap: GridMap, points: np.ndarray,
                      origin: np.ndarray) -> tuple[int, int, int, int] | None:
    """What GridMap.insert must do to the raw layers, one point at a time.

    Per scan, a cell's new heights are summed in point order starting from 0.0 and then
    added to the layer (the bits insert's per-scan bincount gives); tiles touched are
    bumped once per scan.
    """
    spec, nx = gmap.spec, gmap.spec.shape[1]
    t = gmap.config.tile
    scan_sum: dict[int, float] = {}
    tiles = set()
    cells_y, cells_x = [], []
    for p in points:
        if float(np.sum((p - origin) ** 2)) > gmap.config.mapping_range**2:
            continue
        iy, ix = (int(v[0]) for v in spec.cell_of(p[None, :2]))
        if not spec.contains_cell(np.array(iy), np.array(ix)):
            continue
        c = iy * nx + ix
        raw["count"].ravel()[c] += 1
        scan_sum[c] = scan_sum.get(c, 0.0) + p[2]
        raw["zmin"].ravel()[c] = min(raw["zmin"].ravel()[c], p[2])
        raw["zmax"].ravel()[c] = max(raw["zmax"].ravel()[c], p[2])
        tiles.add((iy // t, ix // t))
        cells_y.append(iy)
        cells_x.append(ix)
    for c, s in scan_sum.items():
        raw["sum_z"].ravel()[c] += s
    for tile in tiles:
        raw["tile_version"][tile] += 1
    if not cells_y:
        return None
    return min(cells_y), max(cells_y) + 1, min(cells_x), max(cells_x) + 1


def test_insert_matches_point_by_point_reference() -> None:
    world = lunar(0)
    path = polyline([(10, 10), (16, 12)], spacing=1.0)
    scans = scans_along(world, path)
    # The near-field pattern too (missions.runner.NEAR_FIELD): dense hits, many per cell.
    near = LidarPattern(8, (np.deg2rad(-65.0), np.deg2rad(-25.0)), 72, max_range=3.0)
    scans += scans_along(world, path, pattern=near)
    gmap = GridMap.from_bounds(world.terrain.bounds)
    raw = {"count": np.zeros(gmap.spec.shape, np.int32), "sum_z": np.zeros(gmap.spec.shape),
           "zmin": np.full(gmap.spec.shape, np.inf), "zmax": np.full(gmap.spec.shape, -np.inf),
           "tile_version": np.zeros(gmap.tile_shape, np.int64)}
    for k, scan in enumerate(scans):
        # Out-of-range and off-grid points (and duplicates) must be handled as well.
        pts = np.concatenate([scan.points, scan.points[:50], [[-5.0, 3.0, 0.0]],
                              scan.origin + [[9.0, 0.0, 0.0]]])
        assert gmap.insert(pts, scan.origin) == _reference_insert(raw, gmap, pts, scan.origin)
        assert gmap.version == k + 1
    for name, want in raw.items():
        np.testing.assert_array_equal(getattr(gmap, name), want, err_msg=name)
    # The derived layers the inserts left equal a full recompute from the raw layers.
    _assert_derived_equal_full_recompute(gmap)


def test_update_cells_ignores_order_and_repeats() -> None:
    world = lunar(1)
    a = _map_of(world, polyline([(10, 10), (14, 12)]))
    b = GridMap(a.spec, a.config)
    for name in ("count", "sum_z", "zmin", "zmax"):
        getattr(b, name)[:] = getattr(a, name)
    cells = np.flatnonzero(a.observed)
    rng = np.random.default_rng(0)
    a.update_cells(cells)
    b.update_cells(rng.permutation(np.concatenate([cells, cells[::3]])))
    for name in ("elevation", "slope", "step", "roughness", "cost"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_a_rock_the_husky_would_high_centre_on_is_an_obstacle_for_it_only() -> None:
    """The rock the Husky high-centred on (ESRIC seed 4: 8 cm radius, its top 13 cm up):
    a walker's map lets it step over, the Husky's (its belly clears 13 cm) does not
    (robots/husky/constants.py MAX_STEP)."""
    from missions.build import agent_config  # noqa: F401  (the kinds' figures reach the map)
    from robots.registry import capabilities
    from worlds.terrain import Rock

    husky, spot = capabilities("husky").max_step_m, capabilities("spot").max_step_m
    assert husky < 0.129 < spot
    world = _plane_world(rocks=(Rock((1.5, 0.0, 0.047), 0.082),))
    path = np.column_stack([np.linspace(-2.0, 0.0, 11), np.full(11, -0.6)])  # 0.2 m a scan
    cells = np.array([[1.5, 0.0]])
    walker = _map_of(world, path, MapConfig(max_step=spot))
    wheels = _map_of(world, path, MapConfig(max_step=husky))
    assert np.isfinite(walker.sample(walker.cost, cells)).all()
    assert not np.isfinite(wheels.sample(wheels.cost, cells)).any()
