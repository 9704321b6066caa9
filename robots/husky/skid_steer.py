"""Skid-steer locomotion for the Husky, and the Husky's whole controller (drive + arm).

A skid-steer base turns by driving its sides at different speeds while the tyres scrub
sideways, so the ideal-differential-drive mapping turns too slowly. Three things fix it
(docs/design.md §4.4): an effective track width ~1.6 x the real one in the mapping, PI feedback on
the measured yaw rate (the base's angular velocity), and PI feedback on the measured
forward speed (the wheels slip when the tyres scrub). ``vy`` cannot be driven and is
ignored.

The hot path reads a handful of scalars from ``data`` and writes four ``ctrl`` entries; it
allocates no arrays (~3 µs per call on this machine; with the arm holding, ~5 µs).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco

from robots.husky import constants as C
from robots.ur10.arm import ArmController


@dataclass(frozen=True)
class SkidSteerGains:
    """Feedback gains and limits of :class:`SkidSteerController`.

    Attributes:
        kp_v: Forward speed proportional gain (m/s per m/s of error).
        ki_v: Forward speed integral gain (1/s).
        kp_w: Yaw rate proportional gain.
        ki_w: Yaw rate integral gain (1/s).
        i_v_max: Clamp of the speed integrator, m/s.
        i_w_max: Clamp of the yaw-rate integrator, rad/s.
        accel: Rate limit of the forward speed goal, m/s^2 (keeps the arm-loaded base
            from pitching onto its bumper).
        yaw_accel: Rate limit of the yaw rate goal, rad/s^2.
        effective_track: Track width used in the wheel-speed mapping, metres.
    """

    kp_v: float = 0.8
    ki_v: float = 2.0
    kp_w: float = 1.0
    ki_w: float = 3.0
    i_v_max: float = 0.4
    i_w_max: float = 1.5
    accel: float = 1.0
    yaw_accel: float = 2.0
    effective_track: float = C.EFFECTIVE_TRACK


class SkidSteerController:
    """Turns (vx, wz) goals into wheel speed set points for one Husky in a scene.

    Implements :class:`robots.base.LocomotionController`.

    Args:
        model: The compiled scene.
        prefix: The robot's name prefix (``"husky/"``; ``""`` for a stand-alone model).
        gains: Feedback gains and limits.
    """

    def __init__(
        self, model: mujoco.MjModel, prefix: str = "husky/", gains: SkidSteerGains | None = None
    ) -> None:
        self.prefix = prefix
        self.gains = gains or SkidSteerGains()
        self._base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + "base")
        if self._base < 0:
            raise ValueError(f"no body {prefix + 'base'!r} in the model")
        jnt = int(model.body_jntadr[self._base])
        if jnt < 0 or model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"body {prefix + 'base'!r} has no free joint")
        self._vadr = int(model.jnt_dofadr[jnt])
        acts = []
        for name in C.WHEEL_NAMES:
            a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, prefix + name)
            if a < 0:
                raise ValueError(f"no actuator {prefix + name!r} in the model")
            acts.append(a)
        self._left = [a for a, left in zip(acts, C.WHEEL_LEFT, strict=True) if left]
        self._right = [a for a, left in zip(acts, C.WHEEL_LEFT, strict=True) if not left]
        self._inv_r = 1.0 / C.WHEEL_RADIUS
        self._wmax = C.MAX_WHEEL_SPEED
        self._cos_fall = math.cos(C.FALL_TILT)
        self._goal = (0.0, 0.0)
        self._fallen = False
        self._reset_state(0.0)

    def _reset_state(self, t: float) -> None:
        self._v_ref = 0.0
        self._w_ref = 0.0
        self._i_v = 0.0
        self._i_w = 0.0
        self._t_last = t
        self._v_meas = 0.0
        self._w_meas = 0.0

    # --- LocomotionController ------------------------------------------------------------
    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Start from the state in ``data``: integrators cleared, goal ramps from rest."""
        del model
        self._reset_state(float(data.time))
        self._fallen = data.xmat[self._base][8] < self._cos_fall

    def set_goal(self, vx: float, vy: float, wz: float) -> None:
        """Set the body-frame goal; ``vy`` is ignored (a skid-steer base cannot strafe)."""
        del vy
        self._goal = (float(vx), float(wz))

    @property
    def fallen(self) -> bool:
        """Whether the base is tilted more than 60° from upright (or upside down)."""
        return self._fallen

    def step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Write the four wheel speed set points for sim time ``data.time``."""
        del model
        g = self.gains
        t = data.time
        dt = t - self._t_last
        if dt < 0.0 or dt > 0.5:  # time went back (reset) or a long pause: no integration
            dt = 0.0
        self._t_last = t

        xmat = data.xmat[self._base]
        self._fallen = xmat[8] < self._cos_fall
        ctrl = data.ctrl
        if self._fallen:
            for a in self._left:
                ctrl[a] = 0.0
            for a in self._right:
                ctrl[a] = 0.0
            return

        # Rate-limited goals.
        gv, gw = self._goal
        dv = g.accel * dt
        dw = g.yaw_accel * dt
        v_ref = self._v_ref + max(-dv, min(dv, gv - self._v_ref))
        w_ref = self._w_ref + max(-dw, min(dw, gw - self._w_ref))
        self._v_ref = v_ref
        self._w_ref = w_ref

        # Measured forward speed: world linear velocity onto the body x axis. The free
        # joint's angular velocity is in the body frame, so qvel[5] is the yaw rate about
        # the body's own z axis (what the wheels control, also on slopes).
        qv = data.qvel
        a = self._vadr
        v = xmat[0] * qv[a] + xmat[3] * qv[a + 1] + xmat[6] * qv[a + 2]
        w = qv[a + 5]
        self._v_meas = float(v)
        self._w_meas = float(w)
        ev = v_ref - v
        ew = w_ref - w

        vc = v_ref + g.kp_v * ev + self._i_v
        wc = w_ref + g.kp_w * ew + self._i_w
        half = 0.5 * g.effective_track * wc
        wl = (vc - half) * self._inv_r
        wr = (vc + half) * self._inv_r
        wmax = self._wmax
        saturated = abs(wl) > wmax or abs(wr) > wmax
        if saturated:
            # Keep the turn/drive ratio when a side saturates: scale both sides together.
            s = wmax / max(abs(wl), abs(wr))
            wl *= s
            wr *= s
        else:
            # Integrate only when the wheels can follow (anti-windup).
            self._i_v = max(-g.i_v_max, min(g.i_v_max, self._i_v + g.ki_v * ev * dt))
            self._i_w = max(-g.i_w_max, min(g.i_w_max, self._i_w + g.ki_w * ew * dt))
        for i in self._left:
            ctrl[i] = wl
        for i in self._right:
            ctrl[i] = wr

    # --- extras ------------------------------------------------------------------------------
    @property
    def measured(self) -> tuple[float, float]:
        """(forward speed m/s, yaw rate rad/s) measured at the last step."""
        return (self._v_meas, self._w_meas)


class HuskyController:
    """The Husky's controller as the scene uses it: skid-steer drive plus the arm.

    Implements :class:`robots.base.LocomotionController` (velocity goals go to
    :attr:`drive`). The arm controller, :attr:`arm`, holds the arm (stowed after a fresh
    compile) with gravity feed-forward unless told to move; the autonomy layer commands it
    directly (``controller.arm.move_named("grind", point)``).

    While the arm is out of its stowed pose (moving, or holding a work pose) the drive is
    capped at :attr:`arm_out_speed` and :attr:`arm_out_yaw_rate`: 29 kg swinging 1.3 m out
    on a 50 kg base tips it over on rough ground. Stow the arm to drive at full speed.

    Args:
        model: The compiled scene.
        prefix: The robot's name prefix (``"husky/"``).
        gains: Drive gains.
        arm_out_speed: Forward speed cap while the arm is out, m/s.
        arm_out_yaw_rate: Yaw rate cap while the arm is out, rad/s.
        tip_margin: Tipping check: with the arm out, a centre of mass closer than this to
            the support rectangle's edge stows the arm, m [EST]: on flat ground the grind
            pose 1.2 m ahead leaves 9 cm, so 4 cm fires on ~8-10° facing downhill at full
            reach (desert seed 4 tipped over on 18°); 8 cm fired on nearly every slope.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        prefix: str = "husky/",
        gains: SkidSteerGains | None = None,
        arm_out_speed: float = 0.2,
        arm_out_yaw_rate: float = 0.3,
        tip_margin: float = 0.04,
    ) -> None:
        self.prefix = prefix
        self.tip_margin = tip_margin
        #: Times the tipping guard pulled the arm in (the whole robot's centre of mass came
        #: within ``tip_margin`` of the wheels' support rectangle).
        self.tip_stops = 0
        self._tip_at: tuple[float, float] | None = None
        self.arm_out_speed = arm_out_speed
        self.arm_out_yaw_rate = arm_out_yaw_rate
        self._goal = (0.0, 0.0, 0.0)
        self._capped = False
        self.drive = SkidSteerController(model, prefix, gains)
        has_arm = (
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + C.ARM_PREFIX + "base_link")
            >= 0
        )
        self.arm: ArmController | None = (
            ArmController(model, prefix + C.ARM_PREFIX, carrier_stand_height=C.STAND_HEIGHT)
            if has_arm
            else None
        )

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Reset the drive and hold the arm where it is."""
        self.drive.reset(model, data)
        if self.arm is not None:
            self.arm.reset(model, data)

    def set_goal(self, vx: float, vy: float, wz: float) -> None:
        """Set the body-frame velocity goal (``vy`` ignored)."""
        self._goal = (float(vx), float(vy), float(wz))
        self._capped = False
        self.drive.set_goal(vx, vy, wz)

    @property
    def arm_deployed(self) -> bool:
        """Whether the arm is out of (or not yet back in) its stowed pose."""
        return self.arm is not None and not self.arm.stowed

    def step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Write wheel and arm set points."""
        deployed = self.arm_deployed
        if deployed != self._capped:
            vx, vy, wz = self._goal
            if deployed:
                vmax, wmax = self.arm_out_speed, self.arm_out_yaw_rate
                vx, wz = max(-vmax, min(vmax, vx)), max(-wmax, min(wmax, wz))
            self.drive.set_goal(vx, vy, wz)
            self._capped = deployed
        self.drive.step(model, data)
        if self.arm is not None:
            self._tip_guard(data)
            self.arm.step(model, data)

    def support_margin(self, data: mujoco.MjData) -> float:
        """How far inside the wheels' support rectangle the whole robot's centre of mass
        projects along gravity onto the wheels' contact plane, m (negative: outside)."""
        b = self.drive._base
        rot = data.xmat[b].reshape(3, 3)
        com = rot.T @ (data.subtree_com[b] - data.xpos[b])
        g = -rot[2]  # gravity's direction in the base frame (rows of R are world axes)
        gz = g[2] if abs(g[2]) > 1e-3 else -1e-3
        s = (-C.WHEEL_RADIUS - com[2]) / gz
        x, y = com[0] + s * g[0], com[1] + s * g[1]
        return min(0.5 * C.WHEELBASE - abs(x), 0.5 * C.TRACK - abs(y))

    def _tip_guard(self, data: mujoco.MjData) -> None:
        """Tipping check: with the arm out, a centre of mass within ``tip_margin`` of the
        support rectangle's edge (the arm reaching downhill on a slope) stows the arm, and
        it stays stowed until the base has moved 0.5 m (another stand-off)."""
        arm = self.arm
        p = data.xpos[self.drive._base]
        if self._tip_at is not None:
            if math.hypot(p[0] - self._tip_at[0], p[1] - self._tip_at[1]) > 0.5:
                self._tip_at = None
            elif not arm.stow_commanded:
                arm.move_named("stowed")
            return
        if arm.stowed or arm.stow_commanded:
            return
        if self.support_margin(data) < self.tip_margin:
            self.tip_stops += 1
            self._tip_at = (float(p[0]), float(p[1]))
            arm.move_named("stowed")

    @property
    def fallen(self) -> bool:
        """Whether the base has tipped past 60°."""
        return self.drive.fallen


def make_controller(
    model: mujoco.MjModel,
    prefix: str = "husky/",
    height_fn: Callable[..., object] | None = None,
) -> HuskyController:
    """Registry factory: the Husky's controller for the robot under ``prefix``.

    Args:
        model: The compiled scene.
        prefix: The robot's name prefix.
        height_fn: Terrain height lookup; unused (wheels need no footholds).
    """
    del height_fn
    return HuskyController(model, prefix)
