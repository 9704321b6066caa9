"""Scene assembly: one MuJoCo model holding the world and every robot.

Robots are composed with ``MjSpec.attach`` under a name prefix (``"spot/"``), so any number
of robots of any kind share one model and every name stays unique. Attach is by reference,
so each robot's spec is a fresh build (or a copy).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from robots.base import Capabilities, LocomotionController
from robots.quadruped.footholds import FootholdField
from robots.registry import RobotDefinition, load
from worlds.mujoco_terrain import add_terrain
from worlds.terrain import World

PHYSICS_DT = 0.002  # s; docs/design.md §4.1: 2 ms with implicitfast kept the trot stable
START_CLEARANCE = 0.03  # m the robot is dropped from, above its stand height
EARTH_GRAVITY = 9.81  # m/s²; the Moon's is 1.62 (a scenario's world.gravity_mps2)
# Radius around the start that a robot's feet or wheels may reach (ANYmal's feet sit
# within 0.45 m of its base, the Husky's wheels within 0.38 m), with margin.
FOOTPRINT_RADIUS = 0.6  # m


def _start_ground(world: World, x: float, y: float) -> float:
    """The highest ground within the footprint of a robot standing at (x, y).

    The ground under the base alone is not enough: on a slope or a bump the uphill feet
    would start inside the ground and the first step would kick the robot.
    """
    r = FOOTPRINT_RADIUS
    u = np.linspace(-r, r, 9)
    gx, gy = np.meshgrid(u, u)
    inside = gx**2 + gy**2 <= r * r
    heights = world.terrain.height_at(x + gx[inside], y + gy[inside])
    return float(max(np.max(heights), world.ground_height(x, y)))


@dataclass(frozen=True)
class Placement:
    """Where a robot starts.

    Attributes:
        name: Instance name, also the model prefix (``"spot"`` → ``"spot/"``).
        kind: Registry name of the robot kind.
        x: Start x, metres.
        y: Start y, metres.
        yaw: Start heading, radians.
    """

    name: str
    kind: str
    x: float
    y: float
    yaw: float = 0.0


@dataclass
class RobotHandle:
    """One robot inside the compiled scene.

    Attributes:
        name: Instance name.
        definition: Its registry definition.
        prefix: Name prefix in the model.
        base_body: Body id of its root body.
        qpos_adr: Address of its free joint in ``qpos`` (7 numbers: pos, quat).
        qvel_adr: Address of its free joint in ``qvel`` (6 numbers: lin, ang in world).
        controller: Its locomotion controller.
        body_ids: Ids of all its bodies (for recording geometry).
    """

    name: str
    definition: RobotDefinition
    prefix: str
    base_body: int
    qpos_adr: int
    qvel_adr: int
    controller: LocomotionController | None = None
    body_ids: list[int] = field(default_factory=list)

    @property
    def capabilities(self) -> Capabilities:
        """The robot kind's capabilities."""
        return self.definition.capabilities

    def position(self, data: mujoco.MjData) -> np.ndarray:
        """World position of the base body."""
        return data.xpos[self.base_body].copy()

    def yaw(self, data: mujoco.MjData) -> float:
        """Heading of the base body, radians."""
        w, x, y, z = data.xquat[self.base_body]
        return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))

    def body_velocity(self, data: mujoco.MjData) -> np.ndarray:
        """(vx, vy, wz) in the base's heading frame (forward, left, yaw rate)."""
        v = data.qvel[self.qvel_adr : self.qvel_adr + 6]
        c, s = np.cos(self.yaw(data)), np.sin(self.yaw(data))
        return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[5]])


@dataclass
class Scene:
    """The compiled scene: model, data, the world and the robots in it."""

    world: World
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    data: mujoco.MjData
    robots: list[RobotHandle]

    def robot(self, name: str) -> RobotHandle:
        """The robot called ``name``."""
        for r in self.robots:
            if r.name == name:
                return r
        raise KeyError(f"no robot {name!r} in the scene; have {[r.name for r in self.robots]}")


def _set_options(spec: mujoco.MjSpec, gravity: float = EARTH_GRAVITY) -> None:
    # docs/design.md §4.1: elliptic cones with impratio 10 stop feet from creeping; implicitfast
    # keeps the stiff joint position servos stable at 2 ms.
    spec.option.timestep = PHYSICS_DT
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    spec.option.gravity = [0.0, 0.0, -gravity]
    # Sparse Jacobians: the robots' dofs are independent blocks, and MuJoCo's "auto" picks
    # dense below 60 dofs (a 3-robot scene has 52). Sparse is the same mathematics and
    # measured ~12 % less physics time per step on the ESRIC scene.
    spec.option.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480


def build_scene(world: World, placements: list[Placement], with_controllers: bool = True,
                gravity: float = EARTH_GRAVITY) -> Scene:
    """Compile the world with the robots at their start poses and make their controllers.

    Args:
        world: The world to put the robots in.
        placements: One per robot; names must be unique.
        with_controllers: Also build each robot's locomotion controller.
        gravity: Gravitational acceleration, m/s² (the controllers read it from the model).

    Raises:
        ValueError: Duplicate names, or a start pose outside the terrain.
    """
    names = [p.name for p in placements]
    if len(set(names)) != len(names):
        raise ValueError(f"robot names must be unique, got {names}")
    spec = mujoco.MjSpec()
    _set_options(spec, gravity)
    add_terrain(spec, world)
    # Worlds with fixtures in physics (the indoor world's valves and buttons) add them here.
    add_fixtures = getattr(world, "add_fixtures", None)
    if add_fixtures is not None:
        add_fixtures(spec)
    defs: dict[str, RobotDefinition] = {}
    for p in placements:
        if not world.terrain.contains(p.x, p.y, margin=1.0):
            raise ValueError(
                f"robot {p.name!r}: start ({p.x:.2f}, {p.y:.2f}) is outside the world "
                f"{world.name!r} (bounds {tuple(round(b, 2) for b in world.terrain.bounds)}, "
                "1 m margin)"
            )
        d = defs.setdefault(p.kind, load(p.kind))
        z = _start_ground(world, p.x, p.y) + d.capabilities.stand_height + START_CLEARANCE
        frame = spec.worldbody.add_frame(
            pos=[p.x, p.y, z], quat=[np.cos(p.yaw / 2), 0, 0, np.sin(p.yaw / 2)]
        )
        # attach() brings the robot's actuators, sensors and defaults along with its bodies.
        spec.attach(d.build_spec(), prefix=f"{p.name}/", frame=frame)
    model = spec.compile()
    data = mujoco.MjData(model)
    handles = []
    for p in placements:
        prefix = f"{p.name}/"
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{prefix}base")
        jid = model.body_jntadr[bid]
        bodies = [
            b
            for b in range(model.nbody)
            if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b).startswith(prefix)
        ]
        handles.append(
            RobotHandle(
                name=p.name,
                definition=defs[p.kind],
                prefix=prefix,
                base_body=bid,
                qpos_adr=int(model.jnt_qposadr[jid]),
                qvel_adr=int(model.jnt_dofadr[jid]),
                body_ids=bodies,
            )
        )
    mujoco.mj_forward(model, data)
    if with_controllers:
        # The legs' foot-level view of the ground: heights plus the rocks (docs/design.md §4.3).
        rocks = np.array([[*r.center, r.radius] for r in world.rocks]).reshape(-1, 4)
        height_fn = FootholdField(world.terrain.height_at, rocks)
        for h in handles:
            h.controller = h.definition.make_controller(model, h.prefix, height_fn)
            h.controller.reset(model, data)
    return Scene(world, spec, model, data, handles)
