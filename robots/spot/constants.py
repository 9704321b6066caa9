"""Boston Dynamics Spot: every figure of the model, with its source.

Sources:
    [BD-spec]  Boston Dynamics, Spot SDK "About Spot" / robot specifications
               (dev.bostondynamics.com/docs/concepts/about_spot): net weight 32.5 kg,
               max speed 1.6 m/s, joint ranges HX ±45°, HY ±91° about a 50° bias,
               knee 14°–160°; Spot datasheet: battery 605 Wh, runtime 90 min,
               standby 180 min.
    [BD-joint] Spot SDK "Supplemental Data" (docs/concepts/joint_control/
               supplemental_data): HX/HY gear ratio 51, max motor torque 0.88 N m; knee
               torque limits table (knee_torque_limits.md): ~113 N m mid-range, ~31–37 N m
               at the range ends (push-rod linkage).
    [MJM]      MuJoCo Menagerie ``boston_dynamics_spot/spot.xml`` (Google DeepMind; from
               bdaiinstitute/spot_ros2): link frames, link masses and inertias, joint
               ranges, foot sphere. Its total mass (50.3 kg) exceeds [BD-spec]; we scale its
               masses to 32.5 kg (factor ``MASS_SCALE``).
    [design]   docs/design.md §4.2, §4.3, §8.1 (gains and gait that walked on this machine).
    [EST]      Our estimate, where no public figure exists (said why at the figure).
"""

from __future__ import annotations

from robots.base import Capabilities, SensorMount
from robots.quadruped.builder import Link, QuadrupedDims
from robots.quadruped.caution import CautionParams
from robots.quadruped.recovery import RecoveryParams
from robots.quadruped.trot import TrotParams

TOTAL_MASS = 32.5  # kg [BD-spec]
_MJM_TOTAL = 32.86 + 4 * (1.68 + 2.34 + 0.35)  # kg, body + 4 × (hip, upper, lower leg) [MJM]
MASS_SCALE = TOTAL_MASS / _MJM_TOTAL

BASE_HALF_SIZE = (
    0.42,
    0.12,
    0.085,
)  # m; body ~0.84 × 0.24 × 0.17 (1.1 × 0.5 m incl. legs) [BD-spec, EST]
_BODY_MASS = 32.86 * MASS_SCALE  # kg [MJM] scaled
# [EST] uniform box of the body's size: [MJM]'s 0.131 kg m² sphere-like placeholder
# understates the pitch/yaw inertia of a 0.84 m long body.
_BODY_INERTIA = tuple(
    _BODY_MASS / 3 * (a * a + b * b)
    for a, b in (
        (BASE_HALF_SIZE[1], BASE_HALF_SIZE[2]),
        (BASE_HALF_SIZE[0], BASE_HALF_SIZE[2]),
        (BASE_HALF_SIZE[0], BASE_HALF_SIZE[1]),
    )
)

HIP_POS = (0.29785, 0.055, 0.0)  # m, HX joint in the body frame [MJM fl_hip]
HFE_OFFSET = (0.0, 0.1108)  # m, HX joint to HY axis [MJM fl_uleg]
KNEE_OFFSET = (0.025, -0.32)  # m, HY axis to knee axis, zero pose [MJM fl_lleg]
FOOT_OFFSET = (0.0, -0.3365)  # m, knee axis to foot centre [MJM foot class]
THIGH_LENGTH = 0.3210  # m, |KNEE_OFFSET|; docs/design.md §4.2 rounds it to 0.32
SHANK_LENGTH = 0.3365  # m, |FOOT_OFFSET|; docs/design.md §4.2 rounds it to 0.34
FOOT_RADIUS = 0.036  # m [MJM]
FOOT_FRICTION = 0.8  # [MJM], [design]

HAA_RANGE = (-0.785398, 0.785398)  # rad, HX ±45° [BD-spec], [MJM]
HFE_RANGE = (-0.898845, 2.29511)  # rad, HY [MJM] (= 50° bias ± ~91° [BD-spec])
KFE_RANGE = (-2.7929, -0.254402)  # rad, knee 14.6°–160° flexed [MJM], [BD-spec]

HX_TORQUE = 51 * 0.88  # N m = gear ratio × max motor torque [BD-joint]
HY_TORQUE = 51 * 0.88  # N m [BD-joint]
# N m: peak of the knee table [BD-joint]. A constant force range cannot follow the
# linkage; the trot keeps the knee mid-range (~-1.2 to -2.0 rad) where the table is near
# its peak.
KN_TORQUE = 113.0

