"""Footholds off step edges: the edge measure and the move of a landing point off an edge."""

from __future__ import annotations

import numpy as np
import pytest

from robots.quadruped.footholds import FootholdField
from worlds.generators import make_world

FOOT_R = 0.03
MARGIN = 0.04
LIMIT = 0.01


def _steps() -> FootholdField:
    return FootholdField(make_world("steps_10cm", 0).terrain.height_at)


def test_a_plane_or_slope_reads_flat_and_a_step_edge_does_not() -> None:
    slope = FootholdField(lambda x, y: 0.3 * np.asarray(x) - 0.2 * np.asarray(y))
    pts = np.array([[0.0, 1.0, -2.0], [0.0, 0.5, 3.0]])
    assert slope.edge_residual(pts, FOOT_R + MARGIN) == pytest.approx(np.zeros(3), abs=1e-12)
    f = _steps()
    # x = -2.8: a 10 cm step between y = 1.95 (low) and y = 2.0 (high); 0.2 m either side is flat.
    r = f.edge_residual(np.array([[-2.8] * 4, [1.75, 1.97, 2.0, 2.25]]), FOOT_R + MARGIN)
    assert r[0] < 1e-9 and r[3] < 1e-9
    assert r[1] > LIMIT and r[2] > LIMIT


def test_a_landing_point_on_a_step_edge_moves_to_flat_ground_within_reach() -> None:
    f = _steps()
    lxy = np.array([[-2.8, -2.8, 0.5, 0.5], [1.99, 1.75, 0.5, 0.5]])
    anchor = lxy.copy()
    out = f.off_edges(lxy.copy(), FOOT_R, anchor, 0.4, MARGIN, LIMIT)
    np.testing.assert_array_equal(out[:, 1:], anchor[:, 1:])  # flat: unchanged
    moved = out[:, :1]
    assert f.edge_residual(moved, FOOT_R + MARGIN)[0] <= LIMIT
    assert 0.0 < np.hypot(*(moved[:, 0] - anchor[:, 0])) <= 2.2 * (FOOT_R + MARGIN) + 1e-9
    # No flat point within reach of the hip: it stays.
    tight = f.off_edges(lxy.copy(), FOOT_R, anchor, 0.01, MARGIN, LIMIT)
    np.testing.assert_array_equal(tight, anchor)


def test_a_kept_landing_point_stays_while_it_is_within_reach() -> None:
    f = _steps()
    lxy = np.array([[-2.8] * 4, [1.99, 1.75, 1.75, 1.75]])
    keep = np.full((2, 4), np.nan)
    keep[:, 0] = (-2.8, 2.12)  # this swing's earlier choice: the upper side
    out = f.off_edges(lxy.copy(), FOOT_R, lxy.copy(), 0.4, MARGIN, LIMIT, keep)
    np.testing.assert_array_equal(out[:, 0], keep[:, 0])
    far = lxy.copy()
    far[1, 0] = 1.80  # the Raibert point moved away: the kept point is out of the moves' reach
    out = f.off_edges(far.copy(), FOOT_R, far.copy(), 0.4, MARGIN, LIMIT, keep)
    assert out[1, 0] != keep[1, 0]
