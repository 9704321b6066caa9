"""The observable arena: roofs no lidar can see are left out of the second coverage curve."""

from __future__ import annotations

import numpy as np

from autonomy.mapping import GridSpec
from missions.evaluation import CoverageTracker, unseeable_cells
from missions.metrics import time_to_fraction
from worlds.generators import make_world
from worlds.terrain import Structure, World


def _world(*structures: Structure) -> tuple[World, GridSpec]:
    base = make_world("flat", 0)
    world = World(base.name, 0, base.terrain, (), tuple(structures), base.arena, {}, base.base)
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.2, shape=(50, 50))
    return world, spec


def test_a_roof_above_the_lidar_is_hidden_and_a_low_box_is_not() -> None:
    world, spec = _world()
    ground = float(world.terrain.height_at(3.0, 3.0))
    tall = Structure("habitat", (3.0, 3.0, ground + 1.1), (1.0, 0.5, 1.1), 0.0)
    low = Structure("crate", (7.0, 7.0, ground + 0.2), (0.5, 0.5, 0.2), 0.0)
    world, spec = _world(tall, low)
    hidden = unseeable_cells(world, spec, sensor_height_m=0.8)
    # A 2 m x 1 m footprint on 0.2 m cells: 10 x 4 cell centres strictly inside.
    assert int(hidden.sum()) == 40
    assert hidden[15, 15] and not hidden[35, 35]
    # A lidar above the roof sees it.
    assert not unseeable_cells(world, spec, sensor_height_m=2.5).any()


def test_a_yawed_footprint_is_rotated() -> None:
    world, spec = _world()
    ground = float(world.terrain.height_at(5.0, 5.0))
    st = Structure("wall", (5.0, 5.0, ground + 1.0), (2.0, 0.2, 1.0), np.pi / 2)
    world, spec = _world(st)
    hidden = unseeable_cells(world, spec, 0.8)
    ys, xs = np.nonzero(hidden)
    # Turned a quarter: long along y.
    assert np.ptp(ys) > 3 * np.ptp(xs)


def test_observable_coverage_reaches_one_when_only_roofs_are_left() -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(10, 10))
    arena = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    hidden = np.zeros(spec.shape, dtype=bool)
    hidden[2:4, 2:4] = True  # 4 of 100 cells under a roof
    tracker = CoverageTracker(spec, arena, hidden)
    seen = ~hidden
    tracker.update(5.0, [seen], [True])
    assert tracker.curve[-1][1] == 0.96
    assert tracker.curve_observable[-1][1] == 1.0
    assert 0.0 < time_to_fraction(tracker.curve_observable, 0.99) <= 5.0
    assert time_to_fraction(tracker.curve, 0.99) is None
    # Without hidden cells both curves agree.
    plain = CoverageTracker(spec, arena)
    plain.update(5.0, [seen], [True])
    assert plain.curve[-1][1] == plain.curve_observable[-1][1]
