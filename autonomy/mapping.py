"""A robot's own elevation / traversability grid map, built from lidar point clouds.

The map is a regular grid of square cells over fixed bounds. Every cell keeps raw
statistics of the hits that landed in it (count, sum of heights, lowest and highest hit);
everything else — mean elevation, slope, step height, roughness, traversability cost — is
derived from those, and only re-derived near the cells that changed (incremental). Raw
statistics merge exactly (sums add, min/max combine), which is what map sharing relies on
(:mod:`autonomy.mapshare`).

Unknown is never flat: a cell with no hit has NaN elevation and NaN cost, and the planner
decides what unknown costs.

Conventions: cell ``(iy, ix)`` covers ``[x0 + ix·res, x0 + (ix+1)·res) × [y0 + iy·res, …)``
with ``(x0, y0) = GridSpec.origin`` — note this is a *cell corner*, unlike
``worlds.terrain.HeightGrid`` whose origin is a sample point. Arrays are ``[iy, ix]``.

This module sees point clouds, poses and sim time only (no simulator imports).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a regular grid of square cells.

    Attributes:
        origin: World (x, y) of the lower-left corner of cell (0, 0).
        resolution: Cell edge, metres.
        shape: (ny, nx) cells.
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    @classmethod
    def from_bounds(
        cls, bounds: tuple[float, float, float, float], resolution: float
    ) -> GridSpec:
        """The grid of ``resolution`` cells covering ``(xmin, ymin, xmax, ymax)``."""
        x0, y0, x1, y1 = (float(b) for b in bounds)
        if not (x1 > x0 and y1 > y0 and resolution > 0):
            raise ValueError(f"bad bounds {bounds} or resolution {resolution}")
        nx = int(np.ceil((x1 - x0) / resolution - 1e-9))
        ny = int(np.ceil((y1 - y0) / resolution - 1e-9))
        return cls((x0, y0), float(resolution), (ny, nx))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the covered area."""
        ny, nx = self.shape
        r = self.resolution
        return (self.origin[0], self.origin[1], self.origin[0] + nx * r, self.origin[1] + ny * r)

    @property
    def size(self) -> int:
        """Number of cells."""
        return self.shape[0] * self.shape[1]

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(iy, ix) integer cell indices of world points (N, 2); may fall outside the grid."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ix = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return iy, ix

    def contains_cell(self, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        """Whether the cell indices lie inside the grid."""
        ny, nx = self.shape
        return (iy >= 0) & (iy < ny) & (ix >= 0) & (ix < nx)

    def center_of(self, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        """World (x, y) of cell centres, (N, 2)."""
        r = self.resolution
        return np.stack(
            [self.origin[0] + (np.asarray(ix) + 0.5) * r, self.origin[1] + (np.asarray(iy) + 0.5) * r],
            axis=-1,
        )

    def centers(self) -> tuple[np.ndarray, np.ndarray]:
        """World x and y of every cell centre, two (ny, nx) arrays."""
        ny, nx = self.shape
        r = self.resolution
        xs = self.origin[0] + (np.arange(nx) + 0.5) * r
        ys = self.origin[1] + (np.arange(ny) + 0.5) * r
        return np.meshgrid(xs, ys)

    def polygon_mask(self, polygon: np.ndarray) -> np.ndarray:
        """Cells whose centre lies inside ``polygon`` (N, 2), (ny, nx) bool (even-odd rule)."""
        x, y = self.centers()
        return points_in_polygon(np.column_stack([x.ravel(), y.ravel()]), polygon).reshape(x.shape)


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Which points (N, 2) lie inside ``polygon`` (M, 2), by the even-odd rule; (N,) bool."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    poly = np.asarray(polygon, dtype=np.float64)
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(len(pts), dtype=bool)
    for (xa, ya), (xb, yb) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        if ya == yb:
            continue
        crosses = (ya > y) != (yb > y)
        x_at = xa + (y - ya) * (xb - xa) / (yb - ya)
        inside ^= crosses & (x < x_at)
    return inside


def points_in_boxes(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Which of the axis-aligned boxes (K, 4+) of (xmin, ymin, xmax, ymax, ...) hold each
    point (N, 2), edges included; (N, K) bool."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(boxes, dtype=np.float64)
    b = b.reshape(-1, b.shape[-1]) if b.size else np.zeros((0, 4))
    return ((b[None, :, 0] <= p[:, None, 0]) & (p[:, None, 0] <= b[None, :, 2])
            & (b[None, :, 1] <= p[:, None, 1]) & (p[:, None, 1] <= b[None, :, 3]))


@dataclass(frozen=True)
class MapConfig:
    """Mapping and traversability parameters (per robot kind).

    Attributes:
        resolution: Cell edge, metres.
        mapping_range: Hits farther than this from the sensor are ignored, metres (far
            returns are sparse and grazing; docs/design.md §5.3).
        max_slope_deg: Steeper ground is untraversable.
        max_step: Larger step height (peak-to-peak deviation from the local plane, or
            spread of hits inside a cell) is untraversable, metres.
        max_roughness: Larger RMS deviation from the local plane is untraversable, metres.
        slope_weight: Extra cost at the slope limit (cost 1 on flat smooth ground).
        step_weight: Extra cost at the step limit.
        rough_weight: Extra cost at the roughness limit.
        tile: Tile edge in cells (the unit of versioning and sharing).
    """

    resolution: float = 0.2
    mapping_range: float = 5.0
    max_slope_deg: float = 30.0
    max_step: float = 0.15
    max_roughness: float = 0.06
    slope_weight: float = 1.0
    step_weight: float = 1.0
    rough_weight: float = 0.5
    tile: int = 16


# The 3x3 neighbourhood, as (dy, dx) cell offsets.
_OFFSETS = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]


@dataclass
class GridMap:
    """A per-robot elevation and traversability map.

    Raw layers (what is shared): ``count``, ``sum_z``, ``zmin``, ``zmax``. Derived layers
    (recomputed near changes): ``elevation``, ``slope`` (rad), ``step`` (m), ``roughness``
    (m), ``cost`` (≥ 1 traversable, ``inf`` untraversable, NaN unknown).

    Args:
        spec: Grid geometry.
        config: Mapping parameters.
    """

    spec: GridSpec
    config: MapConfig = field(default_factory=MapConfig)

    def __post_init__(self) -> None:
        shape = self.spec.shape
        self.count = np.zeros(shape, np.int32)
        self.sum_z = np.zeros(shape, np.float64)
        self.zmin = np.full(shape, np.inf)
        self.zmax = np.full(shape, -np.inf)
        self.elevation = np.full(shape, np.nan)
        self.slope = np.full(shape, np.nan)
        self.step = np.full(shape, np.nan)
        self.roughness = np.full(shape, np.nan)
        self.cost = np.full(shape, np.nan, np.float32)
        # Elevation with a NaN border: neighbourhood gathers need no bounds checks.
        self._epad = np.full((shape[0] + 2, shape[1] + 2), np.nan)
        t = self.config.tile
        self.tile_shape = (-(-shape[0] // t), -(-shape[1] // t))
        self.tile_version = np.zeros(self.tile_shape, np.int64)
        #: Bumped on every change; caches (distance fields) key on it.
        self.version = 0
        self._tan_max_slope = np.tan(np.deg2rad(self.config.max_slope_deg))
        # Scratch for de-duplicating cell indices in O(n) (see _distinct), sized for the
        # padded grid; allocated on first use (merged views that only copy never need it).
        self._slot: np.ndarray | None = None
        # Padded flat index -> flat cell index, -1 on the NaN border (see update_cells).
        self._pad_to_cell: np.ndarray | None = None

    @classmethod
    def from_bounds(
        cls, bounds: tuple[float, float, float, float], config: MapConfig | None = None
    ) -> GridMap:
        """An empty map over ``(xmin, ymin, xmax, ymax)``."""
        config = config or MapConfig()
        return cls(GridSpec.from_bounds(bounds, config.resolution), config)

    # -- queries -----------------------------------------------------------------------

    @property
    def observed(self) -> np.ndarray:
        """Cells that received at least one hit, (ny, nx) bool."""
        return self.count > 0

    @property
    def traversable(self) -> np.ndarray:
        """Observed cells a robot may cross."""
        return np.isfinite(self.cost)

    @property
    def obstacle(self) -> np.ndarray:
        """Observed cells a robot may not cross (rocks, walls, cliffs, steep slopes)."""
        return self.observed & ~np.isfinite(self.cost)

    def sample(self, layer: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Values of a (ny, nx) layer at world points (N, 2); NaN outside the grid."""
        iy, ix = self.spec.cell_of(xy)
        ok = self.spec.contains_cell(iy, ix)
        out = np.full(len(iy), np.nan)
        out[ok] = layer[iy[ok], ix[ok]]
        return out

    # -- updates -----------------------------------------------------------------------

    def insert(self, points: np.ndarray, sensor_origin: np.ndarray) -> tuple[int, int, int, int] | None:
        """Add one scan's hits and update the derived layers near them.

        Args:
            points: World-frame hit points, (N, 3).
            sensor_origin: Where the scan was taken from, (3,); hits farther than
                ``config.mapping_range`` are ignored.

        Returns:
            The changed cell window ``(iy0, iy1, ix0, ix1)`` (half-open), or None.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        o = np.asarray(sensor_origin, dtype=np.float64)
        # Squared distance, summed x, y, z in that order like np.sum(..., axis=1) (same
        # bits), without numpy's slow reduction over a length-3 axis.
        d = pts - o
        d *= d
        d2 = d[:, 0] + d[:, 1]
        d2 += d[:, 2]
        pts = pts[d2 <= self.config.mapping_range**2]
        iy, ix = self.spec.cell_of(pts[:, :2])
        ok = self.spec.contains_cell(iy, ix)
        if not ok.any():
            return None
        iy, ix, z = iy[ok], ix[ok], pts[ok, 2]
        nx = self.spec.shape[1]
        flat = iy * nx + ix
        cells = self._distinct(flat)
        # Compact label per point (cells are distinct, so this is well defined).
        slot = self._slot
        slot[cells] = np.arange(cells.size)
        inv = slot[flat]
        # bincount adds the points in their order, as with np.unique's labels: the same
        # sums to the bit.
        n = np.bincount(inv, minlength=cells.size)
        s = np.bincount(inv, weights=z, minlength=cells.size)
        self.count.ravel()[cells] += n.astype(np.int32)
        self.sum_z.ravel()[cells] += s
        # min/max are exact and order-free: fold the points straight into the layers.
        np.minimum.at(self.zmin.ravel(), flat, z)
        np.maximum.at(self.zmax.ravel(), flat, z)
        window = (int(iy.min()), int(iy.max()) + 1, int(ix.min()), int(ix.max()) + 1)
        self._touch_tiles(iy, ix)
        self.update_cells(cells)
        return window

    def _distinct(self, idx: np.ndarray) -> np.ndarray:
        """The distinct values of ``idx`` (indices into the padded grid), in no order.

        O(len(idx)) with a grid-sized scratch array, where ``np.unique`` sorts: every
        position writes itself into its value's slot, and the one position per value
        that reads itself back stands for that value. (Which of several duplicates wins
        the write does not matter: exactly one does.)
        """
        if self._slot is None:
            ny, nx = self.spec.shape
            self._slot = np.empty((ny + 2) * (nx + 2), dtype=np.intp)
        slot = self._slot
        pos = np.arange(idx.size)
        slot[idx] = pos
        return idx[slot[idx] == pos]

    def _touch_tiles(self, iy: np.ndarray, ix: np.ndarray) -> None:
        """Bump the version of every tile holding one of the cells (repeats allowed)."""
        t = self.config.tile
        tiles = (iy // t) * self.tile_shape[1] + (ix // t)
        # A fancy-indexed ``+=`` reads all, adds, then writes: a tile listed twice gets
        # the same new value twice, i.e. it is bumped once — no de-duplication needed.
        self.tile_version.ravel()[tiles] += 1
        self.version += 1

    def tile_window(self, ty: int, tx: int) -> tuple[int, int, int, int]:
        """Cell window ``(iy0, iy1, ix0, ix1)`` of tile (ty, tx), clipped to the grid."""
        t = self.config.tile
        ny, nx = self.spec.shape
        return (ty * t, min((ty + 1) * t, ny), tx * t, min((tx + 1) * t, nx))

    def set_raw(
        self,
        window: tuple[int, int, int, int],
        count: np.ndarray,
        sum_z: np.ndarray,
        zmin: np.ndarray,
        zmax: np.ndarray,
        derive: bool = True,
    ) -> None:
        """Overwrite the raw layers in a window (a merged view) and re-derive around it.

        With ``derive=False`` the caller re-derives later (batching several windows into
        one :meth:`update_cells` call).
        """
        iy0, iy1, ix0, ix1 = window
        sl = np.s_[iy0:iy1, ix0:ix1]
        self.count[sl] = count
        self.sum_z[sl] = sum_z
        self.zmin[sl] = zmin
        self.zmax[sl] = zmax
        t = self.config.tile
        self.tile_version[iy0 // t : (iy1 - 1) // t + 1, ix0 // t : (ix1 - 1) // t + 1] += 1
        self.version += 1
        if derive:
            self.update_derived(window)

    def update_derived(self, window: tuple[int, int, int, int] | None = None) -> None:
        """Recompute elevation and traversability for a cell window and its neighbours.

        ``None`` recomputes everything.
        """
        ny, nx = self.spec.shape
        iy0, iy1, ix0, ix1 = window if window is not None else (0, ny, 0, nx)
        yy, xx = np.mgrid[iy0:iy1, ix0:ix1]
        self.update_cells((yy * nx + xx).ravel())

    def update_cells(self, cells: np.ndarray) -> None:
        """Recompute the derived layers of changed cells (flat indices) and their neighbours.

        A cell's slope/step/roughness depend on its 3x3 neighbourhood, so every neighbour
        of a changed cell is re-derived too — and only those (a scan changes a few hundred
        cells; its bounding box holds thousands).
        """
        ny, nx = self.spec.shape
        cells = np.asarray(cells, dtype=np.int64)
        if cells.size == 0:
            return
        cnt = self.count.ravel()[cells]
        with np.errstate(invalid="ignore", divide="ignore"):
            elev = np.where(cnt > 0, self.sum_z.ravel()[cells] / cnt, np.nan)
        self.elevation.ravel()[cells] = elev
        pw = nx + 2
        # Padded index of cell (cy, cx) is (cy + 1)·pw + cx + 1 = cell + 2·cy + pw + 1.
        pcell = cells + 2 * (cells // nx) + (pw + 1)
        self._epad.ravel()[pcell] = elev
        # Neighbours (in padded indices), de-duplicated, dropping the NaN border. Every
        # cell's result depends on its own neighbourhood only, so their order is free.
        offs = np.array([dy * pw + dx for dy, dx in _OFFSETS], dtype=np.int64)
        nb = self._distinct((pcell[:, None] + offs[None, :]).ravel())
        if self._pad_to_cell is None:
            table = np.full((ny + 2, pw), -1, dtype=np.int64)
            table[1:-1, 1:-1] = np.arange(ny * nx).reshape(ny, nx)
            self._pad_to_cell = table.ravel()
        target = self._pad_to_cell[nb]
        keep = target >= 0
        nb, target = nb[keep], target[keep]
        zs = self._epad.ravel()[nb[None, :] + offs[:, None]]  # (9, M)
        slope, step_fit, rough = _plane_fit_3x3(zs, self.spec.resolution)
        obs = self.count.ravel()[target] > 0
        spread = np.where(obs, self.zmax.ravel()[target] - self.zmin.ravel()[target], np.nan)
        # Hits spread over a sloped cell by up to res·√2·tan(slope) without any step.
        spread = np.maximum(spread - self.spec.resolution * np.sqrt(2) * np.tan(slope), 0.0)
        step = np.fmax(step_fit, spread)
        c = self.config
        slope_deg = np.rad2deg(slope)
        ok = (
            obs
            & (slope_deg <= c.max_slope_deg)
            & (step <= c.max_step)
            & (rough <= c.max_roughness)
        )
        cost = (
            1.0
            + c.slope_weight * (slope_deg / c.max_slope_deg) ** 2
            + c.step_weight * (step / c.max_step) ** 2
            + c.rough_weight * (rough / c.max_roughness)
        )
        self.slope.ravel()[target] = np.where(obs, slope, np.nan)
        self.step.ravel()[target] = np.where(obs, step, np.nan)
        self.roughness.ravel()[target] = np.where(obs, rough, np.nan)
        self.cost.ravel()[target] = np.where(obs, np.where(ok, cost, np.inf), np.nan)


_DX = np.array([o[1] for o in _OFFSETS], dtype=np.float64)[:, None]
_DY = np.array([o[0] for o in _OFFSETS], dtype=np.float64)[:, None]
#: Weights of the mask moments Σ1, Σdx, Σdy, Σdx², Σdy², Σdx·dy over a 3x3 neighbourhood.
_MASK_MOMENTS = np.concatenate(
    [np.ones((1, 9)), _DX.T, _DY.T, (_DX * _DX).T, (_DY * _DY).T, (_DX * _DY).T]
)


def _plane_fit_3x3(zs: np.ndarray, res: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares plane through each cell's known 3x3 neighbourhood.

    Args:
        zs: Elevations (9, M) of the 3x3 neighbourhoods in ``_OFFSETS`` order, NaN unknown.
        res: Cell edge, metres.

    Returns:
        (slope angle rad, peak-to-peak residual m, RMS residual m), each (M,); a cell
        with no known neighbours gets slope 0 and residuals 0 (its own spread still counts).
    """
    m = np.isfinite(zs)
    mf = m.astype(np.float64)
    z = np.where(m, zs, 0.0)
    # Work in cell units (dx, dy ∈ {-1, 0, 1}); the gradient is divided by res at the end.
    dx, dy = _DX, _DY
    # The moments of the known-cell mask are sums of small integers: exact in any order,
    # and never -0.0 (each sum has no negative term, or a +0.0 one from a zero weight),
    # so one matrix product gives the same bits as summing the rows one by one.
    s1, sx, sy, sxx, syy, sxy = _MASK_MOMENTS @ mf
    sz, sxz, syz = z.sum(0), (z * dx).sum(0), (z * dy).sum(0)
    # A small ridge on the gradient keeps under-determined fits (1-2 known cells, a line)
    # solvable: their gradient shrinks to 0 instead of blowing up.
    a11, a22, a33 = sxx + 1e-3, syy + 1e-3, np.maximum(s1, 1e-9)
    a12, a13, a23 = sxy, sx, sy
    # Symmetric 3x3 solve by the adjugate (much cheaper than batched linalg.solve).
    c11 = a22 * a33 - a23 * a23
    c12 = a13 * a23 - a12 * a33
    c13 = a12 * a23 - a13 * a22
    c22 = a11 * a33 - a13 * a13
    c23 = a12 * a13 - a11 * a23
    c33 = a11 * a22 - a12 * a12
    det = a11 * c11 + a12 * c12 + a13 * c13
    inv_det = 1.0 / det
    ga = (c11 * sxz + c12 * syz + c13 * sz) * inv_det
    gb = (c12 * sxz + c22 * syz + c23 * sz) * inv_det
    c0 = (c13 * sxz + c23 * syz + c33 * sz) * inv_det
    slope = np.arctan(np.hypot(ga, gb) / res)
    r = zs - (ga * dx + gb * dy + c0)
    rmax = np.where(m, r, -np.inf).max(0)
    rmin = np.where(m, r, np.inf).min(0)
    p2p = np.where(s1 > 0, rmax - rmin, 0.0)
    dof = np.maximum(s1 - 3.0, 1.0)
    rough = np.where(s1 > 3, np.sqrt(np.where(m, r * r, 0.0).sum(0) / dof), 0.0)
    return slope, p2p, rough
