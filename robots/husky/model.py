"""Clearpath Husky A200 with a UR10 on top, from MuJoCo primitives via MjSpec.

Layout of the compiled stand-alone model (names get the scene's prefix on attach):

* ``base`` — the one root body, with a free joint; its origin is the centre of the wheel
  axles (one wheel radius above flat ground), +x forward, +y left.
* ``wheel_fl``, ``wheel_fr``, ``wheel_rl``, ``wheel_rr`` — hinge joints of the same names
  about the base's y axis, velocity actuators of the same names (rad/s).
* ``arm/...`` — the UR10 (:mod:`robots.ur10.model`) bolted to the top plate: joints
  ``arm/shoulder_pan_joint`` ..., position actuators ``arm/shoulder_pan`` ..., tool site
  ``arm/tool`` at the flange.
* sites ``lidar`` and ``camera`` on the base at the sensor mounts.

Every geom has contype=1, conaffinity=1 so it touches the terrain and other robots; all
contacts inside the robot are excluded pair by pair.
"""

from __future__ import annotations

import math

import mujoco

from robots.husky import constants as C
from robots.ur10 import constants as UR10
from robots.ur10 import model as ur10_model

_BODY_RGBA = (0.85, 0.72, 0.1, 1.0)  # Husky yellow
_TYRE_RGBA = (0.12, 0.12, 0.12, 1.0)


def set_scene_options(spec: mujoco.MjSpec) -> None:
    """The physics options every fieldsim scene uses (docs/design.md §4.1), for stand-alone use."""
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10


def _box_inertia(mass: float, half: tuple[float, float, float]) -> list[float]:
    a, b, c = (2 * h for h in half)
    return [mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12]


def build_spec(with_arm: bool = True) -> mujoco.MjSpec:
    """The Husky (with the UR10 mounted unless ``with_arm`` is False) as a fresh spec.

    The worldbody holds exactly one body, ``base``, with a free joint, at the origin: the
    scene places it with the attach frame (the base origin is :data:`C.STAND_HEIGHT` above
    the ground when the wheels touch it).
    """
    spec = mujoco.MjSpec()
    spec.modelname = "husky"
    spec.compiler.degree = False  # every angle below is in radians
    set_scene_options(spec)

    base = spec.worldbody.add_body(name="base")
    base.add_freejoint(name="root")
    # Explicit inertia: the batteries sit low in the tub, below the box's centre.
    base.explicitinertial = True
    base.mass = C.CHASSIS_MASS
    base.ipos = [0.0, 0.0, C.CHASSIS_COM_Z]
    base.inertia = _box_inertia(C.CHASSIS_MASS, C.CHASSIS_HALF)
    base.add_geom(
        name="chassis",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(C.CHASSIS_HALF),
        pos=[0.0, 0.0, C.CHASSIS_Z],
        rgba=list(_BODY_RGBA),
        contype=1,
        conaffinity=1,
    )
    base.add_site(name="lidar", pos=list(C.LIDAR_POS), size=[0.03, 0, 0], rgba=[0.1, 0.1, 0.1, 1])
    pitch = C.CAMERA_PITCH
    base.add_site(
        name="camera",
        pos=list(C.CAMERA_POS),
        quat=[math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0],
        size=[0.02, 0, 0],
        rgba=[0.1, 0.1, 0.1, 1],
    )

    for name, (x, y) in zip(C.WHEEL_NAMES, C.WHEEL_POS, strict=True):
        wheel = base.add_body(name=name, pos=[x, y, 0.0])
        wheel.add_joint(
            name=name,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 1, 0],
            damping=C.WHEEL_DAMPING,
            armature=C.WHEEL_ARMATURE,
        )
        # A sphere: its contact with a heightfield is far cheaper than a cylinder's, and it
        # rolls the same on the ground patch under it.
        wheel.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[C.WHEEL_RADIUS, 0, 0],
            mass=C.WHEEL_MASS,
            friction=[C.WHEEL_FRICTION, 0.005, 0.0001],
            # MuJoCo mixes equal-priority frictions by taking the larger, so the terrain's
            # 0.8 would win; priority 1 makes the tyre's own friction the contact's.
            priority=1,
            rgba=list(_TYRE_RGBA),
            contype=1,
            conaffinity=1,
        )
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_velocity(kv=C.WHEEL_KV)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-C.WHEEL_TORQUE, C.WHEEL_TORQUE]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-C.MAX_WHEEL_SPEED, C.MAX_WHEEL_SPEED]

    own = ["base", *C.WHEEL_NAMES]
    if with_arm:
        yaw = C.ARM_MOUNT_YAW
        mount = base.add_frame(
            pos=list(C.ARM_MOUNT_POS), quat=[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        )
        spec.attach(ur10_model.build_spec(), prefix=C.ARM_PREFIX, frame=mount)
        arm_bodies = [C.ARM_PREFIX + n for n in UR10.LINK_NAMES]
        for b in own:
            for a in arm_bodies:
                spec.add_exclude(bodyname1=b, bodyname2=a)
    ur10_model.add_self_excludes(spec, own)
    return spec
