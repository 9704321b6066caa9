"""The trot's fast paths against their numpy reference, bit for bit (like MuJoCo's
rollout_test against its Python loop).

``leg_ik_torque`` and ``TrotController._swing_targets`` run the legs one by one on Python
floats for speed; ``leg_ik_torque_reference`` and the numpy block in ``TrotController.step``
(``fast_paths = False``) are the code they replaced. Both must give the same doubles: any
difference, one ulp included, would change every later step of a chaotic contact
simulation, and ESRIC's decisions with it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import robots.quadruped.trot as trot
from robots.anymal.constants import DIMS as ANYMAL_DIMS
from robots.quadruped.ik import leg_ik_torque, leg_ik_torque_reference
from robots.quadruped.trot import TrotController
from robots.spot.constants import DIMS as SPOT_DIMS
from sim.drive import Segment, goal_at
from sim.runner import Runner
from sim.scene import Placement, build_scene
from worlds.generators import make_world

# Walk, turn at speed both ways, turn in place, stop: every branch of the swing and the
# stance code (lift-off, early touchdown, probing, winding down) runs in a few seconds.
SCHEDULE = [Segment(0.0, 0.8, 0.0, 0.5), Segment(1.5, 1.0, 0.1, -0.6),
            Segment(3.0, 0.0, 0.0, 1.0), Segment(4.0, 0.5, -0.2, 0.0), Segment(4.8, 0.0)]
SECONDS = 5.5


def test_the_float_functions_are_numpys() -> None:
    """What the fast paths rest on: ``math``'s sin/cos/atan2/sqrt and ``abs(complex)``
    give numpy's float64 results (all the C library's here). A platform where numpy
    uses its own vector loops fails here first, not only in a rollout."""
    rng = np.random.default_rng(5)
    x = rng.normal(scale=rng.uniform(0.0, 4.0, 20000))
    y = rng.normal(scale=rng.uniform(0.0, 4.0, 20000))
    xs, ys = x.tolist(), y.tolist()
    for name, fast, ref in [
        ("sin", [math.sin(a) for a in xs], np.sin(x)),
        ("cos", [math.cos(a) for a in xs], np.cos(x)),
        ("atan2", [math.atan2(a, b) for a, b in zip(xs, ys, strict=True)], np.arctan2(x, y)),
        ("sqrt", [math.sqrt(abs(a)) for a in xs], np.sqrt(np.abs(x))),
        ("hypot", [abs(complex(a, b)) for a, b in zip(xs, ys, strict=True)], np.hypot(x, y)),
    ]:
        assert np.array(fast).tobytes() == ref.tobytes(), name


@pytest.mark.parametrize("dims", [SPOT_DIMS, ANYMAL_DIMS], ids=["spot", "anymal"])
def test_leg_ik_torque_matches_reference(dims) -> None:
    geo = dims.geometry()
    nominal = dims.stand_feet()
    rng = np.random.default_rng(3)
    for k in range(3000):
        # Near the stance pose, and far off it (unreachable: stretched or folded legs).
        p = nominal + rng.normal(scale=0.05 if k % 2 else 0.5, size=(3, 4))
        force = tuple(rng.normal(scale=150.0, size=(3, 4)))
        q, tau = leg_ik_torque(geo, p, force)
        q_ref, tau_ref = leg_ik_torque_reference(geo, p, force)
        assert q.tobytes() == q_ref.tobytes(), k
        assert tau.tobytes() == tau_ref.tobytes(), k
        assert leg_ik_torque(geo, p, None)[0].tobytes() == q_ref.tobytes()


# (robot, world, gravity, variant): the ESRIC pair on the rock field (FootholdField
# footholds), Spot with the cautious slowdown walking blind on bumps (footholds from the
# plane through the feet), ANYmal at lunar gravity (softer stance, longer duty).
CASES = {
    "spot-rocks": ("spot", "rocks", 9.81, None),
    "anymal-rocks": ("anymal", "rocks", 9.81, None),
    "spot-blind-caution": ("spot", "bumps_10cm", 9.81, "blind-caution"),
    "anymal-moon": ("anymal", "rocks", 1.62, None),
}


def _rollout(case: str, fast: bool, monkeypatch: pytest.MonkeyPatch) -> tuple[np.ndarray, ...]:
    """qpos and ctrl after every control tick of a robot on a world, walking SCHEDULE."""
    robot, world_name, gravity, variant = CASES[case]
    with monkeypatch.context() as mp:
        if not fast:
            mp.setattr(TrotController, "fast_paths", False)
            mp.setattr(trot, "leg_ik_torque", leg_ik_torque_reference)
        if variant == "blind-caution":
            import robots.spot as spot
            from robots.spot.constants import CAUTION, GAIT
            mp.setattr(spot, "GAIT", replace(GAIT, caution=CAUTION))
        world = make_world(world_name, 0)
        scene = build_scene(world, [Placement(robot, robot, 0.0, 0.0, 0.4)], gravity=gravity)
        ctrl = scene.robots[0].controller
        if variant == "blind-caution":
            assert ctrl.caution is not None
            ctrl.height_fn = ctrl._field = None
        runner = Runner(scene)
        runner.every("goal", runner.control_dt,
                     lambda t: ctrl.set_goal(*[getattr(goal_at(SCHEDULE, t), k)
                                               for k in ("vx", "vy", "wz")]))
        qpos, act = [], []
        while runner.time < SECONDS:
            runner.tick()
            qpos.append(scene.data.qpos.copy())
            act.append(scene.data.ctrl.copy())
        assert not ctrl.fallen
        return np.array(qpos), np.array(act), np.array([ctrl.falls])


@pytest.mark.parametrize("case", list(CASES))
def test_trot_rollout_matches_reference(case: str, monkeypatch: pytest.MonkeyPatch) -> None:
    fast = _rollout(case, True, monkeypatch)
    ref = _rollout(case, False, monkeypatch)
    # The robot really walked and turned (a frozen robot would match trivially).
    assert np.linalg.norm(fast[0][-1, :2] - fast[0][0, :2]) > 0.5
    for name, a, b in zip(("qpos", "ctrl", "falls"), fast, ref, strict=True):
        assert a.shape == b.shape
        bad = np.flatnonzero((a != b).any(axis=tuple(range(1, a.ndim))))
        assert len(bad) == 0, f"{name} differs first at tick {bad[0] if len(bad) else None}"
        assert a.tobytes() == b.tobytes(), name


def _near_reference(field, xy: np.ndarray, radius: float) -> np.ndarray:
    """FootholdField.near as first written: the bucket range in numpy, every key looked up."""
    if not field._buckets:
        return np.zeros(0, int)
    reach = radius + field._reach
    lo = np.floor((xy.min(axis=1) - reach) / field.cell).astype(int)
    hi = np.floor((xy.max(axis=1) + reach) / field.cell).astype(int)
    out: list[int] = []
    for i in range(lo[0], hi[0] + 1):
        for j in range(lo[1], hi[1] + 1):
            out.extend(field._buckets.get((i, j), ()))
    return np.asarray(out, int)


def test_foothold_near_equals_its_reference() -> None:
    """The float path returns what the numpy bucket loop does, in its order, on queries
    inside, across and outside the rocks' extent (negative coordinates too)."""
    from robots.quadruped.footholds import FootholdField

    rng = np.random.default_rng(7)
    rocks = np.column_stack([rng.uniform(-20, 20, 40), rng.uniform(-5, 30, 40),
                             rng.uniform(-0.1, 0.1, 40), rng.uniform(0.05, 0.45, 40)])
    field = FootholdField(lambda x, y: np.zeros_like(x), rocks)
    hits = 0
    for _ in range(3000):
        c = rng.uniform(-30, 40, 2)
        xy = c[:, None] + rng.uniform(-0.6, 0.6, (2, 4))
        r = float(rng.uniform(0.0, 0.2))
        got, ref = field.near(xy, r), _near_reference(field, xy, r)
        assert got.dtype == ref.dtype and got.tolist() == ref.tolist()
        hits += len(ref) > 0
    assert 100 < hits < 2900  # both branches taken


