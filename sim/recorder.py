"""The Rerun recorder: the only module that talks to Rerun.

Everything time-varying is buffered and written in columns (``send_columns``): one
``rr.log`` call costs ~40–110 µs while a column of 10k rows costs a few ms (docs/design.md §8.5), so
per-tick logging would cost more than the physics. Static things (terrain, robot geometry)
are logged once. Time is sim time on the ``sim_time`` timeline.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from robots.base import DEFAULT_COLOR
from sim.scene import Scene
from worlds.io import grid_to_mesh
from worlds.terrain import HeightGrid, World

TIMELINE = "sim_time"


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions are (w, x, y, z); Rerun's are (x, y, z, w)."""
    q = np.asarray(wxyz)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def decimate(grid: HeightGrid, max_cells: int) -> HeightGrid:
    """A coarser grid with at most ``max_cells`` samples per side (for display)."""
    step = max(1, int(np.ceil(max(grid.shape) / max_cells)))
    return HeightGrid(grid.heights[::step, ::step], grid.resolution * step, grid.origin)


def robot_color(name_or_kind: str) -> tuple[int, int, int]:
    """Display colour of a robot: its kind's ``Capabilities.color``.

    ``name_or_kind`` is a robot kind (``"husky"``) or a robot name that starts with its
    kind (``"spot2"``; the longest registered kind that is a prefix wins); anything else
    gets :data:`DEFAULT_COLOR`.
    """
    from robots import registry

    kinds = [k for k in registry.names() if name_or_kind.startswith(k)]
    if not kinds:
        return DEFAULT_COLOR
    return tuple(registry.capabilities(max(kinds, key=len)).color)


@dataclass
class _Series:
    times: list[float] = field(default_factory=list)
    values: list = field(default_factory=list)


