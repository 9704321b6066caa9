"""``fieldsim sweep``: a grid over scenario fields × seeds, run on an engine.

``--grid planner.depth=1,2,3,4 --grid planner.period_s=1,2 --seeds 1-5`` is 4 × 2 grid points
× 5 seeds = 40 runs. Each value is a ``--set`` value (YAML), and every grid point is validated
through :func:`missions.scenario.load_scenario` before any run starts, so a bad field is the
usual one-line error (exit 2). Runs go to the engine (``missions/engines.py``); a run that
fails is a row with its ``error``, never the end of the sweep. ``sweep.json`` has one row per
grid point × seed (sorted by point, then seed — never by completion order) and, per grid
point, the median / min / max of each figure over its seeds.
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

import yaml

# The key figures of a run, in table order; timing figures last (they are not results: they
# differ from run to run and engine to engine, everything else is a function of the inputs).
FIGURES = ("t99_s", "t95_s", "coverage_final", "falls", "slips", "t80_science_s", "lost",
           "double_owned", "rocks_analysed", "fixtures_verified", "queued_at_end",
           "source_error_max_m", "floor_mapped")
TIMING = ("real_time_factor", "wall_s")


def split_values(text: str) -> list[str]:
    """``1,2,[3,4],'a,b'`` → ``['1', '2', '[3,4]', "'a,b'"]``: commas inside brackets, braces
    or quotes do not split."""
    out, cur, depth, quote = [], [], 0, ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_grid(specs: list[str]) -> list[tuple[str, list[str]]]:
    """``["planner.depth=1,2"]`` → ``[("planner.depth", ["1", "2"])]``.

    Raises:
        ValueError: Not ``KEY=V1,V2,...``, an empty value, a key given twice, or ``seed``
            (the seeds are ``--seeds``).
    """
    grid: list[tuple[str, list[str]]] = []
    seen: set[str] = set()
    for spec in specs:
        key, eq, values = spec.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ValueError(f"--grid {spec!r}: expected KEY=V1,V2,..., e.g. planner.depth=1,2,3")
        if key == "seed":
            raise ValueError("--grid seed: give the seeds with --seeds, e.g. --seeds 1-5")
        if key in seen:
            raise ValueError(f"--grid {key}: given twice; list all its values in one --grid")
        vals = split_values(values)
        if any(not v for v in vals):
            raise ValueError(f"--grid {key}: expected comma-separated values, got {values!r}")
        seen.add(key)
        grid.append((key, vals))
    return grid


def points(grid: list[tuple[str, list[str]]]) -> list[list[tuple[str, str]]]:
    """The grid's points (its product, first key slowest), each a list of (key, value text)."""
    keys = [k for k, _ in grid]
    return [list(zip(keys, combo, strict=True))
            for combo in itertools.product(*(vals for _, vals in grid))]


def _value(text: str):
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def point_label(point: list[tuple[str, str]]) -> str:
    return " ".join(f"{k}={v}" for k, v in point) or "(base scenario)"


def run_point(mission: str, overrides: list[str], seed: int, duration: float | None,
              stop: float | None) -> dict:
    """One run of a sweep, in a worker: the key figures of the scenario with ``overrides``
    and ``seed``. Raises what the run raises (the engine reports it)."""
    from missions.runner import RunOptions, run_scenario
    from missions.scenario import load_scenario

    scn = load_scenario(mission, [*overrides, f"seed={seed}"])
    return run_figures(run_scenario(scn, RunOptions(duration_s=duration, stop_at_coverage=stop,
                                                    record=False)))


def run_figures(s: dict) -> dict:
    """A run summary's key figures (a sweep row's results). A mission without an evaluation
    term (indoor missions have no science, outdoor ones no fixtures) gives None for its
    figures; an ENRICH sweep failed every run on the missing science term."""
    c, rel = s["coverage"], s["reliability"]
    fx, dz, rad = s.get("fixtures"), s.get("dead_zones"), s.get("radiation")
    errors = [src.get("error_m") for src in (rad or {}).get("sources", [])]
    return {
        "t99_s": c["t99_s"], "t95_s": c["t95_s"], "coverage_final": c["final"],
        "falls": sum(r["falls"] for r in s["robots"].values()),
        "slips": sum(r.get("slips", 0) for r in s["robots"].values()),
        "t80_science_s": s.get("science", {}).get("t80_science_s"),
        "lost": rel["lost"], "double_owned": rel["double_owned"],
        "rocks_analysed": s.get("science", {}).get("rocks_analysed"),
        "fixtures_verified": None if fx is None else fx.get("verified_by_robots"),
        "queued_at_end": None if dz is None else dz.get("queued_at_end"),
        "source_error_max_m": (None if not errors or None in errors else max(errors)),
        # Indoor missions: the share of the reachable floor mapped (ENRICH's 99 % floor).
        "floor_mapped": s.get("floor", {}).get("floor_mapped_fraction"),
        "physics_diverged": s.get("physics_diverged"),
        "sim_s": s["sim_s"],
        "real_time_factor": s["real_time_factor"], "wall_s": s["wall_s"],
    }


