"""The Rerun recorder: the only module that talks to Rerun.

Everything time-varying is buffered and written in columns (``send_columns``): one
``rr.log`` call costs ~40–110 µs while a column of 10k rows costs a few ms (docs/design.md §8.5), so
per-tick logging would cost more than the physics. Static things (terrain, robot geometry)
are logged once. Time is sim time on the ``sim_time`` timeline.
"""

from __future__ import annotations

import logging
import re
import socket
import struct
import sys
import time
import zlib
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
log = logging.getLogger(__name__)


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions are (w, x, y, z); Rerun's are (x, y, z, w)."""
    q = np.asarray(wxyz)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _listening(port: int, wait_s: float = 3.0) -> bool:
    """Whether something accepts TCP connections on localhost:``port`` within ``wait_s``."""
    end = time.monotonic() + wait_s
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return True
        except OSError:
            if time.monotonic() > end:
                return False
            time.sleep(0.2)


#: A viewer's or server's gRPC address: ``rerun+http://host:port/proxy`` (also
#: ``rerun://`` and ``rerun+https://``), as ``rerun --connect`` takes it.
LIVE_URL = re.compile(r"^rerun(\+https?)?://(?P<host>[^/:]+):(?P<port>\d{1,5})/proxy$")


def check_live_url(url: str) -> str:
    """``url`` when it is a viewer's gRPC address, else ValueError saying what is expected."""
    if not LIVE_URL.match(url):
        raise ValueError(f"expected a Rerun viewer's address like rerun+http://127.0.0.1:9876/proxy, "
                         f"got {url!r}")
    return url


def _url_port(url: str) -> int | None:
    m = LIVE_URL.match(url)
    return int(m["port"]) if m else None


def _url_host(url: str) -> str | None:
    m = LIVE_URL.match(url)
    return m["host"] if m else None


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


# ---------------------------------------------------------------------- pictures


def encode_png(img: np.ndarray, level: int = 6) -> bytes:
    """A PNG of a uint8 image: (H, W) grey, (H, W, 3) RGB or (H, W, 4) RGBA.

    Written with numpy and zlib (each row Sub-filtered, which suits maps and plots): a map
    of 260 x 260 cells is a few kB instead of 200 kB raw.
    """
    a = np.ascontiguousarray(img, dtype=np.uint8)
    if a.ndim == 2:
        a = a[:, :, None]
    h, w, ch = a.shape
    color_type = {1: 0, 3: 2, 4: 6}[ch]
    rows = a.reshape(h, w * ch).astype(np.int16)
    filt = rows.copy()
    filt[:, ch:] = rows[:, ch:] - rows[:, :-ch]
    raw = np.empty((h, w * ch + 1), np.uint8)
    raw[:, 0] = 1  # Sub
    raw[:, 1:] = (filt & 0xFF).astype(np.uint8)

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack("!I", len(data)) + tag + data + struct.pack("!I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    head = struct.pack("!IIBBBBB", w, h, 8, color_type, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", head)
            + chunk(b"IDAT", zlib.compress(raw.tobytes(), level)) + chunk(b"IEND", b""))


#: Colour maps as anchor colours (evenly spaced over [0, 1]); :func:`colorize` interpolates.
COLORMAPS: dict[str, np.ndarray] = {
    "viridis": np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], float),
    "terrain": np.array([(40, 60, 120), (60, 140, 120), (150, 170, 90), (190, 160, 110), (245, 240, 230)], float),
    "inferno": np.array([(0, 0, 4), (87, 16, 110), (188, 55, 84), (249, 142, 9), (252, 255, 164)], float),
    "diverging": np.array([(59, 76, 192), (141, 176, 254), (221, 221, 221), (244, 154, 123), (180, 4, 38)], float),
}


def colorize(values: np.ndarray, cmap: str = "viridis", lo: float | None = None,
             hi: float | None = None, nan_color=(30, 30, 30)) -> np.ndarray:
    """RGB uint8 colours of ``values`` over ``[lo, hi]`` (default: their finite range)."""
    v = np.asarray(values, float)
    fin = np.isfinite(v)
    if lo is None:
        lo = float(v[fin].min()) if fin.any() else 0.0
    if hi is None:
        hi = float(v[fin].max()) if fin.any() else 1.0
    x = np.clip((np.where(fin, v, lo) - lo) / max(hi - lo, 1e-9), 0.0, 1.0)
    anchors = COLORMAPS[cmap]
    pos = x * (len(anchors) - 1)
    i = np.minimum(pos.astype(int), len(anchors) - 2)
    f = (pos - i)[..., None]
    rgb = anchors[i] * (1 - f) + anchors[i + 1] * f
    rgb[~fin] = nan_color
    return rgb.astype(np.uint8)


