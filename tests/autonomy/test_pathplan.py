"""Grid path planning: optimality against a brute-force reference, refusal, the provider."""

from __future__ import annotations

import heapq

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autonomy.mapping import GridMap, GridSpec, MapConfig
from autonomy.pathplan import (
    GridPathCost,
    PlanConfig,
    coarsen,
    distance_field,
    traversal_cost,
)


def brute_dijkstra(cost: np.ndarray, res: float, start: tuple[int, int]) -> np.ndarray:
    """Textbook heap Dijkstra, pure Python, same edge model (mean cost × step length)."""
    ny, nx = cost.shape
    dist = np.full(cost.shape, np.inf)
    dist[start] = 0.0
    heap = [(0.0, start)]
    while heap:
        d, (y, x) = heapq.heappop(heap)
        if d > dist[y, x]:
            continue
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                if dy == 0 and dx == 0:
                    continue
                v, u = y + dy, x + dx
                if not (0 <= v < ny and 0 <= u < nx):
                    continue
                w = 0.5 * (cost[y, x] + cost[v, u]) * res * np.hypot(dy, dx)
                if d + w < dist[v, u]:
                    dist[v, u] = d + w
                    heapq.heappush(heap, (d + w, (v, u)))
    return dist


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    ny=st.integers(2, 12),
    nx=st.integers(2, 12),
    blocked=st.floats(0.0, 0.4),
)
def test_distance_field_matches_brute_force(seed: int, ny: int, nx: int, blocked: float) -> None:
    rng = np.random.default_rng(seed)
    cost = rng.uniform(1.0, 3.0, (ny, nx))
    cost[rng.random((ny, nx)) < blocked] = np.inf
    start = (int(rng.integers(ny)), int(rng.integers(nx)))
    cost[start] = 1.5
    spec = GridSpec((0.0, 0.0), 0.5, (ny, nx))
    f = distance_field(cost, spec, spec.center_of(np.array(start[0]), np.array(start[1])))
    ref = brute_dijkstra(cost, 0.5, start)
    np.testing.assert_allclose(f.dist, ref, rtol=1e-9)
    # Refused cells are never reached; path costs reproduce the field.
    assert np.isinf(f.dist[np.isinf(cost)]).all()
    reach = np.argwhere(np.isfinite(ref))
    gy, gx = reach[rng.integers(len(reach))]
    path = f.path_to(spec.center_of(gy, gx))
    assert path is not None
    cells = [spec.cell_of(p[None]) for p in path]
    total = 0.0
    for (ay, ax), (by, bx) in zip(cells[:-1], cells[1:], strict=True):
        step = np.hypot(int(by[0]) - int(ay[0]), int(bx[0]) - int(ax[0]))
        assert step <= np.sqrt(2) + 1e-9  # 8-connected moves
        total += 0.5 * (cost[ay[0], ax[0]] + cost[by[0], bx[0]]) * 0.5 * step
    assert total == pytest.approx(ref[gy, gx])


def _map(cost: np.ndarray, res: float = 0.2) -> GridMap:
    g = GridMap(GridSpec((0.0, 0.0), res, cost.shape), MapConfig(resolution=res))
    g.cost[...] = cost
    g.count[np.isfinite(cost) | np.isinf(cost)] = 1
    g.version += 1
    return g


def test_untraversable_cells_are_refused_and_unknown_costs_more() -> None:
    cost = np.ones((40, 40), np.float32)
    cost[:, 20] = np.inf  # a wall across the map
    gmap = _map(cost)
    provider = GridPathCost(gmap, PlanConfig(goal_tolerance=0.0, blocked_goal_tolerance=0.0))
    assert np.isinf(provider.distances([1.0, 4.0], np.array([[7.0, 4.0]]))[0])
    assert provider.plan([1.0, 4.0], [7.0, 4.0]) is None
    assert np.isinf(provider.distances([1.0, 4.0], np.array([[4.1, 4.0]]))[0])  # on the wall
    # A goal on the wall itself (a rock's task) is reached from its near side by default;
    # one beyond the wall on free ground is still out of reach.
    provider = GridPathCost(gmap, PlanConfig(goal_tolerance=0.0))
    assert 3.1 <= provider.distances([1.0, 4.0], np.array([[4.1, 4.0]]))[0] <= 3.1 + 0.6
    assert np.isinf(provider.distances([1.0, 4.0], np.array([[7.0, 4.0]]))[0])

    cost[3:9, 20] = np.nan  # a 1.2 m gap of unknown ground
    gmap = _map(cost)
    provider = GridPathCost(gmap, PlanConfig(goal_tolerance=0.0))
    d = provider.distances([1.0, 1.1], np.array([[7.0, 1.1]]))[0]
    assert np.isfinite(d) and d > 6.0
    path = provider.plan([1.0, 1.1], [7.0, 1.1])
    assert path is not None
    # Through the gap, clear of the inflated wall ends (rows 4-7 remain), nowhere else.
    fine = traversal_cost(gmap, provider.config)
    dense = np.concatenate(
        [np.linspace(a, b, 20) for a, b in zip(path[:-1], path[1:], strict=True)]
    )
    iy, ix = gmap.spec.cell_of(dense)
    assert np.isfinite(fine[iy, ix]).all()
    assert set(iy[ix == 20].tolist()) <= {4, 5, 6, 7}
    # Unknown costs more: the same trip over known ground is cheaper.
    cost[3:9, 20] = 1.0
    known = GridPathCost(_map(cost), PlanConfig(goal_tolerance=0.0))
    assert known.distances([1.0, 1.1], np.array([[7.0, 1.1]]))[0] < d


