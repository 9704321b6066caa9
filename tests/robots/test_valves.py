"""Valves and buttons in physics (worlds/valves.py), and the UR10 on the Husky working them.

Short physics: a valve needs its running torque to turn and a button its operating force to
press; the Husky's UR10 closes a valve and presses a button, verified by the joints alone,
and leaves the valve open when it is kept away; bad panels fail with one line.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np
import pytest

import robots.husky as husky
from tests.scenes import physics_spec
from worlds.valves import (
    BUTTON_FORCE,
    PRESS_FRACTION,
    RUN_TORQUE,
    Button,
    Panel,
    Valve,
    add_panel,
    find_fixtures,
)

CONTROL_EVERY = 5  # physics steps per control tick: 100 Hz at 2 ms


def panel_scene(kind: str, make_controller: Callable, build_spec: Callable, stand_height: float,
                panel_x: float, valve: Valve, height: float = 0.8):
    """A flat world, one robot at the origin facing +x, a panel facing it at ``panel_x``
    with ``valve`` (u = 0.15) and a button (u = -0.25).

    Returns:
        (model, data, controller, fixtures, run) where ``run(seconds, until=None)`` steps
        the controller at 100 Hz until the time is up or ``until()`` is true.
    """
    spec, world = physics_spec("flat")
    frame = spec.worldbody.add_frame(pos=[0, 0, world.ground_height(0, 0) + stand_height + 0.03])
    spec.attach(build_spec(), prefix=f"{kind}/", frame=frame)
    panel = Panel("p1", valves=(valve,), buttons=(Button("b1", u=-0.25),))
    add_panel(spec, panel, (panel_x, 0.0, world.ground_height(panel_x, 0) + height), math.pi)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ctrl = make_controller(model, f"{kind}/", world.terrain.height_at)
    ctrl.reset(model, data)

    def run(seconds: float, until: Callable[[], bool] | None = None) -> float:
        t0 = data.time
        while data.time - t0 < seconds - 1e-9:
            ctrl.step(model, data)
            mujoco.mj_step(model, data, CONTROL_EVERY)
            if until is not None and until():
                break
        return data.time - t0

    return model, data, ctrl, find_fixtures(model), run


def _husky(valve: Valve, panel_x: float = 1.2):
    return panel_scene("husky", husky.make_controller, husky.build_spec,
                       husky.CAPABILITIES.stand_height, panel_x, valve)


def _bare(panel: Panel) -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    add_panel(spec, panel, (1.0, 0.0, 1.0), math.pi)
    model = spec.compile()
    return model, mujoco.MjData(model)


# --- the fixtures alone ------------------------------------------------------------------
def test_a_valve_turns_only_under_its_running_torque() -> None:
    model, data = _bare(Panel("p", valves=(Valve("v", turns=1.0),)))
    v = find_fixtures(model)["p/valve/v"]
    dof = model.jnt_dofadr[v.joint]
    turned = {}
    for torque in (0.8 * RUN_TORQUE, 1.2 * RUN_TORQUE):
        mujoco.mj_resetData(model, data)
        for _ in range(500):  # 1 s
            data.qfrc_applied[dof] = torque
            mujoco.mj_step(model, data)
        turned[torque] = v.position(data)
    assert turned[0.8 * RUN_TORQUE] < 0.05  # held by the dry friction (a few mrad of creep)
    assert turned[1.2 * RUN_TORQUE] > 0.5
    assert not v.done(data)  # far from the seat after a fraction of a turn


def test_a_valve_reads_closed_at_its_seat_and_stops_there() -> None:
    model, data = _bare(Panel("p", valves=(Valve("v", turns=0.25),)))
    v = find_fixtures(model)["p/valve/v"]
    assert v.goal == pytest.approx(2 * math.pi * 0.25 - math.radians(5))
    for _ in range(1500):
        data.qfrc_applied[model.jnt_dofadr[v.joint]] = 2 * RUN_TORQUE
        mujoco.mj_step(model, data)
    assert v.done(data)
    assert v.position(data) < 2 * math.pi * 0.25 + 0.05  # the seat is a hard stop


def test_a_button_presses_past_its_operating_force_and_springs_back() -> None:
    model, data = _bare(Panel("p", buttons=(Button("b"),)))
    b = find_fixtures(model)["p/button/b"]
    travel = {}
    for force in (0.8 * BUTTON_FORCE, 1.3 * BUTTON_FORCE):
        mujoco.mj_resetData(model, data)
        for _ in range(500):
            data.qfrc_applied[model.jnt_dofadr[b.joint]] = force
            mujoco.mj_step(model, data)
        travel[force] = b.position(data)
    assert travel[0.8 * BUTTON_FORCE] < b.goal and travel[1.3 * BUTTON_FORCE] >= b.goal
    assert b.goal == pytest.approx(PRESS_FRACTION * 0.005)
    data.qfrc_applied[:] = 0.0
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert b.position(data) < 0.2 * b.goal and not b.done(data)  # a momentary button


def test_fixtures_are_found_under_an_attach_prefix_and_face_the_right_way() -> None:
    inner = mujoco.MjSpec()
    add_panel(inner, Panel("p", valves=(Valve("v", u=0.2),)), (1.0, 0.0, 1.0), math.pi)
    outer = mujoco.MjSpec()
    outer.attach(inner, prefix="hall/", frame=outer.worldbody.add_frame())
    model = outer.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    fx = find_fixtures(model)
    assert list(fx) == ["hall/p/valve/v"] and fx["hall/p/valve/v"].panel == "hall/p"
    v = fx["hall/p/valve/v"]
    # The panel faces -x (yaw pi): into the plate is +x; the wheel sits the stem out in -x;
    # u = 0.2 to the left seen from the front is world -y.
    np.testing.assert_allclose(v.inward(data), [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(v.centre(data), [0.92, -0.2, 1.0], atol=1e-9)


@pytest.mark.parametrize("panel, needle", [
    (Panel("p", valves=(Valve("v", turns=0),)), r"panel 'p' valve 'v': turns must be > 0 full turns, got 0"),
    (Panel("p", valves=(Valve("v", turns=-1.0),)), r"valve 'v': turns must be > 0"),
    (Panel("p", valves=(Valve("v", torque=0.0),)), r"valve 'v': torque must be > 0 N m"),
    (Panel("p", valves=(Valve("v", u=0.45),)), r"valve 'v': at \(u=0.45, v=0.0\) .* off the 1.0 x 0.8 m plate"),
    (Panel("p", valves=(Valve("v"), Valve("w", u=0.1))), r"panel 'p': 'v' and 'w' overlap"),
    (Panel("p", valves=(Valve("v"),), buttons=(Button("v", u=0.3),)), r"button 'v': the name is used twice"),
    (Panel("p"), r"panel 'p': expected at least one valve or button"),
    (Panel("p q", valves=(Valve("v"),)), r"panel name: expected letters, digits"),
    (Panel("p", width=0.0, valves=(Valve("v"),)), r"panel 'p': width must be a positive number"),
    (Panel("p", buttons=(Button("b", travel=0.0),)), r"button 'b': travel must be > 0 metres"),
])
def test_bad_panels_fail_with_one_line_naming_the_field(panel: Panel, needle: str) -> None:
    with pytest.raises(ValueError, match=needle) as e:
        add_panel(mujoco.MjSpec(), panel, (0.0, 0.0, 1.0), 0.0)
    assert "\n" not in str(e.value)


def test_a_panel_name_is_used_once_per_scene() -> None:
    spec = mujoco.MjSpec()
    add_panel(spec, Panel("p", valves=(Valve("v"),)), (0.0, 0.0, 1.0), 0.0)
    with pytest.raises(ValueError, match="panel 'p': a panel of that name is already in the scene"):
        add_panel(spec, Panel("p", buttons=(Button("b"),)), (3.0, 0.0, 1.0), 0.0)


# --- the Husky's UR10 ------------------------------------------------------------------------
def test_the_ur10_closes_a_valve_verified_by_its_joint() -> None:
    model, data, ctrl, fx, run = _husky(Valve("v1", u=0.15, turns=1.0))
    v = fx["p1/valve/v1"]
    run(0.5)
    ctrl.arm.move_named("turn_valve", v.centre(data))
    took = run(30.0, until=lambda: ctrl.arm.reached or ctrl.arm.failure is not None)
    assert ctrl.arm.failure is None, ctrl.arm.failure
    assert ctrl.arm.reached and v.done(data)
    assert ctrl.arm.work.t_done is not None and took < 20.0
    # The key is back out: off the knob, in front of the wheel.
    tip = ctrl.arm.tip_pose(data)[:3, 3]
    assert float((v.centre(data) - tip) @ v.inward(data)) > 0.1
    closed_at = v.position(data)
    run(1.0)
    assert v.position(data) == pytest.approx(closed_at, abs=0.01)  # it stays closed
    assert not ctrl.fallen


def test_a_valve_the_arm_is_kept_from_stays_open() -> None:
    model, data, ctrl, fx, run = _husky(Valve("v1", u=0.15, turns=1.0))
    v = fx["p1/valve/v1"]
    ctrl.arm.move_named("closeup")  # the arm out and busy, but not at the valve
    run(15.0)
    assert ctrl.arm.reached and not ctrl.arm.stowed
    assert abs(v.position(data)) < 0.01 and not v.done(data)


def test_the_ur10_presses_a_button_verified_by_its_joint() -> None:
    model, data, ctrl, fx, run = _husky(Valve("v1", u=0.15, turns=1.0))
    b = fx["p1/button/b1"]
    pressed = []
    ctrl.arm.move_named("press_button", b.centre(data))
    run(15.0, until=lambda: pressed.append(b.done(data)) or ctrl.arm.reached)
    assert ctrl.arm.reached and any(pressed)
    assert not b.done(data)  # released: the spring brought the cap back


def test_a_panel_out_of_reach_fails_with_one_line() -> None:
    model, data, ctrl, fx, run = _husky(Valve("v1", u=0.15, turns=1.0), panel_x=2.6)
    v = fx["p1/valve/v1"]
    ctrl.arm.move_named("turn_valve", v.centre(data))
    run(0.05)
    assert ctrl.arm.failure == "valve p1/valve/v1 is out of the arm's reach"
    assert not ctrl.arm.reached and not v.done(data)
    ctrl.arm.move_named("turn_valve", (10.0, 10.0, 0.0))
    run(0.05)
    assert ctrl.arm.failure.startswith("no valve within 1.0 m of (10.00, 10.00); the scene has: p1/valve/v1")
    with pytest.raises(ValueError, match="pose 'turn_valve' needs the point of the valve"):
        ctrl.arm.move_named("turn_valve")
    ctrl.arm.move_named("stowed")  # a failure does not stick to the next command
    run(5.0, until=lambda: ctrl.arm.reached)
    assert ctrl.arm.reached and ctrl.arm.stowed and ctrl.arm.failure is None


def test_a_command_mid_turn_pulls_the_key_out_first() -> None:
    model, data, ctrl, fx, run = _husky(Valve("v1", u=0.15, turns=1.0))
    v = fx["p1/valve/v1"]
    ctrl.arm.move_named("turn_valve", v.centre(data))
    run(20.0, until=lambda: v.position(data) > 1.0)  # part way round, the key on the knob
    assert ctrl.arm.work.phase == "work"
    work = ctrl.arm.work
    ctrl.arm.move_named("stowed")
    depth = []
    run(15.0, until=lambda: depth.append(
        float((v.centre(data) - ctrl.arm.tip_pose(data)[:3, 3]) @ v.inward(data)))
        or (ctrl.arm.stowed and ctrl.arm.reached))
    assert work.failure == "valve p1/valve/v1: interrupted"
    assert ctrl.arm.stowed and ctrl.arm.reached and not ctrl.fallen
    assert max(depth) > 0.1  # it came straight out along the axle first
    assert 1.0 < v.position(data) < v.goal and not v.done(data)  # left part-turned