class Recorder:
    """Writes one ``.rrd`` file.

    Args:
        path: Output file.
        application_id: Rerun application id.
        recording_id: Stable id (derive it from the scenario and seed for reproducible files).
        blueprint: Default layout stored in the file.
        flush_every: Sim seconds between column flushes.
    """

    def __init__(
        self,
        path: str | Path,
        application_id: str = "fieldsim",
        recording_id: str | None = None,
        blueprint: rrb.Blueprint | None = None,
        flush_every: float = 10.0,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id)
        self.rec.save(str(self.path), default_blueprint=blueprint or default_blueprint())
        self.flush_every = flush_every
        self._last_flush = 0.0
        self._scalars: dict[str, _Series] = defaultdict(_Series)
        self._poses: dict[str, tuple[list[float], list[np.ndarray], list[np.ndarray]]] = {}
        self._pose_bodies: list[tuple[str, int]] = []
        self._trails: dict[str, list[np.ndarray]] = defaultdict(list)
        self.trail_every = 60.0
        self._last_trail = -1e9
        self.closing = False
        self.closed = False

    # ------------------------------------------------------------------ static content

    def log_world(self, world: World, max_cells: int = 260) -> None:
        """Terrain mesh (decimated for display), rocks and structures, once."""
        g = decimate(world.terrain, max_cells)
        mesh = grid_to_mesh(g)
        z = mesh.vertices[:, 2]
        shade = ((z - z.min()) / max(np.ptp(z), 1e-6) * 80 + 120).astype(np.uint8)
        colors = np.column_stack([shade, shade, shade * 0.95]).astype(np.uint8)
        self.rec.log(
            "world/terrain",
            rr.Mesh3D(
                vertex_positions=mesh.vertices.astype(np.float32),
                triangle_indices=mesh.faces.astype(np.uint32),
                vertex_colors=colors,
            ),
            static=True,
        )
        if world.rocks:
            c = np.array([r.center for r in world.rocks])
            rad = np.array([r.radius for r in world.rocks])
            self.rec.log(
                "world/rocks",
                rr.Ellipsoids3D(
                    centers=c,
                    half_sizes=np.repeat(rad[:, None], 3, axis=1),
                    colors=[(150, 110, 80) if r.science else (110, 105, 100) for r in world.rocks],
                    fill_mode="solid",
                ),
                static=True,
            )
        if world.structures:
            self.rec.log(
                "world/structures",
                rr.Boxes3D(
                    centers=[s.center for s in world.structures],
                    half_sizes=[s.half_size for s in world.structures],
                    quaternions=[
                        (0, 0, np.sin(s.yaw / 2), np.cos(s.yaw / 2)) for s in world.structures
                    ],
                    labels=[s.name for s in world.structures],
                    colors=(220, 220, 235),
                    fill_mode="solid",
                ),
                static=True,
            )
        arena = world.arena_polygon()
        ring = np.vstack([arena, arena[:1]])
        zr = np.asarray(world.terrain.height_at(ring[:, 0], ring[:, 1])) + 0.05
        self.rec.log(
            "world/arena",
            rr.LineStrips3D([np.column_stack([ring, zr])], colors=(80, 200, 255)),
            static=True,
        )

    def log_robot_geometry(self, scene: Scene) -> None:
        """Each robot body's geoms as static shapes under its body entity."""
        m = scene.model
        for robot in scene.robots:
            color = robot_color(robot.name)
            for b in robot.body_ids:
                bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b).split("/", 1)[1]
                path = f"world/robots/{robot.name}/{bname.replace('/', '_')}"
                self._pose_bodies.append((path, b))
                self._log_body_geoms(m, b, path, color)

    def _log_body_geoms(self, m: mujoco.MjModel, body: int, path: str, color) -> None:
        boxes, spheres, caps, cyls = [], [], [], []
        for g in range(m.ngeom):
            if m.geom_bodyid[g] != body or m.geom_rgba[g, 3] == 0:
                continue
            t, size = m.geom_type[g], m.geom_size[g]
            pos, quat = m.geom_pos[g], m.geom_quat[g]
            if t == mujoco.mjtGeom.mjGEOM_BOX:
                boxes.append((pos, quat, size))
            elif t in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
                hs = size if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID else np.repeat(size[0], 3)
                spheres.append((pos, quat, hs))
            elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
                caps.append((pos, quat, size))
            elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:
                cyls.append((pos, quat, size))
        if boxes:
            self.rec.log(
                f"{path}/boxes",
                rr.Boxes3D(
                    centers=[b[0] for b in boxes],
                    half_sizes=[b[2] for b in boxes],
                    quaternions=[_xyzw(b[1]) for b in boxes],
                    colors=color,
                    fill_mode="solid",
                ),
                static=True,
            )
        if spheres:
            self.rec.log(
                f"{path}/spheres",
                rr.Ellipsoids3D(
                    centers=[s[0] for s in spheres],
                    half_sizes=[s[2] for s in spheres],
                    quaternions=[_xyzw(s[1]) for s in spheres],
                    colors=(60, 60, 60),
                    fill_mode="solid",
                ),
                static=True,
            )
        if caps:
            # Rerun capsules run from the origin along +z; MuJoCo's are centred.
            trans, quats = [], []
            for pos, quat, size in caps:
                mat = np.zeros(9)
                mujoco.mju_quat2Mat(mat, quat)
                trans.append(pos - mat.reshape(3, 3)[:, 2] * size[1])
                quats.append(_xyzw(quat))
            self.rec.log(
                f"{path}/capsules",
                rr.Capsules3D(
                    lengths=[2 * c[2][1] for c in caps],
                    radii=[c[2][0] for c in caps],
                    translations=trans,
                    quaternions=quats,
                    colors=color,
                ),
                static=True,
            )
        if cyls:
            self.rec.log(
                f"{path}/cylinders",
                rr.Cylinders3D(
                    lengths=[2 * c[2][1] for c in cyls],
                    radii=[c[2][0] for c in cyls],
                    centers=[c[0] for c in cyls],
                    quaternions=[_xyzw(c[1]) for c in cyls],
                    colors=(40, 40, 40),
                    fill_mode="solid",
                ),
                static=True,
            )

    # ------------------------------------------------------------------ time series

    def record_poses(self, t: float, data: mujoco.MjData) -> None:
        """Buffer every robot body's world pose at sim time ``t``."""
        for path, b in self._pose_bodies:
            ts, ps, qs = self._poses.setdefault(path, ([], [], []))
            ts.append(t)
            ps.append(data.xpos[b].copy())
            qs.append(data.xquat[b].copy())
        self._maybe_flush(t)

    def scalar(self, path: str, t: float, value: float) -> None:
        """Buffer one scalar sample of the series at ``path``."""
        s = self._scalars[path]
        s.times.append(t)
        s.values.append(float(value))

    def trail(self, name: str, point: np.ndarray) -> None:
        """Append a point to a robot's trajectory (written as a growing line strip)."""
        self._trails[name].append(np.asarray(point, dtype=np.float32))

    def log(self, path: str, t: float, archetype, static: bool = False) -> None:
        """Log one archetype at sim time ``t`` (for sparse things: maps, paths, events)."""
        if not static:
            self.rec.set_time(TIMELINE, duration=t)
        self.rec.log(path, archetype, static=static)

    def points(self, path: str, t: float, xyz: np.ndarray, colors=None, radii: float = 0.03,
               labels: list[str] | None = None) -> None:
        """A point cloud (lidar, tasks, candidates) at sim time ``t``."""
        self.log(path, t, rr.Points3D(np.asarray(xyz, np.float32).reshape(-1, 3), colors=colors,
                                      radii=radii, labels=labels))

    def lines(self, path: str, t: float, strips: list[np.ndarray], color=None,
              radius: float = 0.03) -> None:
        """Line strips (planned paths) at sim time ``t``."""
        self.log(path, t, rr.LineStrips3D([np.asarray(s, np.float32) for s in strips],
                                          colors=color, radii=radius))

    def grid(self, path: str, t: float, values: np.ndarray, cell: float,
             origin: tuple[float, float], z: float = 0.0, colormap: str = "viridis") -> None:
        """A 2-D grid (coverage, titanium) placed in the world; ``values`` in [0, 1], rows = y."""
        img = (np.clip(np.nan_to_num(values, nan=0.0), 0.0, 1.0) * 255).astype(np.uint8)
        h, w = img.shape
        self.log(
            path,
            t,
            rr.GridMap(
                data=np.ascontiguousarray(img).tobytes(),
                format=rr.components.ImageFormat(
                    width=w, height=h, color_model="L", channel_datatype="U8"
                ),
                cell_size=cell,
                translation=[origin[0], origin[1], z],
                colormap=colormap,
            ),
        )

    def text(self, t: float, message: str, level: str = "INFO", path: str = "log") -> None:
        """A text-log line at sim time ``t``."""
        self.log(path, t, rr.TextLog(message, level=level))

    def _maybe_flush(self, t: float) -> None:
        if t - self._last_flush >= self.flush_every:
            self.flush(t)

    def flush(self, t: float | None = None) -> None:
        """Write all buffered columns."""
        rec = self.rec
        for path, (ts, ps, qs) in self._poses.items():
            if not ts:
                continue
            rec.send_columns(
                path,
                indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(ts))],
                columns=rr.Transform3D.columns(
                    translation=np.asarray(ps), quaternion=_xyzw(np.asarray(qs))
                ),
            )
            ts.clear()
            ps.clear()
            qs.clear()
        for path, s in self._scalars.items():
            if not s.times:
                continue
            rec.send_columns(
                path,
                indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(s.times))],
                columns=rr.Scalars.columns(scalars=np.asarray(s.values)),
            )
            s.times.clear()
            s.values.clear()
        # Trails are re-logged whole, so they are written less often than poses: the file
        # grows with (mission length / trail_every) x trail length, not per tick.
        if t is not None and (t - self._last_trail >= self.trail_every or self.closing):
            self._last_trail = t
            rec.set_time(TIMELINE, duration=t)
            for name, pts in self._trails.items():
                if len(pts) >= 2:
                    rec.log(
                        f"world/trails/{name}",
                        rr.LineStrips3D([np.asarray(pts)], colors=robot_color(name), radii=0.03),
                    )
        if t is not None:
            self._last_flush = t

    def close(self, t: float | None = None) -> None:
        """Flush and close the file."""
        if self.closed:
            return
        self.closing = True
        self.flush(t)
        self.rec.flush()
        self.rec.disconnect()
        self.closed = True


def default_blueprint(extra_views: list | None = None) -> rrb.Blueprint:
    """The drive layout: the 3D world large, velocities and the event log beside it."""
    right = [
        rrb.TimeSeriesView(origin="/velocity", name="velocity: commanded vs actual"),
        rrb.TextLogView(origin="/log", name="events"),
    ]
    if extra_views:
        right = extra_views + right
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="world"),
            rrb.Vertical(*right),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def mission_blueprint() -> rrb.Blueprint:
    """The mission layout: world, maps, the figures over time and the event log."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="/world", name="world"),
                rrb.Horizontal(
                    rrb.Spatial3DView(origin="/maps/coverage", name="merged coverage map"),
                    rrb.Spatial3DView(origin="/maps/titanium", name="titanium (measured)"),
                ),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/metrics", name="coverage, battery, health"),
                rrb.TimeSeriesView(origin="/utility", name="utilities and selection optimality"),
                rrb.TextLogView(origin="/log", name="claims, conflicts, operators, faults"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )
