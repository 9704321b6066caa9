"""What every robot declares, and the interface every locomotion controller implements.

A robot package (``robots/spot``, ``robots/anymal``, ``robots/husky``) provides:

* ``constants.py`` — every figure of the model, each with its source;
* ``model.py`` — ``build_spec() -> mujoco.MjSpec``: a stand-alone model whose worldbody holds
  one free-floating root body named ``base`` (plus the actuators). The scene attaches it
  with a name prefix (``"spot/"``), so any number of robots share one model;
* a ``CAPABILITIES`` :class:`Capabilities` in one place;
* a controller class implementing :class:`LocomotionController`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import mujoco
import numpy as np

#: Display colour of a robot that declares none.
DEFAULT_COLOR: tuple[int, int, int] = (180, 180, 180)


@dataclass(frozen=True)
class SensorMount:
    """Where a sensor sits on the robot's base body.

    Attributes:
        pos: Position in the base frame, metres.
        pitch: Downward tilt, radians (positive looks down).
    """

    pos: tuple[float, float, float]
    pitch: float = 0.0


@dataclass(frozen=True)
class Capabilities:
    """What a robot can do, declared once per robot kind.

    Attributes:
        kind: Robot kind name (``spot``, ``anymal``, ``husky``).
        top_speed: Top forward speed on flat ground, m/s.
        top_yaw_rate: Top yaw rate, rad/s.
        battery_wh: Usable battery energy, Wh.
        power_idle_w: Power drawn standing still, W.
        power_per_mps_w: Extra power per m/s of speed, W/(m/s).
        task_kinds: Task kinds the robot can execute.
        lidar: Lidar mount on the base body.
        camera: Camera mount on the base body.
        stand_height: Nominal base height above the ground, metres.
        legged: Whether it walks (True) or drives (False).
        extras: Further figures (mass, reach, ...), by name.
        arm: Whether it carries the arm and the instruments (grinder, close-up camera, XRF).
        damage_actuators: Actuator-name prefixes (after the robot's scene prefix) that an
            ``actuator_damage`` fault weakens (one leg, or one side's wheels).
        color: Display colour (RGB, 0..255).
        role: Short role text for tables and docs, e.g. ``"fast explorer"``.
        speed_margin: Fraction of ``top_speed`` the autonomy commands, in (0, 1].
        yaw_margin: Fraction of ``top_yaw_rate`` the autonomy commands, in (0, 1].
        valve_torque_nm: The stiffest valve (running torque, N m) its arm is trusted to
            close, the figure its valve tests measured; 0: no arm that turns valves.
        max_step_m: The tallest step or rock its own map lets it cross, metres: a wheeled
            robot's belly sets it (a rock taller than its ground clearance between the
            wheels high-centres it), a walker's leg lift is well above the default.
    """

    kind: str
    top_speed: float
    top_yaw_rate: float
    battery_wh: float
    power_idle_w: float
    power_per_mps_w: float
    task_kinds: tuple[str, ...]
    lidar: SensorMount
    camera: SensorMount
    stand_height: float
    legged: bool = True
    extras: dict[str, float] = field(default_factory=dict)
    arm: bool = False
    damage_actuators: tuple[str, ...] = ()
    color: tuple[int, int, int] = DEFAULT_COLOR
    role: str = ""
    speed_margin: float = 1.0
    yaw_margin: float = 0.6
    valve_torque_nm: float = 0.0
    max_step_m: float = 0.15

    @property
    def endurance_s(self) -> float:
        """Runtime at top speed on a full battery, seconds."""
        return 3600.0 * self.battery_wh / (self.power_idle_w + self.power_per_mps_w * self.top_speed)


@dataclass
class VelocityGoal:
    """A body-frame velocity goal: forward, left (m/s) and yaw rate (rad/s)."""

    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0

    def as_array(self) -> np.ndarray:
        """(vx, vy, wz) as an array."""
        return np.array([self.vx, self.vy, self.wz])


class LocomotionController(Protocol):
    """Turns a velocity goal into ``data.ctrl`` for one robot's actuators.

    A controller is bound to one robot (by its name prefix) inside a compiled scene model.
    It reads only that robot's state from ``data`` and writes only that robot's actuators.
    """

    prefix: str

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Prepare for a run starting from the state in ``data`` (e.g. after mj_forward)."""

    def set_goal(self, vx: float, vy: float, wz: float) -> None:
        """Set the body-frame velocity goal (m/s, m/s, rad/s)."""

    def step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Compute and write ``data.ctrl`` for this robot at sim time ``data.time``."""

    @property
    def fallen(self) -> bool:
        """Whether the robot has fallen (base too low or tilted past recovery)."""
