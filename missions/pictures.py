"""Pictures next to the JSON: ``fieldsim compare`` and ``fieldsim chaos`` also write a PNG.

Drawn with numpy into an RGB array and written by :func:`sim.recorder.encode_png` (numpy +
zlib): no plotting dependency, no display or GPU (rendering with Rerun's viewer needs both,
and compare and chaos run on headless workers), a few milliseconds per picture. Labels use a
5 x 7 pixel font drawn here. What each picture shows:

* ``compare.png``: t99 per planner and seed (a dot per seed, a bar at the median; a run that
  never reached 99 % is a hollow mark at the top), and the coverage curves of every run,
  coloured by planner;
* ``chaos.png``: per seed, each outcome the checker counts (green 0, red otherwise, with the
  count) and the time the replicas took to converge.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sim.recorder import encode_png

#: 5 x 7 glyphs, one string of 7 rows of 5 pixels each ("#" set).
_FONT_ROWS = {
    "0": ".###.#...##..###.#.###..##...#.###.", "1": "..#...##....#....#....#....#...###.",
    "2": ".###.#...#....#...#...#...#...#####", "3": "#####...#...#.....#.....##...#.###.",
    "4": "...#...##..#.#.#..#.#####...#....#.", "5": "#####.....####.....#....##...#.###.",
    "6": "..##..#...#....####.#...##...#.###.", "7": "#####....#...#...#...#....#....#...",
    "8": ".###.#...##...#.###.#...##...#.###.", "9": ".###.#...##...#.####....#...#..##..",
    "A": ".###.#...##...#######...##...##...#", "B": "####.#...##...#####.#...##...#####.",
    "C": ".###.#...##....#....#....#...#.###.", "D": "###..#..#.#...##...##...##..#.###..",
    "E": "######....#....####.#....#....#####", "F": "######....#....####.#....#....#....",
    "G": ".###.#...##....#.####...##...#.####", "H": "#...##...##...#######...##...##...#",
    "I": ".###...#....#....#....#....#...###.", "J": "..###...#....#....#....##..#..##...",
    "K": "#...##..#.#.#..##...#.#..#..#.#...#", "L": "#....#....#....#....#....#....#####",
    "M": "#...###.###.#.##.#.##...##...##...#", "N": "#...##...###..##.#.##..###...##...#",
    "O": ".###.#...##...##...##...##...#.###.", "P": "####.#...##...#####.#....#....#....",
    "Q": ".###.#...##...##...##.#.##..#..##.#", "R": "####.#...##...#####.#.#..#..#.#...#",
    "S": ".####.....#.....###.....#....#####.", "T": "#####..#....#....#....#....#....#..",
    "U": "#...##...##...##...##...##...#.###.", "V": "#...##...##...##...##...#.#.#...#..",
    "W": "#...##...##...##.#.##.#.##.#.#.#.#.", "X": "#...##...#.#.#...#...#.#.#...##...#",
    "Y": "#...##...##...#.#.#...#....#....#..", "Z": "#####....#...#...#...#...#....#####",
    ".": "..............................##...", ",": "......................##...##..#...",
    "-": "...............#####...............", "_": "..............................#####",
    "/": "....#....#...#...#...#...#....#....", "%": "##...##..#...#...#...#...#..##...##",
    ":": "......##...##.........##...##......", "(": "...#...#...#....#....#.....#.....#.",
    ")": ".#.....#.....#....#....#...#...#...", "=": "..........#####.....#####..........",
    " ": "...................................", "+": ".......#....#..#####..#....#.......",
    ">": ".#.....#.....#.....#...#...#...#...", "<": "...#...#...#...#.....#.....#.....#.",
    "'": "..#....#....#......................",
}
_FONT = {c: np.array([[ch == "#" for ch in rows[i * 5:(i + 1) * 5].ljust(5, ".")] for i in range(7)])
         for c, rows in _FONT_ROWS.items()}

#: One colour per planner (the paper's first), then a cycle.
PLANNER_COLORS = {"paper": (230, 90, 60), "greedy": (70, 140, 230), "nearest": (90, 190, 110),
                  "uncoordinated": (200, 160, 40), "oracle": (160, 100, 220)}
_CYCLE = [(230, 90, 60), (70, 140, 230), (90, 190, 110), (200, 160, 40), (160, 100, 220), (80, 200, 200)]
BG, FG, GRID, MUTED = (255, 255, 255), (30, 30, 30), (225, 225, 225), (120, 120, 120)


class Canvas:
    """An RGB picture to draw on (pixel (0, 0) top left)."""

    def __init__(self, width: int, height: int, bg=BG) -> None:
        self.img = np.empty((height, width, 3), np.uint8)
        self.img[:] = bg

    @property
    def size(self) -> tuple[int, int]:
        return self.img.shape[1], self.img.shape[0]

    def rect(self, x0: float, y0: float, x1: float, y1: float, color) -> None:
        h, w = self.img.shape[:2]
        a, b = sorted((int(round(x0)), int(round(x1))))
        c, d = sorted((int(round(y0)), int(round(y1))))
        self.img[max(c, 0):min(d + 1, h), max(a, 0):min(b + 1, w)] = color

    def dot(self, x: float, y: float, r: float, color, hollow: bool = False) -> None:
        h, w = self.img.shape[:2]
        ri = int(math.ceil(r))
        ys, xs = np.mgrid[-ri:ri + 1, -ri:ri + 1]
        d2 = xs * xs + ys * ys
        m = d2 <= r * r
        if hollow:
            m &= d2 >= (r - 1.6) ** 2
        px, py = xs[m] + int(round(x)), ys[m] + int(round(y))
        ok = (px >= 0) & (px < w) & (py >= 0) & (py < h)
        self.img[py[ok], px[ok]] = color

    def line(self, pts: np.ndarray, color, width: float = 1.5) -> None:
        """A polyline through (N, 2) pixel points."""
        pts = np.asarray(pts, float)
        for (xa, ya), (xb, yb) in zip(pts[:-1], pts[1:], strict=True):
            n = int(max(abs(xb - xa), abs(yb - ya))) + 1
            for s in np.linspace(0.0, 1.0, n + 1):
                self.dot(xa + s * (xb - xa), ya + s * (yb - ya), width / 2, color)

    def text(self, x: float, y: float, s: str, color=FG, scale: int = 2, anchor: str = "left") -> None:
        """Text in the 5 x 7 font; ``anchor`` ``left``, ``center`` or ``right`` of x, top at y."""
        width = len(s) * 6 * scale
        x0 = int(round(x - (width / 2 if anchor == "center" else width if anchor == "right" else 0)))
        h, w = self.img.shape[:2]
        for i, ch in enumerate(s):
            g = _FONT.get(ch.upper(), _FONT[" "])
            big = np.kron(g, np.ones((scale, scale), bool))
            ys, xs = np.nonzero(big)
            px, py = xs + x0 + i * 6 * scale, ys + int(round(y))
            ok = (px >= 0) & (px < w) & (py >= 0) & (py < h)
            self.img[py[ok], px[ok]] = color

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(encode_png(self.img))
        return p


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """Round tick values covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        hi = lo + 1.0
    raw = (hi - lo) / max(n, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=10 * mag)
    start = math.floor(lo / step) * step
    return [round(start + k * step, 10) for k in range(int(math.ceil((hi - start) / step)) + 1)]