KP = 250.0  # N m/rad [design] 250–300
KV = 5.0  # N m s/rad [design] 5–6
ARMATURE = 0.02  # kg m² [EST] reflected rotor inertia of a 51:1 gearmotor (~8e-6 × 51²)
JOINT_DAMPING = 0.1  # N m s/rad [EST] small passive drive friction

STAND_HEIGHT = 0.50  # m, base above ground [design]; [MJM] home keyframe 0.46
STAND_FOOT = (0.29785, 0.1658)  # m, feet under the hips (HIP_POS + HFE_OFFSET) [MJM]

LIDAR_POS = (
    0.223,
    0.0,
    0.18,
)  # m: front payload rail (0.223, 0, 0.0805) [spot_ros2] + 0.1 m head [EST]
CAMERA_POS = (0.42, 0.0, 0.0)  # m: front stereo pair at the nose [EST from BD-spec length]
CAMERA_PITCH = 0.3  # rad down [EST]

DIMS = QuadrupedDims(
    name="spot",
    base=Link(_BODY_MASS, (0.0063944, 0.0, 0.0009114), _BODY_INERTIA),  # com [MJM]
    base_half_size=BASE_HALF_SIZE,
    hip=HIP_POS,
    hfe_offset=HFE_OFFSET,
    knee_offset=KNEE_OFFSET,
    foot_offset=FOOT_OFFSET,
    mirror_hind_x=False,  # Spot's hind legs are the front legs moved back [MJM]
    knee_sign=(-1.0, -1.0, -1.0, -1.0),  # every knee points backwards [MJM] (knee < 0)
    foot_radius=FOOT_RADIUS,
    foot_friction=FOOT_FRICTION,
    # Link masses and principal inertias [MJM] × MASS_SCALE; com of the left-front leg.
    hip_link=Link(
        1.68 * MASS_SCALE,
        (-0.00537, 0.01284, 0.0),
        tuple(v * MASS_SCALE for v in (0.00226544, 0.00211474, 0.00181296)),
    ),
    thigh_link=Link(
        2.34 * MASS_SCALE,
        (0.00514, -0.00243, -0.12101),
        tuple(v * MASS_SCALE for v in (0.0275596, 0.0273549, 0.00284815)),
    ),
    shank_link=Link(
        0.35 * MASS_SCALE,
        (0.00226, 0.0, -0.18008),
        tuple(v * MASS_SCALE for v in (0.00405032, 0.00399902, 0.00014934)),
    ),
    haa_range=HAA_RANGE,
    hfe_range=HFE_RANGE,
    kfe_range=KFE_RANGE,
    torque_limits=(HX_TORQUE, HY_TORQUE, KN_TORQUE),
    kp=KP,
    kv=KV,
    armature=ARMATURE,
    joint_damping=JOINT_DAMPING,
    stand_height=STAND_HEIGHT,
    stand_foot=STAND_FOOT,
    lidar_pos=LIDAR_POS,
    camera_pos=CAMERA_POS,
    camera_pitch=CAMERA_PITCH,
    color=(0.95, 0.75, 0.15, 1.0),
)

TOP_SPEED = 1.6  # m/s [BD-spec]
TOP_YAW_RATE = 1.0  # rad/s [EST] what the trot tracks; BD publishes no figure
BATTERY_WH = 605.0  # Wh [BD-spec]
RUNTIME_S = 90 * 60  # s at work [BD-spec]
STANDBY_S = 180 * 60  # s standing [BD-spec]
POWER_IDLE_W = BATTERY_WH * 3600 / STANDBY_S  # ~202 W so standby matches [BD-spec]
# So that endurance at top speed is the 90 min runtime: ~126 W per m/s.
POWER_PER_MPS_W = (BATTERY_WH * 3600 / RUNTIME_S - POWER_IDLE_W) / TOP_SPEED

CAPABILITIES = Capabilities(
    kind="spot",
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
    extras={"mass_kg": TOTAL_MASS, "max_step_height_m": 0.3},  # step height [BD-spec]
    arm=False,
    damage_actuators=("LF_",),  # one leg: the left front
    color=(250, 200, 40),
    role="fast explorer",
    # Autonomy keeps a margin below the controller's limits: turning fast, or trotting at
    # full speed on crater walls, was where the quadrupeds fell.
    speed_margin=0.85,
    yaw_margin=0.6,
)

