"""ANYbotics ANYmal C: every figure of the model, with its source.

Sources:
    [ANY-spec] ANYbotics ANYmal C datasheet/product page: weight ~50 kg, max speed
               ~1.0 m/s, battery ~930 Wh, runtime 90–120 min.
    [MJM]      MuJoCo Menagerie ``anybotics_anymal_c/anymal_c.xml`` (Google DeepMind;
               from ANYbotics' anymal_c_simple_description): link frames, masses,
               inertias, HAA ranges, foot sphere, actuator force range. Its links sum to
               45.0 kg; the ~5 kg it lacks against [ANY-spec] (payload interface, cabling)
               is added to the base. Figures below were read off its kinematic tree at
               zero joint angles (the menagerie's rotated frames flattened to ours).
    [design]   docs/design.md §4.2, §4.3, §8.1.
    [EST]      Our estimate, where no public figure exists (said why at the figure).
"""

from __future__ import annotations

from robots.base import Capabilities, SensorMount
from robots.quadruped.builder import Link, QuadrupedDims
from robots.quadruped.caution import CautionParams
from robots.quadruped.recovery import RecoveryParams
from robots.quadruped.trot import TrotParams

TOTAL_MASS = 50.0  # kg [ANY-spec], [design]
_LEG_MASS = 2.781 + 3.071 + 0.58842  # kg, hip + thigh + shank [MJM]
_BASE_MASS = TOTAL_MASS - 4 * _LEG_MASS  # kg; [MJM] base 19.2035 + the ~5 kg difference
_BASE_SCALE = _BASE_MASS / 19.2035
# Principal moments of [MJM]'s base (0.6396, 0.6240, 0.2174 about y, z, x once its
# inertial quat (0.5, 0.5, 0.5, 0.5) is applied), scaled with the mass.
_BASE_INERTIA = (0.217374 * _BASE_SCALE, 0.639559 * _BASE_SCALE, 0.624031 * _BASE_SCALE)

BASE_HALF_SIZE = (
    0.525,
    0.14,
    0.09,
)  # m: [MJM] collision boxes/cylinders span x ±0.5245, y ±0.1425, z ±0.09

HIP_POS = (0.2999, 0.104, 0.0)  # m, HAA joint [MJM LF_HIP]
# HAA to HFE: 0.0599 forward [MJM LF_THIGH]; the lateral offset sums thigh (0.0838),
# knee (0.1003) and foot (0.01305) offsets along the parallel HFE/KFE axes [MJM]:
# foot at y = 0.30116 with the HAA axis at y = 0.104.
HFE_OFFSET = (0.0599, 0.30116 - 0.104)
KNEE_OFFSET = (0.0, -0.285)  # m, HFE to KFE [MJM LF_SHANK]; thigh 0.285 [design]
FOOT_OFFSET = (0.08795, -0.31547)  # m, KFE to foot centre at zero angle [MJM LF foot]
THIGH_LENGTH = 0.285  # m [MJM], [design]
SHANK_LENGTH = 0.32750  # m, |FOOT_OFFSET|; [design] rounds it to 0.33
FOOT_RADIUS = 0.03  # m [MJM]
FOOT_FRICTION = 0.8  # [MJM], [design]

HAA_RANGE = (-0.72, 0.49)  # rad, left legs (+ = outwards) [MJM LF_HAA]; right mirrored
# ANYmal's HFE and KFE drives turn through full circles; [MJM] gives ±3π.
HFE_RANGE = (-9.42478, 9.42478)
KFE_RANGE = (-9.42478, 9.42478)
DRIVE_TORQUE = 80.0  # N m, every ANYdrive [MJM] forcerange

KP = 300.0  # N m/rad [design] 250–300 (the heavier robot takes the top)
KV = 6.0  # N m s/rad [design] 5–6
ARMATURE = 0.04  # kg m² [EST] reflected rotor inertia of an ANYdrive (~50:1 harmonic)
JOINT_DAMPING = 0.1  # N m s/rad [EST]; [MJM] uses 1.0 with frictionloss 0.1

STAND_HEIGHT = 0.50  # m [design]
# m: feet under the HFE axes [MJM] in x; in y drawn in from the leg plane (0.301) so the
# weight's lever about the HAA axis (y = 0.104) is 0.12 m, not 0.2 m: at 0.2 m a trot's
# stance impacts (2-3 × body weight on two feet) exceed the 80 N m drives and the hips
# fold in. [EST], in line with ANYmal's trotting stance (HAA slightly adducted).
STAND_FOOT = (0.3598, 0.22)

# The project mounts the lidar on top at the front (forward look-ahead for mapping); the
# real ANYmal C carries its Velodyne on top at the rear, (-0.364, 0, 0.142) [MJM].
LIDAR_POS = (0.30, 0.0, 0.16)
CAMERA_POS = (0.513, 0.0, 0.015)  # m, front wide-angle camera [MJM]
CAMERA_PITCH = 0.0  # rad [MJM]; its depth camera below looks 30° down