def test_inflation_keeps_paths_off_obstacles() -> None:
    cost = np.ones((50, 50), np.float32)
    cost[20:30, 20:30] = np.inf
    gmap = _map(cost)
    provider = GridPathCost(gmap, PlanConfig(inflate_radius=0.4))
    path = provider.plan([1.0, 5.0], [9.0, 5.0])
    assert path is not None
    dense = np.concatenate([np.linspace(a, b, 30) for a, b in zip(path[:-1], path[1:], strict=True)])
    # Distance from the block [4, 6] x [4, 6] m.
    dx = np.maximum(np.maximum(4.0 - dense[:, 0], dense[:, 0] - 6.0), 0)
    dy = np.maximum(np.maximum(4.0 - dense[:, 1], dense[:, 1] - 6.0), 0)
    assert np.hypot(dx, dy).min() >= 0.4 - 0.15  # inflation, less half a cell of sampling


def test_keep_out_disc_is_avoided_for_one_query_only() -> None:
    # Another robot standing on the straight line: the detour query goes round it, the
    # next ordinary query (the map has no robots in it) goes straight again.
    gmap = _map(np.ones((50, 50), np.float32))
    provider = GridPathCost(gmap, PlanConfig(inflate_radius=0.0))
    disc = np.array([[5.0, 5.0, 1.1]])
    path = provider.plan([1.0, 5.0], [9.0, 5.0], keep_out=disc)
    assert path is not None
    dense = np.concatenate([np.linspace(a, b, 30) for a, b in zip(path[:-1], path[1:], strict=True)])
    assert np.hypot(dense[:, 0] - 5.0, dense[:, 1] - 5.0).min() >= 1.1 - 0.2
    straight = provider.plan([1.0, 5.0], [9.0, 5.0])
    assert np.abs(straight[:, 1] - 5.0).max() < 0.2
    # A disc over the goal leaves no way: None, not a path into the other robot.
    assert provider.plan([1.0, 5.0], [9.0, 5.0], keep_out=np.array([[9.0, 5.0, 1.0]])) is None


def test_provider_serves_many_goals_from_one_field() -> None:
    rng = np.random.default_rng(0)
    cost = rng.uniform(1.0, 1.5, (100, 100)).astype(np.float32)
    cost[rng.random((100, 100)) < 0.05] = np.nan
    gmap = _map(cost)
    provider = GridPathCost(gmap)
    start = np.array([2.1, 3.1])
    goals = rng.uniform(0.5, 19.5, (200, 2))
    d = provider.distances(start, goals)
    assert provider.n_fields == 1
    d2 = provider.distances(start + 0.01, goals)
    assert provider.n_fields == 1  # same coarse cell, same map version: cached
    np.testing.assert_array_equal(d, d2)
    euclid = np.linalg.norm(goals - start, axis=1)
    assert np.all(d >= euclid - 1e-9)  # the planner's Euclidean bound holds
    assert np.all(d <= 2.0 * euclid + 2.0)
    gmap.version += 1
    provider.distances(start, goals)
    assert provider.n_fields == 2  # a map change invalidates the field
    assert provider.factor == 3  # 0.2 m map -> 0.6 m coarse field (never finer than 0.5)


