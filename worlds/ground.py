"""Ground types: what the ground is made of, per tile, and how it behaves in the physics.

A world may carry a :class:`GroundMap` (``World.ground``): a grid of square tiles, each of
one :class:`GroundType` (bedrock, gravel, gully floor, loose sand). The MuJoCo scene gives
every tile its own heightfield geom with the type's friction and contact softness
(:func:`worlds.mujoco_terrain.add_terrain`), so a foot slips on loose sand where it holds
on bedrock. The robots never read this map: each classifies the ground it sees
(:mod:`autonomy.ground_classifier`) into a layer of its own.

The contact figures are engineering estimates for rubber feet, not measurements of
Tabernas soils (sources per figure below). Softness follows the MuJoCo limits measured for
this project (docs/design.md, research notes §J): time constants ≥ 2·dt and ≤ 0.1 s,
``dmin`` ≥ 0.9, so a robot sinks millimetres, never through the heightfield's base.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from worlds.terrain import HeightGrid


@dataclass(frozen=True)
class GroundType:
    """One kind of ground and its contact parameters in MuJoCo.

    Attributes:
        name: Its name (``bedrock``).
        friction: Sliding friction coefficient (MuJoCo ``friction[0]``).
        solref: MuJoCo ``solref`` (time constant s, damping ratio): larger is softer.
        solimp: MuJoCo ``solimp`` (dmin, dmax, width m): lower impedance is softer.
        rgba: Colour of its tiles in the scene.
    """

    name: str
    friction: float
    solref: tuple[float, float]
    solimp: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


#: The ground types in code order (a map stores the index).
#: Friction: rubber on dry rock ≈ 0.8–1.0, on gravel ≈ 0.6–0.7, on dry silt crust ≈ 0.6;
#: loose dry sand 0.5: a foot on sand is limited by the sand's shear failure, below the
#: internal friction of dry sand (tan of its ~30° angle of repose ≈ 0.58) and above the
#: 0.3–0.5 traction of tyres that sink into it (Bekker-Wong terramechanics, Wong, "Theory
#: of Ground Vehicles", ch. 2) — estimates, see module doc.
#: Softness: MuJoCo's default contact (solref 0.02, solimp 0.9 0.95 0.001) for rock, softer
#: towards sand by the impedance's width (0.003: a little more sinkage), at the default time
#: constant. Softer sand (0.08 s) with μ 0.4 made every quadruped of the mars team fall within
#: 130 s (seed 2; none fell with bedrock tiles, so the tiling itself is not the cause). At
#: 0.04 s MuJoCo's soft contact also softens friction: a loaded foot creeps. The hexapod fell
#: within 1-2 s walking across 8-12° sand in the tripod gait (0 of 6 upright; at 0.02 s, 6 of
#: 6), and on mars seed 2 it crept from rest (commanded 0) down a 9° sand flank, ran away at
#: 2 m/s and fell; so sand keeps its low friction and width, not the time constant.
GROUND_TYPES: tuple[GroundType, ...] = (
    GroundType("bedrock", 0.9, (0.02, 1.0), (0.9, 0.95, 0.001), (0.55, 0.5, 0.46, 1.0)),
    GroundType("gravel", 0.7, (0.025, 1.0), (0.9, 0.95, 0.002), (0.66, 0.6, 0.52, 1.0)),
    GroundType("gully_floor", 0.6, (0.03, 1.0), (0.9, 0.95, 0.002), (0.74, 0.68, 0.58, 1.0)),
    GroundType("loose_sand", 0.5, (0.02, 1.0), (0.9, 0.95, 0.003), (0.86, 0.78, 0.6, 1.0)),
)

GROUND_NAMES: tuple[str, ...] = tuple(g.name for g in GROUND_TYPES)
BEDROCK, GRAVEL, GULLY_FLOOR, LOOSE_SAND = range(4)


def ground_index(name: str) -> int:
    """The code of the ground type ``name``.

    Raises:
        ValueError: Unknown name; the message lists the known ones.
    """
    try:
        return GROUND_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown ground type {name!r}; expected one of: "
                         f"{', '.join(GROUND_NAMES)}") from None


@dataclass(frozen=True)
class GroundMap:
    """Ground type per square tile.

    Attributes:
        labels: (nty, ntx) type codes (indices into :data:`GROUND_TYPES`); row = y.
        tile: Tile edge, metres.
        origin: World (x, y) of tile ``[0, 0]``'s lower-left corner.
    """

    labels: np.ndarray
    tile: float
    origin: tuple[float, float]

    def __post_init__(self) -> None:
        lab = np.asarray(self.labels, dtype=np.int8)
        if lab.ndim != 2 or lab.size == 0:
            raise ValueError(f"labels: expected a non-empty 2-D array, got shape {lab.shape}")
        if lab.min() < 0 or lab.max() >= len(GROUND_TYPES):
            raise ValueError(f"labels: expected codes 0..{len(GROUND_TYPES) - 1}")
        object.__setattr__(self, "labels", lab)

    def tile_of(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(row, column) of the tile holding each point, clamped to the map."""
        nty, ntx = self.labels.shape
        ix = np.clip(np.floor((np.asarray(x, float) - self.origin[0]) / self.tile), 0, ntx - 1)
        iy = np.clip(np.floor((np.asarray(y, float) - self.origin[1]) / self.tile), 0, nty - 1)
        return iy.astype(np.int64), ix.astype(np.int64)

    def type_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Ground type code at world (x, y) (points outside take the nearest edge tile)."""
        iy, ix = self.tile_of(x, y)
        return self.labels[iy, ix]

    def friction_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Sliding friction of the ground at world (x, y)."""
        mu = np.array([g.friction for g in GROUND_TYPES])
        return mu[self.type_at(x, y)]

    def fractions(self) -> dict[str, float]:
        """Share of tiles of each type."""
        n = self.labels.size
        return {g.name: float((self.labels == i).sum()) / n for i, g in enumerate(GROUND_TYPES)}