DIMS = QuadrupedDims(
    name="anymal_c",
    base=Link(_BASE_MASS, (0.0025, 0.0, 0.0502), _BASE_INERTIA),  # com [MJM]
    base_half_size=BASE_HALF_SIZE,
    hip=HIP_POS,
    hfe_offset=HFE_OFFSET,
    knee_offset=KNEE_OFFSET,
    foot_offset=FOOT_OFFSET,
    mirror_hind_x=True,  # X-shaped legs: hind legs are the front legs mirrored [MJM]
    knee_sign=(-1.0, -1.0, 1.0, 1.0),  # front knees point back, hind knees forward [MJM]
    foot_radius=FOOT_RADIUS,
    foot_friction=FOOT_FRICTION,
    # [MJM] masses and principal moments (taken as aligned with the link frame).
    hip_link=Link(2.781, (0.0567, -0.0153, -0.0083), (0.00585729, 0.00491868, 0.00329081)),
    thigh_link=Link(3.071, (0.0, 0.0308, -0.2457), (0.03025, 0.0298943, 0.00418465)),
    shank_link=Link(0.58842, (0.0613, 0.0055, -0.0807), (0.0101637, 0.00923838, 0.00111927)),
    haa_range=HAA_RANGE,
    hfe_range=HFE_RANGE,
    kfe_range=KFE_RANGE,
    torque_limits=(DRIVE_TORQUE, DRIVE_TORQUE, DRIVE_TORQUE),
    kp=KP,
    kv=KV,
    armature=ARMATURE,
    joint_damping=JOINT_DAMPING,
    stand_height=STAND_HEIGHT,
    stand_foot=STAND_FOOT,
    lidar_pos=LIDAR_POS,
    camera_pos=CAMERA_POS,
    camera_pitch=CAMERA_PITCH,
    color=(0.85, 0.25, 0.1, 1.0),
)

TOP_SPEED = 1.0  # m/s [ANY-spec]
TOP_YAW_RATE = 1.0  # rad/s [EST] what the trot tracks
BATTERY_WH = 930.0  # Wh [ANY-spec]
RUNTIME_WALK_S = 90 * 60  # s, lower end of 90–120 min: walking [ANY-spec]
RUNTIME_STAND_S = 120 * 60  # s, upper end: mostly standing [ANY-spec], [EST] reading
POWER_IDLE_W = BATTERY_WH * 3600 / RUNTIME_STAND_S  # 465 W
POWER_PER_MPS_W = (BATTERY_WH * 3600 / RUNTIME_WALK_S - POWER_IDLE_W) / TOP_SPEED  # 155 W/(m/s)

CAPABILITIES = Capabilities(
    kind="anymal",
    top_speed=TOP_SPEED,
    top_yaw_rate=TOP_YAW_RATE,
    battery_wh=BATTERY_WH,
    power_idle_w=POWER_IDLE_W,
    power_per_mps_w=POWER_PER_MPS_W,
    task_kinds=("exploration", "rock_candidate", "recharge",
                # indoor missions (ENRICH): every robot carries a dosimeter and a radio
                "radiation_mapping", "return_to_comm"),
    lidar=SensorMount(LIDAR_POS, 0.0),
    camera=SensorMount(CAMERA_POS, CAMERA_PITCH),
    stand_height=STAND_HEIGHT,
    legged=True,
    extras={"mass_kg": TOTAL_MASS},
    arm=False,
    damage_actuators=("LF_",),  # one leg: the left front
    color=(220, 70, 40),
    role="explorer",
    # Autonomy keeps a margin below the controller's limits: turning fast, or trotting at
    # full speed on crater walls, was where the quadrupeds fell.
    speed_margin=0.85,
    yaw_margin=0.6,
)

