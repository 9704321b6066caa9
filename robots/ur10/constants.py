"""Figures of the Universal Robots UR10 (CB3 series), each with its source.

Sources:

* [DH] Universal Robots support article "DH parameters for calculations of kinematics and
  dynamics" (UR10 row), the same numbers as ROS-Industrial ``ur_description``
  ``ur10.urdf.xacro`` (d1, a2, a3, d4, d5, d6 below; shoulder offset 0.220941 m and elbow
  offset 0.1719 m, which sum with the 0.1149 m wrist offset to d4). The CB3 user manual's
  appendix ("serie 1": d1 0.118, a2 -0.6127, a3 -0.5716, d4 0.1639) rounds differently;
  the support-article set is the one every ROS/MuJoCo model uses, so it is used here.
* [DS] UR10 CB3 technical specifications: weight 28.9 kg, reach 1300 mm, payload 10 kg,
  joint ranges +/-360 deg on all joints, joint speed base and shoulder 120 deg/s, all other
  joints 180 deg/s, typical power ~350 W.
* [TQ] Universal Robots support article "Max. joint torques" (as quoted in
  ``ur_description`` ``joint_limits.yaml``): size 4 joints (base, shoulder) 330 N m, size 3
  (elbow) 150 N m, size 2 (wrists) 56 N m.
* [URDF] ``ur_description`` ``ur10.urdf.xacro`` link masses: base 4.0, shoulder 7.778,
  upper arm 12.93, forearm 3.87, wrist 1 1.96, wrist 2 1.96, wrist 3 0.202 kg (32.7 kg in
  all, more than the datasheet's 28.9 kg; the file itself flags the base mass as doubtful).
  They are scaled uniformly to the datasheet total, keeping the distribution.
* [MEN] MuJoCo Menagerie ``universal_robots_ur10e``: kinematic cross-check only (the
  e-series has different link lengths; nothing is copied from it).
"""

from __future__ import annotations

import math

# --- Kinematics: standard Denavit-Hartenberg, T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
DH_D: tuple[float, ...] = (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922)  # m [DH]
DH_A: tuple[float, ...] = (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0)  # m [DH]
DH_ALPHA: tuple[float, ...] = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)  # [DH]
SHOULDER_OFFSET = 0.220941  # m, lateral offset of the upper arm from the base axis [DH]
ELBOW_OFFSET = 0.1719  # m, forearm back toward the base axis [DH]

REACH = 1.3  # m, base axis to flange, fully stretched [DS]
PAYLOAD = 10.0  # kg [DS]
MASS = 28.9  # kg, whole arm [DS]

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
# Body names, base first; body i+1 carries joint i.
LINK_NAMES: tuple[str, ...] = (
    "base_link",
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
ACTUATOR_NAMES: tuple[str, ...] = tuple(n.replace("_joint", "") for n in JOINT_NAMES)
TOOL_SITE = "tool"  # at the flange, z out of the flange (DH frame 6)

_URDF_MASSES = (4.0, 7.778, 12.93, 3.87, 1.96, 1.96, 0.202)  # kg [URDF]
LINK_MASSES: tuple[float, ...] = tuple(m * MASS / sum(_URDF_MASSES) for m in _URDF_MASSES)

JOINT_RANGE = (-2 * math.pi, 2 * math.pi)  # rad, +/-360 deg on every joint [DS]
JOINT_MAX_SPEED: tuple[float, ...] = tuple(
    math.radians(v) for v in (120, 120, 180, 180, 180, 180)
)  # rad/s [DS]
JOINT_MAX_TORQUE: tuple[float, ...] = (330.0, 330.0, 150.0, 56.0, 56.0, 56.0)  # N m [TQ]
POWER_TYPICAL_W = 350.0  # W, "approx. 350 W using a typical program" [DS]

# --- Modelling choices (not datasheet figures) -------------------------------------------
# Joint position servo gains (N m/rad, N m s/rad). High enough that gravity feed-forward
# plus the servo holds the flange within a millimetre; the damping is close to critical for
# the stretched arm's inertia, and implicitfast integrates it stably at 2 ms.
KP: tuple[float, ...] = (4000.0, 4000.0, 2500.0, 500.0, 500.0, 300.0)
KV: tuple[float, ...] = (400.0, 400.0, 200.0, 25.0, 25.0, 10.0)
# Rotor/gear inertia reflected to the joint (kg m^2). Harmonic-drive joints have a large
# reflected inertia; it also keeps the light wrist links numerically tame at 2 ms.
ARMATURE: tuple[float, ...] = (1.0, 1.0, 0.5, 0.1, 0.1, 0.1)
JOINT_DAMPING: tuple[float, ...] = (2.0, 2.0, 1.0, 0.2, 0.2, 0.2)  # N m s/rad, gear losses
# Capsule radii of the primitive links (m); the real tubes are ~Ø120 / Ø90 mm.
LINK_RADIUS: tuple[float, ...] = (0.075, 0.075, 0.06, 0.045, 0.045, 0.045, 0.045)

# Stowed joint angles (rad): upper arm laid back along the carrier's deck, forearm folded
# over it, tool pointing down. The model's reference configuration (qpos0), so a freshly
# compiled arm starts folded instead of stretched out (q = 0 is the arm straight out).
STOWED_Q: tuple[float, ...] = tuple(
    math.radians(v) for v in (0.0, -180.0, 160.0, -70.0, -90.0, 0.0)
)

# --- The valve tool ------------------------------------------------------------------------
# A socket ("valve key", robots/manipulation.py add_socket) on the flange, along the
# flange's z: the one part of the arm with collision, and on the manipulation bit only
# (worlds/valves.py MANIPULATION_BIT), so it meets valve knobs and button caps and nothing
# else — the rest of the scene, ESRIC included, is unchanged. [EST] 12 cm out of the flange.
TIP_LENGTH = 0.12  # m, flange to the socket's mouth
TIP_SITE = "tip"  # at the socket's mouth, z along the tool axis (the flange's z)

# The stiffest valve this arm is trusted with (N m of running torque): the 1/2" gate valve of
# worlds/valves.py (6 N m x 4 turns) closes in 29.2 s (measured, NOTES-valves). Stiffer ones
# were not measured; the joints' [TQ] limits are far above the 6 N m at the rim, but the
# Husky's base, not the arm, then takes the reaction — untested, so not claimed.
VALVE_TORQUE_MAX = 6.0
