"""Terrain data: height grids, rocks, structures and the worlds built from them.

Conventions (shared by every layer, and chosen to match MuJoCo heightfields):

* ``HeightGrid.heights[iy, ix]`` is the ground height (m) at
  ``x = origin[0] + ix * resolution``, ``y = origin[1] + iy * resolution``. Row index is y,
  column index is x, exactly as MuJoCo lays out ``hfield_data``.
* Heights between samples are bilinear (MuJoCo triangulates each cell; the difference is
  below a millimetre on the smooth terrains generated here).
* Rocks are spheres, partly buried: centre ``(x, y, z)`` and ``radius``. Spheres make
  collision cheap and raycasts exact.
* Structures (a habitat mock-up, walls) are yaw-rotated boxes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from worlds.ground import GroundMap


#: Up to this many points, :meth:`HeightGrid.height_at` runs on Python floats.
_FEW = 8


@dataclass(frozen=True)
class HeightGrid:
    """A regular grid of ground heights.

    Attributes:
        heights: Array of shape (ny, nx), metres; row = y, column = x.
        resolution: Spacing between samples, metres.
        origin: World (x, y) of sample ``heights[0, 0]``.
    """

    heights: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        h = np.asarray(self.heights, dtype=np.float64)
        if h.ndim != 2 or h.shape[0] < 2 or h.shape[1] < 2:
            raise ValueError(f"heights: expected a 2-D array of at least 2x2, got shape {h.shape}")
        if not np.all(np.isfinite(h)):
            raise ValueError("heights: expected finite numbers, found NaN or inf")
        if not self.resolution > 0:
            raise ValueError(f"resolution: expected a positive number, got {self.resolution}")
        object.__setattr__(self, "heights", h)

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return self.heights.shape  # type: ignore[return-value]

    @property
    def size(self) -> tuple[float, float]:
        """Extent (x, y) in metres from the first to the last sample."""
        ny, nx = self.shape
        return ((nx - 1) * self.resolution, (ny - 1) * self.resolution)

    @property
    def center(self) -> tuple[float, float]:
        """World (x, y) of the grid's centre."""
        sx, sy = self.size
        return (self.origin[0] + sx / 2, self.origin[1] + sy / 2)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax)."""
        sx, sy = self.size
        return (self.origin[0], self.origin[1], self.origin[0] + sx, self.origin[1] + sy)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether (x, y) lies inside the grid, at least ``margin`` from its edge."""
        x0, y0, x1, y1 = self.bounds
        return x0 + margin <= x <= x1 - margin and y0 + margin <= y <= y1 - margin

    def height_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray | float:
        """Bilinear ground height at world (x, y); points outside are clamped to the edge."""
        if (type(x) is np.ndarray and type(y) is np.ndarray and x.ndim == 1
                and x.shape == y.shape and x.size <= _FEW and x.dtype == y.dtype == np.float64):
            # The legged controllers ask for a handful of points each tick: on floats that
            # is several times cheaper than a dozen numpy calls (same result, bit for bit).
            try:
                return np.array(self._heights_few(x.tolist(), y.tolist()))
            except (ValueError, IndexError):  # NaN or out of the grid: numpy's answer
                pass
        return self.height_at_reference(x, y)

    def _heights_few(self, xs: list[float], ys: list[float]) -> list[float]:
        """:meth:`height_at_reference` on a few points, every operation on Python floats in
        its order (``np.clip``: a NaN stays NaN, ``-0.0`` clamps to ``0.0``)."""
        item = self.heights.item
        ny, nx = self.heights.shape
        ox, oy = self.origin
        res = self.resolution
        hx, hy = float(nx - 1), float(ny - 1)
        mx, my = nx - 2, ny - 2
        out = []
        for x, y in zip(xs, ys, strict=True):
            fx = (x - ox) / res
            fx = fx if fx > 0.0 or fx != fx else 0.0
            fx = fx if fx < hx or fx != fx else hx
            fy = (y - oy) / res
            fy = fy if fy > 0.0 or fy != fy else 0.0
            fy = fy if fy < hy or fy != fy else hy
            ix = min(int(fx), mx)
            iy = min(int(fy), my)
            tx = fx - ix
            ty = fy - iy
            out.append(item(iy, ix) * (1 - tx) * (1 - ty)
                       + item(iy, ix + 1) * tx * (1 - ty)
                       + item(iy + 1, ix) * (1 - tx) * ty
                       + item(iy + 1, ix + 1) * tx * ty)
        return out

    def height_at_reference(self, x: np.ndarray | float,
                            y: np.ndarray | float) -> np.ndarray | float:
        """:meth:`height_at` in numpy (any shapes; the reference its fast path is tested
        against)."""
        h = self.heights
        ny, nx = h.shape
        fx = np.clip((np.asarray(x, dtype=np.float64) - self.origin[0]) / self.resolution, 0, nx - 1)
        fy = np.clip((np.asarray(y, dtype=np.float64) - self.origin[1]) / self.resolution, 0, ny - 1)
        ix = np.minimum(fx.astype(np.int64), nx - 2)
        iy = np.minimum(fy.astype(np.int64), ny - 2)
        tx = fx - ix
        ty = fy - iy
        z = (
            h[iy, ix] * (1 - tx) * (1 - ty)
            + h[iy, ix + 1] * tx * (1 - ty)
            + h[iy + 1, ix] * (1 - tx) * ty
            + h[iy + 1, ix + 1] * tx * ty
        )
        return float(z) if np.ndim(z) == 0 else z

    def normal_at(self, x: float, y: float) -> np.ndarray:
        """Unit surface normal at (x, y) from central differences."""
        d = self.resolution
        dzdx = (self.height_at(x + d, y) - self.height_at(x - d, y)) / (2 * d)
        dzdy = (self.height_at(x, y + d) - self.height_at(x, y - d)) / (2 * d)
        n = np.array([-dzdx, -dzdy, 1.0])
        return n / np.linalg.norm(n)


