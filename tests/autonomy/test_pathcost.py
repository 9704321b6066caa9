"""Path costs as named parts: ``shortest`` is today's cost, ``risk_aware`` avoids bad ground."""

from __future__ import annotations

import numpy as np
import pytest

from autonomy.mapping import GridMap, GridSpec
from autonomy.pathcost import (
    PathCostContext,
    RiskAware,
    make_path_cost,
    path_cost_names,
    risk_profile,
)
from autonomy.pathplan import GridPathCost, PlanConfig, traversal_cost
from autonomy.registry import UnknownPartError
from worlds.ground import BEDROCK, LOOSE_SAND


def _map(seed: int = 0) -> GridMap:
    """A 20 x 10 m map, known everywhere, with random slopes and a few refused cells."""
    rng = np.random.default_rng(seed)
    g = GridMap(GridSpec.from_bounds((0.0, 0.0, 20.0, 10.0), 0.2))
    ny, nx = g.spec.shape
    g.count[:] = 1
    g.slope[:] = np.radians(rng.uniform(0, 15, (ny, nx)))
    g.roughness[:] = rng.uniform(0, 0.02, (ny, nx))
    g.cost[:] = (1 + (np.degrees(g.slope) / 30) ** 2).astype(np.float32)
    g.cost[rng.random((ny, nx)) < 0.01] = np.inf
    g.cost[:5, :5] = np.nan  # unknown corner
    return g


def test_shortest_is_traversal_cost_bit_for_bit() -> None:
    g = _map()
    cfg = PlanConfig(inflate_radius=0.45)
    np.testing.assert_array_equal(make_path_cost("shortest")(g, cfg, None), traversal_cost(g, cfg))
    a, b = GridPathCost(g, cfg), GridPathCost(g, cfg)
    b.set_cell_cost(make_path_cost("shortest"))
    goals = np.array([[18.0, 8.0], [10.0, 1.0], [3.0, 9.0]])
    np.testing.assert_array_equal(a.distances(np.array([1.0, 5.0]), goals),
                                  b.distances(np.array([1.0, 5.0]), goals))


def test_risk_aware_never_below_shortest_and_refuses_the_same_cells() -> None:
    g = _map(1)
    cfg = PlanConfig()
    labels = np.random.default_rng(2).integers(-1, 4, g.spec.shape).astype(np.int8)
    for kind in ("spot", "anymal", "husky", "hexapod", "someone_new"):
        short = traversal_cost(g, cfg)
        risk = RiskAware(PathCostContext(kind, lambda: labels))(g, cfg, None)
        assert np.array_equal(np.isinf(short), np.isinf(risk))
        fin = np.isfinite(short)
        assert np.all(risk[fin] >= short[fin])
        assert np.all(np.isfinite(risk[fin]))


def test_risk_aware_goes_round_loose_sand_that_shortest_crosses() -> None:
    g = GridMap(GridSpec.from_bounds((0.0, 0.0, 20.0, 14.0), 0.2))
    g.count[:] = 1
    g.slope[:] = np.radians(8.0)  # a moderate slope everywhere: sand slips there
    g.roughness[:] = 0.0
    g.cost[:] = 1.0
    labels = np.full(g.spec.shape, BEDROCK, np.int8)
    cx, cy = g.spec.centers()
    labels[(np.abs(cx - 10) < 2) & (np.abs(cy - 7) < 4)] = LOOSE_SAND
    start, goal = np.array([2.0, 7.0]), np.array([18.0, 7.0])
    paths = {}
    for name in ("shortest", "risk_aware"):
        pc = GridPathCost(g, PlanConfig())
        pc.set_cell_cost(make_path_cost(name, PathCostContext("spot", lambda: labels)))
        paths[name] = pc.plan(start, goal)
    # Where the path crosses x = 10: straight through the sand, or round it.
    def y_at_10(p: np.ndarray) -> float:
        return float(np.interp(10.0, p[:, 0], p[:, 1]))
    assert abs(y_at_10(paths["shortest"]) - 7.0) < 0.5
    assert abs(y_at_10(paths["risk_aware"]) - 7.0) > 3.9
    # The detour is longer in metres: the time it costs is the price of the risk avoided.
    def length(p: np.ndarray) -> float:
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
    assert length(paths["risk_aware"]) > length(paths["shortest"])


def test_a_swapped_cell_cost_takes_effect_at_the_next_query() -> None:
    g = _map(3)
    pc = GridPathCost(g, PlanConfig())
    before = pc.distances(np.array([6.0, 5.0]), np.array([[18.0, 5.0]]))
    pc.set_cell_cost(make_path_cost("risk_aware", PathCostContext("spot")))
    after = pc.distances(np.array([6.0, 5.0]), np.array([[18.0, 5.0]]))
    assert after[0] > before[0]


def test_unknown_path_cost_lists_the_registered_ones() -> None:
    assert {"shortest", "risk_aware"} <= set(path_cost_names())
    with pytest.raises(UnknownPartError, match="expected one of: risk_aware, shortest"):
        make_path_cost("fastest")


def test_a_kind_without_a_profile_gets_the_default() -> None:
    assert risk_profile("rover9") == risk_profile("default")
    # Measured: the hexapod slides off side slopes a trot walks (autonomy/pathcost.py).
    assert risk_profile("hexapod").fall_slope_deg < risk_profile("spot").fall_slope_deg