def classify_terrain(grid: HeightGrid, tile: float, rng: np.random.Generator,
                     flat_zones: tuple[tuple[float, float, float], ...] = ()) -> GroundMap:
    """A plausible badlands ground map from the relief alone (the world's truth).

    Per tile: gully floors in low, gentle ground (drainage collects fines there), bedrock on
    steep or high ground (erosion strips the cover off ridges), loose sand on the moderate
    flanks below ridges (wind- and slope-deposited), gravel elsewhere; a little noise from
    ``rng`` mixes the borders. Tiles whose centre lies in a flat zone ``(x, y, radius)``
    are gravel (a landing zone is chosen where the ground is firm).

    Args:
        grid: The heights.
        tile: Tile edge, metres (a whole number of height samples is not required).
        rng: The world's stream for this map.
        flat_zones: Discs kept firm.
    """
    h = grid.heights
    res = grid.resolution
    gy, gx = np.gradient(h, res)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    # Height relative to the surroundings ~6 m across: negative in gullies, positive on ridges.
    rel = h - ndimage.uniform_filter(h, size=max(int(6.0 / res), 3), mode="nearest")
    x0, y0, x1, y1 = grid.bounds
    ntx = int(np.ceil((x1 - x0) / tile - 1e-9))
    nty = int(np.ceil((y1 - y0) / tile - 1e-9))
    k = tile / res
    iy = np.minimum((np.arange(h.shape[0]) / k).astype(int), nty - 1)
    ix = np.minimum((np.arange(h.shape[1]) / k).astype(int), ntx - 1)
    lab_idx = (iy[:, None] * ntx + ix[None, :]).ravel()
    cnt = np.bincount(lab_idx, minlength=nty * ntx)
    s = (np.bincount(lab_idx, slope.ravel(), nty * ntx) / cnt).reshape(nty, ntx)
    r = (np.bincount(lab_idx, rel.ravel(), nty * ntx) / cnt).reshape(nty, ntx)
    r = r / max(float(np.std(r)), 1e-6)
    noise = rng.standard_normal((nty, ntx))
    labels = np.full((nty, ntx), GRAVEL, np.int8)
    labels[(s + 3.0 * noise > 11.0) & (r < 0.8)] = LOOSE_SAND
    labels[(r < -0.6 + 0.3 * noise) & (s < 14.0)] = GULLY_FLOOR
    labels[(s > 20.0 + 3.0 * noise) | (r > 1.1 + 0.3 * noise)] = BEDROCK
    cy = y0 + (np.arange(nty) + 0.5) * tile
    cx = x0 + (np.arange(ntx) + 0.5) * tile
    for fx, fy, fr in flat_zones:
        labels[(cy[:, None] - fy) ** 2 + (cx[None, :] - fx) ** 2 <= fr * fr] = GRAVEL
    return GroundMap(labels, tile, (x0, y0))