@dataclass(frozen=True)
class Rock:
    """A rock: a sphere partly buried in the ground.

    Attributes:
        center: World (x, y, z) of the sphere's centre.
        radius: Sphere radius, metres.
        composition: Mass fractions of what an X-ray spectrometer would read (e.g.
            ``{"TiO2": 0.08, "FeO": 0.12}``); empty for plain rocks.
        science: Whether mission control considers it worth analysing.
    """

    center: tuple[float, float, float]
    radius: float
    composition: dict[str, float] = field(default_factory=dict)
    science: bool = False

    @property
    def top(self) -> float:
        """Height of the rock's highest point."""
        return self.center[2] + self.radius


@dataclass(frozen=True)
class Structure:
    """A yaw-rotated box standing on the ground (habitat mock-up, wall, lander).

    Attributes:
        name: Unique name within the world.
        center: World (x, y, z) of the box centre.
        half_size: Half extents (x, y, z) in the box frame.
        yaw: Rotation about z, radians.
    """

    name: str
    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    yaw: float = 0.0


@dataclass(frozen=True)
class ScalarField:
    """A hidden scalar field over the ground, e.g. titanium-oxide concentration.

    Same grid conventions as :class:`HeightGrid`.
    """

    values: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def value_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray | float:
        """Bilinear value at world (x, y)."""
        return HeightGrid(self.values, self.resolution, self.origin).height_at(x, y)


@dataclass(frozen=True)
class World:
    """Everything about a world that does not move: ground, rocks, structures, hidden fields.

    Attributes:
        name: Generator name (``lunar``, ``desert``, ``flat``...).
        seed: Seed it was generated from.
        terrain: The ground height grid.
        rocks: Rocks standing out of the ground (collide, sensors see them).
        structures: Boxes standing on the ground.
        arena: Polygon (N, 2) of the mission area, counter-clockwise; the whole grid when
            the world has no arena.
        fields: Hidden scalar fields by name (``"TiO2"``).
        base: World (x, y) of the base station / lander, where robots recharge.
        ground: Ground type per tile (:mod:`worlds.ground`), or None: one ground everywhere
            (the scene's default friction).
    """

    name: str
    seed: int
    terrain: HeightGrid
    rocks: tuple[Rock, ...] = ()
    structures: tuple[Structure, ...] = ()
    arena: np.ndarray | None = None
    fields: dict[str, ScalarField] = field(default_factory=dict)
    base: tuple[float, float] = (0.0, 0.0)
    ground: GroundMap | None = None

    def arena_polygon(self) -> np.ndarray:
        """The arena polygon, defaulting to the terrain's bounds shrunk by 1 m."""
        if self.arena is not None:
            return np.asarray(self.arena, dtype=np.float64)
        x0, y0, x1, y1 = self.terrain.bounds
        return np.array([[x0 + 1, y0 + 1], [x1 - 1, y0 + 1], [x1 - 1, y1 - 1], [x0 + 1, y1 - 1]])

    def ground_height(self, x: float, y: float) -> float:
        """Terrain height at (x, y), ignoring rocks and structures."""
        return float(self.terrain.height_at(x, y))
