"""Mission figures: coverage over time, coverage times, the sweep bound, deposit IoU, tables.

Coverage is measured from what the robots actually observed (their own sensor hits), not
from what they were told, on a grid of the mapping cell size inside the arena polygon.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from autonomy.mapping import points_in_polygon

__all__ = [
    "format_table", "iou", "points_in_polygon", "polygon_area", "sweep_bound_s",
    "time_to_fraction",
]


def polygon_area(poly: np.ndarray) -> float:
    """Shoelace area of a simple polygon (N, 2)."""
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


def sweep_bound_s(area_m2: float, ranges_m: Sequence[float], speeds: Sequence[float]) -> float:
    """Lower bound on coverage time: ``A / Σ 2 r_i v_i`` (docs/design.md §6.2)."""
    rate = sum(2.0 * r * v for r, v in zip(ranges_m, speeds, strict=True))
    return float(area_m2 / rate) if rate > 0 else float("inf")


def time_to_fraction(curve: Sequence[tuple[float, float]], fraction: float) -> float | None:
    """First time the coverage curve reaches ``fraction`` (linear between samples)."""
    prev_t, prev_f = None, None
    for t, f in curve:
        if f >= fraction:
            if prev_t is None or f == prev_f:
                return float(t)
            return float(prev_t + (fraction - prev_f) * (t - prev_t) / (f - prev_f))
        prev_t, prev_f = t, f
    return None


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def format_table(rows: list[list[str]], header: list[str]) -> str:
    """A plain fixed-width text table."""
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows, strict=True)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(out)