class Axes:
    """A plot area of a canvas with data → pixel mapping, grid, ticks and labels."""

    def __init__(self, cv: Canvas, box: tuple[int, int, int, int], x: tuple[float, float],
                 y: tuple[float, float], title: str, xlabel: str, ylabel: str,
                 xticks: list[float] | None = None, yticks: list[float] | None = None,
                 xfmt=lambda v: f"{v:g}", yfmt=lambda v: f"{v:g}") -> None:
        self.cv, self.box = cv, box
        self.yt = yticks if yticks is not None else nice_ticks(*y)
        self.x = x
        self.y = (min(y[0], self.yt[0]), max(y[1], self.yt[-1]))
        x0, y0, x1, y1 = box
        cv.text((x0 + x1) / 2, y0 - 34, title, FG, 2, "center")
        for v in self.yt:
            py = self.py(v)
            cv.rect(x0, py, x1, py, GRID)
            cv.text(x0 - 8, py - 7, yfmt(v), MUTED, 2, "right")
        for v in xticks if xticks is not None else nice_ticks(*x):
            if x[0] - 1e-9 <= v <= x[1] + 1e-9:
                px = self.px(v)
                cv.rect(px, y1, px, y1 + 5, MUTED)
                cv.text(px, y1 + 10, xfmt(v), MUTED, 2, "center")
        cv.rect(x0, y1, x1, y1, FG)
        cv.rect(x0, y0, x0, y1, FG)
        cv.text((x0 + x1) / 2, y1 + 32, xlabel, FG, 2, "center")
        cv.text(x0, y0 - 16, ylabel, MUTED, 1, "left")

    def px(self, v: float) -> float:
        x0, _, x1, _ = self.box
        return x0 + (v - self.x[0]) / max(self.x[1] - self.x[0], 1e-12) * (x1 - x0)

    def py(self, v: float) -> float:
        _, y0, _, y1 = self.box
        return y1 - (v - self.y[0]) / max(self.y[1] - self.y[0], 1e-12) * (y1 - y0)