@dataclass(frozen=True)
class MapFrame:
    """The pixel frame of the top-down 2-D map views: one pixel per map cell, north up.

    Attributes:
        origin: World (x, y) of the grid's lower-left corner.
        resolution: Cell size (m).
        shape: (ny, nx) cells.
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def px(self, xy: np.ndarray) -> np.ndarray:
        """World (N, 2) points as pixel coordinates of the map images."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        return np.column_stack([(xy[:, 0] - self.origin[0]) / self.resolution,
                                self.shape[0] - (xy[:, 1] - self.origin[1]) / self.resolution]
                               ).astype(np.float32)

    def image(self, grid: np.ndarray) -> np.ndarray:
        """A grid (rows = y) as image rows (north up)."""
        return np.ascontiguousarray(grid[::-1])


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
        flush_every: float = 300.0,
        spawn: bool = False,
        serve_web: bool = False,
        connect: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # Rows of one entity logged within ``flush_tick`` (wall time) go into one chunk: a
        # chunk costs ~2 kB of framing and schema in the file, so logging row by row made
        # the file 3x its data (``rerun rrd stats`` warned of 25x too many chunks). Live, a
        # viewer should see data within a second.
        live = bool(spawn or serve_web or connect)
        tick = 1.0 if live else 120.0
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id,
                                      batcher_config=rr.ChunkBatcherConfig(
                                          flush_tick=tick, flush_num_bytes=8 << 20, flush_num_rows=100_000))
        bp = blueprint or default_blueprint()
        self.rec.save(str(self.path), default_blueprint=bp)
        #: Where a live viewer can be found (``--spawn`` / ``--serve-web``), else None.
        self.live_url: str | None = None
        if live:
            self._go_live(bp, spawn, serve_web, connect)
        self.flush_every = 10.0 if live else flush_every
        self._last_flush = 0.0
        self._scalars: dict[str, _Series] = defaultdict(_Series)
        self._poses: dict[str, tuple[list[float], list[np.ndarray], list[np.ndarray]]] = {}
        self._pose_bodies: list[tuple[str, int]] = []
        self._trails: dict[str, list[np.ndarray]] = defaultdict(list)
        self.trail_every = 60.0
        self.trail_step_m = 0.3
        self._last_trail = -1e9
        #: Non-base bodies' poses are kept every ``limb_every``-th sample; the base keeps
        #: every one (a mission sets 10: legs and arm joints at 2 Hz were a fifth of its file).
        self.limb_every = 1
        self._pose_calls = 0
        self._base_paths: set[str] = set()
        self.map_frame: MapFrame | None = None
        self.closing = False
        self.closed = False

    def _go_live(self, bp: rrb.Blueprint, spawn: bool, serve_web: bool, connect: str | None) -> None:
        """Stream to a viewer as well as to the file (Rerun 0.41: ``set_sinks`` with a
        ``FileSink`` plus a ``GrpcSink`` to a spawned native viewer or to a viewer or
        server already running at ``connect``, or a ``GrpcServerSink`` that the web viewer
        served by ``serve_web_viewer`` connects to)."""
        sinks: list = [rr.FileSink(str(self.path))]
        if spawn:
            # The viewer that came with rerun-sdk, beside this Python: a venv run without
            # activating it has no `rerun` on PATH.
            beside = Path(sys.executable).with_name("rerun")
            rr.spawn(port=9876, connect=False, hide_welcome_screen=True, recording=self.rec,
                     executable_path=str(beside) if beside.exists() else None)
            if _listening(9876):
                sinks.append(rr.GrpcSink("rerun+http://127.0.0.1:9876/proxy"))
                self.live_url = "rerun+http://127.0.0.1:9876/proxy"
            else:  # no display: the viewer did not start; the file is written all the same
                log.warning("no Rerun viewer came up on port 9876 (no display?); recording to %s only",
                            self.path)
        if connect:
            sinks.append(rr.GrpcSink(connect))
            self.live_url = connect
            port = _url_port(connect)
            if port is not None and _url_host(connect) in ("127.0.0.1", "localhost") \
                    and not _listening(port, wait_s=1.0):
                log.warning("nothing listens at %s yet; the stream goes there once a viewer does "
                            "(recording to %s as well)", connect, self.path)
        if serve_web:
            server = rr.GrpcServerSink(port=9877)
            sinks.append(server)
            self.live_url = server.uri.replace("0.0.0.0", "localhost")
        self.rec.set_sinks(*sinks, default_blueprint=bp)
        if serve_web:
            rr.serve_web_viewer(web_port=9090, open_browser=False, connect_to=self.live_url)
            self.live_url = f"http://localhost:9090/?url={self.live_url}"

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
                if b == robot.body_ids[0]:
                    self._base_paths.add(path)
                    # A labelled marker above the base, so a robot is found at any zoom.
                    self.rec.log(f"{path}/marker", rr.Points3D([(0.0, 0.0, 1.3)], radii=0.45, colors=color,
                                                               labels=robot.name, show_labels=True),
                                 static=True)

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
        """Buffer every robot body's world pose at sim time ``t`` (the bases' at every
        call, the other bodies' at every ``limb_every``-th)."""
        limbs = self._pose_calls % self.limb_every == 0
        self._pose_calls += 1
        for path, b in self._pose_bodies:
            if not limbs and path not in self._base_paths:
                continue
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
        """Append a point to a robot's trajectory once it moved ``trail_step_m``; written as
        one segment per ``trail_every`` (the views show them all up to the cursor)."""
        p = np.asarray(point, dtype=np.float32)
        pts = self._trails[name]
        if not pts or float(np.linalg.norm(p[:2] - pts[-1][:2])) >= self.trail_step_m:
            pts.append(p)

    def log(self, path: str, t: float, archetype, static: bool = False) -> None:
        """Log one archetype at sim time ``t`` (for sparse things: maps, paths, events)."""
        if not static:
            self.rec.set_time(TIMELINE, duration=t)
        self.rec.log(path, archetype, static=static)

    def points(self, path: str, t: float, xyz: np.ndarray, colors=None, radii: float = 0.03,
               labels: list[str] | None = None, class_ids=None, show_labels: bool | None = None) -> None:
        """A point cloud (lidar, tasks, candidates) at sim time ``t``."""
        self.log(path, t, rr.Points3D(np.asarray(xyz, np.float32).reshape(-1, 3), colors=colors,
                                      radii=radii, labels=labels, class_ids=class_ids,
                                      show_labels=show_labels))

    def series_style(self, path: str, name: str, color) -> None:
        """A time series' legend name and colour (static, once per series)."""
        self.rec.log(path, rr.SeriesLines(colors=[color], names=[name], widths=[1.5]), static=True)

    def lines(self, path: str, t: float, strips: list[np.ndarray], color=None,
              radius: float = 0.03) -> None:
        """Line strips (planned paths) at sim time ``t``."""
        self.log(path, t, rr.LineStrips3D([np.asarray(s, np.float32) for s in strips],
                                          colors=color, radii=radius))

    def points2d(self, path: str, t: float, xy_px: np.ndarray, colors=None, radii=2.0,
                 labels: list[str] | str | None = None, class_ids=None, show_labels: bool | None = None,
                 draw_order: float | None = None, static: bool = False) -> None:
        """Points in a top-down map view (pixel coordinates of :class:`MapFrame`)."""
        self.log(path, t, rr.Points2D(np.asarray(xy_px, np.float32).reshape(-1, 2), colors=colors,
                                      radii=radii, labels=labels, class_ids=class_ids,
                                      show_labels=show_labels, draw_order=draw_order), static=static)

    def arrows2d(self, path: str, t: float, origins: np.ndarray, vectors: np.ndarray, colors=None,
                 labels: list[str] | None = None, radii: float = 1.2) -> None:
        """Arrows in a top-down map view (the chosen plan, in order)."""
        self.log(path, t, rr.Arrows2D(origins=np.asarray(origins, np.float32).reshape(-1, 2),
                                      vectors=np.asarray(vectors, np.float32).reshape(-1, 2),
                                      colors=colors, labels=labels, radii=radii, draw_order=30.0))

    def lines2d(self, path: str, t: float, strips: list[np.ndarray], color=None, radius: float = 0.6,
                labels: list[str] | None = None, static: bool = False, draw_order: float = 20.0) -> None:
        """Line strips in a top-down map view."""
        self.log(path, t, rr.LineStrips2D([np.asarray(s, np.float32) for s in strips], colors=color,
                                          radii=radius, labels=labels, draw_order=draw_order),
                 static=static)

    def png(self, path: str, t: float, data: bytes, opacity: float | None = None,
            draw_order: float | None = None, static: bool = False) -> None:
        """An encoded PNG (maps drawn by :func:`encode_png`, camera images as taken)."""
        self.log(path, t, rr.EncodedImage(contents=data, media_type="image/png", opacity=opacity,
                                          draw_order=draw_order), static=static)

    def camera_image(self, path: str, t: float, blob: bytes) -> bool:
        """A camera image as the link carries it (:func:`sim.camera.encode_image`), as a PNG;
        False when the bytes are not such an image."""
        from sim.camera import decode_image

        try:
            img = decode_image(blob)
        except ValueError:
            return False
        self.picture(path, t, img)
        return True

    def picture(self, path: str, t: float, rgb: np.ndarray, **kw) -> None:
        """A uint8 image, PNG-encoded (see :meth:`png`)."""
        self.png(path, t, encode_png(rgb), **kw)

    def photo(self, path: str, t: float, rgb: np.ndarray, quality: int = 70) -> None:
        """A camera photo, JPEG-encoded (a rendered view of the terrain is a tenth the size
        of its PNG; maps stay PNG, where exact colours matter)."""
        self.log(path, t, rr.Image(rgb, color_model="RGB").compress(jpeg_quality=quality))

    def annotations(self, path: str, classes: list[tuple[int, str, tuple[int, int, int]]]) -> None:
        """A static annotation context: class id → label and colour (the viewer's legend)."""
        self.rec.log(path, rr.AnnotationContext([rr.AnnotationInfo(id=i, label=lbl, color=c)
                                                 for i, lbl, c in classes]), static=True)

    def scale_bar(self, path: str, frame: MapFrame, length_m: float = 10.0) -> None:
        """A static scale bar of ``length_m`` in the lower-left corner of a map view."""
        n = length_m / frame.resolution
        y = frame.shape[0] + 6.0
        self.lines2d(path, 0.0, [np.array([[0.0, y], [n, y]])], color=(255, 255, 255), radius=1.0,
                     labels=[f"{length_m:g} m"], static=True, draw_order=50.0)

    def text_doc(self, path: str, t: float, text: str) -> None:
        """A markdown document (an image's caption and verdict)."""
        self.log(path, t, rr.TextDocument(text, media_type="text/markdown"))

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
        # Trails are written as one segment per ``trail_every`` (the blueprint shows each
        # trail entity from the start to the cursor), so the file grows with the length of
        # the mission, not with its square as when the whole trail was re-logged.
        if t is not None and (t - self._last_trail >= self.trail_every or self.closing):
            self._last_trail = t
            rec.set_time(TIMELINE, duration=t)
            for name, pts in self._trails.items():
                if len(pts) >= 2:
                    seg = np.asarray(pts)
                    rec.log(f"world/trails/{name}",
                            rr.LineStrips3D([seg], colors=robot_color(name), radii=0.04))
                    if self.map_frame is not None:
                        rec.log(f"maps/team/trails/{name}",
                                rr.LineStrips2D([self.map_frame.px(seg[:, :2])], colors=robot_color(name),
                                                radii=0.7, draw_order=15.0))
                    del pts[:-1]  # the next segment starts where this one ended
        if t is not None:
            self._last_flush = t

    def close(self, t: float | None = None) -> None:
        """Flush and close the file."""
        if self.closed:
            return
        self.closing = True
        self.flush(t)
        # A live viewer that went away must not hold the end of the run.
        self.rec.flush(timeout_sec=10.0) if self.live_url else self.rec.flush()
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


