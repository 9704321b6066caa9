"""Boston Dynamics Spot with the Spot Arm: the arm's figures, each with its source.

The body, legs, gait and battery are Spot's (``robots/spot/constants.py``); only the arm is
new here.

Sources:
    [ARM]  Boston Dynamics Spot SDK, docs/concepts/arm/arm_specification.md: 6 DoF plus the
           gripper; reach 984 mm extended (reach height 1800 mm); mass 8 kg including the
           gripper; lift up to 11 kg, continuous 5 kg at 0.5 m, drag 25 kg; gripper 90 mm
           deep, peak clamp force 130 N; endpoint speed up to 10 m/s.
    [URDF] bdaiinstitute/spot_ros2 spot_description/urdf/spot_arm_macro.urdf: joint axes
           (sh0 z, sh1 y, el0 y, el1 x, wr0 y, wr1 x), ranges (sh0 -150..180°, sh1
           -180..30°, el0 0..180°, el1 ±160°, wr0 ±105°, wr1 ±165°), link offsets (shoulder
           (0.292, 0, 0.188) m on the body, sh1 → el0 0.3385 m, el0 → el1 (0.4033, 0,
           0.075) m, wrist → finger hinge 0.117 m); spot_description/README.md link masses
           (Isaac-Sim estimates): sh0+sh1 2.596 kg (90/10 %), el0+el1 1.450 kg (50/50 %),
           wr0 0.980, wr1 0.785, finger 0.200 kg — 6.0 kg in all, less than [ARM]'s 8 kg;
           they are scaled to 8 kg, keeping the distribution.
    [SDK]  Spot SDK inverse-kinematics example config: el1, wr0 and wr1 axes meet in one
           point (a spherical wrist), (0.7428, 0, 0.0693) m from the shoulder.
    [BD-spec] Spot's own figures, robots/spot/constants.py.
    [EST]  Our estimate, where no public figure exists (said why at the figure). The
           URDF's velocity and effort limits are 1000/1000 placeholders, so joint speeds and
           torques are estimates.
"""

from __future__ import annotations

import math

from robots.base import Capabilities, SensorMount
from robots.spot import constants as SPOT

DOF = 6  # [ARM]
REACH = 0.984  # m, extended [ARM]
MASS = 8.0  # kg including the gripper [ARM]
PAYLOAD_LIFT = 11.0  # kg [ARM]
PAYLOAD_CONTINUOUS = 5.0  # kg at 0.5 m [ARM]
# N m, the stiffest valve the Spot Arm closes (measured in tests/robots/test_spot_arm.py: a
# 2 N m valve on a 0.1 m rim closes; at 3 N m the braced body yields and the socket stalls).
# The 20 N rim pull is what a 32 kg quadruped standing on its legs can react 0.9 m ahead.
VALVE_TORQUE_MAX = 2.0
CLAMP_FORCE = 130.0  # N, peak [ARM]

SHOULDER_POS = (0.292, 0.0, 0.188)  # m, arm mount on the body frame [URDF]
UPPER_ARM = (0.3385, 0.0, 0.0)  # m, sh1 → el0 [URDF]
FOREARM = (0.4033, 0.0, 0.075)  # m, el0 → el1 (= wr0 = wr1, a spherical wrist) [URDF, SDK]
FINGER_HINGE = 0.117  # m, wrist → finger hinge [URDF]
# m, wrist centre to the middle of the closed jaws, the point that holds a knob: the hinge
# plus half the 90 mm jaw depth [URDF + ARM].
JAW_CENTRE = FINGER_HINGE + 0.045

JOINT_NAMES: tuple[str, ...] = ("sh0", "sh1", "el0", "el1", "wr0", "wr1")
LINK_NAMES: tuple[str, ...] = ("base_link", "link_sh0", "link_sh1", "link_el0", "link_el1",
                               "link_wr0", "link_wr1")
JOINT_AXES: tuple[tuple[float, float, float], ...] = (
    (0, 0, 1), (0, 1, 0), (0, 1, 0), (1, 0, 0), (0, 1, 0), (1, 0, 0))  # [URDF]
JOINT_RANGES: tuple[tuple[float, float], ...] = tuple(
    (math.radians(lo), math.radians(hi))
    for lo, hi in ((-150, 180), (-180, 30), (0, 180), (-160, 160), (-105, 105), (-165, 165))
)  # [URDF]