def planner_color(name: str, i: int = 0) -> tuple[int, int, int]:
    return PLANNER_COLORS.get(name, _CYCLE[i % len(_CYCLE)])


def compare_picture(report: dict, path: str | Path) -> Path:
    """t99 per planner and seed, and every run's coverage curve, from ``compare.json``."""
    planners = list(report.get("planners", {}))
    cv = Canvas(1400, 560)
    cv.text(700, 12, f"fieldsim compare: {report.get('mission', '')}, seeds {report.get('seeds', '')}",
            FG, 2, "center")
    # Left: t99 per planner, a dot per seed and a bar at the median.
    t99 = {p: [r.get("coverage", {}).get("t99_s") for r in report["planners"][p]["runs"]] for p in planners}
    vals = [v / 60 for vs in t99.values() for v in vs if v is not None]
    durs = [r.get("sim_s") or 0 for p in planners for r in report["planners"][p]["runs"]]
    top = max(vals + [max(durs or [0]) / 60, 1.0])
    ax = Axes(cv, (90, 90, 560, 460), (-0.5, max(len(planners), 1) - 0.5), (0.0, top * 1.05),
              "time to 99 % coverage (t99) per seed", "planner", "minutes", xticks=[])
    for i, p in enumerate(planners):
        c = planner_color(p, i)
        x = ax.px(i)
        ok = [v / 60 for v in t99[p] if v is not None]
        n = len(t99[p])
        for k, v in enumerate(t99[p]):
            dx = (k - (n - 1) / 2) * min(10, 60 / max(n, 1))
            if v is None:
                cv.dot(x + dx, ax.py(top * 1.02), 6, c, hollow=True)
            else:
                cv.dot(x + dx, ax.py(v / 60), 6, c)
        if ok:
            med = float(np.median(ok))
            cv.rect(x - 34, ax.py(med) - 1, x + 34, ax.py(med) + 1, FG)
            cv.text(x + 38, ax.py(med) - 7, f"{med:.0f}", FG, 2)
        cv.text(x, 468, p, c, 2, "center")
    cv.text(90, 512, "hollow: 99 % not reached; bar: median", MUTED, 2)
    # Right: coverage curves.
    tmax = max([c[-1][0] for p in planners for r in report["planners"][p]["runs"]
                if (c := r.get("coverage", {}).get("curve"))] + [60.0]) / 60
    ax2 = Axes(cv, (720, 90, 1360, 460), (0.0, tmax), (0.0, 100.0), "coverage of every run",
               "sim time, minutes", "coverage %", yticks=[0, 25, 50, 75, 90, 99, 100][::1][:5] + [100])
    for i, p in enumerate(planners):
        c = planner_color(p, i)
        for r in report["planners"][p]["runs"]:
            curve = r.get("coverage", {}).get("curve")
            if curve:
                a = np.asarray(curve, float)
                cv.line(np.column_stack([[ax2.px(t / 60) for t in a[:, 0]], [ax2.py(100 * v) for v in a[:, 1]]]),
                        c, 2.0)
        cv.rect(1200, 380 - 22 * i, 1220, 384 - 22 * i, c)
        cv.text(1228, 375 - 22 * i, p, c, 2)
    return cv.save(path)


