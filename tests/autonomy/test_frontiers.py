"""Frontier targets: where, how many, when pointless, reachability, dedupe."""

from __future__ import annotations

import numpy as np

from autonomy.frontiers import (
    FrontierConfig,
    dedupe_targets,
    find_targets,
    frontier_mask,
    is_pointless,
    remaining_unknown,
)
from autonomy.mapping import GridMap
from autonomy.pathplan import GridPathCost
from tests.scenes import lunar, polyline, scans_along


def _seen(gmap: GridMap, mask: np.ndarray, z: float = 0.0) -> None:
    """Mark cells as observed flat ground at height z."""
    gmap.count[mask] = 3
    gmap.sum_z[mask] = 3 * z
    gmap.zmin[mask] = z
    gmap.zmax[mask] = z
    gmap.version += 1
    gmap.update_derived(None)


def _square_map() -> tuple[GridMap, np.ndarray]:
    gmap = GridMap.from_bounds((0.0, 0.0, 20.0, 20.0))
    x, y = gmap.spec.centers()
    _seen(gmap, (np.abs(x - 10) < 3) & (np.abs(y - 10) < 3))
    arena = gmap.spec.polygon_mask(np.array([[1, 1], [19, 1], [19, 19], [1, 19]], float))
    return gmap, arena


def test_frontier_is_the_known_free_border() -> None:
    gmap, arena = _square_map()
    mask = frontier_mask(gmap, arena)
    x, y = gmap.spec.centers()
    edge = np.maximum(np.abs(x - 10), np.abs(y - 10))
    assert mask.any()
    assert (edge[mask] > 2.7).all() and (edge[mask] < 3.0).all()  # only the outer ring
    assert gmap.traversable[mask].all()
    targets = find_targets(gmap, arena)
    assert 4 <= len(targets) <= 16  # a 6 m square's ring, in chunks of <= 4 m
    for t in targets:
        iy, ix = gmap.spec.cell_of(t.xy[None])
        assert mask[iy[0], ix[0]]  # viewpoint: a known traversable frontier cell
        assert t.gain >= FrontierConfig().min_gain
        assert np.linalg.norm(t.xy - t.centroid) < 4.0
    assert [t.gain for t in targets] == sorted((t.gain for t in targets), reverse=True)


def test_unknown_outside_the_arena_makes_no_frontier() -> None:
    gmap, _ = _square_map()
    x, y = gmap.spec.centers()
    arena = (np.abs(x - 10) < 3) & (np.abs(y - 10) < 3)  # arena == what is already known
    assert not frontier_mask(gmap, arena).any()
    assert find_targets(gmap, arena) == []


def test_target_becomes_pointless_once_its_area_is_seen() -> None:
    gmap, arena = _square_map()
    target = find_targets(gmap, arena)[0]
    assert not is_pointless(target, gmap)
    assert remaining_unknown(target, gmap) == target.gain
    x, y = gmap.spec.centers()
    d = np.hypot(x - target.xy[0], y - target.xy[1])
    _seen(gmap, (d < 1.5) | gmap.observed)  # a quarter of the 3 m disc: still worth it
    assert remaining_unknown(target, gmap) < target.gain
    assert not is_pointless(target, gmap)
    _seen(gmap, (d < 2.7) | gmap.observed)  # most of it
    assert is_pointless(target, gmap)


def test_unreachable_targets_are_dropped() -> None:
    gmap = GridMap.from_bounds((0.0, 0.0, 20.0, 20.0))
    x, y = gmap.spec.centers()
    d_home = np.maximum(np.abs(x - 5), np.abs(y - 10))
    # Home: free ground around an unknown pocket, walled in by obstacles (tall cells).
    home = (d_home < 2) & (d_home >= 0.8)
    island = np.maximum(np.abs(x - 15), np.abs(y - 10)) < 2  # free, outside the wall
    _seen(gmap, home | island)
    wall = (d_home >= 2) & (d_home < 2.6)
    gmap.count[wall] = 3
    gmap.sum_z[wall] = 3.0
    gmap.zmin[wall] = 0.0
    gmap.zmax[wall] = 1.0
    gmap.update_derived(None)
    arena = np.ones(gmap.spec.shape, bool)
    everywhere = find_targets(gmap, arena)
    assert any(t.xy[0] > 10 for t in everywhere) and any(t.xy[0] < 10 for t in everywhere)
    provider = GridPathCost(gmap)
    reachable = find_targets(gmap, arena, path_cost=provider, start_xy=np.array([6.5, 10.0]))
    assert reachable and all(t.xy[0] < 10 for t in reachable)


def test_dedupe_by_distance() -> None:
    gmap, arena = _square_map()
    targets = find_targets(gmap, arena, FrontierConfig(max_extent=1.0))
    kept = dedupe_targets(targets, existing_xy=np.array([[7.0, 7.0]]), min_dist=2.5)
    assert 0 < len(kept) < len(targets)
    pts = np.array([t.xy for t in kept])
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 1e9
    assert d.min() >= 2.5
    assert np.linalg.norm(pts - [7.0, 7.0], axis=1).min() >= 2.5


def test_targets_on_a_real_scan_map_are_sane() -> None:
    # Their time is `fieldsim bench perception`'s `frontier` figure.
    world = lunar(0)
    gmap = GridMap.from_bounds(world.terrain.bounds)
    for s in scans_along(world, polyline([(6, 6), (20, 8), (22, 20)])):
        gmap.insert(s.points, s.origin)
    arena = gmap.spec.polygon_mask(world.arena_polygon())
    targets = find_targets(gmap, arena)
    assert len(targets) >= 5
    pts = np.array([t.xy for t in targets])
    assert gmap.traversable[gmap.spec.cell_of(pts)].all()