def _describe(fig: dict) -> str:
    t99 = fig.get("t99_s")
    return (f"coverage {100 * fig['coverage_final']:.1f} %, t99 "
            f"{'-' if t99 is None else f'{t99:.0f}'} s, falls {fig['falls']}, lost {fig['lost']}, "
            f"RTF {fig['real_time_factor']}")


def deterministic(row: dict) -> dict:
    """A row without its timing figures: what must be equal whichever engine ran it."""
    return {k: v for k, v in row.items() if k not in TIMING}


def _fmt(st: dict, nd: int = 0) -> str:
    if st["median"] is None:
        return "-"
    m, lo, hi = (f"{v:.{nd}f}" for v in (st["median"], st["min"], st["max"]))
    return m if lo == hi else f"{m} ({lo}..{hi})"


def cmd_sweep(args: argparse.Namespace) -> int:
    from missions.cli import UserError
    from missions.commands import _stats, _write_json, run_jobs
    from missions.engines import Job
    from missions.metrics import format_table
    from missions.scenario import ScenarioError, load_scenario

    try:
        grid = parse_grid(args.grid)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    pts = points(grid)
    # Validate every point before any run: a bad field is a one-line error, exit 2.
    for pt in pts:
        try:
            load_scenario(args.mission, [*args.set, *(f"{k}={v}" for k, v in pt)])
        except ScenarioError as exc:
            if not grid:
                raise
            msg = str(exc).replace("--set ", "", 1)
            raise UserError(f"--grid point {point_label(pt)}: {msg}") from None

    jobs = []
    for i, pt in enumerate(pts):
        overrides = [*args.set, *(f"{k}={v}" for k, v in pt)]
        for s in args.seeds:
            jobs.append(Job((i, s), run_point,
                            (args.mission, overrides, s, args.duration, args.stop_at_coverage),
                            f"{point_label(pt)} seed {s}"))
    t0 = time.perf_counter()
    outcomes = run_jobs(args, jobs, _describe)
    wall = time.perf_counter() - t0

    rows = []
    for job, o in zip(jobs, outcomes, strict=True):
        i, seed = job.key
        row = {"point": i, "overrides": {k: _value(v) for k, v in pts[i]}, "seed": seed}
        fig = o.value if o.ok else {}
        row.update({k: fig.get(k) for k in (*FIGURES, "physics_diverged", "sim_s")})
        row["error"] = o.error
        row.update({k: fig.get(k) for k in TIMING})
        rows.append(row)

    summary = []
    for i, pt in enumerate(pts):
        mine = [r for r in rows if r["point"] == i]
        agg = {"point": i, "overrides": {k: _value(v) for k, v in pt}, "runs": len(mine),
               "failed": sum(1 for r in mine if r["error"])}
        for k in (*FIGURES, *TIMING):
            agg[k] = _stats([r[k] for r in mine if not r["error"]])
        summary.append(agg)

    failed = sum(1 for r in rows if r["error"])
    report = {
        "mission": args.mission, "grid": {k: [_value(v) for v in vals] for k, vals in grid},
        "set": args.set, "seeds": args.seeds, "duration_s": args.duration,
        "stop_at_coverage": args.stop_at_coverage, "engine": args.engine,
        "runs": len(rows), "failed": failed, "wall_s": round(wall, 1),
        "rows": rows, "points": summary,
    }
    out = Path(args.out)
    _write_json(out / "sweep.json", report)

    keys = [k for k, _ in grid]
    table = []
    for agg, pt in zip(summary, pts, strict=True):
        table.append([*(v for _, v in pt), _fmt(agg["t99_s"]), _fmt(agg["t95_s"]),
                      _fmt(agg["coverage_final"], 3), _fmt(agg["falls"]), _fmt(agg["lost"]),
                      _fmt(agg["double_owned"]), _fmt(agg["rocks_analysed"]),
                      _fmt(agg["real_time_factor"], 1), f"{agg['failed']}/{agg['runs']}"])
    print(format_table(table, [*keys, "t99 s", "t95 s", "coverage", "falls", "lost",
                               "double-owned", "rocks analysed", "RTF", "failed"]))
    print(f"{len(rows)} runs, {failed} failed, {wall:.0f} s wall on {args.engine}; "
          f"wrote {out / 'sweep.json'}")
    if rows and failed == len(rows):
        return 1
    return 0