#: The outcomes the chaos table shows, in order (bad when non-zero).
CHAOS_KEYS = ("lost", "unsynced_at_loss", "unexpected", "double_owned", "done_twice", "regressed",
              "crashes", "rejected_messages")


def chaos_picture(report: dict, path: str | Path) -> Path:
    """Per seed: each outcome count (green 0, red otherwise) and the convergence time."""
    runs = report.get("runs", [])
    n = max(len(runs), 1)
    row_h = 26
    h = 150 + row_h * n + 60
    cv = Canvas(1400, max(h, 300))
    cv.text(700, 12, f"fieldsim chaos: {report.get('mission', '')}, {len(runs)} seeds", FG, 2, "center")
    x0, y0, cw = 110, 110, 92
    for j, k in enumerate(CHAOS_KEYS):
        cv.text(x0 + j * cw + cw / 2, y0 - 42 + (j % 2) * 16, k.replace("_", " "), FG, 1, "center")
    cv.text(x0 - 10, y0 - 20, "seed", FG, 2, "right")
    worst = 1.0
    for r in runs:
        if r.get("converge_s") is not None:
            worst = max(worst, float(r["converge_s"]))
    bx0, bx1 = x0 + len(CHAOS_KEYS) * cw + 40, 1360
    cv.text((bx0 + bx1) / 2, y0 - 42, "converge s (grey: never)", FG, 2, "center")
    for i, r in enumerate(runs):
        y = y0 + i * row_h
        cv.text(x0 - 10, y + 5, str(r.get("seed")), FG, 2, "right")
        for j, k in enumerate(CHAOS_KEYS):
            v = r.get(k)
            bad = bool(v) and k not in ("rejected_messages", "unsynced_at_loss")
            col = (215, 70, 60) if bad else ((245, 200, 90) if v else (110, 190, 120))
            cv.rect(x0 + j * cw + 2, y + 1, x0 + (j + 1) * cw - 2, y + row_h - 3, col)
            cv.text(x0 + j * cw + cw / 2, y + 5, "-" if v is None else str(v), (255, 255, 255), 2, "center")
        c = r.get("converge_s")
        if c is None:
            cv.rect(bx0, y + 4, bx1, y + row_h - 6, (200, 200, 200))
        else:
            cv.rect(bx0, y + 4, bx0 + (bx1 - bx0 - 70) * float(c) / worst, y + row_h - 6, (90, 140, 220))
            cv.text(bx0 + (bx1 - bx0 - 70) * float(c) / worst + 6, y + 5, f"{float(c):.0f}", FG, 2)
    tot = report.get("totals", {})
    cv.text(x0, y0 + n * row_h + 20, "totals: " + ", ".join(f"{k} {tot.get(k)}" for k in
                                                            ("lost", "unexpected", "double_owned",
                                                             "regressed", "crashes", "not_converged")),
            FG, 2)
    return cv.save(path)
