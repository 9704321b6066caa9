"""A fast simulated spinning lidar over a :class:`~worlds.terrain.World`.

MuJoCo's own ``mj_ray`` gets slow on large heightfields (docs/design.md §8.2: ~100 µs per ray on a
257² field), so this sensor ray-marches the world's height grid in numpy instead and tests
rocks (spheres), structures (yaw boxes) and other robots analytically. The terrain surface
is MuJoCo's: each grid cell is split into two triangles along the diagonal from sample
``(ix, iy)`` to ``(ix + 1, iy + 1)`` — so a ray hits the ground where ``mj_ray`` on the
scene's heightfield would (tests check this against ``mujoco.mj_ray``).

Algorithm per scan:

1. Build the ray directions from the pattern and the sensor pose.
2. Exact hits on spheres and boxes (static ones from the world, dynamic ones passed in:
   other robots). Those shorten the terrain march.
3. Per ray, clip the march to the part of the ray that lies between the lowest and the
   highest ground within range: rays above the horizon usually drop out at once, and
   downward rays stop where they must have hit. March that interval in fixed steps
   (0.2 m), find the first step below ground, refine by bisection. The march evaluates
   only the steps it must: a coarse pass over a max-pooled height tile map skips
   stretches of ray that provably stay above ground, and each ray stops at its first
   step below ground (:meth:`Lidar._march_terrain`). It returns, to the bit, what
   sampling every step would (:meth:`Lidar._march_terrain_reference`, kept for tests).
4. Noise (Gaussian on range) and dropouts, drawn from the ``numpy.random.Generator`` the
   caller passes, so runs are reproducible.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from worlds.terrain import HeightGrid, World


@dataclass(frozen=True)
class LidarPattern:
    """Scan pattern and error model of a spinning multi-beam lidar.

    The default is a Velodyne VLP-16-like pattern thinned to 2° horizontally, with a 7 m
    range (mapping uses hits within 5 m; docs/design.md §5.1).

    Attributes:
        channels: Number of beams (rows).
        vfov: (lowest, highest) beam elevation in the sensor frame, radians.
        h_samples: Rays per beam over the horizontal field of view.
        hfov: Horizontal field of view, radians (2π = full turn).
        max_range: Longest range reported, metres.
        min_range: Returns closer than this are dropped (the robot's own body).
        rate_hz: Scans per second (the sim loop decides when to call :meth:`Lidar.scan`).
        range_noise: Standard deviation of the Gaussian range noise, metres.
        dropout: Probability that a ray which hit returns nothing.
    """

    channels: int = 16
    vfov: tuple[float, float] = (np.deg2rad(-15.0), np.deg2rad(15.0))
    h_samples: int = 180
    hfov: float = 2 * np.pi
    max_range: float = 7.0
    min_range: float = 0.3
    rate_hz: float = 2.0
    range_noise: float = 0.01
    dropout: float = 0.01

    @property
    def n_rays(self) -> int:
        """Rays per scan."""
        return self.channels * self.h_samples

    def directions(self) -> np.ndarray:
        """Unit ray directions in the sensor frame, shape (channels * h_samples, 3).

        x forward, y left, z up; rays are ordered beam-major (all azimuths of beam 0 first).
        """
        if self.channels == 1:
            elev = np.array([0.5 * (self.vfov[0] + self.vfov[1])])
        else:
            elev = np.linspace(self.vfov[0], self.vfov[1], self.channels)
        full_turn = abs(self.hfov - 2 * np.pi) < 1e-9
        az = np.linspace(-self.hfov / 2, self.hfov / 2, self.h_samples, endpoint=not full_turn)
        e, a = np.meshgrid(elev, az, indexing="ij")
        ce = np.cos(e)
        return np.stack([ce * np.cos(a), ce * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)


@dataclass(frozen=True)
class Box:
    """A yaw-rotated box obstacle (a structure, or another robot's body).

    Attributes:
        center: World (x, y, z).
        half_size: Half extents in the box frame.
        yaw: Rotation about z, radians.
    """

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    yaw: float = 0.0


@dataclass(frozen=True)
class Sphere:
    """A sphere obstacle (a rock, or a coarse stand-in for another robot)."""

    center: tuple[float, float, float]
    radius: float


#: Target edge of the coarse-march height tiles, metres (a few grid cells: small tiles
#: bound the ground tightly, large ones skip more of a ray per test).
_TILE_M = 0.8
#: Slack on the coarse test for rounding in the triangle interpolation (heights are
#: metres; the interpolation is off by a few ulps at most).
_HEIGHT_EPS = 1e-6
#: Rounds of the fine march that evaluate one candidate segment per ray before the
#: last round takes the rest of every remaining ray (most rays hit in their first or
#: second candidate segment; the rounds after that would each cost a full numpy pass).
_SINGLE_SEGMENT_ROUNDS = 2

#: What a ray hit, in :attr:`LidarScan.kind` (ground truth: a real lidar cannot tell).
KIND_NONE, KIND_TERRAIN, KIND_ROCK, KIND_STRUCTURE, KIND_DYNAMIC = 0, 1, 2, 3, 4


@dataclass
class LidarScan:
    """One scan: every ray, whether it hit, and the pose it was taken from.

    Attributes:
        time: Sim time of the scan, seconds.
        origin: Sensor position in the world, (3,).
        rotation: World-from-sensor rotation matrix, (3, 3).
        directions: Unit ray directions in the world frame, (R, 3).
        ranges: Measured range per ray, metres; ``inf`` where nothing came back.
        hit: Whether the ray returned, (R,) bool.
        kind: What each ray hit (``KIND_*``), (R,) int8 — ground truth for scoring and
            for a sim loop that wants to leave other robots out of the maps (a real robot
            would track and filter them).
    """

    time: float
    origin: np.ndarray
    rotation: np.ndarray
    directions: np.ndarray
    ranges: np.ndarray
    hit: np.ndarray
    kind: np.ndarray

    @property
    def points(self) -> np.ndarray:
        """World-frame hit points, (N, 3), N = number of returns."""
        return self.origin + self.directions[self.hit] * self.ranges[self.hit, None]

    def points_except(self, *kinds: int) -> np.ndarray:
        """World-frame hit points leaving out the given kinds (e.g. ``KIND_DYNAMIC``)."""
        keep = self.hit & ~np.isin(self.kind, kinds)
        return self.origin + self.directions[keep] * self.ranges[keep, None]

    @property
    def n_rays(self) -> int:
        """Rays cast."""
        return int(self.hit.size)


def pose_from_mount(
    base_pos: Sequence[float],
    base_rot: np.ndarray,
    mount_pos: Sequence[float],
    mount_pitch: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Sensor pose in the world from the robot base pose and a mount (robots' ``SensorMount``).

    Args:
        base_pos: Base position in the world, (3,).
        base_rot: World-from-base rotation matrix, (3, 3).
        mount_pos: Sensor position in the base frame.
        mount_pitch: Downward tilt of the sensor, radians (positive looks down).

    Returns:
        (origin (3,), world-from-sensor rotation (3, 3)).
    """
    c, s = np.cos(mount_pitch), np.sin(mount_pitch)
    # Positive pitch about +y tips +x down (right-handed rotation about y by +pitch).
    r_mount = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    base_rot = np.asarray(base_rot, dtype=np.float64)
    origin = np.asarray(base_pos, dtype=np.float64) + base_rot @ np.asarray(mount_pos, float)
    return origin, base_rot @ r_mount


def yaw_rotation(yaw: float) -> np.ndarray:
    """World-from-body rotation for a level body with heading ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def terrain_height_tri(grid: HeightGrid, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Ground height on MuJoCo's triangulated surface; ``nan`` outside the grid.

    Each cell is split along the diagonal from sample (ix, iy) to (ix+1, iy+1); this is
    the surface ``mj_ray`` and collisions see, not the bilinear one.
    """
    h = grid.heights
    ny, nx = h.shape
    inv = 1.0 / grid.resolution
    fx = (x - grid.origin[0]) * inv
    fy = (y - grid.origin[1]) * inv
    inside = (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
    ix = np.clip(fx.astype(np.int64), 0, nx - 2)
    iy = np.clip(fy.astype(np.int64), 0, ny - 2)
    tx = fx - ix
    ty = fy - iy
    flat = h.ravel()
    i00 = iy * nx + ix
    h00 = flat[i00]
    h11 = flat[i00 + nx + 1]
    # Lower-right triangle (tx >= ty) has corner h10, the upper-left one h01; in both the
    # height is h00 + max(t)·(hc − h00) + min(t)·(h11 − hc).
    upper = ty > tx
    hc = flat[i00 + np.where(upper, nx, 1)]
    a = np.maximum(tx, ty)
    b = np.minimum(tx, ty)
    z = h00 + a * (hc - h00) + b * (h11 - hc)
    return np.where(inside, z, np.nan)


def ray_spheres(
    origin: np.ndarray, dirs: np.ndarray, centers: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Distance along each ray to the nearest sphere it enters from outside (inf if none).

    Args:
        origin: (3,) ray origin.
        dirs: (R, 3) unit directions.
        centers: (S, 3) sphere centres.
        radii: (S,) radii.
    """
    if len(centers) == 0:
        return np.full(len(dirs), np.inf)
    oc = centers - origin  # (S, 3)
    b = dirs @ oc.T  # (R, S) projection of centre on the ray
    c = np.einsum("ij,ij->i", oc, oc) - radii**2  # (S,)
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        t = b - np.sqrt(disc)
    # Origins inside a sphere (c < 0) are ignored: the sensor never starts inside a rock.
    t = np.where((disc >= 0) & (t > 0) & (c > 0), t, np.inf)
    # Column by column: numpy reduces a short last axis slowly (~20x for a few spheres).
    best = t[:, 0].copy()
    for s in range(1, t.shape[1]):
        np.minimum(best, t[:, s], out=best)
    return best


def ray_boxes(origin: np.ndarray, dirs: np.ndarray, boxes: Sequence[Box]) -> np.ndarray:
    """Distance along each ray to the nearest yaw box it hits (slab method), inf if none."""
    best = np.full(len(dirs), np.inf)
    for box in boxes:
        c, s = np.cos(box.yaw), np.sin(box.yaw)
        rot_t = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # box-from-world
        o = rot_t @ (origin - np.asarray(box.center, dtype=np.float64))
        d = dirs @ rot_t.T
        hs = np.asarray(box.half_size, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t1 = (-hs - o) * inv
            t2 = (hs - o) * inv
        # Per-axis columns with fmax/fmin (NaN-ignoring, like nanmax/nanmin, and exact):
        # numpy reduces a length-3 last axis far more slowly.
        near, far = np.minimum(t1, t2), np.maximum(t1, t2)
        tmin = np.fmax(np.fmax(near[:, 0], near[:, 1]), near[:, 2])
        tmax = np.fmin(np.fmin(far[:, 0], far[:, 1]), far[:, 2])
        ok = (tmax >= tmin) & (tmin > 0)
        best = np.where(ok & (tmin < best), tmin, best)
    return best


#: Surface tables per height array (see _surface_tables), keyed by id; an entry goes
#: when its array does.
_SURFACE_TABLES: dict[int, tuple[weakref.ref, tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}


def _surface_tables(heights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(h00, hc − h00, h11 − hc)`` per cell and triangle of a height grid, at ``2·i + u``.

    ``i`` is the flat index of the cell's first sample, ``u`` 1 for the upper-left
    triangle (``ty > tx``, corner ``hc = h01``) and 0 for the lower-right one
    (``hc = h10``). A mission runs two lidars per robot over one terrain, so the tables
    (48 bytes per sample) are built once per height array and shared.
    """
    key = id(heights)
    entry = _SURFACE_TABLES.get(key)
    if entry is not None and entry[0]() is heights:
        return entry[1]
    ny, nx = heights.shape
    flat = heights.ravel()
    # Entries past the last sample row/column only belong to cells that
    # terrain_height_tri never uses (it clips indices to nx - 2 / ny - 2): pad them.
    pad = np.concatenate([flat, np.full(nx + 1, flat[-1])])
    h10 = pad[1 : 1 + flat.size]
    h01 = pad[nx : nx + flat.size]
    h11 = pad[nx + 1 : nx + 1 + flat.size]
    first = np.empty(2 * flat.size)
    second = np.empty(2 * flat.size)
    first[0::2] = h10 - flat
    first[1::2] = h01 - flat
    second[0::2] = h11 - h10
    second[1::2] = h11 - h01
    tables = (np.repeat(flat, 2), first, second)
    for a in tables:
        a.flags.writeable = False
    ref = weakref.ref(heights, lambda _ref, k=key: _SURFACE_TABLES.pop(k, None))
    _SURFACE_TABLES[key] = (ref, tables)
    return tables


@dataclass
class _MarchRays:
    """The live rays of one scan's terrain march (:meth:`Lidar._march_terrain`).

    Attributes:
        o: Sensor position, (3,).
        dx: Direction x component per ray, (R,) (likewise ``dy``, ``dz``).
        lo: Start of each ray's march interval, metres.
        hi: Its end.
        n: Samples per ray: ``t_k = min(lo + k·step, hi)``, ``k < n``.
        interior: Every sample of every ray lies inside the grid, clear of its last
            row and column (no clipping or off-grid test needed).
    """

    o: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    dz: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    n: np.ndarray
    interior: bool


@dataclass
class Lidar:
    """A lidar bound to one world's static geometry.

    Args:
        world: The world whose terrain, rocks and structures the rays hit.
        pattern: Scan pattern and error model.
        step: Ray-march step, metres (≈ one to two grid cells; features thinner than this
            along a ray can be skipped; 99.8 % agree with MuJoCo at 0.2 m, docs/design.md §8.2).
    """

    world: World
    pattern: LidarPattern = field(default_factory=LidarPattern)
    step: float = 0.2

    def __post_init__(self) -> None:
        self._dirs_sensor = self.pattern.directions()
        rocks = self.world.rocks
        self._rock_c = np.array([r.center for r in rocks], dtype=np.float64).reshape(-1, 3)
        self._rock_r = np.array([r.radius for r in rocks], dtype=np.float64)
        self._boxes = [Box(s.center, s.half_size, s.yaw) for s in self.world.structures]
        self._box_reach = np.array(
            [np.linalg.norm(b.half_size) for b in self._boxes], dtype=np.float64
        )
        self._box_xy = np.array([b.center[:2] for b in self._boxes], dtype=np.float64).reshape(-1, 2)
        self._build_tiles()

    def _build_tiles(self) -> None:
        """Lookup tables for the fast terrain march (the terrain is static: built once).

        *Surface tables* for :meth:`_clearance_fast`: per cell and triangle (lower-right,
        ``tx ≥ ty``, at ``2·i``; upper-left at ``2·i + 1``, ``i`` the flat index of the cell's
        first sample) ``h00`` and the differences ``hc − h00`` and ``h11 − hc`` that
        :func:`terrain_height_tri` forms on the fly — the same subtractions, done once.
        They take 48 bytes per grid sample, shared by all lidars on one grid
        (:func:`_surface_tables`).

        *Height tiles* for the coarse pass: tile ``(ty, tx)`` holds the grid cells
        ``[ty·T, (ty+1)·T) × [tx·T, (tx+1)·T)`` (cell ``(iy, ix)`` spans samples
        ``iy..iy+1 × ix..ix+1``). The triangulated surface over a cell is a convex
        combination of the cell's corner samples, so it never rises above the max over
        the tile's samples ``[ty·T, (ty+1)·T]`` (both ends included). ``_tile_max2`` holds,
        per tile, the max over that tile and its neighbours at ``+1`` in y, x and both: a
        piece of ray that spans less than one tile along each axis lies within the four
        tiles from the smaller tile index of its two end points, on each axis.

        A march segment is ``m`` steps, ``m·step`` at most 99 % of a tile edge, so the
        "less than one tile" holds for every direction, with margin to spare for rounding.
        """
        grid = self.world.terrain
        res = grid.resolution
        h = grid.heights
        ny, nx = h.shape
        self._h_first, self._d_first, self._d_second = _surface_tables(h)

        # Tiles near _TILE_M, but at least large enough that one step fits in one.
        t_cells = max(int(round(_TILE_M / res)), int(np.ceil(self.step / (0.99 * res))), 1)
        self._tile_cells = t_cells
        self._seg_steps = max(int(0.99 * t_cells * res / self.step), 1)
        nty = (ny - 2) // t_cells + 1
        ntx = (nx - 2) // t_cells + 1
        # Pad with edge copies to whole tiles (+1 sample for the shared far edge); the
        # copies repeat heights of the same tile, so they change no max.
        hp = np.pad(h, ((0, nty * t_cells + 1 - ny), (0, ntx * t_cells + 1 - nx)), mode="edge")
        rows = hp[:-1].reshape(nty, t_cells, -1).max(axis=1)
        rows = np.maximum(rows, hp[t_cells::t_cells])  # the tile's far-edge sample row
        tmax = rows[:, :-1].reshape(nty, ntx, t_cells).max(axis=2)
        tmax = np.maximum(tmax, rows[:, t_cells::t_cells])  # ... and far-edge column
        # 2x2 max; past the last row/column there is no tile (a segment's larger tile
        # index never leaves the grid), so edge copies are exact there.
        tp = np.pad(tmax, ((0, 1), (0, 1)), mode="edge")
        tile_max2 = np.maximum(
            np.maximum(tp[:-1, :-1], tp[1:, :-1]), np.maximum(tp[:-1, 1:], tp[1:, 1:])
        )
        self._tile_max2 = tile_max2
        # The coarse test compares against max + slack: store it that way, flat.
        self._tile_bound = (tile_max2 + _HEIGHT_EPS).ravel()
        # Cell column -> tile column and cell row -> flat offset of its tile row; taken
        # with mode="clip", which clips the cell index exactly as terrain_height_tri does.
        self._col_tile = np.arange(nx - 1) // t_cells
        self._row_tile = (np.arange(ny - 1) // t_cells) * ntx

    def scan(
        self,
        origin: Sequence[float],
        rotation: np.ndarray,
        rng: np.random.Generator,
        time: float = 0.0,
        spheres: Sequence[Sphere] = (),
        boxes: Sequence[Box] = (),
    ) -> LidarScan:
        """Cast one scan.

        Args:
            origin: Sensor position in the world, (3,).
            rotation: World-from-sensor rotation, (3, 3) (see :func:`pose_from_mount`).
            rng: Source of range noise and dropouts.
            time: Sim time stamped on the scan.
            spheres: Dynamic sphere obstacles for this scan (other robots); never the
                scanning robot itself.
            boxes: Dynamic box obstacles for this scan (other robots' bodies).

        Returns:
            The scan, with ``inf`` ranges where nothing came back.
        """
        p = self.pattern
        o = np.asarray(origin, dtype=np.float64)
        rot = np.asarray(rotation, dtype=np.float64)
        dirs = self._dirs_sensor @ rot.T
        t_obj, kind_obj = self._objects(o, dirs, spheres, boxes)
        t_ter = self._march_terrain(o, dirs, np.minimum(t_obj, p.max_range))
        terrain_first = t_ter < t_obj
        t_hit = np.where(terrain_first, t_ter, t_obj)
        t_hit = np.where((t_hit <= p.max_range) & (t_hit >= p.min_range), t_hit, np.inf)
        hit = np.isfinite(t_hit)
        n = int(hit.sum())
        if n:
            t_hit[hit] += rng.normal(0.0, p.range_noise, n) if p.range_noise > 0 else 0.0
            if p.dropout > 0:
                lost = np.zeros_like(hit)
                lost[hit] = rng.random(n) < p.dropout
                t_hit[lost] = np.inf
                hit &= ~lost
        kind = np.where(terrain_first, KIND_TERRAIN, kind_obj).astype(np.int8)
        kind[~hit] = KIND_NONE
        return LidarScan(
            time=time, origin=o, rotation=rot, directions=dirs, ranges=t_hit, hit=hit, kind=kind
        )

    def line_of_sight(self, origin: Sequence[float], targets: np.ndarray,
                      short_by: float = 0.0) -> np.ndarray:
        """Whether each target is in view from ``origin``: nothing of the world (ground,
        rock, structure) on the straight line to it, up to ``short_by`` before it.

        Args:
            origin: The viewpoint, (3,).
            targets: Points to look at, (N, 3).
            short_by: How far before each target the line must be clear (m): the target's
                own radius, when it is a body and not a point.

        Returns:
            (N,) bool.
        """
        o = np.asarray(origin, dtype=np.float64)
        tg = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
        if len(tg) == 0:
            return np.zeros(0, dtype=bool)
        d = tg - o
        dist = np.linalg.norm(d, axis=1)
        dirs = d / np.maximum(dist, 1e-9)[:, None]
        limit = np.maximum(dist - short_by, 0.0)
        t_obj, _kind = self._objects(o, dirs, (), ())
        t_ter = self._march_terrain(o, dirs, np.minimum(t_obj, limit))
        return np.minimum(t_obj, t_ter) >= limit

    # -- internals ---------------------------------------------------------------------

    def _objects(
        self,
        o: np.ndarray,
        dirs: np.ndarray,
        spheres: Sequence[Sphere],
        boxes: Sequence[Box],
    ) -> tuple[np.ndarray, np.ndarray]:
        """Nearest analytic hit per ray and what it was (``KIND_*``)."""
        reach = self.pattern.max_range
        t = np.full(len(dirs), np.inf)
        kind = np.zeros(len(dirs), np.int8)

        def take(t_new: np.ndarray, k: int) -> None:
            closer = t_new < t
            t[closer] = t_new[closer]
            kind[closer] = k

        if len(self._rock_r):
            # Only rocks that can be within range: the lunar world has hundreds.
            near = np.linalg.norm(self._rock_c - o, axis=1) <= reach + self._rock_r
            if near.any():
                take(ray_spheres(o, dirs, self._rock_c[near], self._rock_r[near]), KIND_ROCK)
        if self._boxes:
            d = np.linalg.norm(self._box_xy - o[:2], axis=1)
            near_boxes = [
                b for b, di, r in zip(self._boxes, d, self._box_reach, strict=True)
                if di <= reach + r
            ]
            if near_boxes:
                take(ray_boxes(o, dirs, near_boxes), KIND_STRUCTURE)
        if spheres:
            c = np.array([s.center for s in spheres], dtype=np.float64)
            r = np.array([s.radius for s in spheres], dtype=np.float64)
            take(ray_spheres(o, dirs, c, r), KIND_DYNAMIC)
        if boxes:
            take(ray_boxes(o, dirs, boxes), KIND_DYNAMIC)
        return t, kind

    def _march_terrain(self, o: np.ndarray, dirs: np.ndarray, t_max: np.ndarray) -> np.ndarray:
        """Distance along each ray to the terrain (inf where it misses).

        Returns exactly what :meth:`_march_terrain_reference` (the dense march) returns:
        it looks at the same samples ``t_k = min(lo + k·step, hi)``, computes them with the
        same floating-point operations, takes the first one below ground and refines it
        the same way — the result is bit-identical. It just evaluates far fewer samples:

        1. A coarse pass (:meth:`_coarse_candidates`) splits each ray into segments of
           ``m`` steps and rules out those that provably stay above the ground.
        2. The candidate segments are evaluated nearest first: a few rounds of one
           segment per ray, then the rest of the ray for the few rays still going. A ray
           is done at its first sample below ground; the dense march samples every
           downward ray down to the lowest ground in range.
        3. The clearance at the two samples around each hit is kept for the refinement,
           which then re-evaluates neither end of its bracket.
        """
        out = np.full(len(dirs), np.inf)
        interval = self._ray_interval(o, dirs, t_max)
        if interval is None:
            return out
        live, lo, hi = interval
        rays = self._march_rays(o, dirs[live], lo, hi)
        cand = self._coarse_candidates(rays)
        m = self._seg_steps
        seg = np.arange(cand.shape[0])[:, None]
        todo = np.arange(live.size)
        # Per ray, the first segment not yet looked at: candidates before it were
        # evaluated (no hit), non-candidates are proven above ground.
        next_seg = np.zeros(live.size, dtype=np.int64)
        hits: list[tuple[np.ndarray, ...]] = []
        for r in range(_SINGLE_SEGMENT_ROUNDS + 1):
            sub = cand if r == 0 else cand[:, todo] & (seg >= next_seg[todo])
            j = np.argmax(sub, axis=0)  # the nearest candidate left (0 if none)
            has = sub.ravel().take(j * todo.size + np.arange(todo.size))
            todo, j = todo[has], j[has]
            if todo.size == 0:
                break
            # Every sample before the segment's first boundary is above ground.
            k0 = j * m
            if r < _SINGLE_SEGMENT_ROUNDS:
                width = m + 1  # the segment, both boundaries
            else:  # the rest of the ray, for the few rays still going
                width = int((rays.n[todo] - k0).max())
            hit = self._first_below(rays, todo, k0, width, hits)
            todo = todo[~hit]
            next_seg[todo] = j[~hit] + 1
        if not hits:
            return out
        idx, t_a, t_b, f_a, f_b, at_start = (np.concatenate(c) for c in zip(*hits, strict=True))
        out[live[idx]] = self._refine_fast(rays, idx, t_a, t_b, f_a, f_b, at_start)
        return out

    def _march_rays(self, o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> _MarchRays:
        """Bundle the live rays of a scan for the fast march; decide ``interior``."""
        grid = self.world.terrain
        ny, nx = grid.shape
        dx, dy, dz = (np.ascontiguousarray(d[:, i]) for i in range(3))
        # Same sample count as the dense march: lo, lo + step, ..., and hi itself.
        n = np.ceil((hi - lo) / self.step).astype(np.int64) + 1
        # Every sample is within |d|·hi of the origin along each axis. When that box lies
        # inside the grid, clear of its last row and column (1e-6 cell of slack for
        # rounding), no cell index needs clipping and no sample can be off the grid.
        inv = 1.0 / grid.resolution
        ex = float((np.abs(dx) * hi).max()) * inv
        ey = float((np.abs(dy) * hi).max()) * inv
        fx = (o[0] - grid.origin[0]) * inv
        fy = (o[1] - grid.origin[1]) * inv
        eps = 1e-6
        interior = (
            fx - ex > eps and fx + ex < nx - 1 - eps and fy - ey > eps and fy + ey < ny - 1 - eps
        )
        return _MarchRays(o, dx, dy, dz, lo, hi, n, interior)

    def _coarse_candidates(self, rays: _MarchRays) -> np.ndarray:
        """Which march segments of each ray may hold a sample below ground.

        Segment ``j`` of a ray holds samples ``k`` in ``[j·m, min((j+1)·m, n-1)]``. Its end
        points are computed with exactly the operations of :meth:`_clearance_fast`, each
        monotone in ``t``, so every sample of the segment lies between them — in ``z`` and
        in grid column/row, rounding included. The segment is ruled out when its lower end
        is above the highest ground of the tiles it can touch (see :meth:`_build_tiles`).
        That holds whether the ray goes up, down or level, and when it starts below
        ground (then its first segment is never ruled out).

        Returns:
            (S, R) bool, S the most segments of any ray; segments past a ray's end are
            False. (Arrays here are (samples, rays): numpy broadcasts a per-ray row over
            them far faster than a per-ray column over (rays, samples).)
        """
        m = self._seg_steps
        n = rays.n
        nseg = (n + m - 2) // m  # ceil((n - 1) / m) ≥ 1, as n ≥ 2
        s = int(nseg.max())
        kb = np.minimum((np.arange(s + 1) * m)[:, None], n - 1)  # boundary sample indices
        t = np.minimum(rays.lo + kb * self.step, rays.hi)
        fx = self._grid_coord(rays.o[0], rays.dx, t, 0)
        fy = self._grid_coord(rays.o[1], rays.dy, t, 1)
        # Tile of the cell terrain_height_tri uses: trunc, clipped to [0, n - 2] — which
        # is what take(mode="clip") does to the index.
        cx = self._col_tile.take(fx.astype(np.int64), mode="clip")
        cy = self._row_tile.take(fy.astype(np.int64), mode="clip")
        tile = np.minimum(cx[:-1], cx[1:])
        tile += np.minimum(cy[:-1], cy[1:])
        z = rays.dz * t
        z += rays.o[2]
        # The ray's lowest point on a segment is one of its ends (up- or downward ray).
        cand = np.minimum(z[:-1], z[1:]) <= self._tile_bound.take(tile)
        cand &= np.arange(s)[:, None] < nseg
        return cand

    def _first_below(
        self,
        rays: _MarchRays,
        sel: np.ndarray,
        k0: np.ndarray,
        width: int,
        hits: list[tuple[np.ndarray, ...]],
    ) -> np.ndarray:
        """Evaluate samples ``k0 .. k0 + width - 1`` of some rays; record first hits.

        Sample ``k0`` must be known above ground unless ``k0 == 0`` (a hit there means
        the ray starts below ground), so that every hit comes with the sample before it,
        for the refinement. Indices past a ray's last sample are clipped to it: repeats
        never change which sample is the first below ground.

        Args:
            rays: The scan's live rays.
            sel: Which of them to march, (A,) indices.
            k0: First sample of each, (A,).
            width: Samples per ray.
            hits: Appended with ``(sel, t_a, t_b, f_a, f_b, at_start)`` for the rays
                that hit: the bracket and the clearance at its ends.

        Returns:
            (A,) bool: which of ``sel`` hit.
        """
        # (width, A): samples along axis 0, rays along axis 1 (see _coarse_candidates).
        k = np.arange(width)[:, None] + k0
        np.minimum(k, rays.n[sel] - 1, out=k)
        t = np.minimum(rays.lo[sel] + k * self.step, rays.hi[sel])
        f = self._clearance_fast(
            rays.o, rays.dx[sel], rays.dy[sel], rays.dz[sel], t, rays.interior
        )
        below = f <= 0  # nan (off the grid) compares False: no ground there
        hit = below.any(axis=0)
        col = np.flatnonzero(hit)
        if col.size:
            # Row of each ray's first sample below ground. For a few rows, a backward
            # sweep of putmask beats argmax, which numpy runs slowly along axis 0.
            if width <= 8:
                first = np.full(sel.size, width - 1)
                for w in range(width - 2, -1, -1):
                    np.putmask(first, below[w], w)
                first = first[col]
            else:
                first = np.argmax(below[:, col], axis=0)
            # Flat indices of each hit and of the sample before it (the one at k0 if
            # the hit is at k0: only for k0 == 0, a ray starting below ground).
            i_b = first * sel.size + col
            i_a = i_b - np.where(first > 0, sel.size, 0)
            hits.append(
                (sel[col], t.take(i_a), t.take(i_b), f.take(i_a), f.take(i_b), k.take(i_b) == 0)
            )
        return hit

    def _refine_fast(
        self,
        rays: _MarchRays,
        sel: np.ndarray,
        t_a: np.ndarray,
        t_b: np.ndarray,
        f_a: np.ndarray,
        f_b: np.ndarray,
        at_start: np.ndarray,
    ) -> np.ndarray:
        """:meth:`_refine`, carrying the clearance at the bracket ends along.

        ``f_a``/``f_b`` follow ``t_a``/``t_b`` through the bisection; the clearance is a
        pure function of ``t``, so they equal what :meth:`_refine` re-evaluates at the
        end, and the result is the same to the bit with two evaluations fewer.
        """
        dx, dy, dz = rays.dx[sel], rays.dy[sel], rays.dz[sel]
        for _ in range(5):  # 0.2 m / 2^5 ≈ 6 mm, then linear interpolation
            tm = 0.5 * (t_a + t_b)
            fm = self._clearance_fast(rays.o, dx, dy, dz, tm, rays.interior)
            below_m = fm <= 0
            above_m = ~below_m
            np.putmask(t_a, above_m, tm)
            np.putmask(f_a, above_m, fm)
            np.putmask(t_b, below_m, tm)
            np.putmask(f_b, below_m, fm)
        denom = f_a - f_b
        with np.errstate(invalid="ignore", divide="ignore"):
            tt = np.where(denom > 1e-12, t_a + (t_b - t_a) * f_a / denom, t_b)
        tt = np.where(np.isfinite(tt), tt, t_b)
        return np.where(at_start, t_b, tt)

    def _grid_coord(self, o: float, d: np.ndarray, t: np.ndarray, axis: int) -> np.ndarray:
        """Fractional grid coordinate of ray points, as terrain_height_tri computes it.

        ``(o + d·t − origin) · (1 / res)``, rounded operation by operation exactly like
        :meth:`_clearance` → :func:`terrain_height_tri` (``x − 0.0`` is skipped for a grid
        at the origin: it changes nothing).
        """
        grid = self.world.terrain
        f = d * t
        f += o
        if grid.origin[axis] != 0.0:
            f -= grid.origin[axis]
        f *= 1.0 / grid.resolution
        return f

    def _clearance_fast(
        self,
        o: np.ndarray,
        dx: np.ndarray,
        dy: np.ndarray,
        dz: np.ndarray,
        t: np.ndarray,
        interior: bool,
    ) -> np.ndarray:
        """:meth:`_clearance` at ``t`` along directions ``(dx, dy, dz)``, to the bit.

        The direction components broadcast against ``t`` (e.g. (A,) against (W, A)).
        The floating-point operations and operands are those of :meth:`_clearance` and
        :func:`terrain_height_tri` (only commuted, which IEEE addition and multiplication
        allow); what changes gives the same values:

        * ``h00``, ``hc − h00`` and ``h11 − hc`` per cell and triangle come from tables
          (:func:`_surface_tables`), one ``take`` each;
        * the cell index is clipped as a float (``floor`` clipped to ``[0, n − 2]``
          equals ``trunc`` clipped to it), and not at all for an ``interior`` scan;
        * "inside the grid" is read off the cell coordinates: with the cell index ``i``
          clipped to ``[0, n − 2]``, ``0 ≤ f ≤ n − 1`` holds exactly when
          ``0 ≤ f − i ≤ 1`` (``f − i`` is exact there, by Sterbenz's lemma), i.e. when
          ``min(tx, ty) ≥ 0`` and ``max(tx, ty) ≤ 1``; an interior scan skips it.
        """
        grid = self.world.terrain
        ny, nx = grid.shape
        fx = self._grid_coord(o[0], dx, t, 0)
        fy = self._grid_coord(o[1], dy, t, 1)
        ix = np.floor(fx)
        iy = np.floor(fy)
        if not interior:
            np.maximum(ix, 0.0, out=ix)
            np.minimum(ix, nx - 2, out=ix)
            np.maximum(iy, 0.0, out=iy)
            np.minimum(iy, ny - 2, out=iy)
        tx = fx - ix
        ty = fy - iy
        a = np.maximum(tx, ty)
        b = np.minimum(tx, ty)
        # Index into the per-triangle tables: 2·(iy·nx + ix) + (upper-left triangle),
        # exact in float64.
        iy *= 2 * nx
        ix *= 2
        iy += ix
        iy += ty > tx
        i2 = iy.astype(np.int64)
        # h00 + a·(hc − h00) + b·(h11 − hc), as in terrain_height_tri.
        ground = self._d_first.take(i2)
        ground *= a
        ground += self._h_first.take(i2)
        second = self._d_second.take(i2)
        second *= b
        ground += second
        f = dz * t
        f += o[2]
        f -= ground
        if not interior:
            outside = b < 0
            outside |= a > 1
            np.putmask(f, outside, np.nan)
        return f

    def _march_terrain_reference(
        self, o: np.ndarray, dirs: np.ndarray, t_max: np.ndarray
    ) -> np.ndarray:
        """The dense march that :meth:`_march_terrain` replaces, kept as its oracle.

        Samples every live ray at every step from ``lo`` to ``hi`` with :meth:`_clearance`,
        then takes each ray's first sample below ground and refines it. Only tests call
        it: the fast march must return exactly this.
        """
        out = np.full(len(dirs), np.inf)
        interval = self._ray_interval(o, dirs, t_max)
        if interval is None:
            return out
        live, lo, hi = interval
        d = dirs[live]
        step = self.step
        # Sample lo, lo+step, ..., and always hi itself (a downward ray must hit by then).
        nsteps = np.ceil((hi - lo) / step).astype(np.int64) + 1
        ray = np.repeat(np.arange(live.size), nsteps)
        starts = np.cumsum(nsteps) - nsteps
        k = np.arange(ray.size) - np.repeat(starts, nsteps)
        t = np.minimum(lo[ray] + k * step, hi[ray])
        f = self._clearance(o, d[ray], t)
        below = f <= 0  # nan (outside the grid) compares False: no ground there
        idx = np.flatnonzero(below)
        if idx.size == 0:
            return out
        first_ray, first_pos = np.unique(ray[idx], return_index=True)
        j = idx[first_pos]
        t_b = t[j]
        # The sample before (same ray) is above ground; at k == 0 the ray starts below.
        at_start = k[j] == 0
        t_a = np.where(at_start, t_b, t[np.maximum(j - 1, 0)])
        out[live[first_ray]] = self._refine(o, d[first_ray], t_a, t_b, at_start)
        return out

    def _ray_interval(
        self, o: np.ndarray, dirs: np.ndarray, t_max: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The part of each ray that can meet the ground (step 3 of the module docstring).

        Returns:
            ``(live, lo, hi)``: indices of the rays with a non-empty interval and their
            interval ``[lo, hi]`` along the ray; None when no ray has one.
        """
        grid = self.world.terrain
        res = grid.resolution
        reach = float(np.max(t_max)) if len(t_max) else 0.0
        ny, nx = grid.shape
        # Ground height bounds in the square the scan can reach (scalar math: np.clip on
        # a scalar costs more than the rest of this block).
        ix0 = min(max(math.floor((o[0] - reach - grid.origin[0]) / res), 0), nx - 1)
        ix1 = min(max(math.ceil((o[0] + reach - grid.origin[0]) / res) + 1, 1), nx)
        iy0 = min(max(math.floor((o[1] - reach - grid.origin[1]) / res), 0), ny - 1)
        iy1 = min(max(math.ceil((o[1] + reach - grid.origin[1]) / res) + 1, 1), ny)
        window = grid.heights[iy0:iy1, ix0:ix1]
        if window.size == 0:
            return None
        zmin, zmax = float(window.min()), float(window.max())
        dz = dirs[:, 2]
        lo = np.zeros(len(dirs))
        hi = t_max.astype(np.float64).copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            t_top = (zmax - o[2]) / dz  # where the ray crosses the highest ground
            t_bot = (zmin - o[2]) / dz  # ... and the lowest
        up = dz > 1e-12
        down = dz < -1e-12
        above = o[2] > zmax
        # Upward rays from above all ground never hit; from below they must hit before zmax.
        # A small pad keeps rays that graze the bounds (flat ground: zmin == zmax) alive.
        pad = 1e-4
        hi = np.where(up, np.minimum(hi, np.where(above, -1.0, t_top + pad)), hi)
        # Downward rays: skip the part above the highest ground, stop below the lowest.
        lo = np.where(down & above, np.maximum(t_top - pad, 0.0), lo)
        hi = np.where(down, np.minimum(hi, t_bot + pad), hi)
        # Level rays from above everything can't hit.
        hi = np.where(~up & ~down & above, -1.0, hi)
        live = np.flatnonzero(hi > lo)
        if live.size == 0:
            return None
        return live, lo[live], hi[live]

    def _refine(
        self,
        o: np.ndarray,
        dd: np.ndarray,
        t_a: np.ndarray,
        t_b: np.ndarray,
        at_start: np.ndarray,
    ) -> np.ndarray:
        """Hit distance inside each bracket ``[t_a, t_b]`` (above ground at ``t_a``, not at ``t_b``).

        Rays that start below ground (``at_start``) report ``t_b``.
        """
        for _ in range(5):  # 0.2 m / 2^5 ≈ 6 mm, then linear interpolation
            tm = 0.5 * (t_a + t_b)
            fm = self._clearance(o, dd, tm)
            above_m = ~(fm <= 0)
            t_a = np.where(above_m, tm, t_a)
            t_b = np.where(above_m, t_b, tm)
        # Linear interpolation inside the last bracket (exact on a planar triangle).
        fa = self._clearance(o, dd, t_a)
        fb = self._clearance(o, dd, t_b)
        denom = fa - fb
        with np.errstate(invalid="ignore", divide="ignore"):
            tt = np.where(denom > 1e-12, t_a + (t_b - t_a) * fa / denom, t_b)
        tt = np.where(np.isfinite(tt), tt, t_b)
        return np.where(at_start, t_b, tt)

    def _clearance(self, o: np.ndarray, d: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Height of the ray point above ground (nan off the grid)."""
        x = o[0] + d[:, 0] * t
        y = o[1] + d[:, 1] * t
        z = o[2] + d[:, 2] * t
        return z - terrain_height_tri(self.world.terrain, x, y)