# Gait [design] §4.3, §8.1: 0.5 s period, duty 0.5, 8 cm step worked to 1.5 m/s; at 1.6 m/s the
# stride is shortened in time (period scales down to 0.4 s) so the step stays reachable.
GAIT = TrotParams(
    period_slow=0.5,
    period_fast=0.4,
    fast_speed=TOP_SPEED,
    duty=0.5,
    step_height=0.08,
    max_speed=TOP_SPEED,
    max_yaw_rate=TOP_YAW_RATE,
    attitude_damping=0.0,  # [EST] tuned: roll/pitch damping made Spot's light body wobble
    yaw_damping=0.03,  # [EST] tuned
    # Steep ground (docs/design.md §4.3) [EST] tuned on the 20° and 25° bench slopes: from
    # 10° of ground inclination (±0.5 m around the base) to 22° the speed and yaw-rate
    # goals fall to half (at full speed across 25° the friction cone, 0.8 on the ground,
    # leaves too little sideways force to stop a downhill drift); the first step waits
    # until the feet are loaded.
    steep_from_deg=10.0,
    steep_full_deg=22.0,
    steep_speed=0.5,
    steep_yaw=0.5,
    settle_start=True,
    # Lunar gravity [EST] tuned (bench: 0.6 m/s + 0.5 rad/s, 0.5 m/s straight at 1.62 m/s²):
    # stance stiffness × (g / 9.81)^0.75 (0.26 on the Moon); at full stiffness the
    # Moon-weight body bounced off its stance feet and fell within 5-11 s.
    low_gravity_stiffness=0.75,
    # Standing still, 4° off the desired attitude and 2° more than when the stance settled
    # re-plants the feet (one cycle in place) [EST] traced: ENRICH seed 4, Spot with its arm
    # idle 115 s crept from -3° to -11° of roll and tipped over (TrotParams.restance_tilt_deg).
    # ANYmal keeps it off: its idle stance steps every few seconds anyway.
    restance_tilt_deg=4.0,
)

# Cautious slowdown (robots/quadruped/caution.py, issue 13 item 6), off in GAIT (ESRIC keeps
# its decisions); a scenario switches it on with ``replace(GAIT, caution=CAUTION)``. The
# defaults sit above Spot's normal trot (flat, rocks, turning). [EST] tuned
CAUTION = CautionParams()

# Self-righting (robots/quadruped/recovery.py) [EST]: settle 1 s, roll, fold, stand 1.5 s, up
# to 4 tries; the real robot's get-up takes a few seconds too. The roll [EST] found by trying
# poses from Spot lying on its back and on its sides (docs/design.md §4.5), one sequence for
# both, 1 s a pose, each blended in over 0.5 s (stepped, the feet sank into the heightfield):
# (1) every leg straight up, abducted towards the side to go down (the weight shift); (2) the
# lower side's thighs swing over the body's back, knees fully bent; (3) those knees kick
# straight, the feet striking the ground beyond the body's midline; (4) both sides' legs
# straight over the back, abducted outward (the body stands on them upside down and topples
# over the lower side onto its belly). Before the fold the legs tuck (1 s), so they swing
# under the body close to the hips. Joint ranges as [BD-spec]. The fall reflex (tuck_s) stays
# off: on held-out shoves it did no better (docs/design.md §4.5).
_SHIFT = (1.0, 0.0, 0.25)
RECOVERY = RecoveryParams(
    side_phases=((_SHIFT, _SHIFT),
                 ((1.0, 2.3, 2.6), _SHIFT),
                 ((1.0, 2.3, 0.25), _SHIFT),
                 ((-1.0, 2.3, 0.25), (1.0, 2.3, 0.25))),
    back_s=0.0,  # the phases do the weight shift themselves
    phase_s=1.0,
    phase_blend=0.5,
    # [EST] 4.5 s: the fourth pose held 1.5 s; a missed roll and a settle (5.5 s) fit twice
    # before a third try's roll, fold and stand (8.5 s) within 20 s (5 s: 17 of 24 shoves up
    # within 20 s, 4.5 s: 18).
    roll_s=4.5,
    fold_tuck_s=1.0,
)
