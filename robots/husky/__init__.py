"""Clearpath Husky A200 carrying a UR10: model, capabilities and controllers.

For a robot attached under prefix ``"husky/"`` in a compiled scene::

    ctrl = make_controller(model, "husky/")      # HuskyController: drive + arm
    ctrl.reset(model, data)
    ctrl.set_goal(0.6, 0.0, 0.3)                 # vx m/s, (vy ignored), wz rad/s
    ctrl.arm.move_named("grind", ground_point)   # or move_to(pos, quat)
    ctrl.step(model, data)                       # every control tick
"""

from robots.base import Capabilities, SensorMount
from robots.husky import constants as _C
from robots.husky.model import build_spec
from robots.husky.skid_steer import (
    HuskyController,
    SkidSteerController,
    SkidSteerGains,
    make_controller,
)
from robots.ur10.constants import VALVE_TORQUE_MAX as _UR10_VALVE_TORQUE_MAX

CAPABILITIES = Capabilities(
    kind="husky",
    top_speed=_C.TOP_SPEED,
    top_yaw_rate=_C.TOP_YAW_RATE,
    battery_wh=_C.BATTERY_WH,
    power_idle_w=_C.POWER_IDLE_W,
    power_per_mps_w=_C.POWER_PER_MPS_W,
    task_kinds=("rock_analysis", "ground_analysis", "exploration", "rock_candidate", "recharge",
                "valve", "button",  # the UR10 turns valves with its key (robots/ur10/model.py)
                # indoor missions (ENRICH): every robot carries a dosimeter and a radio
                "radiation_mapping", "return_to_comm"),
    lidar=SensorMount(pos=_C.LIDAR_POS, pitch=0.0),
    camera=SensorMount(pos=_C.CAMERA_POS, pitch=_C.CAMERA_PITCH),
    stand_height=_C.STAND_HEIGHT,
    legged=False,
    valve_torque_nm=_UR10_VALVE_TORQUE_MAX,
    max_step_m=_C.MAX_STEP,
    extras={"arm_power_typical_w": 350.0, "arm_reach_m": 1.3, "mass_kg": _C.MASS + _C.ARM_MASS},
    arm=True,
    damage_actuators=("wheel_f",),  # the front wheels
    color=(60, 140, 230),
    role="scientist (arm, grinder, XRF)",
    speed_margin=1.0,
    yaw_margin=0.6,
)

__all__ = [
    "CAPABILITIES",
    "HuskyController",
    "SkidSteerController",
    "SkidSteerGains",
    "build_spec",
    "make_controller",
]
