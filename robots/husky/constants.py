"""Figures of the Clearpath Husky A200 (carrying a UR10), each with its source.

Sources:

* [DS] Clearpath Robotics Husky A200 datasheet / docs/design.md §4.2: mass 50 kg, external
  dimensions 990 x 670 x 390 mm, wheel diameter 330 mm, track 555 mm, wheelbase 512 mm,
  ground clearance 130 mm, max speed 1.0 m/s, 24 V 20 Ah sealed lead-acid battery
  (480 Wh), ~3 h typical run time, max payload 75 kg.
* [D6] docs/design.md §4.4, §8.1, checked on this kind of machine: skid-steer needs
  yaw-rate feedback and wheel friction 0.4-0.6 to turn in place; wheel velocity servos
  need gain >= 150 and ~60 N m; effective track ~1.6 x the real one; sphere wheels
  collide cheaper than cylinders.
"""

from __future__ import annotations

import math

from robots.ur10 import constants as UR10

# --- Chassis and wheels [DS] ---------------------------------------------------------------
MASS = 50.0  # kg, whole platform without payload [DS]
LENGTH = 0.990  # m, bumper to bumper [DS]
WIDTH = 0.670  # m, outside of the tyres [DS]
HEIGHT = 0.390  # m, ground to top plate [DS]
WHEEL_DIAMETER = 0.330  # m [DS]
WHEEL_RADIUS = WHEEL_DIAMETER / 2
TRACK = 0.555  # m, wheel centre to wheel centre across [DS]
WHEELBASE = 0.512  # m, axle to axle [DS]
GROUND_CLEARANCE = 0.130  # m [DS]
#: The tallest step or rock the Husky's map lets it cross: the ground clearance less 3 cm
#: for the tyres' squash and the ground's undulation under the wheels. ESRIC seed 4: at
#: 0.15 m (the team's default) it drove onto a 13 cm rock it had just analysed, high-centred
#: on it at 462 s and spun its wheels there for the rest of the run (health 0.05).
MAX_STEP = GROUND_CLEARANCE - 0.03  # m
TOP_SPEED = 1.0  # m/s [DS]
BATTERY_WH = 480.0  # Wh, 24 V x 20 Ah [DS]
RUNTIME_H = 3.0  # h, typical use [DS]

# Derived geometry. The base body's origin is the centre of the four wheel axles, so it sits
# one wheel radius above flat ground.
WHEEL_WIDTH = WIDTH - TRACK  # m, 115 mm tyres
CHASSIS_HALF = (LENGTH / 2, (TRACK - WHEEL_WIDTH) / 2, (HEIGHT - GROUND_CLEARANCE) / 2)
CHASSIS_Z = (HEIGHT + GROUND_CLEARANCE) / 2 - WHEEL_RADIUS  # chassis box centre above axles
TOP_PLATE_Z = HEIGHT - WHEEL_RADIUS  # top plate above the axles
STAND_HEIGHT = WHEEL_RADIUS  # base origin above flat ground

# Mass split (modelling choice: [DS] gives only the total). Tyre + hub + in-wheel share of
# the drivetrain ~2.5 kg each; the rest, batteries included, in the chassis.
WHEEL_MASS = 2.5  # kg
CHASSIS_MASS = MASS - 4 * WHEEL_MASS  # kg
# Batteries and motors sit low in the chassis tub: centre of mass below the box centre.
CHASSIS_COM_Z = CHASSIS_Z - 0.05  # m above the axles

WHEEL_NAMES = ("wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")  # front/rear, left/right
# (x, y) of each wheel centre in the base frame; +x forward, +y left.
WHEEL_POS = (
    (WHEELBASE / 2, TRACK / 2),
    (WHEELBASE / 2, -TRACK / 2),
    (-WHEELBASE / 2, TRACK / 2),
    (-WHEELBASE / 2, -TRACK / 2),
)
WHEEL_LEFT = (True, False, True, False)

# --- Drive (modelling choices after [D6]) -----------------------------------------------------
WHEEL_FRICTION = 0.5  # sliding; 0.4-0.6 lets the tyres scrub sideways when turning in place
WHEEL_KV = 200.0  # N m s/rad, velocity servo gain (>= 150)
WHEEL_TORQUE = 60.0  # N m, servo torque limit
WHEEL_DAMPING = 0.1  # N m s/rad, bearing and gearbox losses
# kg m^2, motor rotor reflected through the gearbox: a ~3e-5 kg m^2 rotor through the
# Husky's ~79:1 gearbox (approximate; not on the datasheet). It also damps the tyres'
# stick-slip chatter when turning in place (yaw-rate RMS 0.06 -> 0.02 rad/s at 1 rad/s).
WHEEL_ARMATURE = 0.2
TRACK_FACTOR = 1.6  # effective / real track: lateral tyre scrub in skid steering
EFFECTIVE_TRACK = TRACK_FACTOR * TRACK
MAX_WHEEL_SPEED = 1.3 * TOP_SPEED / WHEEL_RADIUS  # rad/s; headroom for slip and turning
TOP_YAW_RATE = 1.0  # rad/s; a conservative in-place turning rate for the planners

# --- Energy -----------------------------------------------------------------------------------
# ~3 h on 480 Wh is 160 W average in typical use; split as idle electronics + drive. The arm
# draws more than the base when it works: its typical power is kept apart in extras.
POWER_IDLE_W = 80.0
POWER_PER_MPS_W = BATTERY_WH / RUNTIME_H - POWER_IDLE_W  # so endurance at top speed ~3 h

# --- Payload -------------------------------------------------------------------------------
# UR10 base on the top plate, ahead of centre so the folded arm lies along the deck and the
# grind point in front of the bumper is within easy reach. Yawed by pi: the UR10's zero pose
# stretches along its -x, which then points forward.
ARM_PREFIX = "arm/"
ARM_MOUNT_POS = (0.15, 0.0, TOP_PLATE_Z)
ARM_MOUNT_YAW = math.pi
ARM_MASS = UR10.MASS

# --- Sensors (modelling choices: a mast lidar and a front camera, as on ESRIC rovers) -------
LIDAR_POS = (0.35, 0.0, TOP_PLATE_Z + 0.25)
CAMERA_POS = (0.47, 0.0, TOP_PLATE_Z - 0.02)
CAMERA_PITCH = 0.35  # rad, looking at the ground ahead

# --- Fall detection ------------------------------------------------------------------------
FALL_TILT = math.radians(60.0)  # base z axis more than this from vertical: fallen