# Gait [design] §4.3, §8.1: duty 0.5, 8 cm step. Period 0.4 s, not the design's 0.5 s [EST]
# tuned: at 0.5 s ANYmal's body rolled ±0.45 rad while turning at 0.8 m/s on the 10° slope
# and fell in 2 of 4 start headings (slope_10deg, 120 s survival schedule), and once on
# 5 cm steps; at 0.4 s it survived every heading on every terrain but the 10 cm steps (see
# step_edge_margin below for those).
GAIT = TrotParams(
    period_slow=0.4,
    period_fast=0.4,
    fast_speed=TOP_SPEED,
    duty=0.5,
    step_height=0.08,
    max_speed=TOP_SPEED,
    max_yaw_rate=TOP_YAW_RATE,
    attitude_damping=0.02,  # [EST] tuned: damps ANYmal's roll/pitch/yaw wobble
    yaw_damping=0.03,  # [EST] tuned
    # Steep ground (docs/design.md §4.3) [EST] tuned on the 20° and 25° bench slopes: from
    # 10° of ground inclination (±0.5 m around the base) to 22° the speed and yaw-rate
    # goals fall to a fifth and the duty rises to 0.7 (four feet down for 40 % of each
    # cycle); at Spot's half speed ANYmal's heavier, stiffer trot slid downhill. At duty
    # 0.55 (a tenth of the cycle on four feet) it fell on the 25° slope in 7 of 8 start
    # headings (the bench's at 17.4 s: the body rolled to the downhill side while two
    # feet carried it), at 0.6 in 2 of 8, at 0.7 in 1 of 8 (at its start drop). The first
    # step waits until the feet are loaded.
    steep_from_deg=10.0,
    steep_full_deg=22.0,
    steep_speed=0.2,
    steep_yaw=0.2,
    steep_duty=0.7,
    settle_start=True,
    # Lunar gravity [EST] tuned (bench: 0.6 m/s + 0.5 rad/s, 0.5 m/s straight at 1.62 m/s²):
    # stance stiffness × (g / 9.81)^0.75 (0.26 on the Moon); at full stiffness the
    # Moon-weight body bounced off its stance feet and fell within 5-11 s.
    low_gravity_stiffness=0.75,
    # and duty 0.6 there [EST] tuned: at 0.5 ANYmal still fell on longer runs (0.5 m/s
    # straight for 30 s at 15.4 s; 0.6 m/s + 0.5 rad/s from yaw 1.0 at 12.8 s).
    low_gravity_duty=0.6,
    # A foot whose swing ended in the air is placed in the actual body frame until it is
    # loaded [EST] traced: about the desired pose its target jumped up to ~20 cm at the
    # switch and the servos flung it sideways at ~5 m/s, into a 10 cm step's face, where
    # the heightfield's prisms trapped it 8-10 cm deep (steps_10cm: the fall at 88.3 s,
    # and at 69 s from the opposite heading).
    probe_in_actual_frame=True,
    # Rock clearance lifts at most 0.2 m [EST] from the IK: with the feet drawn in
    # (STAND_FOOT) a foot lifted 0.2 m needs 0.33 rad of HAA adduction, 0.3 m needs 0.68 of
    # the 0.72 rad range; a 0.28 m lift over a rock (rocks, 101.7 s) with the body rolled
    # drove the leg over the top (HFE target 3.5 rad), the foot ended its swing 0.68 m up
    # and the footholds' plane read that as a fall (the body stood upright 0.5 m up).
    max_swing_lift=0.2,
    # Edge guard [EST] traced: desert seed 1 (600 s) ANYmal trotted at 0.6 m/s over a dune
    # crest onto its slip face (2° to 41° within 0.8 m; friction 0.8 holds to 38.7°) and
    # fell at 61.9 s; the inclination around the base (steep_*) saw it only once on it.
    edge_max_deg=28.0,
    # Footholds off step edges [EST] traced: steps_10cm (bench, 120 s) the RF foot came down
    # on a step's edge at 74.6 s, was wedged in the heightfield at 20-28 kN for 5 s while
    # the body pitched 30-45°, and when it tore free the body rolled over (80.1 s). Seeds
    # 0-2 x 4 start headings: falls 5 of 12 -> 2 of 12 (a 6 cm margin: 6 of 12).
    step_edge_margin=0.04,
)

# Cautious slowdown (robots/quadruped/caution.py, issue 13 item 6), off in GAIT (ESRIC keeps
# its decisions); a scenario switches it on with ``replace(GAIT, caution=CAUTION)``. ANYmal's
# trot rocks more than Spot's (99.9th percentiles over 40 s turning on flat ground and on
# rocks: roll/pitch rate 5.5-6.5 rad/s, tilt off the wanted attitude 0.39-0.54 rad), so its
# thresholds sit above those. [EST] tuned
CAUTION = CautionParams(rate_threshold=7.0, tilt_threshold=0.6, slip_threshold=0.08)

# Self-righting (robots/quadruped/recovery.py) [EST]: settle 1.5 s (the legs go to the standing
# pose), roll, fold, stand 1.5 s, up to 4 tries; the real robot's get-up takes a few seconds too.
# The side roll's two phases [EST] searched: 120 random trials from ANYmal lying still on its
# left side; this one also rolled it from its right side and from its back edge (130°) both
# ways (docs/design.md §4.5). Spot's swing-back move rolled ANYmal onto its back.
RECOVERY = RecoveryParams(
    side_phases=(((-0.93, -1.94, 1.89), (0.14, -2.12, 2.67)),
                 ((-0.69, 0.06, 0.40), (0.43, -1.39, 0.38))),
    roll_s=3.0,
    settle_s=1.5,
    # Fall reflex [EST] tuned (pushes of 720-1080 N sideways + 160-240 N m of roll for 0.25 s,
    # both directions, two headings): legs tucked for 0.75 s after the fall is detected —
    # up again in 9 of 12 (6 of 12 untucked; 1.25 s: 8 of 12). Untucked, the feet landed
    # 5-8 cm deep in the flat heightfield, held there by its prism faces (docs/design.md §4.5).
    tuck_s=0.75,
)
