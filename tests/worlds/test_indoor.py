"""The indoor world: walls from a floor plan, doorways as gaps, equipment, validation with
one-line errors, and walls that MuJoCo, the lidar and the elevation map all see."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from autonomy.mapping import GridMap, GridSpec, MapConfig
from missions.scenario import ScenarioError, load_scenario
from sim.lidar import KIND_STRUCTURE, Lidar, LidarPattern
from worlds.generators import make_world
from worlds.indoor import DEFAULT_PLAN, FloorPlan, build_indoor, segment_crossings
from worlds.mujoco_terrain import add_terrain


def _plan(**kw) -> FloorPlan:
    return FloorPlan.model_validate({**DEFAULT_PLAN, **kw})


def test_walls_close_the_rooms_and_doorways_open_them() -> None:
    w = build_indoor(_plan())
    # Entry (0..8 x 0..8) to the corridor through the doorway at (8, 1.5): no wall.
    assert segment_crossings(w.walls, (4.0, 1.5), (12.0, 1.5)) == 0
    # Entry to the corridor beside the doorway: one wall.
    assert segment_crossings(w.walls, (4.0, 2.95), (12.0, 2.6)) == 1
    # Entry to the reactor hall: the wall at x = 8 only.
    assert segment_crossings(w.walls, (4.0, 4.0), (15.0, 8.0)) == 1
    # Through the vault's doorway (4, 8): nothing.
    assert segment_crossings(w.walls, (4.0, 4.0), (4.0, 11.0)) == 0
    # Out of the building: the outer wall.
    assert segment_crossings(w.walls, (4.0, 4.0), (-1.0, 4.0)) == 1
    # A shared edge is one wall, not two (each room's edge merged once).
    assert segment_crossings(w.walls, (4.0, 10.0), (12.0, 10.0)) == 1


def test_the_floor_mask_leaves_out_walls_and_holds_the_rooms() -> None:
    w = build_indoor(_plan())
    floor = w.fields["floor"]
    assert floor.value_at(4.0, 4.0) == 1.0
    assert floor.value_at(8.0, 5.0) == 0.0  # inside the wall at x = 8
    rooms = sum(r.w * r.h for r in w.plan.rooms)
    area = float(floor.values.sum()) * floor.resolution**2
    assert 0.8 * rooms < area < rooms


def test_thresholds_and_ramps_raise_the_floor_a_little() -> None:
    plan = _plan(ramps=[{"x": 12.0, "y": 1.5, "axis": "y", "length_m": 2.6, "width_m": 0.4,
                         "height_m": 0.04}])
    w = build_indoor(plan)
    g = w.terrain
    assert g.height_at(12.0, 1.5) == pytest.approx(0.04, abs=1e-6)
    assert g.height_at(12.5, 1.5) == 0.0
    assert g.height_at(8.0, 1.5) == pytest.approx(0.02, abs=1e-6)  # the sill of a doorway
    assert float(g.heights.max()) <= 0.04 + 1e-9


def test_the_indoor_world_is_registered() -> None:
    w = make_world("indoor", 3)
    assert w.name == "indoor" and len(w.structures) >= 8


def test_mujoco_and_the_lidar_see_the_walls_and_the_map_marks_them() -> None:
    w = build_indoor(_plan())
    spec = mujoco.MjSpec()
    add_terrain(spec, w)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.array([-1], np.int32)
    # From (4, 4, 0.6) toward -x: the west wall's inner face is at x = 0.15.
    d = mujoco.mj_ray(model, data, np.array([4.0, 4.0, 0.6]), np.array([-1.0, 0.0, 0.0]), None,
                      1, -1, geomid)
    assert d == pytest.approx(3.85, abs=1e-6)
    assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(geomid[0])).startswith("wall_")
    lidar = Lidar(w, LidarPattern(channels=4, vfov=(math.radians(-5), math.radians(5)),
                                  h_samples=90, max_range=10.0, range_noise=0.0, dropout=0.0))
    scan = lidar.scan(np.array([2.0, 4.0, 0.6]), np.eye(3), np.random.default_rng(0))
    hit = scan.hit & (scan.kind == KIND_STRUCTURE)
    assert hit.sum() > 0.5 * len(scan.ranges)
    pts = scan.points_except(-1)
    gs = GridSpec.from_bounds(w.terrain.bounds, 0.2)
    gmap = GridMap(gs, MapConfig(resolution=0.2, mapping_range=5.0))
    floor = np.column_stack([np.random.default_rng(1).uniform(0.5, 7.5, (4000, 2)), np.zeros(4000)])
    gmap.insert(np.vstack([pts, floor]), np.array([2.0, 4.0, 0.6]))
    iy, ix = gs.cell_of(np.array([[0.1, 4.0]]))  # the west wall's face
    assert not np.isfinite(gmap.cost[int(iy[0]), int(ix[0])])  # an obstacle
    iy, ix = gs.cell_of(np.array([[3.0, 4.0]]))
    assert np.isfinite(gmap.cost[int(iy[0]), int(ix[0])])  # the floor is free


@pytest.mark.parametrize("override, field", [
    ("floor_plan.rooms[1].y=6.0", "floor_plan: rooms[1] 'vault' overlaps rooms[0] 'entry'"),
    ("floor_plan.doorways[0].x=6.0", "floor_plan: doorways[0]: (6.0, 2.0) is not on a wall"),
    ("floor_plan.panels[0].at_m=15.6", "floor_plan: panels[0]: "),
    ("floor_plan.panels[0].valves=[{name: v1, at_m: 2.35}]",
     "floor_plan: panels[0].valves[0] 'v1': outside its panel"),
    ("floor_plan.panels[0].valves[0].at_m=0.05",  # the rim would stick out past the edge
     "floor_plan: panels[0].valves[0] 'coolant': outside its panel"),
    ("floor_plan.panels[0].valves[1].at_m=0.5",
     "floor_plan: panels[0]: panel 'hall_panel': 'coolant' and 'scram' overlap"),
    ("floor_plan.panels[1].valves[1].torque_nm=3",
     "floor_plan: panels[1].valves[1] 'pump_stop': a button has no turns or torque_nm"),
    ("floor_plan.panels[0].valves[0].torque_nm=-1",
     "floor_plan.panels[0].valves[0].torque_nm: expected a value greater than 0, got -1"),
    ("floor_plan.sources[0].x=40", "floor_plan: sources[0] 'hall_source': (40.0, 9.0) is not inside"),
    ("team[0].start.x=-0.5", "team[0].start: (-0.5, 2.0) is not inside any room"),
    ("floor_plan.panels[0].room=attic", "floor_plan: panels[0].room: unknown room 'attic'"),
])
def test_bad_floor_plans_fail_with_one_line_naming_the_field(override: str, field: str) -> None:
    with pytest.raises(ScenarioError) as e:
        load_scenario("enrich", [override])
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith("enrich.yaml: ") and field in msg


def test_the_panels_valves_and_buttons_are_in_physics_where_the_tasks_say() -> None:
    from sim.scene import Placement, build_scene  # noqa: F401  (the scene path is the mission's)
    from worlds.indoor import panel_mounts
    from worlds.valves import find_fixtures

    scn = load_scenario("enrich")
    w = build_indoor(scn.floor_plan)
    spots = {f.key: f for f in w.fixtures()}
    assert sorted(spots) == ["hall_panel/button/scram", "hall_panel/valve/coolant",
                             "pump_panel/button/pump_stop", "pump_panel/valve/drain"]
    coolant = spots["hall_panel/valve/coolant"]
    # The hall panel: on the reactor hall's north wall (y = 14), 4 m from its west end
    # (x = 8), 2.4 m wide; the valve 0.4 m from the panel's west edge, its wheel 8 cm out
    # of the plate on the cabinet's face (wall half-thickness 0.15 + depth 0.25).
    assert (coolant.x, coolant.y) == pytest.approx((8.0 + 4.0 - 1.2 + 0.4, 14.0 - 0.4 - 0.08))
    assert coolant.normal == pytest.approx(-math.pi / 2)  # it faces south, into the hall
    assert (coolant.turns, coolant.torque) == (4.0, 6.0)
    assert spots["pump_panel/valve/drain"].torque == 2.0
    spec = mujoco.MjSpec()
    add_terrain(spec, w)
    w.add_fixtures(spec)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    found = find_fixtures(model)
    assert set(found) == set(spots)
    for key, f in found.items():
        assert f.centre(data) == pytest.approx((spots[key].x, spots[key].y, spots[key].z), abs=1e-3)
        # Into the plate is away from the room: the opposite of the panel's facing.
        n = spots[key].normal
        assert f.inward(data)[:2] == pytest.approx((-math.cos(n), -math.sin(n)), abs=1e-6)
        assert not f.done(data)  # open / released at the start
    # The valve's stiffness is the plan's: 6 N m of dry friction on the coolant valve.
    assert model.dof_frictionloss[model.jnt_dofadr[found["hall_panel/valve/coolant"].joint]] == 6.0
    assert len(panel_mounts(scn.floor_plan)) == 2


def test_a_panel_across_a_doorway_is_refused() -> None:
    with pytest.raises(ScenarioError, match=r"panels\[1\]: stands across doorways\[2\]"):
        load_scenario("enrich", ["floor_plan.panels[1].wall=west", "floor_plan.panels[1].at_m=1.5"])