def test_the_edge_guard_sees_a_slip_face_ahead_and_not_a_gentle_slope() -> None:
    # Desert seed 1: ANYmal trotted over a dune crest onto a 41° slip face and fell. The
    # guard probes the terrain ``edge_ahead`` m along the walking direction.
    import math
    from types import SimpleNamespace

    from robots.quadruped.trot import TrotController, TrotParams, _cross_rises

    def dune(x, y):  # flat to x = 1.2, then a 41° face
        x = np.asarray(x, float)
        return np.where(x > 1.2, (x - 1.2) * math.tan(math.radians(41.0)), 0.0) + 0.0 * y

    hx, hy = _cross_rises(dune, [2.0], [0.0], 0.25)
    assert math.degrees(math.atan(hx[0] / 0.5)) == pytest.approx(41.0)
    assert hy[0] == 0.0
    params = TrotParams(edge_max_deg=28.0)
    ctl = SimpleNamespace(_edge_t=-math.inf, _edge=False, _field=None, height_fn=dune,
                          params=params, edge_stops=0)
    steep = TrotController._steep_ahead
    assert steep(ctl, 0.0, 0.6, 0.0, 1.0, 0.0)  # heading +x, the face 0.6 m ahead
    assert ctl.edge_stops == 1
    assert not steep(ctl, 0.2, 0.6, 0.0, -1.0, 0.0)  # turned away: flat ahead
    ctl.height_fn = lambda x, y: 0.3 * np.asarray(x, float)  # a 17° slope everywhere
    assert not steep(ctl, 0.4, 0.0, 0.0, 1.0, 0.0)
