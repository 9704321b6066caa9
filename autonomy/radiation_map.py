"""Radiation mapping on the robot and at mission control: dose tracks, maps, sources.

A robot's dosimeter hands each observation the counts since the last one and the counting
time (``Observation.dose``). :class:`DoseTrack` sums them per cell of a coarse grid, with
the time-weighted mean position of the readings in the cell; every ``batch_s`` the cells
that changed go to mission control as a result (through the outbox, so nothing is lost in
a dead zone). Mission control adds the batches of every robot into the team's
:class:`DoseMap` (sums: the merge is exact whatever the order) and locates the sources
(:func:`locate_sources`): a least-squares fit of an inverse-square point source plus
background to the cells round each hot spot.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

#: Result kind of a dose-track batch and of a dwell reading at a radiation-mapping task.
TRACK_KIND = "dose_track"
POINT_KIND = "dose_point"


@dataclass(frozen=True)
class RadiationConfig:
    """Radiation mapping settings of a robot.

    Attributes:
        sensitivity: The dosimeter's counts per second per µSv/h.
        cell_m: Cell of the dose track and the team's map.
        batch_s: How often the track's changed cells go to mission control.
        survey_spacing_m: Spacing of the radiation-mapping task lattice.
        dwell_s: Counting time at a radiation-mapping task.
        alarm_usv_h: A dwell reading above this is urgent (with an image for the operator).
    """

    sensitivity: float = 3.0
    cell_m: float = 1.0
    batch_s: float = 60.0
    survey_spacing_m: float = 3.0
    dwell_s: float = 10.0
    alarm_usv_h: float = 20.0


class DoseMap:
    """Counts, counting time and time-weighted position sums per cell.

    Args:
        bounds: (xmin, ymin, xmax, ymax).
        cell: Cell size, metres.
    """

    def __init__(self, bounds: tuple[float, float, float, float], cell: float) -> None:
        self.origin = (float(bounds[0]), float(bounds[1]))
        self.cell = float(cell)
        nx = max(int(math.ceil((bounds[2] - bounds[0]) / cell)), 1)
        ny = max(int(math.ceil((bounds[3] - bounds[1]) / cell)), 1)
        self.counts = np.zeros((ny, nx))
        self.seconds = np.zeros((ny, nx))
        self.sx = np.zeros((ny, nx))
        self.sy = np.zeros((ny, nx))

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """(iy, ix) of (x, y), or None outside."""
        ix = int((x - self.origin[0]) // self.cell)
        iy = int((y - self.origin[1]) // self.cell)
        ny, nx = self.counts.shape
        return (iy, ix) if 0 <= ix < nx and 0 <= iy < ny else None

    def add(self, x: float, y: float, counts: float, seconds: float) -> tuple[int, int] | None:
        """Add a reading taken at (x, y)."""
        c = self.cell_of(x, y)
        if c is not None and seconds > 0:
            self.counts[c] += counts
            self.seconds[c] += seconds
            self.sx[c] += x * seconds
            self.sy[c] += y * seconds
        return c

    def add_cell(self, iy: int, ix: int, counts: float, seconds: float, sx: float, sy: float
                 ) -> None:
        """Add a cell's sums (a batch row)."""
        ny, nx = self.counts.shape
        if 0 <= iy < ny and 0 <= ix < nx:
            self.counts[iy, ix] += counts
            self.seconds[iy, ix] += seconds
            self.sx[iy, ix] += sx
            self.sy[iy, ix] += sy

    def visited(self) -> np.ndarray:
        """Cells with counting time."""
        return self.seconds > 0

    def rates(self, sensitivity: float) -> np.ndarray:
        """Dose-rate estimate per cell (µSv/h), NaN where unvisited."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.seconds > 0, self.counts / (sensitivity * self.seconds), np.nan)

    def mean_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Time-weighted mean (x, y) of the readings per cell (NaN where unvisited)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.sx / self.seconds, self.sy / self.seconds


class DoseTrack:
    """A robot's own dose readings, per cell, and what changed since the last batch."""

    def __init__(self, config: RadiationConfig, bounds: tuple[float, float, float, float]) -> None:
        self.config = config
        self.map = DoseMap(bounds, config.cell_m)
        self._sent = DoseMap(bounds, config.cell_m)
        self._changed: set[tuple[int, int]] = set()
        self.next_batch = config.batch_s

    def add(self, x: float, y: float, counts: int, seconds: float) -> None:
        """One reading of the dosimeter."""
        c = self.map.add(x, y, counts, seconds)
        if c is not None and seconds > 0:
            self._changed.add(c)

    def batch(self, now: float, robot: str) -> bytes | None:
        """The changed cells as a result payload when a batch is due (else None)."""
        if now < self.next_batch or not self._changed:
            return None
        self.next_batch = now + self.config.batch_s
        rows = []
        m, s = self.map, self._sent
        for iy, ix in sorted(self._changed):
            d = [m.counts[iy, ix] - s.counts[iy, ix], m.seconds[iy, ix] - s.seconds[iy, ix],
                 m.sx[iy, ix] - s.sx[iy, ix], m.sy[iy, ix] - s.sy[iy, ix]]
            s.add_cell(iy, ix, *d)
            rows.append([iy, ix, round(d[0]), round(d[1], 3), round(d[2], 3), round(d[3], 3)])
        self._changed.clear()
        return json.dumps({"kind": TRACK_KIND, "by": robot, "t": round(now, 2),
                           "k": self.config.sensitivity, "cell": m.cell, "origin": list(m.origin), "rows": rows}).encode()


