"""Rock-candidate detection, tracking and scoring."""

from __future__ import annotations

import numpy as np
import pytest

from autonomy.mapping import GridMap
from autonomy.rocks import RockTracker, detect, evaluate_candidates
from tests.scenes import lunar, polyline, scans_along
from worlds.terrain import HeightGrid, Rock, World


def _world_with(rocks: tuple[Rock, ...], mound: float = 0.0) -> World:
    res, n = 0.1, 241
    x = np.arange(n) * res - 12.0
    xx, yy = np.meshgrid(x, x)
    # A broad, low swell (crater-rim-like): stands out of its surroundings but is no rock.
    h = mound * np.exp(-(((xx - 0.0) ** 2 + (yy + 5.0) ** 2) / (2 * 1.2**2)))
    return World("t", 0, HeightGrid(h, res, (-12.0, -12.0)), rocks=rocks)


def _mapped(world: World, path: np.ndarray) -> tuple[GridMap, RockTracker, list]:
    gmap = GridMap.from_bounds(world.terrain.bounds)
    tracker = RockTracker()
    fresh = []
    for s in scans_along(world, path):
        win = gmap.insert(s.points, s.origin)
        if win is not None:
            fresh.append(tracker.update(gmap, win, s.time))
    return gmap, tracker, fresh


def test_rocks_on_flat_ground_are_found_where_they_are() -> None:
    rocks = (
        Rock((2.0, 2.5, 0.05), 0.12),
        Rock((-3.0, 2.0, 0.1), 0.25),
        Rock((4.0, -2.5, 0.2), 0.45),
    )
    world = _world_with(rocks, mound=0.25)
    _, tracker, _ = _mapped(world, polyline([(-6, 0), (6, 0), (6, -4), (-6, -4)]))
    cands = tracker.candidates
    for r in rocks:
        d = [np.linalg.norm(c.xy - r.center[:2]) for c in cands]
        assert min(d) < 0.25, (r, d)
        c = cands[int(np.argmin(d))]
        assert c.height == pytest.approx(r.top, abs=0.08)
        assert 0.2 <= c.size <= 2 * r.radius + 0.5
    # Nothing on the smooth swell at (0, -5), nor anywhere else.
    assert len(cands) == len(rocks)


def test_tracker_merges_repeats_and_confirms_once() -> None:
    world = _world_with((Rock((1.5, 2.0, 0.1), 0.2),))
    gmap, tracker, fresh = _mapped(world, polyline([(-4, 0), (4, 0)]))
    assert len(tracker.all_tracks) == 1
    (track,) = tracker.all_tracks
    assert track.hits > 5  # re-detected scan after scan, merged into one candidate
    reported = [c.id for batch in fresh for c in batch]
    assert reported == [track.id]  # confirmed exactly once
    assert track.first_seen < track.last_seen
    # Detection is local: a window away from the rock finds nothing.
    assert detect(gmap, (0, 20, 0, 20)) == []


def test_evaluate_candidates_counts_hits_misses_and_false_ones() -> None:
    rocks = np.array([[0.0, 0.0], [10.0, 0.0], [50.0, 0.0], [3.0, 0.0]])
    radius = np.array([0.2, 0.3, 0.3, 0.05])
    path = polyline([(0, 2), (12, 2)], 0.1)
    cands = np.array([[0.2, 0.1], [3.0, 0.1], [6.0, 0.0]])
    r = evaluate_candidates(cands, rocks, radius, path, area_m2=200.0)
    # Required: the 0.4 and 0.6 m rocks near the path (not the far one, not the pebble).
    assert r["n_required"] == 2 and r["n_found"] == 1 and r["recall"] == 0.5
    # The candidate on the pebble is not false; the one at x=6 is.
    assert r["n_false"] == 1 and r["false_positives_per_100m2"] == pytest.approx(0.5)


def test_lunar_recall_and_false_positives() -> None:
    world = lunar(0)
    wps = []
    for k, y in enumerate(np.arange(5.0, 30.0, 7.0)):
        wps += [(4.0, y), (48.0, y)] if k % 2 == 0 else [(48.0, y), (4.0, y)]
    gmap, tracker, _ = _mapped(world, polyline(wps))
    cands = np.array([c.xy for c in tracker.candidates])
    area = float(gmap.observed.sum()) * gmap.spec.resolution**2
    r = evaluate_candidates(
        cands,
        np.array([rk.center[:2] for rk in world.rocks]),
        np.array([rk.radius for rk in world.rocks]),
        polyline(wps, 0.2),
        area,
    )
    assert r["n_required"] >= 10
    assert r["recall"] >= 0.85, r
    # Crater rims and the habitat/lander raise some false candidates; keep them rare.
    assert r["false_positives_per_100m2"] < 2.0, r
