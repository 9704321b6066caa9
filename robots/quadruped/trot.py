"""Trot controller for a quadruped inside a compiled (multi-robot) scene.

The recipe is the one that walked on this machine (docs/design.md §4.3):

* a trot clock (diagonal pairs LF+RH and RF+LH, duty ``duty``) whose period shortens with
  speed, so the stride stays reachable at top speed;
* stance feet stay where they landed; their joint targets are the leg IK for the body at
  its *desired* pose (integrated from the rate-limited velocity goal and clamped to
  ±8 cm / ±0.2 rad of the actual pose), so the joint stiffness acts as a 6-axis spring that
  pulls the body along;
* desired height = plane through the footholds + stand height; desired roll/pitch follow
  70 % of that plane;
* a gravity torque ``-J^T f`` that shares the weight over the stance feet, and a
  ``kv × (rate of the joint targets)`` term so the actuators' damping does not drag the
  stance legs;
* swing feet land at the Raibert point ``hip + v T_stance / 2 + k (v - v_cmd)`` (hip
  velocity, so turning is included), capped, at the terrain height when a height
  function is given (else on the plane through the footholds), aiming ``land_depth``
  below the ground so contact is made; a foot that touches down late in its swing
  becomes a stance foot at once, one that ends its swing in the air keeps reaching down;
* swing paths are followed in the actual body frame, and the pose the stance IK solves
  for is shifted against the velocity error (a damper through the joint stiffness; it
  keeps ANYmal's trot from rocking in yaw).

Speed (the controller runs at 100 Hz for every robot): the geometry is numpy on (3, 4)
arrays (rows x/y/z or HAA/HFE/KFE, columns LF, RF, LH, RH), scalars of the base pose are
Python floats, the per-leg state machine runs on 4-bit masks (``_MASK``), state is read
through views cached at ``reset``, the footholds' plane is refitted only when a foothold
moves and terrain heights are queried only when a landing point moved. The hottest
per-leg code (swing targets, leg IK, servo set points) runs leg by leg on Python floats,
where a numpy call costs more than the arithmetic on four numbers; it does the numpy
reference's operations in its order, so the result is bit-identical (``fast_paths``
False runs the reference; tests/robots/test_trot_reference.py compares the two).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from robots.quadruped.builder import JOINTS, LEGS, QuadrupedDims
from robots.quadruped.caution import Caution, CautionParams
from robots.quadruped.footholds import FootholdField
from robots.quadruped.ik import leg_ik_torque, leg_ik_torque_rows
from robots.quadruped.recovery import RecoveryParams, SelfRighting

HeightFn = Callable[[np.ndarray, np.ndarray], np.ndarray]

# Legs as bits of a 4-bit mask (LF 1, RF 2, LH 4, RH 8): the per-leg state machine runs on
# Python ints, and _MASK[bits] turns a mask into a boolean array for the geometry.
# Trot pairs: LF and RH swing together (pair A), RF and LH half a period later (pair B).
_PAIR_A = 0b1001
_PAIR_B = 0b0110
_ALL = 0b1111
_MASK = [np.array([(m >> i) & 1 == 1 for i in range(4)]) for m in range(16)]
_MASKF = [mk.astype(np.float64) for mk in _MASK]
_NPOP = [bin(m).count("1") for m in range(16)]
_TWO_PI = 2.0 * math.pi
EARTH_G = 9.81
# A foot this far above the ground under it at the start hangs (on a slope): its foothold
# starts on the ground (see _start_gait).
HANGING_FOOT_M = 0.05
GRAVITY_PERIOD_CAP = 2.0
# Foothold selection (FootholdField): a foothold moved off a rock may lie this much farther
# from the hip than ``step_cap`` (the legs reach ~0.45 m out at stand height); a swing
# over a rock clears its top by SWING_CLEARANCE; one that would need more than
# MAX_SWING_LIFT keeps the normal step height.
FOOTHOLD_EXTRA_REACH = 0.1
SWING_CLEARANCE = 0.04
MAX_SWING_LIFT = 0.3
# A swing whose landing point was moved off a step edge keeps its Raibert point from this
# fraction of the swing on (``TrotParams.step_edge_margin``).
EDGE_FREEZE_AT = 0.6


@dataclass(frozen=True)
class TrotParams:
    """Gait and controller settings (per robot kind, in its constants).

    Attributes:
        period_slow: Gait period at standstill, s.
        period_fast: Gait period at ``fast_speed`` and above, s.
        fast_speed: Speed at which the period reaches ``period_fast``, m/s.
        duty: Fraction of the period a foot is on the ground.
        step_height: Swing foot lift above the straight line, m.
        max_speed: Forward/lateral goal clamp, m/s.
        max_yaw_rate: Yaw-rate goal clamp, rad/s.
        accel: Rate limit of the linear velocity goal, m/s².
        yaw_accel: Rate limit of the yaw-rate goal, rad/s².
        k_raibert: Velocity-error gain of the foot placement, s.
        step_cap: Largest foothold offset from the nominal foot position, m.
        land_depth: How far below the ground the swing aims, m.
        pose_clamp_xy: Desired position kept within this of the actual, m.
        pose_clamp_yaw: Desired yaw kept within this of the actual, rad.
        attitude_follow: Fraction of the footholds' plane slope the body follows.
        touch_threshold: Foot normal force that counts as a touchdown, N.
        early_touch_after: Swing fraction after which a touchdown ends the swing.
        descend_at: Swing fraction by which the foot reaches its (below-ground) landing
            height; the rest of the swing presses on down, which makes up for the lag of
            the joint servos.
        probe_speed: Speed at which a foot that landed in the air reaches down, m/s.
        probe_depth: How far below its landing point such a foot may reach, m.
        fall_height: Fallen when the base is below this fraction of the stand height.
        fall_tilt: Fallen when the base tilts more than this, rad.
        control_dt: Control period assumed on the first tick, s.
        swing_in_actual_frame: Swing paths in the actual body frame (else the desired).
        pose_damping: Body damping as a pose shift per unit velocity error, s.
        height_query_tolerance: Landing points are re-queried for their ground height
            once one moved this far since its last query, m.
        attitude_damping: Roll/pitch damping as an angle shift per unit rate, s.
        yaw_damping: Yaw damping as an angle shift per unit yaw-rate error, s.
        steep_from_deg: Inclination of the footholds' plane at which the steep-ground
            gait starts to blend in, deg (90: never).
        steep_full_deg: Inclination at which it is fully in, deg.
        steep_speed: Speed goal scale on fully steep ground.
        steep_yaw: Yaw-rate goal scale on fully steep ground.
        steep_duty: Duty on fully steep ground (overlapping stances: four feet down for a
            while each half cycle, a support area instead of a diagonal line).
        steep_lower: Body lowered by this fraction of the stand height on steep ground.
        steep_widen: Feet placed this much farther out sideways on steep ground, m.
        steep_attitude: Fraction of the plane's slope the body follows on steep ground
            (None: ``attitude_follow``).
        steep_probe: The ground's inclination is taken over this distance to each side
            of the base (from the terrain heights, rocks left out), m.
        edge_max_deg: Edge guard: no walking on towards ground steeper than this ahead
            (the inclination at ``edge_ahead`` m along the walking direction, from the
            terrain heights, rocks left out), deg; turning and walking elsewhere go on.
            90: off.
        edge_ahead: Where ahead the edge guard looks, m.
        weight_by_position: Share the weight over the stance feet by their horizontal
            position relative to the base (zero moment about it) instead of equally.
        settle_start: Do not open the first swing until the feet are loaded (a robot
            dropped onto a slope otherwise starts trotting in the air).
        caution: Cautious slowdown on unexpected stimuli (robots/quadruped/caution.py);
            None: off.
        stance_stiffness: Scale of the stance legs' joint stiffness (the servo's target is
            moved toward the measured angle: ``q + s (q_target - q)``); the gravity
            torque is kept whole. Below 1 under weak gravity (``adapt_to_gravity``): a leg
            spring tuned for Earth weight bounces a Moon-weight body off the ground.
        low_gravity_stiffness: ``stance_stiffness`` becomes ``(g / g_earth) **`` this
            under weaker gravity (0: unchanged).
        low_gravity_duty: Duty under weaker gravity (None: ``duty``): longer stances keep
            more feet on a ground the body barely presses on.
        probe_in_actual_frame: A stance foot that is not loaded yet (its swing ended in
            the air) is placed in the actual body frame, as a swing foot is, not about the
            desired pose: that pose may lie 8 cm and 0.2 rad off the actual one, and the
            target's jump at the switch flung an unloaded foot 20 cm sideways at 5 m/s
            (ANYmal, 10 cm steps: into a step face, where the heightfield trapped it).
        max_swing_lift: A swing over a rock that would need more lift than this keeps the
            normal step height, m (the legs' reach: a foot lifted higher comes so near the
            hip that the IK leaves the HAA range).
        plane_min_spread: The footholds' plane fit treats the footholds as spread at least
            this fraction of the standing footprint's narrower spread (its scatter's smaller
            eigenvalue): four footholds nearly in a line (feet drawn in while turning in
            place) otherwise fit a steep plane across the line, which the body's attitude
            followed — a 46° roll goal from one foot on a 15 cm rock, and a fall (ESRIC
            greedy seed 2). 0.25: at 0.5 (7° on that trace) and 0.35 ANYmal's yaw rate on
            the lunar arc fell to 0.41 and 0.40 rad/s of 0.5 asked (its bench floor is ±15 %);
            the fall test no longer reads this plane alone (``_fall_ground``).
        plane_max_slope_deg: Steepest slope the footholds' plane may report, deg.
        step_edge_margin: Footholds off step edges (``FootholdField.off_edges``): a landing
            point whose footprint (foot radius + this) is not flat to
            ``step_edge_residual`` moves to the nearest flat ground, m (0: off). A foot
            landing on a heightfield step's edge is wedged between its cells' prisms and
            held with kilonewtons (ANYmal, 10 cm steps: 5 s at 20-28 kN, then over).
        step_edge_residual: Largest departure of the footprint's ground from a plane that
            counts as flat, m (a 10 cm step's edge reads 0.015-0.043, 5 cm ones half
            that; ESRIC's lunar ground at most 0.0045).
        restance_tilt_deg: Standing still, a body this far off its desired roll or pitch
            takes one gait cycle of steps in place, which plants the feet under the hips
            again, deg (90: never). Why: a stance left skewed by a stop in mid-turn loads
            one side's feet lightly; MuJoCo's soft friction lets a lightly loaded foot
            creep under the legs' sideways push, the support narrows, the body rolls
            further onto the loaded side, and the creep feeds itself. Spot with its arm
            stood idle 115 s in ENRICH (seed 4) while its roll crept from -3° to -11°,
            then tipped over; on flat ground, a stop after 1.8 s of 0.3 m/s sideways at
            -0.6 rad/s crept from 5° to 11.5° in 150 s.
        restance_growth_deg: ... and only once the error has grown this much since the
            stance settled (1 s after the last step), deg: a creep, not a stance that
            stands tilted on rough ground (ESRIC seed 1 lost 38 s of t99 when every
            standing error over 4° re-stanced).
        restance_every_s: Least time between two re-stances, s.
    """

    period_slow: float = 0.5
    period_fast: float = 0.4
    fast_speed: float = 1.6
    duty: float = 0.5
    step_height: float = 0.08
    max_speed: float = 1.6
    max_yaw_rate: float = 1.0
    accel: float = 1.0
    yaw_accel: float = 2.0
    k_raibert: float = 0.15
    step_cap: float = 0.3
    land_depth: float = 0.015
    pose_clamp_xy: float = 0.08
    pose_clamp_yaw: float = 0.2
    attitude_follow: float = 0.7
    touch_threshold: float = 5.0
    early_touch_after: float = 0.5
    descend_at: float = 0.85
    probe_speed: float = 0.5
    probe_depth: float = 0.08
    fall_height: float = 0.5
    fall_tilt: float = math.radians(60.0)
    control_dt: float = 0.01
    swing_in_actual_frame: bool = True
    pose_damping: float = 0.05
    height_query_tolerance: float = 0.03
    attitude_damping: float = 0.0
    yaw_damping: float = 0.03
    steep_from_deg: float = 90.0
    steep_full_deg: float = 90.0
    steep_speed: float = 1.0
    steep_yaw: float = 1.0
    steep_duty: float | None = None
    steep_lower: float = 0.0
    steep_widen: float = 0.0
    steep_attitude: float | None = None
    steep_probe: float = 0.5
    edge_max_deg: float = 90.0
    edge_ahead: tuple[float, ...] = (0.6, 1.0)
    weight_by_position: bool = False
    settle_start: bool = False
    caution: CautionParams | None = None
    stance_stiffness: float = 1.0
    low_gravity_stiffness: float = 0.0
    low_gravity_duty: float | None = None
    probe_in_actual_frame: bool = False
    max_swing_lift: float = MAX_SWING_LIFT
    plane_min_spread: float = 0.25
    plane_max_slope_deg: float = 35.0
    step_edge_margin: float = 0.0
    step_edge_residual: float = 0.01
    restance_tilt_deg: float = 90.0
    restance_growth_deg: float = 2.0
    restance_every_s: float = 3.0


def _tilt_off(roll_d: float, pitch_d: float, r20: float, r21: float, r22: float) -> float:
    """How far the body (rotation matrix entries r20, r21, r22) is off the roll and pitch
    ``roll_d``, ``pitch_d`` (rad): the larger of the two errors, rad."""
    roll = math.atan2(r21, r22)
    pitch = math.asin(min(max(-r20, -1.0), 1.0))
    return max(abs(roll - roll_d), abs(pitch - pitch_d))


def adapt_to_gravity(params: TrotParams, g: float) -> TrotParams:
    """The gait for gravity ``g`` (m/s²): dynamically similar to the Earth gait.

    Froude similarity (gait timing ∝ sqrt(L / g), speed ∝ sqrt(g L)): under weaker gravity a
    body falls back more slowly, so a swing that lasts as long as on Earth lands before the
    body has settled and the trot turns into hopping. The period stretches by
    sqrt(g_earth / g) (capped at GRAVITY_PERIOD_CAP: on the Moon 2.46×, so 2×) and the goal
    speeds shrink by the same factor, so the stride length stays the one the legs reach.
    """
    if g >= EARTH_G * 0.95:
        return params
    k = min(math.sqrt(EARTH_G / max(g, 1e-3)), GRAVITY_PERIOD_CAP)
    soft = (g / EARTH_G) ** params.low_gravity_stiffness
    return replace(params, period_slow=params.period_slow * k,
                   period_fast=params.period_fast * k, max_speed=params.max_speed / k,
                   fast_speed=params.fast_speed / k, accel=params.accel / k,
                   stance_stiffness=params.stance_stiffness * soft,
                   duty=params.duty if params.low_gravity_duty is None
                   else params.low_gravity_duty)


def _span(model: mujoco.MjModel, ids: list[int]) -> slice | np.ndarray:
    """A slice when the addresses are contiguous (cheaper to index), else the array."""
    a = np.asarray(ids)
    if np.all(np.diff(a) == 1):
        return slice(int(a[0]), int(a[-1]) + 1)
    return a



def _cross_rises(height_fn: HeightFn, cx: list[float], cy: list[float], d: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The ground's rise across ``2·d`` along x and along y at each centre (cx, cy): the
    terrain probed ``d`` to each side (+x, −x, +y, −y); (rise_x, rise_y), each (N,)."""
    x = np.asarray(cx, float)[:, None] + np.array([d, -d, 0.0, 0.0])
    y = np.asarray(cy, float)[:, None] + np.array([0.0, 0.0, d, -d])
    h = np.asarray(height_fn(x.ravel(), y.ravel()), float).reshape(-1, 4)
    return h[:, 0] - h[:, 1], h[:, 2] - h[:, 3]

class TrotController:
    """Velocity-goal trot for one quadruped (implements ``LocomotionController``).

    Args:
        model: The compiled scene model.
        prefix: The robot's name prefix in the scene (``"spot/"``).
        dims: The robot's dimensions (the same that built its spec).
        params: Gait settings.
        height_fn: Ground height ``z = f(x, y)`` (vectorized over arrays), or None to walk
            blind (footholds from the plane through the current feet).
    """

    #: Run the per-leg Python-float versions of the hot numpy code (bit-identical to it:
    #: tests/robots/test_trot_reference.py runs both and compares every qpos and ctrl).
    #: False runs the numpy reference, kept in :meth:`step` and beside it.
    fast_paths: bool = True

    def __init__(
        self,
        model: mujoco.MjModel,
        prefix: str,
        dims: QuadrupedDims,
        params: TrotParams,
        height_fn: HeightFn | None = None,
        recovery: RecoveryParams | None = None,
    ) -> None:
        self.prefix = prefix
        self.dims = dims
        g = float(-model.opt.gravity[2])
        self.params = params = adapt_to_gravity(params, g)
        self.height_fn = height_fn
        self._field = height_fn if isinstance(height_fn, FootholdField) else None
        self.geo = dims.geometry()

        def nid(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, prefix + name)
            if i < 0:
                raise ValueError(f"{prefix!r}: no {kind.name} named {prefix + name!r} in the model")
            return i

        self._base = nid(mujoco.mjtObj.mjOBJ_BODY, "base")
        jnt = int(model.body_jntadr[self._base])
        if model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"{prefix}base has no free joint")
        self._qa = int(model.jnt_qposadr[jnt])
        self._va = int(model.jnt_dofadr[jnt])
        acts = [nid(mujoco.mjtObj.mjOBJ_ACTUATOR, f"{lg}_{jn}") for lg in LEGS for jn in JOINTS]
        self._act = _span(model, acts)
        self._jq = model.jnt_qposadr[model.actuator_trnid[acts, 0]].reshape(4, 3).T.copy()
        # Getting up after a fall (robots/quadruped/recovery.py); None holds the joints.
        self._righting = SelfRighting(dims, recovery) if recovery is not None else None
        self.falls = 0
        self.recoveries = 0
        self.restances = 0  # re-stances since the last reset
        #: The cautious slowdown's state (None when ``params.caution`` is None).
        self.caution = Caution(params.caution) if params.caution is not None else None
        self._sites = np.array([nid(mujoco.mjtObj.mjOBJ_SITE, f"{lg}_foot") for lg in LEGS])
        touch = [nid(mujoco.mjtObj.mjOBJ_SENSOR, f"{lg}_touch") for lg in LEGS]
        self._touch = _span(model, [int(model.sensor_adr[s]) for s in touch])
        self._mass = float(model.body_subtreemass[self._base])
        # The weight the stance legs carry, from the model's gravity (Earth, Moon, Mars).
        self._g = g
        # Per-actuator gains from the model (they are what the physics applies).
        kp = model.actuator_gainprm[acts, 0]
        kv = -model.actuator_biasprm[acts, 2]
        self._inv_kp = (1.0 / kp).reshape(4, 3).T.copy()
        self._kv_over_kp = (kv / kp).reshape(4, 3).T.copy()
        self._inv_kp_rows = self._inv_kp.tolist()
        self._kv_over_kp_rows = self._kv_over_kp.tolist()
        nominal = dims.stand_feet()  # (3, 4) base frame
        self._nominal_xy = nominal[:2].copy()
        # The plane fit's floor on the footholds' scatter (see ``plane_min_spread``).
        dxy = nominal[:2] - nominal[:2].mean(axis=1, keepdims=True)
        self._plane_floor = params.plane_min_spread * float(np.linalg.eigvalsh(dxy @ dxy.T)[0])
        self._plane_max_grad = math.tan(math.radians(params.plane_max_slope_deg))
        self._r = dims.foot_radius
        self._data: mujoco.MjData | None = None
        self._goal = (0.0, 0.0, 0.0)
        self._fallen = False
        self._hold: np.ndarray | None = None
        self._period = params.period_slow
        # Constant factors of the swing profile.
        self._perp_sign = np.array([[-1.0], [1.0]])
        self._widen_dir = np.array([[0.0] * 4, [1.0, -1.0, 1.0, -1.0]])
        self._q = np.empty((3, 4))
        self._sw = np.empty((3, 4))
        self._col = np.empty((3, 1))

    # ------------------------------------------------------------------ protocol

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Take the state in ``data`` (after ``mj_forward``) as the start; write a hold."""
        self._bind(data)
        self._last_time: float | None = None
        self._goal = (0.0, 0.0, 0.0)
        self._fallen = False
        self._hold = None
        self.falls = 0
        self.recoveries = 0
        self.restances = 0
        if self.caution is not None:
            self.caution.reset()
        self._slip_t = np.full(4, math.inf)  # inf: not planted; -inf: anchored
        self._slip_xy = np.zeros((2, 4))
        if self._righting is not None:
            self._righting.state = SelfRighting.DONE
        self._start_gait()
        self.step(model, data)

    def _start_gait(self) -> None:
        """Gait state from the pose now: feet where they stand, clock stopped, command 0."""
        self._phase = 0.0
        self._walking = False
        self._vcmd = [0.0, 0.0, 0.0]
        px, py, _ = self._pos.tolist()
        self._pdes = [px, py]
        w, x, y, z = self._quat.tolist()
        self._yaw_des = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        feet = self._site_xpos[self._sites].T.copy()  # (3, 4) world
        if self.height_fn is not None:
            # A foot that hangs clearly (more than the scene's 3 cm drop) gets its foothold
            # on the ground under it: dropped onto a slope, the downhill legs reach down at
            # once instead of the body falling onto the uphill pair (desert seeds 3-5 fell
            # so within 0.3 s). The others land as they did (a user's lighter quadruped
            # drifted 24 cm standing when every foothold was lowered).
            gz = np.asarray(self.height_fn(feet[0], feet[1]), float) + self._r
            feet[2] = np.where(feet[2] - gz > HANGING_FOOT_M, gz, feet[2])
        self._foothold = feet
        self._land_z = feet[2].copy()
        self._swing_start = feet.copy()
        # Leg state as 4-bit masks (see _MASK).
        self._in_swing = 0
        self._touched = 0
        self._window = 0
        self._loaded = _ALL
        self._plane_dirty = True
        self._plane = (0.0, 0.0, 0.0, 0.0, 0.0)
        self._land_cache_xy = np.full((2, 4), np.inf)
        self._land_cache_z = np.zeros(4)
        self._land_shift = np.zeros((2, 4))
        self._edge_keep = np.full((2, 4), np.nan)  # this swing's landing point off a step edge
        self._edge_frozen = np.full((2, 4), np.nan)  # its Raibert point, frozen late in the swing
        self._lift = np.full(4, self.params.step_height)
        self._qdes_prev: np.ndarray | None = None
        self._period = self.params.period_slow
        self._steep = 0.0
        self._incl = 0.0
        self._incl_t = -math.inf
        self._edge_t = -math.inf
        self._edge = False
        self.edge_stops = 0
        self._restance_until = -math.inf  # stepping in place until then (re-stance)
        self._restance_ok = -math.inf  # no new re-stance before then
        self._stood_at = -math.inf  # the gait clock stopped then
        self._stand_err: float | None = None  # attitude error once the stance settled, rad

    def set_goal(self, vx: float, vy: float, wz: float) -> None:
        """Set the body-frame velocity goal (m/s, m/s, rad/s); clamped to the limits."""
        p = self.params
        self._goal = (
            min(max(float(vx), -p.max_speed), p.max_speed),
            min(max(float(vy), -p.max_speed), p.max_speed),
            min(max(float(wz), -p.max_yaw_rate), p.max_yaw_rate),
        )

    @property
    def fallen(self) -> bool:
        """Down: the base went below ``fall_height`` × stand height or tilted too far, and
        has not got up again (without self-righting it stays down)."""
        return self._fallen

    @property
    def recovering(self) -> bool:
        """Whether a self-righting sequence is under way."""
        return self._righting is not None and self._righting.active

    @property
    def gave_up(self) -> bool:
        """Down for good: self-righting failed ``max_tries`` times (or is not fitted)."""
        if self._righting is None:
            return self._fallen
        return self._righting.failed

    @property
    def command(self) -> np.ndarray:
        """The rate-limited velocity command being tracked (vx, vy, wz)."""
        return np.array(self._vcmd)

    @property
    def stance(self) -> np.ndarray:
        """(4,) whether each leg (LF, RF, LH, RH) is in stance."""
        return ~_MASK[self._in_swing]

    @property
    def steepness(self) -> float:
        """How far the steep-ground gait is blended in, 0..1 (``steep_from_deg`` ..
        ``steep_full_deg`` of the ground's inclination, smoothed over ~0.5 s)."""
        return self._steep

    @property
    def period(self) -> float:
        """The gait period in use, s."""
        return self._period

    # ------------------------------------------------------------------ internals

    def _bind(self, data: mujoco.MjData) -> None:
        # Views into data's buffers: valid for the life of ``data`` and free to read.
        self._data = data
        qpos, qvel = data.qpos, data.qvel
        self._pos = qpos[self._qa : self._qa + 3]
        self._quat = qpos[self._qa + 3 : self._qa + 7]
        self._linvel = qvel[self._va : self._va + 3]
        self._angvel = qvel[self._va + 3 : self._va + 6]
        self._site_xpos = data.site_xpos
        self._touch_view = data.sensordata[self._touch]
        if not isinstance(self._touch, slice):
            self._touch_view = None
        # The actuators' ctrl as (3, 4) [joint, leg], so targets are written in one go.
        if isinstance(self._act, slice):
            self._ctrl_view = data.ctrl[self._act].reshape(4, 3).T
        else:
            self._ctrl_view = None
        self._ctrl = data.ctrl
        self._qm_view = None  # joint angles are not contiguous in qpos: read them per tick

    def _check_stance(self, t: float, roll: float, pitch: float, r20: float, r21: float,
                      r22: float, period: float) -> None:
        """Standing still: step in place for one cycle if the body has crept more than
        ``restance_growth_deg`` off the attitude error it settled with, to more than
        ``restance_tilt_deg`` off its desired attitude (see :class:`TrotParams`)."""
        p = self.params
        if t - self._stood_at < 1.0:
            return
        err = _tilt_off(roll, pitch, r20, r21, r22)
        if self._stand_err is None:
            self._stand_err = err
            return
        if err > math.radians(p.restance_tilt_deg) and (
                err - self._stand_err > math.radians(p.restance_growth_deg)):
            self._restance_until = t + period
            self._restance_ok = t + period + p.restance_every_s
            self.restances += 1

    def _fit_plane(self) -> None:
        """Least-squares plane z = mz + gx (x - mx) + gy (y - my) through the footholds."""
        fh = self._foothold
        mx, my, mz = fh.mean(axis=1).tolist()
        dx = fh[0] - mx
        dy = fh[1] - my
        dz = fh[2] - mz
        sxx, syy, sxy, sxz, syz = (
            float(dx @ dx),
            float(dy @ dy),
            float(dx @ dy),
            float(dx @ dz),
            float(dy @ dz),
        )
        # g = S⁻¹ b on the scatter's eigenbasis, each eigenvalue floored: along a direction
        # the footholds barely span, the fit keeps (a fraction of) the slope instead of
        # blowing a few centimetres of height difference up into a cliff.
        half_tr = 0.5 * (sxx + syy)
        disc = math.sqrt(max(0.25 * (sxx - syy) ** 2 + sxy * sxy, 0.0))
        e1 = half_tr + disc
        e2 = half_tr - disc
        if abs(sxy) > 1e-12:
            v1x, v1y = e1 - syy, sxy
            n = math.hypot(v1x, v1y)
            v1x, v1y = v1x / n, v1y / n
        elif sxx >= syy:
            v1x, v1y = 1.0, 0.0
        else:
            v1x, v1y = 0.0, 1.0
        floor = max(self._plane_floor, 1e-9)
        c1 = (v1x * sxz + v1y * syz) / max(e1, floor)
        c2 = (-v1y * sxz + v1x * syz) / max(e2, floor)
        gx = c1 * v1x - c2 * v1y
        gy = c1 * v1y + c2 * v1x
        gn = math.hypot(gx, gy)
        if gn > self._plane_max_grad:
            gx *= self._plane_max_grad / gn
            gy *= self._plane_max_grad / gn
        self._plane = (mx, my, mz, gx, gy)
        self._plane_dirty = False

    def _inclination(self, t: float, px: float, py: float, gx: float, gy: float) -> float:
        """Inclination of the ground around the base, deg: from the terrain (without rocks)
        ``steep_probe`` m to each side, re-sampled every 0.1 s; blind, the footholds' plane.

        The footholds' plane alone tilts whenever a foot stands on a rock or a step, and
        a slowdown on every rock made the trot lurch (rock field, turning).
        """
        fn = self.height_fn
        if fn is None:
            return math.degrees(math.atan(math.hypot(gx, gy)))
        if t - self._incl_t >= 0.1 or t < self._incl_t:
            raw = self._field.height_fn if self._field is not None else fn
            d = self.params.steep_probe
            hx, hy = _cross_rises(raw, [px], [py], d)
            self._incl = math.degrees(math.atan(math.hypot(float(hx[0]), float(hy[0])) / (2 * d)))
            self._incl_t = t
        return self._incl

    def _steep_ahead(self, t: float, px: float, py: float, dx: float, dy: float) -> bool:
        """Whether the ground ``edge_ahead`` m along the unit direction (dx, dy) is steeper
        than ``edge_max_deg`` (re-sampled every 0.1 s; rocks left out)."""
        if t - self._edge_t < 0.1 and t >= self._edge_t:
            return self._edge
        self._edge_t = t
        raw = self._field.height_fn if self._field is not None else self.height_fn
        d = 0.5 * self.params.steep_probe
        hx, hy = _cross_rises(raw, [px + a * dx for a in self.params.edge_ahead],
                              [py + a * dy for a in self.params.edge_ahead], d)
        g = np.hypot(hx, hy) / (2 * d)
        edge = bool(np.degrees(np.arctan(g.max())) > self.params.edge_max_deg)
        if edge and not self._edge:
            self.edge_stops += 1
        self._edge = edge
        return edge

    def _sense_caution(self, caution: Caution, t: float, roll_d: float, pitch_d: float,
                       r20: float, r21: float, r22: float, wx: float, wy: float,
                       feet: np.ndarray, touch_bits: int, stance: int, swing: int,
                       s_a: float, s_b: float, ph_a: float, ph_b: float,
                       duty: float) -> None:
        """Feed this tick's own sensing to the cautious slowdown: IMU rate, tilt off the
        wanted attitude, stance-foot slip, and contact surprises."""
        cp = caution.params
        tilt = _tilt_off(roll_d, pitch_d, r20, r21, r22)
        rate = max(abs(wx), abs(wy))
        # Slip: how far a foot has slid since it was planted (in stance and loaded), from
        # 0.03 s after that, so the touchdown's own motion does not count (an offset from
        # the foothold would also count a foothold that was never reached).
        slip = 0.0
        planted = stance & self._loaded
        held = planted & touch_bits
        anchor_t, anchor = self._slip_t, self._slip_xy
        off = _MASK[~held & _ALL]
        anchor_t[off] = math.inf
        new = _MASK[held] & (anchor_t == math.inf)
        anchor_t[new] = t
        settle = _MASK[held] & (anchor_t < t - 0.03) & (anchor_t > -math.inf)
        if settle.any():
            anchor[:, settle] = feet[:2, settle]
            anchor_t[settle] = -math.inf  # anchored: measure from here on
        done = _MASK[held] & (anchor_t == -math.inf)
        if done.any():
            d = feet[:2, done] - anchor[:, done]
            slip = float(np.sqrt((d * d).sum(axis=0)).max())
        early = False
        unloaded = 0
        if self._walking:
            s_leg = (s_a, s_b, s_b, s_a)
            for i in range(4):
                bit = 1 << i
                if swing & bit and touch_bits & bit and \
                        cp.lift_grace < s_leg[i] < cp.early_touch_before:
                    early = True
            if cp.unloaded_feet:
                # Mid-stance (20-80 % of it): a planted foot should carry load.
                f_a = ph_a / duty if ph_a < duty else -1.0
                f_b = ph_b / duty if ph_b < duty else -1.0
                mid = (_PAIR_A if 0.2 < f_a < 0.8 else 0) | (_PAIR_B if 0.2 < f_b < 0.8 else 0)
                unloaded = _NPOP[planted & mid & ~touch_bits & _ALL]
        caution.update(t, rate=rate, tilt=tilt, slip=slip, early_touch=early,
                       unloaded=unloaded)

    def _weight_shares(self, stance: int, fh: np.ndarray, px: float, py: float) -> np.ndarray:
        """Vertical foot forces (4,) carrying the weight with no moment about the base's
        horizontal position: the equal shares corrected by least squares, kept >= 0.

        On a slope the downhill feet stand farther from the base in the horizontal
        projection than the uphill ones, and a diagonal pair's line misses the base; equal
        shares then twist the body toward one side every half cycle.
        """
        mk = _MASK[stance]
        n = _NPOP[stance]
        w = self._mass * self._g
        x = fh[0, mk] - px
        y = fh[1, mk] - py
        f0 = np.full(n, w / n)
        a = np.stack([np.ones(n), x, y])
        r = np.array([w, 0.0, 0.0]) - a @ f0
        aat = a @ a.T + np.diag([0.0, 1e-4, 1e-4])  # a diagonal pair spans only a line
        f = f0 + a.T @ np.linalg.solve(aat, r)
        f = np.maximum(f, 0.1 * w / n)
        f *= w / f.sum()
        out = np.zeros(4)
        out[mk] = f
        return out

    def _swing_targets(self, swing: int, r00: float, r10: float, u: float, s_a: float,
                       s_b: float, t_swing: float, t_stance: float, cvx_w: float,
                       cvy_w: float, cwz: float, vx_w: float, vy_w: float, wz_w: float,
                       px: float, py: float, plane: tuple[float, ...],
                       caution: Caution | None) -> np.ndarray:
        """(3, 4) world foot targets: swing feet on their paths, stance feet at their
        footholds. The reference's numpy on (2, 4) arrays, leg by leg on Python floats
        (a numpy call on four numbers costs more than its arithmetic): the same operations
        in the same order, so bit-identical; the matrix product stays a numpy call (BLAS
        fuses multiply-adds), and ``np.hypot`` becomes ``abs(complex(x, y))`` (both the C
        library's hypot; ``math.hypot`` is not).
        """
        p = self.params
        # Nominal foot (under the hip) in world for the actual heading, and the hip
        # velocities (actual and commanded): v + w × r.
        h = math.hypot(r00, r10)
        cyw, syw = r00 / h, r10 / h
        nom = self._nominal_xy
        if p.steep_widen and u > 0.0:
            nom = nom + (u * p.steep_widen) * self._widen_dir
        rx, ry = (np.array([[cyw, -syw], [syw, cyw]]) @ nom).tolist()
        s = (s_a, s_b, s_b, s_a)
        k = p.k_raibert
        kv = 0.5 * t_stance + k
        # Raibert: land at hip(touchdown) + v_hip T_st / 2 + k (v_hip - v_hip,cmd).
        ox: list[float] = []
        oy: list[float] = []
        for i in range(4):
            perp_x, perp_y = -ry[i], rx[i]  # z × r
            kt = (1.0 - s[i]) * t_swing - k
            ox.append((perp_x * cwz + cvx_w) * kt + (perp_x * wz_w + vx_w) * kv)
            oy.append((perp_y * cwz + cvy_w) * kt + (perp_y * wz_w + vy_w) * kv)
        cap = p.step_cap
        ax: list[float] = []
        ay: list[float] = []
        for i in range(4):
            # np.minimum(1.0, cap / np.maximum(np.hypot(...), 1e-9)), NaN kept as numpy
            # keeps it; abs(complex) is the C library's hypot, as np.hypot is.
            n = abs(complex(ox[i], oy[i]))
            n = n if not n < 1e-9 else 1e-9
            f = cap / n
            f = 1.0 if f >= 1.0 else f
            ox[i] *= f
            oy[i] *= f
            ax.append(rx[i] + px)
            ay.append(ry[i] + py)
        lxs = [a + o for a, o in zip(ax, ox, strict=True)]
        lys = [a + o for a, o in zip(ay, oy, strict=True)]
        if p.step_edge_margin > 0.0:
            self._freeze_landing(swing, s, lxs, lys)
        if self.height_fn is not None and not self._landing_moved(lxs, lys):
            # _landing_height's cache hit (most ticks), without its numpy calls.
            lzs = self._land_cache_z.tolist()
            if self._field is not None:
                sx, sy = self._land_shift.tolist()
                lxs = [a + s for a, s in zip(lxs, sx, strict=True)]
                lys = [a + s for a, s in zip(lys, sy, strict=True)]
        else:
            lxy = np.array((lxs, lys))
            lzs = self._landing_height(lxy, plane, np.array((ax, ay))).tolist()
            lxs, lys = lxy.tolist()
        lifts = (self._lift if caution is None else self._lift + caution.lift()).tolist()
        stx, sty, stz = self._swing_start.tolist()
        tx, ty, tz = self._foothold.tolist()
        depth = p.land_depth
        inv_d = 1.0 / p.descend_at
        inv_2pi = 1.0 / _TWO_PI
        sin = math.sin
        for i in range(4):
            if not swing >> i & 1:
                continue
            si = s[i]
            # Cycloid horizontally (zero speed at both ends), lift on top of the blend;
            # the vertical profile runs ahead of the horizontal one (``descend_at``).
            sv = si * inv_d
            sv = sv if not sv > 1.0 else 1.0
            b = si - sin(_TWO_PI * si) * inv_2pi
            bv = sv - sin(_TWO_PI * sv) * inv_2pi
            tx[i] = stx[i] + (lxs[i] - stx[i]) * b
            ty[i] = sty[i] + (lys[i] - sty[i]) * b
            tz[i] = stz[i] + ((lzs[i] - depth) - stz[i]) * bv + lifts[i] * sin(math.pi * sv)
        return np.array((tx, ty, tz))

    def _write_ctrl(self, rel: np.ndarray, force: tuple[list[float], ...], dt: float,
                    switched: int) -> None:
        """The end of :meth:`step` (IK, servo set points, write) on Python floats, for the
        usual case (a previous target, full stance stiffness): the reference's numpy on
        (3, 4) arrays element by element, in its order, so bit-identical."""
        q_rows, tau_rows = leg_ik_torque_rows(self.geo, rel, force)
        prev = self._qdes_prev
        inv_dt = 1.0 / dt
        out = []
        for qj, tj, pj, ikp, kvkp in zip(q_rows, tau_rows, prev.tolist(), self._inv_kp_rows,
                                         self._kv_over_kp_rows, strict=True):
            row = []
            for i in range(4):
                # Rate of the targets, clamped (np.maximum/np.minimum keep a NaN), zero
                # where a leg just switched between swing and stance (see step).
                v = (qj[i] - pj[i]) * inv_dt
                v = v if not v < -10.0 else -10.0
                v = v if not v > 10.0 else 10.0
                if switched >> i & 1:
                    v = 0.0
                row.append((qj[i] - tj[i] * ikp[i]) + v * kvkp[i])
            out.append(row)
        prev[:] = q_rows
        if self._ctrl_view is not None:
            self._ctrl_view[:] = out
        else:
            self._ctrl[self._act] = np.array(out).T.ravel()

    def _freeze_landing(self, swing: int, s: tuple[float, ...], lxs: list[float],
                        lys: list[float]) -> None:
        """Late in a swing whose landing point was moved off a step edge, the (Raibert)
        landing point stays where it was at ``EDGE_FREEZE_AT`` of the swing (``lxs``, ``lys``
        changed in place): a point re-placed as the body's velocity wobbles jumped 10-20 cm
        between ticks near a step, and the foot, flung after it, hit the step's face."""
        keep = self._edge_keep[0]
        fr = self._edge_frozen
        for i in range(4):
            if not swing >> i & 1 or s[i] < EDGE_FREEZE_AT or keep[i] != keep[i]:
                continue
            if fr[0, i] != fr[0, i]:
                fr[0, i], fr[1, i] = lxs[i], lys[i]
            lxs[i], lys[i] = float(fr[0, i]), float(fr[1, i])

    def _landing_moved(self, lxs: list[float], lys: list[float]) -> bool:
        """:meth:`_landing_height`'s ``np.abs(lxy - cache).max() > tolerance`` on floats
        (a NaN makes numpy's max NaN, and the test False)."""
        cx, cy = self._land_cache_xy.tolist()
        d = [abs(a - c) for a, c in zip(lxs, cx, strict=True)]
        d += [abs(a - c) for a, c in zip(lys, cy, strict=True)]
        if any(v != v for v in d):
            return False
        return max(d) > self.params.height_query_tolerance

    def _landing_height(self, lxy: np.ndarray, plane: tuple[float, ...],
                        anchor: np.ndarray) -> np.ndarray:
        """Ground height (+ foot radius) under the landing points; cached per leg, since a
        landing point moves little during a swing and a terrain query is the costliest
        call of the tick.

        With a :class:`FootholdField` the landing points are moved off rocks first (``lxy``
        is changed in place; the shift is cached with the height) and the swing lift is
        raised to clear the rocks between the swing's start and its landing point.
        """
        if self.height_fn is None:
            mx, my, mz, gx, gy = plane
            return mz + gx * (lxy[0] - mx) + gy * (lxy[1] - my)
        cache = self._land_cache_xy
        p_tol = self.params.height_query_tolerance
        moved = np.abs(lxy - cache).max() > p_tol
        field = self._field
        if moved:
            cache[:] = lxy
            if field is None:
                self._land_cache_z = np.asarray(self.height_fn(lxy[0], lxy[1])) + self._r
            else:
                reach = self.params.step_cap + FOOTHOLD_EXTRA_REACH
                placed = field.place(lxy.copy(), self._r, anchor, reach)
                if self.params.step_edge_margin > 0.0:
                    before = placed.copy()
                    placed = field.off_edges(placed, self._r, anchor, reach,
                                             self.params.step_edge_margin,
                                             self.params.step_edge_residual, self._edge_keep)
                    moved_off = np.any(placed != before, axis=0)
                    self._edge_keep[:, moved_off] = placed[:, moved_off]
                self._land_shift = placed - lxy
                self._land_cache_z = field.height(placed, self._r)
                top = field.clearance(self._swing_start[:2], placed, self._r)
                base = np.maximum(self._swing_start[2], self._land_cache_z)
                need = top + SWING_CLEARANCE - base
                # A rock too tall to step over is not lifted over: a high, fast swing
                # throws the body about (seed 1: Spot flipped beside a 0.37 m rock).
                need = np.where(need <= self.params.max_swing_lift, need, 0.0)
                self._lift = np.maximum(need, self.params.step_height)
        if field is not None:
            lxy += self._land_shift
        return self._land_cache_z

    def _fall_ground(self, px: float, py: float, plane_z: float) -> float:
        """The ground the fall test measures the base's height from: the lowest of the
        footholds' plane under the base, the lowest foothold and the terrain under the base.

        The plane alone is lifted by a foothold on a rock (and tilted across a narrow
        stance): Spot standing 0.5 m over the ground, one hind foot on a rock, read 0.25 m
        over the plane, counted as fallen, and was "righted" from its feet (ESRIC greedy
        seed 2, 24.6 s). A body that is really down is low over all three.
        """
        z = min(plane_z, float(self._foothold[2].min()) - self._r)
        if self.height_fn is not None:
            z = min(z, float(self.height_fn(np.array([px]), np.array([py]))[0]))
        return z

    def _after_fall(self, data: mujoco.MjData, t: float, px: float, py: float, pz: float) -> None:
        """Joint targets while down: the self-righting sequence, or a hold."""
        rec = self._righting
        if rec is None or rec.failed:
            if self._hold is None:
                self._hold = data.qpos[self._jq].copy()
            self._write(self._hold)
            return
        if self.height_fn is not None:
            gz = float(self.height_fn(np.array([px]), np.array([py]))[0])
        else:
            gz = float(data.site_xpos[self._sites, 2].min()) - self._r
        rot = data.xmat[self._base].reshape(3, 3)
        q = data.qpos[self._jq]
        self._write(rec.targets(t, rot, pz - gz, q))
        if rec.state == SelfRighting.DONE:
            # Up again: walk on from the pose it stands in.
            self._fallen = False
            self._hold = None
            self.recoveries += 1
            self._start_gait()
        elif rec.failed:
            self._hold = data.qpos[self._jq].copy()

    def _write(self, q: np.ndarray) -> None:
        """Write (3, 4) joint targets [joint, leg] to this robot's actuators."""
        if self._ctrl_view is not None:
            self._ctrl_view[:] = q
        else:
            self._ctrl[self._act] = q.T.ravel()

    def step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Compute and write this robot's ``data.ctrl`` for sim time ``data.time``."""
        if data is not self._data:
            self._bind(data)
        p = self.params
        t = data.time
        dt = p.control_dt if self._last_time is None else t - self._last_time
        dt = min(max(dt, 1e-3), 0.05)
        self._last_time = t

        # --- state: base pose as Python floats (cheaper than numpy on 3-vectors)
        px, py, pz = self._pos.tolist()
        w, qx, qy, qz = self._quat.tolist()
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - w * qz)
        r02 = 2 * (qx * qz + w * qy)
        r10 = 2 * (qx * qy + w * qz)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - w * qx)
        r20 = 2 * (qx * qz - w * qy)
        r21 = 2 * (qy * qz + w * qx)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        yaw = math.atan2(r10, r00)
        vx_w, vy_w, vz_w = self._linvel.tolist()
        wx, wy, wzl = self._angvel.tolist()  # body frame (free joint)
        wz_w = r20 * wx + r21 * wy + r22 * wzl
        feet = self._site_xpos[self._sites].T  # (3, 4) world, from this step's kinematics
        touch = self._touch_view if self._touch_view is not None else data.sensordata[self._touch]
        th = p.touch_threshold
        c0, c1, c2, c3 = touch.tolist()
        touch_bits = (c0 > th) | (c1 > th) << 1 | (c2 > th) << 2 | (c3 > th) << 3

        # --- velocity goal, rate-limited (docs/design.md §4.3: ~1 m/s²)
        vc = self._vcmd
        gvx, gvy, gwz = self._goal
        u = self._steep
        if u > 0.0:
            # Steep ground: slower, and turning slower (the friction cone leaves little
            # sideways force to stop a body that drifts downhill).
            ks = 1.0 - u * (1.0 - p.steep_speed)
            gvx *= ks
            gvy *= ks
            gwz *= 1.0 - u * (1.0 - p.steep_yaw)
        if p.edge_max_deg < 90.0 and self.height_fn is not None:
            gsp = math.hypot(gvx, gvy)
            if gsp > 0.05:
                cy_, sy_ = math.cos(yaw), math.sin(yaw)
                if self._steep_ahead(t, px, py, (cy_ * gvx - sy_ * gvy) / gsp,
                                     (sy_ * gvx + cy_ * gvy) / gsp):
                    gvx = gvy = 0.0  # an edge ahead: stop short of it (turning goes on)
        caution = self.caution
        if caution is not None and caution.level > 0.0:
            kc = caution.speed_factor()
            gvx *= kc
            gvy *= kc
            gwz *= caution.yaw_factor()
        a = p.accel * dt
        ya = p.yaw_accel * dt
        vc[0] += min(max(gvx - vc[0], -a), a)
        vc[1] += min(max(gvy - vc[1], -a), a)
        vc[2] += min(max(gwz - vc[2], -ya), ya)
        cvx, cvy, cwz = vc

        # --- gait clock (the two trot pairs are two scalars); stand still when idle
        speed = math.hypot(cvx, cvy)
        moving = (
            speed > 0.02
            or abs(cwz) > 0.05
            or math.hypot(vx_w, vy_w) > 0.15
            or gvx != 0.0
            or gvy != 0.0
            or gwz != 0.0
            or t < self._restance_until
        )
        frac = min(speed / p.fast_speed, 1.0)
        period = p.period_slow + (p.period_fast - p.period_slow) * frac
        self._period = period
        duty = p.duty if p.steep_duty is None else p.duty + u * (p.steep_duty - p.duty)
        t_stance = duty * period
        t_swing = period - t_stance
        if self._walking:
            self._phase = (self._phase + dt / period) % 1.0
        elif moving and (not p.settle_start or _NPOP[touch_bits] >= 3):
            # Start with LF+RH lifting at once (their phase just past the duty point).
            self._walking = True
            self._phase = duty
        ph_a = self._phase
        ph_b = (ph_a + 0.5) % 1.0
        window = 0
        if self._walking:
            window = (_PAIR_A if ph_a >= duty else 0) | (_PAIR_B if ph_b >= duty else 0)
            if not moving:
                window &= self._window  # winding down: finish open swings, open none
        inv_sw = 1.0 / (1.0 - duty)
        s_a = (ph_a - duty) * inv_sw
        s_b = (ph_b - duty) * inv_sw
        late = (_PAIR_A if s_a > p.early_touch_after else 0) | (
            _PAIR_B if s_b > p.early_touch_after else 0
        )

        # --- per-leg state (bit masks): a swing window opens (lift-off from where the
        # foot stands); the foot lands at the window's end or, late in it, as soon as it
        # touches; a foot that landed early stays down until its next window.
        in_swing = self._in_swing
        self._touched &= ~(window & ~self._window)
        lift = window & ~in_swing & ~self._touched
        if lift:
            mk = _MASK[lift]
            self._swing_start[:, mk] = self._foothold[:, mk]
            if self._field is not None:
                self._land_cache_xy[:, mk] = np.inf  # a new swing: new start, new clearance
                self._edge_keep[:, mk] = np.nan
                self._edge_frozen[:, mk] = np.nan
        early = in_swing & window & late & touch_bits
        land = in_swing & (~window | early) & _ALL
        if land:
            mk = _MASK[land]
            self._foothold[:, mk] = feet[:, mk]
            self._land_z[mk] = feet[2, mk]
            self._touched |= early
            self._loaded = (self._loaded & ~land) | (land & touch_bits)
            self._plane_dirty = True
        new_swing = window & ~self._touched & _ALL
        switched = in_swing ^ new_swing
        self._in_swing = swing = new_swing
        self._window = window
        stance = _ALL & ~swing
        if self._walking and not moving and not swing:
            self._walking = False  # all four feet down and nothing asked: stop the clock
            self._stood_at = t
            self._stand_err = None

        # A foot whose swing ended in the air keeps reaching down (at ``probe_speed``, at
        # most ``probe_depth``) until it is loaded; then it stays where it is.
        probing = stance & ~self._loaded
        if probing:
            hit = probing & touch_bits
            if hit:
                mk = _MASK[hit]
                self._loaded |= hit
                self._foothold[:, mk] = feet[:, mk]
            rest = probing & ~hit
            if rest:
                fz = self._foothold[2]
                down = _MASK[rest] & (fz > self._land_z - p.probe_depth)
                fz[down] -= p.probe_speed * dt
            self._plane_dirty = True

        # --- plane through the footholds (foot centres)
        if self._plane_dirty:
            self._fit_plane()
        plane = self._plane
        mx, my, mz, gx, gy = plane
        if p.steep_from_deg < 90.0:
            incl = self._inclination(t, px, py, gx, gy)
            u_t = min(max((incl - p.steep_from_deg)
                          / max(p.steep_full_deg - p.steep_from_deg, 1e-6), 0.0), 1.0)
            # Blended in over ~0.5 s: one step onto a rock tilts the plane for a stride.
            self._steep = u = u + (u_t - u) * min(dt / 0.5, 1.0)
        ground = mz - self._r + gx * (px - mx) + gy * (py - my)

        # --- fall detection (reported, latched): height over the ground, tilt
        if not self._fallen and ((pz - ground < p.fall_height * self.dims.stand_height
                                  and pz - self._fall_ground(px, py, ground)
                                  < p.fall_height * self.dims.stand_height)
                                 or r22 < math.cos(p.fall_tilt)):
            self._fallen = True
            self.falls += 1
            if self._righting is not None:
                self._righting.start(t, data.qpos[self._jq],
                                     data.xmat[self._base].reshape(3, 3))
        if self._fallen:
            # A fallen robot stops trotting, as real quadrupeds do after a fall: the gait
            # solved for a body on its back commands whole-leg swings into the ground,
            # which blew the physics up (oracle seed 2). It gets up if it can, else holds.
            self._after_fall(data, t, px, py, pz)
            return

        # --- desired body pose: integrated from the command, kept near the actual pose
        pd = self._pdes
        cy_d, sy_d = math.cos(self._yaw_des), math.sin(self._yaw_des)
        cxy = p.pose_clamp_xy
        pd[0] = min(max(pd[0] + (cy_d * cvx - sy_d * cvy) * dt, px - cxy), px + cxy)
        pd[1] = min(max(pd[1] + (sy_d * cvx + cy_d * cvy) * dt, py - cxy), py + cxy)
        ey = (self._yaw_des + cwz * dt - yaw + math.pi) % _TWO_PI - math.pi
        ey = min(max(ey, -p.pose_clamp_yaw), p.pose_clamp_yaw)
        self._yaw_des = yaw_d = yaw + ey
        cy_d, sy_d = math.cos(yaw_d), math.sin(yaw_d)
        stand = self.dims.stand_height * (1.0 - p.steep_lower * u)
        z_des = min(max(ground + stand, pz - cxy), pz + cxy)
        slope_f = gx * cy_d + gy * sy_d
        slope_l = -gx * sy_d + gy * cy_d
        follow = p.attitude_follow
        if p.steep_attitude is not None:
            follow += u * (p.steep_attitude - follow)
        pitch = -follow * math.atan(slope_f)
        roll = follow * math.atan(slope_l)
        if not moving and t >= self._restance_ok and p.restance_tilt_deg < 90.0:
            self._check_stance(t, roll, pitch, r20, r21, r22, period)
        if caution is not None:
            self._sense_caution(caution, t, roll, pitch, r20, r21, r22, wx, wy, feet, touch_bits,
                                stance, swing, s_a, s_b, ph_a, ph_b, duty)
        # The pose the stance IK is solved for: the desired pose shifted against the
        # velocity error. Through the joint stiffness that is a damper on the body on top
        # of the spring the pose error makes.
        cvx_w = cy_d * cvx - sy_d * cvy
        cvy_w = sy_d * cvx + cy_d * cvy
        kd, ka = p.pose_damping, p.attitude_damping
        ik_x = pd[0] - kd * (vx_w - cvx_w)
        ik_y = pd[1] - kd * (vy_w - cvy_w)
        ik_z = z_des - kd * vz_w
        ik_yaw = yaw_d - p.yaw_damping * (wz_w - cwz)
        roll -= ka * wx
        pitch -= ka * wy
        cyi, syi = math.cos(ik_yaw), math.sin(ik_yaw)
        cp, sp = math.cos(pitch), math.sin(pitch)
        cr, sr = math.cos(roll), math.sin(roll)
        # R = Rz(yaw) Ry(pitch) Rx(roll), transposed (world -> desired body)
        rot_dt = np.array(
            [
                [cyi * cp, syi * cp, -sp],
                [cyi * sp * sr - syi * cr, syi * sp * sr + cyi * cr, cp * sr],
                [cyi * sp * cr + syi * sr, syi * sp * cr - cyi * sr, cp * cr],
            ]
        )
        col = self._col

        # --- targets in the world: stance feet where they landed, swing feet on their path
        fh = self._foothold
        if swing and self.fast_paths:
            target = self._swing_targets(swing, r00, r10, u, s_a, s_b, t_swing, t_stance,
                                         cvx_w, cvy_w, cwz, vx_w, vy_w, wz_w, px, py, plane,
                                         caution)
        elif swing:
            # The numpy reference of _swing_targets (``fast_paths`` off; tested bit for bit).
            # Nominal foot (under the hip) in world for the actual heading, and the hip
            # velocities (actual and commanded): v + w × r.
            cyw, syw = r00 / math.hypot(r00, r10), r10 / math.hypot(r00, r10)
            nom = self._nominal_xy
            if p.steep_widen and u > 0.0:
                nom = nom + (u * p.steep_widen) * self._widen_dir
            rxy = np.array([[cyw, -syw], [syw, cyw]]) @ nom
            perp = rxy[::-1] * self._perp_sign  # z × r
            s = np.array([s_a, s_b, s_b, s_a])
            t_rem = (1.0 - s) * t_swing
            k = p.k_raibert
            # Raibert: land at hip(touchdown) + v_hip T_st / 2 + k (v_hip - v_hip,cmd).
            col[0, 0], col[1, 0] = cvx_w, cvy_w
            ch = perp * cwz + col[:2]
            col[0, 0], col[1, 0] = vx_w, vy_w
            vh = perp * wz_w + col[:2]
            off = ch * (t_rem - k) + vh * (0.5 * t_stance + k)
            on = np.hypot(off[0], off[1])
            off *= np.minimum(1.0, p.step_cap / np.maximum(on, 1e-9))
            col[0, 0], col[1, 0] = px, py
            lxy = rxy + col[:2] + off
            if p.step_edge_margin > 0.0:
                fx, fy = lxy.tolist()
                self._freeze_landing(swing, (s_a, s_b, s_b, s_a), fx, fy)
                lxy = np.array((fx, fy))
            lz = self._landing_height(lxy, plane, rxy + col[:2]) - p.land_depth
            # Cycloid horizontally (zero speed at both ends), lift on top of the blend;
            # the vertical profile runs ahead of the horizontal one (``descend_at``).
            sv = np.minimum(s * (1.0 / p.descend_at), 1.0)
            b = s - np.sin(_TWO_PI * s) * (1.0 / _TWO_PI)
            bv = sv - np.sin(_TWO_PI * sv) * (1.0 / _TWO_PI)
            st = self._swing_start
            sw = self._sw
            sw[:2] = st[:2] + (lxy - st[:2]) * b
            lift_h = self._lift if caution is None else self._lift + caution.lift()
            sw[2] = st[2] + (lz - st[2]) * bv + lift_h * np.sin(math.pi * sv)
            target = np.where(_MASK[swing], sw, fh)
        else:
            target = fh

        # --- into the base frame. Stance legs about the desired pose: that makes the
        # spring. Swing legs about the actual pose, so the foot follows its path in the
        # world whatever the body does (the joints realise the targets on the actual body).
        col[0, 0], col[1, 0], col[2, 0] = ik_x, ik_y, ik_z
        rel = rot_dt @ (target - col)
        # Feet that carry no load yet (landed in the air, reaching down): like swing feet.
        free = swing | (stance & ~self._loaded) if p.probe_in_actual_frame else swing
        if free and p.swing_in_actual_frame:
            rot_t = np.array([[r00, r10, r20], [r01, r11, r21], [r02, r12, r22]])
            col[0, 0], col[1, 0], col[2, 0] = px, py, pz
            rel = np.where(_MASK[free], rot_t @ (target - col), rel)

        # Weight shared over the stance feet, as the ground's push on each foot (world z),
        # in the base frame: the third row of the base rotation. Actuators add -J^T f.
        fz = _MASKF[stance] * (self._mass * self._g / max(_NPOP[stance], 1))
        if p.weight_by_position and _NPOP[stance] >= 2:
            fz = self._weight_shares(stance, fh, px, py)
        fzl = fz.tolist()  # the IK runs on floats (force components as lists)
        force = ([f * r20 for f in fzl], [f * r21 for f in fzl], [f * r22 for f in fzl])
        if self.fast_paths and p.stance_stiffness == 1.0 and self._qdes_prev is not None:
            self._write_ctrl(rel, force, dt, switched)
            return
        qdes, tau = leg_ik_torque(self.geo, rel, force, self._q)
        if p.stance_stiffness != 1.0 and stance:
            # A softer stance spring: the target moved toward the measured angles.
            qm = self._qm_view if self._qm_view is not None else self._data.qpos[self._jq]
            mk = _MASK[stance]
            qdes = qdes.copy()
            qdes[:, mk] = qm[:, mk] + p.stance_stiffness * (qdes[:, mk] - qm[:, mk])
        ctrl = qdes - tau * self._inv_kp
        prev = self._qdes_prev
        if prev is not None:
            # Rate of the targets (kv × it cancels the actuator damping on a leg that
            # follows them); zero where a leg just changed between swing and stance (its
            # target may step there, and kv × a step is a kick, not feed-forward).
            qdot = np.minimum(np.maximum((qdes - prev) * (1.0 / dt), -10.0), 10.0)
            if switched:
                qdot[:, _MASK[switched]] = 0.0
            ctrl += qdot * self._kv_over_kp
            prev[:] = qdes
        else:
            self._qdes_prev = qdes.copy()
        if self._ctrl_view is not None:
            self._ctrl_view[:] = ctrl
        else:
            self._ctrl[self._act] = ctrl.T.ravel()
