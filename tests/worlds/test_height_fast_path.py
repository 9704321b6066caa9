"""``HeightGrid.height_at`` on a few points (Python floats) against its numpy reference."""

from __future__ import annotations

import numpy as np
import pytest

from worlds.generators import make_world
from worlds.terrain import HeightGrid


def test_few_points_match_the_numpy_reference_bit_for_bit() -> None:
    grid = make_world("lunar", 1).terrain
    x0, y0, x1, y1 = grid.bounds
    rng = np.random.default_rng(0)
    for k in range(3000):
        n = int(rng.integers(1, 9))
        # Inside, outside (clamped to the edge) and exactly on the edges.
        x = rng.uniform(x0 - 3, x1 + 3, n)
        y = rng.uniform(y0 - 3, y1 + 3, n)
        if k % 5 == 0:
            x[0], y[-1] = x0, y1
        fast, ref = grid.height_at(x, y), grid.height_at_reference(x, y)
        assert fast.shape == ref.shape
        assert fast.tobytes() == ref.tobytes(), (x, y)


def test_edge_values_and_bad_input_behave_as_the_reference() -> None:
    grid = HeightGrid(np.random.default_rng(1).normal(size=(5, 6)), 0.5)
    x = np.array([-0.0, 0.0, 2.5, 3.0, -1e-300, np.inf])
    y = np.array([0.25, -0.0, 1.99999, 7.0, -5.0, -np.inf])
    assert grid.height_at(x, y).tobytes() == grid.height_at_reference(x, y).tobytes()
    # NaN: the reference's own answer (an index error), not a different one.
    with pytest.raises(IndexError):
        grid.height_at_reference(np.array([np.nan]), np.array([1.0]))
    with pytest.raises(IndexError):
        grid.height_at(np.array([np.nan]), np.array([1.0]))
    # Scalars and larger arrays take the numpy path unchanged.
    assert grid.height_at(1.0, 1.0) == grid.height_at_reference(1.0, 1.0)
    big = np.linspace(0, 2.5, 50)
    assert grid.height_at(big, big).tobytes() == grid.height_at_reference(big, big).tobytes()