def test_coarse_field_tracks_fine_field() -> None:
    # Spatially smooth costs, like terrain (i.i.d. cell noise lets the fine grid weave
    # through cheap cells the coarse blocks average away).
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[0:120, 0:120] * 0.25
    cost = 1.5 + 0.5 * np.sin(xx / 3.0) * np.cos(yy / 4.0)
    spec = GridSpec((0.0, 0.0), 0.25, cost.shape)
    ccost, cspec = coarsen(cost, spec, 2)
    start = np.array([1.0, 1.0])
    goals = rng.uniform(1.0, 29.0, (50, 2))
    fine = distance_field(cost, spec, start).lookup(goals)
    coarse = distance_field(ccost, cspec, start).lookup(goals)
    np.testing.assert_allclose(coarse, fine, rtol=0.08, atol=0.5)


def test_a_whole_arena_plan_is_found() -> None:
    # Its time is `fieldsim bench perception`'s `plan` figure (a timed assertion here
    # failed on a loaded 2-core machine).
    rng = np.random.default_rng(2)
    cost = rng.uniform(1.0, 1.5, (208, 208))
    cost[rng.random(cost.shape) < 0.03] = np.inf
    spec = GridSpec((0.0, 0.0), 0.25, cost.shape)
    distance_field(cost, spec, np.array([1.0, 1.0]))  # graph skeleton cached per shape
    f = distance_field(cost, spec, np.array([1.0, 1.0]))
    path = f.path_to(np.array([50.0, 50.0]), tolerance=0.5)
    assert path is not None
    assert np.hypot(*(path[-1] - [50.0, 50.0])) <= 0.5 + 1e-9


def test_graph_cache_never_serves_a_grid_edited_in_place() -> None:
    spec = GridSpec((0.0, 0.0), 0.5, (20, 20))
    cost = np.ones((20, 20))
    a = distance_field(cost, spec, np.array([0.2, 0.2]))
    b = distance_field(cost, spec, np.array([0.2, 0.2]))  # served from the cache
    np.testing.assert_array_equal(a.dist, b.dist)
    cost[:, 10] = np.inf  # a wall, written into the same array
    c = distance_field(cost, spec, np.array([0.2, 0.2]))
    assert np.isinf(c.dist[:, 11:]).all() and np.isfinite(a.dist[:, 11:]).all()


def test_goal_on_a_large_rock_is_reached_from_its_stand_off_only() -> None:
    # A 1.2 m rock (plus inflation) covers every cell within the ordinary goal tolerance of
    # its centre, where its rock task sits; the task is still reachable from the rock's edge
    # (the behaviours stand off), at a cost no less than the straight line. A goal inside a
    # closed wall ring on free ground gets no such allowance.
    cost = np.ones((60, 60), np.float32)
    yy, xx = np.mgrid[0:60, 0:60]
    rock = np.hypot(yy - 30 + 0.5, xx - 30 + 0.5) * 0.2 < 0.6
    cost[rock] = np.inf
    gmap = _map(cost)
    narrow = GridPathCost(gmap, PlanConfig(inflate_radius=0.3, blocked_goal_tolerance=0.0))
    wide = GridPathCost(gmap, PlanConfig(inflate_radius=0.3, blocked_goal_tolerance=1.5))
    start, goal = np.array([1.0, 6.0]), np.array([[6.0, 6.0]])
    assert np.isinf(narrow.distances(start, goal)[0])
    d = wide.distances(start, goal)[0]
    assert 5.0 <= d <= 5.0 + 0.5  # to the stand-off ~1 m short, plus that gap
    ring = np.ones((60, 60), np.float32)
    r = np.hypot(yy - 30 + 0.5, xx - 30 + 0.5) * 0.2
    ring[(r > 1.0) & (r < 2.4)] = np.inf  # a closed wall; the goal cell itself is free
    inside = GridPathCost(_map(ring), PlanConfig(inflate_radius=0.0, blocked_goal_tolerance=1.5))
    assert np.isinf(inside.distances(start, goal)[0])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 2.0), st.integers(1, 60))
def test_vectorized_goal_lookup_equals_the_per_offset_reference(seed: int, tol: float, n: int) -> None:
    rng = np.random.default_rng(seed)
    cost = rng.uniform(1.0, 2.0, (30, 40)).astype(np.float32)
    cost[rng.random((30, 40)) < 0.2] = np.inf
    spec = GridSpec((-1.0, 2.0), 0.25, cost.shape)
    f = distance_field(cost.astype(np.float64), spec, np.array([3.0, 5.0]))
    goals = rng.uniform(-3.0, 12.0, (n, 2))  # some off the grid
    iy, ix = spec.cell_of(goals)
    tols = rng.uniform(0.0, tol, n)
    np.testing.assert_array_equal(f._nearest(goals, iy, ix, tols), f._nearest_loop(goals, iy, ix, tols))
