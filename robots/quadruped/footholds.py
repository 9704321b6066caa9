"""Where a foot may land: ground height plus the rocks that stand out of it.

The trot's landing points come from the Raibert rule; on bare ground the heightfield gives
their height. Rocks are separate geoms, so a heightfield-only query lands a foot on a rock's
top or flank unawares — every fall traced in ESRIC runs (docs/design.md §4.5) began so.
A real quadruped sees the ground round its feet with its body depth cameras and picks
footholds off rock edges; :class:`FootholdField` is that foot-level knowledge: it moves a
landing point that falls on a rock to the nearest free ground (within the step limit the
caller allows) and tells how high a swing must lift to clear the rocks on its way.

``robots`` does not import ``worlds``: the scene hands the rocks over as plain discs.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

HeightFn = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: Directions tried (besides straight away from the rock) when a landing point must move.
_DIRS = np.stack([np.cos(np.linspace(0, 2 * math.pi, 16, endpoint=False)),
                  np.sin(np.linspace(0, 2 * math.pi, 16, endpoint=False))])
#: Where a foot's footprint is probed for a step edge (times its radius): the centre and two
#: rings of 8 (a one-cell ramp between two levels fits no plane through both rings).
_RING = np.concatenate([np.zeros((2, 1)), 0.5 * _DIRS[:, ::2], _DIRS[:, ::2]], axis=1)
_NRING = _RING.shape[1]
#: The probe's plane fit: residuals = _RING_RESID @ heights (heights minus their best plane).
_RING_A = np.stack([np.ones(_NRING), _RING[0], _RING[1]], axis=1)
_RING_RESID = np.eye(_NRING) - _RING_A @ np.linalg.pinv(_RING_A)
#: Distances (times the probe radius) a landing point on a step edge is moved by, nearest first.
_EDGE_SHIFTS = (0.6, 1.0, 1.4, 1.8, 2.2)


class FootholdField:
    """Ground height with rock keep-out discs, for foothold selection.

    Callable like a height function (``field(x, y)`` is the bare ground height), so
    controllers that only need heights take it unchanged.

    Args:
        height_fn: Bare ground height ``z = f(x, y)``, vectorized.
        rocks: (N, 4) rocks as sphere centre (x, y, z) and radius.
        margin: Clearance kept between a foot's edge and a rock's outline, m. A foot on a
            flank slides off; one landing a few centimetres clear stands.
        cell: Bucket size of the spatial index, m.
    """

    def __init__(self, height_fn: HeightFn, rocks: np.ndarray | None = None,
                 margin: float = 0.04, cell: float = 1.0) -> None:
        self.height_fn = height_fn
        self.rocks = np.zeros((0, 4)) if rocks is None else np.asarray(rocks, float).reshape(-1, 4)
        self.margin = margin
        self.cell = cell
        # Rock outline radius in plan view: the sphere's widest circle if its centre is above
        # the ground, else the circle where it meets the ground.
        ground = (np.asarray(height_fn(self.rocks[:, 0], self.rocks[:, 1]), float)
                  if len(self.rocks) else np.zeros(0))
        below = np.maximum(ground - self.rocks[:, 2], 0.0)
        self.outline = np.sqrt(np.maximum(self.rocks[:, 3] ** 2 - below**2, 0.0))
        self.top = self.rocks[:, 2] + self.rocks[:, 3]
        self._reach = float(self.outline.max()) if len(self.rocks) else 0.0
        self._buckets: dict[tuple[int, int], list[int]] = {}
        for i, (x, y) in enumerate(self.rocks[:, :2]):
            key = (int(math.floor(x / cell)), int(math.floor(y / cell)))
            self._buckets.setdefault(key, []).append(i)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bare ground height at (x, y)."""
        return self.height_fn(x, y)

    def near(self, xy: np.ndarray, radius: float) -> np.ndarray:
        """Indices of rocks whose outline may come within ``radius`` of any point in xy (2, K)."""
        if not self._buckets:
            return np.zeros(0, int)
        reach = radius + self._reach
        cell = self.cell
        # On Python floats: a numpy call on four points costs more than its arithmetic (the
        # same IEEE operations, so the same buckets; tested against the numpy original).
        xs, ys = xy.tolist()
        i0, i1 = math.floor((min(xs) - reach) / cell), math.floor((max(xs) + reach) / cell)
        j0, j1 = math.floor((min(ys) - reach) / cell), math.floor((max(ys) + reach) / cell)
        get = self._buckets.get
        out: list[int] = []
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                b = get((i, j))
                if b:
                    out.extend(b)
        return np.asarray(out, int) if out else np.zeros(0, int)

    def _blocked(self, p: np.ndarray, idx: np.ndarray, foot_r: float) -> bool:
        d = np.hypot(self.rocks[idx, 0] - p[0], self.rocks[idx, 1] - p[1])
        return bool(np.any(d < self.outline[idx] + foot_r + self.margin))

    def place(self, lxy: np.ndarray, foot_r: float, anchor: np.ndarray,
              max_shift: float) -> np.ndarray:
        """Landing points moved off rocks.

        Args:
            lxy: (2, 4) desired landing points (changed in place and returned).
            foot_r: Foot radius, m.
            anchor: (2, 4) points the moved foothold must stay within ``max_shift`` of (the
                nominal foot under the hip): the leg's reach.
            max_shift: Largest distance from ``anchor``, m.

        A point on a rock goes to the nearest free point among straight away from the rock
        and 16 directions at the distance that clears it; if none is free within reach it
        stays (the landing height then comes from the rock, see :meth:`height`).
        """
        idx = self.near(lxy, foot_r + self.margin)
        if len(idx) == 0:
            return lxy
        rk = self.rocks[idx]
        keep = self.outline[idx] + foot_r + self.margin
        for leg in range(lxy.shape[1]):
            p = lxy[:, leg]
            d = np.hypot(rk[:, 0] - p[0], rk[:, 1] - p[1])
            hit = np.flatnonzero(d < keep)
            if len(hit) == 0:
                continue
            k = hit[np.argmax(keep[hit] - d[hit])]  # the rock it is deepest in
            c = rk[k, :2]
            away = p - c
            n = float(np.hypot(*away))
            away = away / n if n > 1e-6 else _DIRS[:, 0]
            # Candidates: just outside the worst rock, along `away` first, then round it.
            dirs = np.concatenate([away[:, None], _DIRS], axis=1)
            cand = c[:, None] + dirs * (keep[k] + 1e-3)
            a = anchor[:, leg]
            best, best_d = None, math.inf
            for m in range(cand.shape[1]):
                q = cand[:, m]
                if math.hypot(q[0] - a[0], q[1] - a[1]) > max_shift:
                    continue
                dq = math.hypot(q[0] - p[0], q[1] - p[1])
                if dq < best_d and not self._blocked(q, idx, foot_r):
                    best, best_d = q, dq
            if best is not None:
                lxy[:, leg] = best
        return lxy

    def edge_residual(self, lxy: np.ndarray, radius: float) -> np.ndarray:
        """How far the bare ground within ``radius`` of each point (2, K) departs from a
        plane, m (K,): the largest residual of a plane fitted to the height at the point
        and on two rings of 8 round it (``radius`` and half of it). A step edge reads about a third of the step's rise; a slope or a
        gentle undulation reads ~0."""
        x = lxy[0][:, None] + radius * _RING[0]
        y = lxy[1][:, None] + radius * _RING[1]
        h = np.asarray(self.height_fn(x.ravel(), y.ravel()), float).reshape(-1, _NRING)
        return np.abs(h @ _RING_RESID.T).max(axis=1)

    def off_edges(self, lxy: np.ndarray, foot_r: float, anchor: np.ndarray, max_shift: float,
                  margin: float, max_residual: float, keep: np.ndarray | None = None
                  ) -> np.ndarray:
        """Landing points moved off step edges of the bare ground (and kept off rocks).

        A foot sphere that comes down on a heightfield's step edge is wedged between the
        edge cells' prisms and held there with kilonewtons (ANYmal on 10 cm steps:
        trapped 5 s at 20-28 kN, then the body rolled over). A point whose footprint
        (``foot_r + margin`` round it) is not flat to ``max_residual`` goes to the nearest
        flat point among 16 directions at a few distances, within ``max_shift`` of
        ``anchor``; if none is, it stays.

        Args:
            lxy: (2, 4) landing points (changed in place and returned).
            foot_r: Foot radius, m.
            anchor: (2, 4) the nominal feet under the hips (the leg's reach is measured
                from here).
            max_shift: Largest distance from ``anchor``, m.
            margin: Clearance between the foot's edge and a step edge, m.
            max_residual: Largest departure from a plane that counts as flat, m.
            keep: (2, 4) where this swing's landing point was moved to before (NaN: not
                moved). It stays there while it is within the candidates' reach of the new
                point and of the hip: a landing point re-placed as the Raibert point drifts
                otherwise flipped between the upper and the lower side of a step mid-swing,
                and the foot was dragged into the step's face (ANYmal, 10 cm steps).

        Returns:
            ``lxy``; the legs moved (or kept) are those whose point differs from the input.
        """
        r = foot_r + margin
        reach = _EDGE_SHIFTS[-1] * r
        bad = self.edge_residual(lxy, r) > max_residual
        if keep is not None:
            for leg in np.flatnonzero(np.isfinite(keep[0])).tolist():
                q, p, a = keep[:, leg], lxy[:, leg], anchor[:, leg]
                if (math.hypot(q[0] - p[0], q[1] - p[1]) <= reach
                        and math.hypot(q[0] - a[0], q[1] - a[1]) <= max_shift):
                    lxy[:, leg] = q
                    bad[leg] = False
        for leg in np.flatnonzero(bad).tolist():
            p = lxy[:, leg]
            a = anchor[:, leg]
            cands = [p[:, None] + _DIRS * (k * r) for k in _EDGE_SHIFTS]
            cand = np.concatenate(cands, axis=1)
            ok = np.hypot(cand[0] - a[0], cand[1] - a[1]) <= max_shift
            cand = cand[:, ok]
            if cand.shape[1] == 0:
                continue
            flat = self.edge_residual(cand, r) <= max_residual
            for m in np.flatnonzero(flat).tolist():  # nearest first (the shifts ascend)
                q = cand[:, m]
                idx = self.near(q[:, None], foot_r + self.margin)
                if len(idx) == 0 or not self._blocked(q, idx, foot_r):
                    lxy[:, leg] = q
                    break
        return lxy

    def height(self, lxy: np.ndarray, foot_r: float) -> np.ndarray:
        """Height of a foot's centre resting at (x, y): on the ground or on a rock's top."""
        z = np.asarray(self.height_fn(lxy[0], lxy[1]), float) + foot_r
        idx = self.near(lxy, foot_r)
        if len(idx):
            rk = self.rocks[idx]
            # A ball of radius foot_r on a sphere of radius R: centre on the sphere R + r.
            dx = lxy[0][None, :] - rk[:, 0:1]
            dy = lxy[1][None, :] - rk[:, 1:2]
            rr = (rk[:, 3:4] + foot_r) ** 2 - dx * dx - dy * dy
            on = rk[:, 2:3] + np.sqrt(np.maximum(rr, 0.0))
            on = np.where(rr > 0, on, -np.inf)
            z = np.maximum(z, on.max(axis=0))
        return z

    def clearance(self, a: np.ndarray, b: np.ndarray, foot_r: float) -> np.ndarray:
        """Highest rock top (plus the foot radius) within reach of each segment a→b (2, 4).

        -inf where no rock is near. A swing lifts above this so the toe does not stub.
        """
        out = np.full(a.shape[1], -np.inf)
        pts = np.concatenate([a, b], axis=1)
        idx = self.near(pts, foot_r + self.margin)
        if len(idx) == 0:
            return out
        rk = self.rocks[idx]
        keep = self.outline[idx] + foot_r + self.margin
        for leg in range(a.shape[1]):
            p, q = a[:, leg], b[:, leg]
            seg = q - p
            L2 = float(seg @ seg)
            rel = rk[:, :2] - p
            u = np.clip((rel @ seg) / L2, 0.0, 1.0) if L2 > 1e-12 else np.zeros(len(rk))
            closest = p + u[:, None] * seg
            d = np.hypot(*(rk[:, :2] - closest).T)
            hit = d < keep
            if np.any(hit):
                out[leg] = float(self.top[idx][hit].max()) + foot_r
        return out