@dataclass(frozen=True)
class LocatedSource:
    """A source found in a dose map: position (m), strength Γ·A (µSv·m²/h), fitted background."""

    x: float
    y: float
    strength: float
    background: float
    cells: int


def locate_sources(dmap: DoseMap, sensitivity: float, *, hot_factor: float = 10.0,
                   min_sep_m: float = 3.0, fit_radius_m: float = 4.0, z_rel: float = 0.0,
                   same_side: callable | None = None) -> list[LocatedSource]:
    """Sources in a dose map: each hot spot (a cell at least ``hot_factor`` × the median
    rate, the highest within ``min_sep_m``) is fitted with ``b + S / (r² + z²)`` to the
    cells within ``fit_radius_m`` (Poisson-weighted least squares on the counts, at the
    readings' mean positions). ``same_side(a, b)``, when given, keeps only cells the
    straight line to the hot spot reaches without a wall (walls would bend the fit).
    """
    rates = dmap.rates(sensitivity)
    vis = dmap.visited() & (dmap.seconds >= 1.0)
    if not vis.any():
        return []
    mx, my = dmap.mean_positions()
    med = float(np.nanmedian(rates[vis]))
    hot = np.argwhere(vis & (rates >= hot_factor * max(med, 1e-6)))
    order = sorted(hot.tolist(), key=lambda c: -rates[c[0], c[1]])
    peaks: list[tuple[float, float]] = []
    for iy, ix in order:
        p = (float(mx[iy, ix]), float(my[iy, ix]))
        if all(math.dist(p, q) >= min_sep_m for q in peaks):
            peaks.append(p)
    out = []
    iys, ixs = np.nonzero(vis)
    px, py = mx[iys, ixs], my[iys, ixs]
    cnt, sec = dmap.counts[iys, ixs], dmap.seconds[iys, ixs]
    for p in peaks:
        near = np.hypot(px - p[0], py - p[1]) <= fit_radius_m
        if same_side is not None:
            near &= np.array([same_side(p, (a, b)) for a, b in zip(px, py, strict=True)])
        if near.sum() < 4:
            continue
        x_, y_, c_, s_ = px[near], py[near], cnt[near], sec[near]
        r0 = float(np.max(c_ / (sensitivity * s_)))

        def resid(th, x_=x_, y_=y_, c_=c_, s_=s_):
            sx, sy, log_s, log_b = th
            r2 = np.maximum((x_ - sx) ** 2 + (y_ - sy) ** 2 + z_rel**2, 0.09)
            # Clipped: a wild step of the solver must not overflow the exponentials.
            mu = sensitivity * s_ * (np.exp(np.clip(log_b, -30.0, 30.0))
                                     + np.exp(np.clip(log_s, -30.0, 30.0)) / r2)
            return (c_ - mu) / np.sqrt(mu + 1.0)

        fit = least_squares(resid, [p[0], p[1], math.log(max(r0, 1e-3)), math.log(max(med, 1e-3))],
                            method="lm", max_nfev=400)
        sx, sy, log_s, log_b = fit.x
        out.append(LocatedSource(float(sx), float(sy), float(np.exp(np.clip(log_s, -30, 30))),
                                 float(np.exp(np.clip(log_b, -30, 30))), int(near.sum())))
    return out