def _since_start() -> rrb.VisibleTimeRanges:
    """Everything from the start of the mission up to the time cursor (trail segments)."""
    return rrb.VisibleTimeRanges([rrb.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative())])


def _plot(origin: str, name: str, y: tuple[float, float] | None = None, legend: str | None = "LeftBottom",
          overrides: dict | None = None) -> rrb.TimeSeriesView:
    """A time series view over the whole mission with its legend in a corner (or none)."""
    whole = rr.encodings.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
    return rrb.TimeSeriesView(
        origin=origin, name=name, overrides=overrides,
        axis_x=rrb.TimeAxis(view_range=whole, link="Independent"),
        time_ranges=rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                         end=rrb.TimeRangeBoundary.infinite()),
        plot_legend=rrb.PlotLegend(corner=legend, visible=True) if legend else rrb.PlotLegend(visible=False),
        axis_y=rrb.ScalarAxis(range=y) if y else None,
    )


def mission_blueprint(robots: list[str] | None = None) -> rrb.Blueprint:
    """The mission layout, opening at the end of the recording (following the newest data).

    Left: the 3-D world over three tabbed rows of top-down 2-D maps (the team's coverage and
    mission control's team map, as its link delivered it; the titanium science; each
    robot's own map; each robot's Fig. 3 utility map). Right:
    coverage, battery, health, step-1 utility terms and selection optimality over the whole
    mission, the images mission control received with the operators' verdicts and the
    close-ups, and the event log.
    """
    robots = list(robots or ("spot", "anymal", "husky"))
    hidden = rrb.EntityBehavior(visible=False)
    world = rrb.Spatial3DView(origin="/world", name="world", overrides={"world/trails": _since_start()})
    team = rrb.Spatial2DView(origin="/", contents=["/maps/team/**"], name="team map: who mapped each cell first",
                             overrides={"maps/team/trails": _since_start()})
    mc = rrb.Spatial2DView(origin="/", contents=["/maps/mc/**"],
                           name="mission control: the team's map as its link delivered it")
    science = rrb.Spatial2DView(origin="/", contents=["/maps/science/**"],
                                name="titanium: samples and measured deposit over the truth")
    own = [rrb.Spatial2DView(origin="/", contents=[f"/maps/{r}/**"], name=f"{r}: own elevation and traversability")
           for r in robots]
    fig3 = [rrb.Spatial2DView(
        origin="/", name=f"{r}: candidates by utility (Fig. 3)",
        contents=[f"/utility/{r}/**", f"/maps/{r}/elevation", f"/maps/{r}/pose", f"/maps/{r}/scale"],
        overrides={f"utility/{r}/candidates/{term}": hidden for term in ("type", "path", "battery", "health")})
        for r in robots]
    images = rrb.Horizontal(
        rrb.Vertical(rrb.Spatial2DView(origin="/", contents=["/images/context"], name="context image (as received)"),
                     rrb.TextDocumentView(origin="/images/context/caption", name="its task"),
                     rrb.TextLogView(origin="/images/verdicts", name="operators' verdicts"),
                     row_shares=[3, 1, 2]),
        rrb.Tabs(
            rrb.Vertical(rrb.Spatial2DView(origin="/", contents=["/images/closeup"], name="rock close-up"),
                         rrb.TextDocumentView(origin="/images/closeup/caption", name="its analysis"),
                         row_shares=[3, 1], name="close-up"),
            *[rrb.Spatial2DView(origin="/", contents=[f"/images/onboard/{r}"], name=f"{r}: onboard camera")
              for r in robots],
        ),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                world,
                rrb.Horizontal(rrb.Tabs(team, mc, science), rrb.Tabs(*own), rrb.Tabs(*fig3)),
                row_shares=[5, 4],
            ),
            rrb.Vertical(
                _plot("/metrics/coverage", "coverage", (0.0, 1.0), legend=None),
                rrb.Horizontal(_plot("/metrics/battery", "battery", (0.0, 1.0)),
                               _plot("/metrics/health", "health", (0.0, 1.05))),
                rrb.Horizontal(_plot("/plots/utility", "step 1: utility (its terms: toggle)", legend="LeftTop",
                                     overrides={f"plots/utility/{r}/{term}": hidden for r in robots
                                                for term in ("type", "path", "battery", "health")}),
                               _plot("/plots/optimality", "selection optimality", legend="LeftTop")),
                images,
                rrb.TextLogView(origin="/log", name="claims, conflicts, operators, faults"),
                row_shares=[2, 2, 2, 4, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, play_state="following", state="collapsed"),
        collapse_panels=True,
    )