_URDF_MASSES = (0.9 * 2.596, 0.1 * 2.596, 0.5 * 1.450, 0.5 * 1.450, 0.980, 0.785 + 0.200)
#: kg per moving link (sh0 ... wr1, the gripper in wr1), scaled to [ARM]'s 8 kg.
LINK_MASSES: tuple[float, ...] = tuple(m * MASS / sum(_URDF_MASSES) for m in _URDF_MASSES)

# [EST] joint torque limits (N m). The payload figures bound them: 5 kg held at 0.5 m plus
# the arm's own ~3 kg beyond the shoulder at ~0.4 m is ~36 N m continuous at sh1/el0; lift
# 11 kg near the body ~70 N m peak. The wrist: a 60 N push 0.16 m out is ~10 N m.
JOINT_MAX_TORQUE: tuple[float, ...] = (70.0, 70.0, 70.0, 20.0, 20.0, 20.0)
# [EST] joint speeds (rad/s) the planned moves keep under: well below the 10 m/s endpoint
# figure [ARM], at a pace for work near a wall.
JOINT_MAX_SPEED: tuple[float, ...] = (2.0, 2.0, 2.0, 3.0, 3.0, 3.0)

# Modelling choices (servo gains, not figures): stiff enough that gravity feed-forward plus
# the servo holds the jaws within a few mm and pushes a 60 N rim pull with ~2 cm of give.
KP: tuple[float, ...] = (1500.0, 1500.0, 1200.0, 300.0, 300.0, 300.0)  # N m/rad
KV: tuple[float, ...] = (60.0, 60.0, 40.0, 6.0, 6.0, 6.0)  # N m s/rad
# kg m², reflected rotor inertia of geared joint motors [EST]; it also keeps the light wrist
# links tame at the 2 ms step.
ARMATURE: tuple[float, ...] = (0.2, 0.2, 0.1, 0.03, 0.03, 0.03)
JOINT_DAMPING: tuple[float, ...] = (0.5, 0.5, 0.3, 0.1, 0.1, 0.1)  # N m s/rad [EST]
LINK_RADIUS: tuple[float, ...] = (0.05, 0.045, 0.04, 0.035, 0.035, 0.035)  # m, visual

#: rad, stowed: upper arm laid back, forearm folded forward over it, the gripper level
#: on the body's front — the arm's reference pose (qpos0), as on the real robot.
STOWED_Q: tuple[float, ...] = (0.0, -3.0, 3.0, 0.0, 0.0, 0.0)
TIP_SITE = "tip"  # the jaws' centre, z along the gripper

PREFIX = "arm/"  # the arm's names under the robot's prefix

CAPABILITIES = Capabilities(
    kind="spot_arm",
    top_speed=SPOT.TOP_SPEED,
    top_yaw_rate=SPOT.TOP_YAW_RATE,
    battery_wh=SPOT.BATTERY_WH,
    power_idle_w=SPOT.POWER_IDLE_W,
    power_per_mps_w=SPOT.POWER_PER_MPS_W,
    task_kinds=("exploration", "rock_candidate", "recharge", "valve", "button",
                # indoor missions (ENRICH): a dosimeter and a radio, as on every robot
                "radiation_mapping", "return_to_comm"),
    lidar=SensorMount(SPOT.LIDAR_POS, 0.0),
    camera=SensorMount(SPOT.CAMERA_POS, SPOT.CAMERA_PITCH),
    stand_height=SPOT.STAND_HEIGHT,
    legged=True,
    valve_torque_nm=VALVE_TORQUE_MAX,
    extras={"mass_kg": SPOT.TOTAL_MASS + MASS, "max_step_height_m": 0.3,
            "arm_reach_m": REACH, "arm_dof": float(DOF), "arm_mass_kg": MASS,
            "arm_payload_kg": PAYLOAD_LIFT},
    # The arm is there (behaviours keep their arm steps), but not the instruments: the
    # task kinds leave out rock and ground analysis.
    arm=True,
    damage_actuators=("LF_",),
    color=(250, 150, 40),
    role="manipulator (Spot Arm: valves, buttons)",
    speed_margin=SPOT.CAPABILITIES.speed_margin,
    yaw_margin=SPOT.CAPABILITIES.yaw_margin,
)
