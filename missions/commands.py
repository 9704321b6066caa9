"""Mission subcommands of the CLI: ``run``, ``compare``, ``chaos``, ``sweep``, ``explore``,
``missions``.

``compare``, ``chaos`` and ``sweep`` run their missions on an engine (``missions/engines.py``:
the local process pool by default, or Dask distributed with ``--engine dask``).

Output goes to a directory; every file is written under a temporary name and renamed when
complete, so an interrupted run never leaves a ``summary.json`` that looks finished.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path


def _seed(text: str) -> int:
    """An argparse type: a seed, a whole number in ``0 .. 2**32 - 1`` (never masked)."""
    from missions.scenario import check_seed

    try:
        return check_seed(int(text))
    except ValueError as exc:
        msg = str(exc) if "seed" in str(exc) else f"expected a whole number, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None


def _live_url(text: str) -> str:
    """An argparse type: a Rerun viewer's gRPC address."""
    from sim.recorder import check_live_url

    try:
        return check_live_url(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _seeds(text: str) -> list[int]:
    """Parse ``1-5`` or ``1,3,7`` (or a mix) into seeds, each in ``0 .. 2**32 - 1``."""
    import re

    from missions.scenario import SEED_MAX

    out: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        m = re.fullmatch(r"(-?\d+)(?:\s*-\s*(-?\d+))?", part)
        lo = int(m.group(1)) if m else 0
        hi = int(m.group(2)) if m and m.group(2) is not None else lo
        if m is None or hi < lo:
            raise argparse.ArgumentTypeError(
                f"--seeds: expected seeds like '1-5' or '1,3,7', got {text!r}")
        for s in (lo, hi):
            if not 0 <= s <= SEED_MAX:
                raise argparse.ArgumentTypeError(
                    f"--seeds: expected seeds in 0..{SEED_MAX}, got {s} in {text!r}")
        if hi - lo >= 100_000:
            raise argparse.ArgumentTypeError(
                f"--seeds: the range {part!r} has more than 100000 seeds")
        out.extend(range(lo, hi + 1))
    if not out:
        raise argparse.ArgumentTypeError("--seeds: expected at least one seed")
    return out


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}") from None
    if not 0 < v <= 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text}")
    return v


def _positive(text: str) -> float:
    """An argparse type: a positive finite number (the schema's check; argparse names the
    option)."""
    from missions.scenario import check_positive

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    try:
        return check_positive(v)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _planner_names() -> list[str]:
    from autonomy.baselines import planner_names

    return planner_names()


def _planners(text: str) -> list[str]:
    known = _planner_names()
    names = [p.strip() for p in text.split(",") if p.strip()]
    bad = [p for p in names if p not in known]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"--planners: unknown {bad or text!r}; expected names from {', '.join(known)}")
    return names


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=_positive, help="mission length override, sim seconds")
    p.add_argument("--stop-at-coverage", type=_fraction, metavar="F",
                   help="end the run once coverage reaches F (e.g. 0.99)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field (repeatable), e.g. planner.depth=2")


def _workers(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {v}")
    return v


def _add_engine_options(p: argparse.ArgumentParser) -> None:
    from missions.engines import engine_names

    p.add_argument("--engine", choices=engine_names(), default="local",
                   help="where the runs go: local (a process pool, the default) or dask "
                        "(needs the cluster extra: pip install -e \".[cluster]\")")
    p.add_argument("--address", metavar="ADDR",
                   help="a running cluster's scheduler, e.g. tcp://10.0.0.5:8786 (without it "
                        "a cluster engine starts a local cluster of --workers workers)")
    p.add_argument("--workers", type=_workers, default=min(2, os.cpu_count() or 1),
                   help="worker processes of the local pool or local cluster")


def add_subcommands(sub) -> None:
    """Register the mission subcommands on the CLI's subparsers."""
    r = sub.add_parser("run", help="run a mission headless")
    r.add_argument("mission", help="shipped mission name (see `fieldsim missions`) or YAML file")
    r.add_argument("--seed", type=_seed, help="scenario seed override")
    r.add_argument("--planner", choices=_planner_names(), help="planner override")
    r.add_argument("--out", default="out/run", help="output directory")
    r.add_argument("--no-record", action="store_true", help="skip the Rerun recording")
    r.add_argument("--spawn", action="store_true",
                   help="also stream the recording to a spawned Rerun viewer while the mission runs")
    r.add_argument("--serve-web", action="store_true",
                   help="also serve it live to Rerun's web viewer (headless machine: open the printed "
                        "URL in a browser elsewhere; forward ports 9090 and 9877)")
    r.add_argument("--connect", metavar="URL", type=_live_url,
                   help="also stream it live to a Rerun viewer or server already running at URL, "
                        "e.g. rerun+http://127.0.0.1:9876/proxy (`rerun` on a laptop, with the port "
                        "forwarded; `rerun --port 9876 --save live.rrd` keeps it headless)")
    r.add_argument("--quiet", action="store_true", help="no progress line or table")
    r.add_argument("--transport", choices=["inprocess", "zenoh"], default="inprocess",
                   help="where the robots' autonomy runs: in this process, or one process per "
                        "robot over zenoh (needs fieldsim[zenoh])")
    _add_run_options(r)
    r.set_defaults(fn=cmd_run)

    from missions.agent_process import add_parser as add_agent_parser

    add_agent_parser(sub)

    c = sub.add_parser("compare", help="run planners side by side over seeds")
    c.add_argument("mission")
    c.add_argument("--planners", type=_planners, default=["paper", "greedy", "uncoordinated", "oracle"])
    c.add_argument("--seeds", type=_seeds, default=[1, 2, 3, 4, 5])
    c.add_argument("--out", default="out/compare")
    c.add_argument("--record", action="store_true", help="also write a recording per run")
    _add_run_options(c)
    _add_engine_options(c)
    c.set_defaults(fn=cmd_compare)

    k = sub.add_parser("chaos", help="run the mission under random faults and check invariants")
    k.add_argument("mission")
    k.add_argument("--seeds", type=_seeds, default=list(range(1, 11)))
    k.add_argument("--out", default="out/chaos")
    k.add_argument("--intruders", type=int, default=1, help="intruder nodes per run")
    _add_run_options(k)
    _add_engine_options(k)
    k.set_defaults(fn=cmd_chaos)

    w = sub.add_parser("sweep", help="run a grid over scenario fields x seeds")
    w.add_argument("mission")
    w.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a scenario field and its values (parsed like --set values; "
                        "repeatable, the grid is the product), e.g. planner.depth=1,2,3,4")
    w.add_argument("--seeds", type=_seeds, default=[1, 2, 3, 4, 5])
    w.add_argument("--out", default="out/sweep")
    _add_run_options(w)
    _add_engine_options(w)
    w.set_defaults(fn=_cmd_sweep)

    e = sub.add_parser("explore", help="frontier exploration only, in physics")
    e.add_argument("--world", default="lunar", choices=["lunar", "desert"])
    e.add_argument("--robots", default="spot,anymal",
                   help="comma-separated robots of the ESRIC team: spot, anymal, husky")
    e.add_argument("--duration", type=_positive, default=900.0)
    e.add_argument("--seed", type=_seed, default=1)
    e.add_argument("--out", default="out/explore")
    e.add_argument("--no-record", action="store_true")
    e.add_argument("--quiet", action="store_true")
    e.add_argument("--stop-at-coverage", type=_fraction, metavar="F")
    e.add_argument("--planner", choices=_planner_names(), default="nearest",
                   help="task allocation (default: nearest frontier)")
    e.set_defaults(fn=cmd_explore)

    m = sub.add_parser("missions", help="list the missions that ship")
    m.add_argument("--parts", action="store_true",
                   help="list the registered parts a scenario can name instead")
    m.set_defaults(fn=cmd_missions)


# ---------------------------------------------------------------------------- helpers


def _load(mission: str, overrides: list[str], seed: int | None = None):
    from missions.scenario import load_scenario

    extra = list(overrides)
    if seed is not None:
        extra.append(f"seed={seed}")
    return load_scenario(mission, extra)


def _print_table(s: dict) -> None:
    from missions.metrics import format_table

    c = s["coverage"]

    def f(v, nd=0):
        return "-" if v is None else (f"{v:.{nd}f}" if isinstance(v, float) else str(v))

    print(f"\n{s['mission']} seed {s['seed']} planner {s['planner']}: {s['sim_s']:.0f} s sim in "
          f"{s['wall_s']:.0f} s wall (RTF {f(s['real_time_factor'], 1)})")
    print(f"coverage {100 * c['final']:.1f} % of {c['area_m2']:.0f} m²; t90 {f(c['t90_s'])} s, "
          f"t95 {f(c['t95_s'])} s, t99 {f(c['t99_s'])} s; sweep bound {c['sweep_bound_s']:.0f} s "
          f"(t99 / bound {f(c['t99_over_sweep_bound'], 2)})")
    o = c.get("observable")
    if o and o.get("hidden_m2"):
        print(f"observable arena {o['area_m2']:.0f} m² ({o['hidden_m2']:.1f} m² under roofs no lidar sees): "
              f"t99 {f(o['t99_s'])} s, sweep bound {o['sweep_bound_s']:.0f} s "
              f"(t99 / bound {f(o['t99_over_sweep_bound'], 2)})")
    rows = []
    for name, r in s["robots"].items():
        done = ", ".join(f"{k} {v}" for k, v in sorted(r["tasks_done"].items())) or "-"
        rows.append([name, f"{r['distance_m']:.0f} m", f"{100 * r['area_share']:.0f} %",
                     f"{100 * r['battery_min']:.0f} %", str(r["falls"]), str(r.get("slips", "-")), done])
    print(format_table(rows, ["robot", "walked", "area share", "battery min", "falls", "slips",
                              "tasks done"]))
    _print_time_budget(s)
    t, cm, rel = s["tasks"], s["comms"], s["reliability"]
    sc = s.get("science")  # a mission without the science term (indoor) prints no line
    if sc is not None:
        print(f"science: ground samples {sc['ground_samples']} (grid at 35 min "
              f"{f(sc['ground_grid_fraction_at_35min'], 2)}), deposit IoU {f(sc['deposit_iou'], 2)}, "
              f"rocks found {sc['rocks_found']}, confirmed {sc['rocks_confirmed']}, analysed {sc['rocks_analysed']}; "
              f"science rocks seen {sc['science_seen']}/{sc['science_targets']}, "
              f"80 % of them by {f(sc['t80_science_s'])} s")
    print(f"tasks: created {sum(t['created'].values())}, done {sum(t['done'].values())}, lost {t['lost']}, "
          f"duplicated work {t['duplicated_work_s']:.0f} s, walk {t.get('duplicated_walk_m', 0):.0f} m; "
          f"comms: {cm['messages']} messages, "
          f"{cm['bytes'] / 1e6:.1f} MB, dropped {cm['dropped']}, blackout {cm['blackout_s']:.0f} s, "
          f"rejected {cm['rejected_messages']}")
    print(f"reliability: lost {rel['lost']}, unexpected {rel['unexpected']}, regressed {rel['regressed']}, "
          f"double-owned {rel['double_owned']}, converged {f(rel['converge_s'], 1)} s after the last heal")


def _print_time_budget(s: dict) -> None:
    """Where each robot's time went (issue 16): seconds per category, area per metre."""
    from missions.effort import CATEGORIES
    from missions.metrics import format_table

    rows = []
    for name, r in s["robots"].items():
        tb = r.get("time_s") or {}
        m2 = r.get("new_m2_per_m")
        rows.append([name, f"{r['distance_m']:.0f} m", "-" if m2 is None else f"{m2:.2f}"]
                    + [f"{tb.get(k, 0):.0f}" for k in CATEGORIES])
    print(format_table(rows, ["robot", "walked", "new m²/m"] + [f"{k} s" for k in CATEGORIES]))


def _run_one(args: tuple) -> dict:
    """One mission in a worker process (for compare and chaos)."""
    mission, overrides, seed, planner, out, record, duration, stop, faults, intruders = args
    from missions.runner import RunOptions, run_scenario

    scn = _load(mission, overrides, seed)
    if faults is not None:
        from missions.chaos import random_faults

        scn = scn.model_copy(update={"faults": random_faults(scn, seed, duration or scn.duration_s)})
    if intruders:
        scn = scn.model_copy(update={"security": scn.security.model_copy(update={"intruders": intruders})})
    opts = RunOptions(planner=planner, duration_s=duration, stop_at_coverage=stop,
                      record=record, out_dir=Path(out))
    try:
        return run_scenario(scn, opts)
    except Exception as exc:  # a crash is a finding for chaos: report it, don't hide it
        return {"mission": scn.name, "seed": seed, "planner": planner, "crash": repr(exc)}


def _engine(args: argparse.Namespace):
    """The engine ``--engine/--address/--workers`` name (its errors are user errors)."""
    from missions.cli import UserError
    from missions.engines import EngineError, make_engine

    try:
        return make_engine(args.engine, workers=args.workers, address=args.address)
    except EngineError as exc:
        raise UserError(str(exc)) from None


def run_jobs(args: argparse.Namespace, jobs: list, describe=None) -> list:
    """Run ``jobs`` on the engine the options name, a progress line per finished run on
    stderr; the outcomes in the jobs' order."""
    import time

    from missions.engines import stderr_progress

    with _engine(args) as engine:
        t0 = time.perf_counter()
        print(f"{len(jobs)} run(s) on {engine.describe()}", file=sys.stderr, flush=True)
        outcomes = engine.run(jobs, stderr_progress(describe))
        failed = sum(1 for o in outcomes if not o.ok)
        print(f"{len(jobs)} run(s) in {time.perf_counter() - t0:.0f} s wall"
              + (f", {failed} failed" if failed else ""), file=sys.stderr, flush=True)
    return outcomes


def _describe_summary(s: dict) -> str:
    if "crash" in s:
        return f"crashed: {s['crash']}"
    c = s.get("coverage", {})
    t99 = c.get("t99_s")
    return (f"coverage {100 * c.get('final', 0):.1f} %, t99 {'-' if t99 is None else f'{t99:.0f}'} s"
            f", RTF {s.get('real_time_factor')}")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from missions.sweep import cmd_sweep

    return cmd_sweep(args)


def _write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(json.dumps(obj, indent=1))
    tmp.replace(path)


# ---------------------------------------------------------------------------- commands


def cmd_run(args: argparse.Namespace) -> int:
    from missions.runner import RunOptions, run_scenario

    if args.transport == "zenoh":
        from missions.remote import import_zenoh

        import_zenoh()  # one line telling how to install it, before building anything
    scn = _load(args.mission, args.set, args.seed)
    opts = RunOptions(
        planner=args.planner, duration_s=args.duration, stop_at_coverage=args.stop_at_coverage,
        record=not args.no_record, out_dir=Path(args.out), progress=not args.quiet,
        transport=args.transport, spawn=args.spawn, serve_web=args.serve_web,
        connect=args.connect,
    )
    summary = run_scenario(scn, opts)
    if not args.quiet:
        _print_table(summary)
        print(f"\nwrote {Path(args.out) / 'summary.json'}"
              + ("" if args.no_record else f" and {Path(args.out) / 'recording.rrd'}"))
    bad = summary.get("physics_diverged")
    if bad:
        print(f"fieldsim: error: physics diverged at sim time {bad['t_s']} s in {bad['robot']} "
              f"(bad {bad['what']}[{bad['dof']}]); the summary covers the run until then", file=sys.stderr)
        return 1
    return 0


def _stats(values: list[float | None]) -> dict:
    v = [x for x in values if x is not None]
    if not v:
        return {"median": None, "min": None, "max": None, "reached": 0}
    return {"median": statistics.median(v), "min": min(v), "max": max(v), "reached": len(v)}


def cmd_compare(args: argparse.Namespace) -> int:
    from missions.metrics import format_table

    _load(args.mission, args.set)  # validate once, before starting workers
    out = Path(args.out)
    from missions.engines import Job

    jobs = [(args.mission, args.set, s, p, str((out / p / f"seed{s}").resolve()), args.record,
             args.duration, args.stop_at_coverage, None, 0) for p in args.planners for s in args.seeds]
    outcomes = run_jobs(args, [Job((j[3], j[2]), _run_one, (j,), f"{j[3]} seed {j[2]}")
                               for j in jobs], _describe_summary)
    results = [o.value if o.ok else {"mission": args.mission, "seed": j[2], "planner": j[3],
                                     "error": o.error} for j, o in zip(jobs, outcomes, strict=True)]
    report: dict = {"mission": args.mission, "seeds": args.seeds, "engine": args.engine,
                    "failed": sum(1 for o in outcomes if not o.ok), "planners": {}}
    for p in args.planners:
        runs = [r for (_, _, _, pp, *_), r in zip(jobs, results, strict=True) if pp == p]
        report["planners"][p] = {
            "runs": runs,
            "t99_s": _stats([r.get("coverage", {}).get("t99_s") for r in runs]),
            "t95_s": _stats([r.get("coverage", {}).get("t95_s") for r in runs]),
            "t99_observable_s": _stats([r.get("coverage", {}).get("observable", {}).get("t99_s")
                                        for r in runs]),
            "t99_observable_over_bound": _stats([r.get("coverage", {}).get("observable", {})
                                                 .get("t99_over_sweep_bound") for r in runs]),
            "duplicated_work_s": _stats([r.get("tasks", {}).get("duplicated_work_s") for r in runs]),
            "duplicated_walk_m": _stats([r.get("tasks", {}).get("duplicated_walk_m") for r in runs]),
            "duplicated_walk_s": _stats([r.get("tasks", {}).get("duplicated_walk_s") for r in runs]),
            "done_twice": _stats([r.get("tasks", {}).get("done_twice") for r in runs]),
            "rocks_analysed": _stats([r.get("science", {}).get("rocks_analysed") for r in runs]),
            "ground_samples": _stats([r.get("science", {}).get("ground_samples") for r in runs]),
            "explorer_overlap": _stats([r.get("coverage", {}).get("explorer_overlap") for r in runs]),
            # Falls and stance slips of the team, science rocks first seen (80 %).
            "falls": _stats([sum(x["falls"] for x in r["robots"].values()) if "robots" in r else None
                             for r in runs]),
            "slips": _stats([sum(x.get("slips", 0) for x in r["robots"].values()) if "robots" in r
                             else None for r in runs]),
            "t80_science_s": _stats([r.get("science", {}).get("t80_science_s") for r in runs]),
        }
    base = report["planners"].get("paper", {}).get("t99_s", {}).get("median")
    ratios = {}
    for p, d in report["planners"].items():
        m = d["t99_s"]["median"]
        if base is not None and m:
            ratios[f"paper/{p}"] = round(base / m, 3)
    report["t99_ratios"] = ratios
    _write_json(out / "compare.json", report)
    from missions.pictures import compare_picture
    compare_picture(report, out / "compare.png")
    rows = []
    for p, d in report["planners"].items():
        def g(key, d=d, fmt=".0f"):
            v = d[key]["median"]
            return "-" if v is None else f"{v:{fmt}}"
        rows.append([p, g("t99_s"), g("t95_s"), g("t99_observable_s"),
                     g("t99_observable_over_bound", fmt=".2f"), g("duplicated_work_s"), g("duplicated_walk_m"),
                     g("done_twice"), g("explorer_overlap", fmt=".2f"),
                     g("ground_samples"), g("rocks_analysed"), f"{d['t99_s']['reached']}/{len(d['runs'])}"])
    print(format_table(rows, ["planner", "t99 s", "t95 s", "t99 obs s", "obs / bound", "dup work s", "dup walk m", "done twice",
                              "explorer overlap", "ground samples", "rocks analysed",
                              "reached 99 %"]))
    print(f"ratios of median t99: {ratios}\nwrote {out / 'compare.json'}")
    return 1 if outcomes and all(not o.ok for o in outcomes) else 0


def cmd_chaos(args: argparse.Namespace) -> int:
    _load(args.mission, args.set)
    out = Path(args.out)
    from missions.engines import Job

    jobs = [(args.mission, args.set, s, None, str((out / f"seed{s}").resolve()), False,
             args.duration, args.stop_at_coverage, True, args.intruders) for s in args.seeds]
    outcomes = run_jobs(args, [Job((j[2],), _run_one, (j,), f"seed {j[2]}") for j in jobs],
                        _describe_summary)
    # A run the engine lost (its worker died) is a crash, like one that raised in the mission.
    results = [o.value if o.ok else {"seed": j[2], "crash": o.error}
               for j, o in zip(jobs, outcomes, strict=True)]
    runs = []
    for s, r in zip(args.seeds, results, strict=True):
        rel = r.get("reliability", {})
        runs.append({
            "seed": s,
            "faults": r.get("faults", []),
            "lost": rel.get("lost"),
            "unsynced_at_loss": rel.get("unsynced_at_loss"),
            "realloc_pending": rel.get("realloc_pending"),
            "realloc_all_s": rel.get("realloc_all_s"),
            "claims_unsynced_at_loss": rel.get("claims_unsynced_at_loss"),
            "unexpected": rel.get("unexpected"),
            "double_owned": rel.get("double_owned"),
            "done_twice": rel.get("done_twice"),
            "regressed": rel.get("regressed"),
            "converge_s": rel.get("converge_s"),
            "realloc_s": rel.get("realloc_s"),
            "duplicated_work_s": rel.get("duplicated_work_s"),
            "rejected_messages": r.get("comms", {}).get("rejected_messages"),
            "intruder_sent": rel.get("intruder_sent"),
            "intruder_accepted": rel.get("intruder_accepted"),
            "crashes": 1 if "crash" in r else 0,
            "crash": r.get("crash"),
            "coverage_final": r.get("coverage", {}).get("final"),
        })
    keys = ("lost", "unsynced_at_loss", "unexpected", "double_owned", "done_twice", "regressed",
            "crashes", "rejected_messages")
    totals = {k: sum(x[k] or 0 for x in runs) for k in keys}
    conv = [x["converge_s"] for x in runs if x["converge_s"] is not None]
    real = [x["realloc_s"] for x in runs if x["realloc_s"] is not None]
    totals["converge_s_max"] = max(conv) if conv else None
    totals["realloc_s_max"] = max(real) if real else None
    totals["not_converged"] = sum(1 for x in runs if x["converge_s"] is None)
    report = {"mission": args.mission, "runs": runs, "totals": totals}
    _write_json(out / "chaos.json", report)
    from missions.pictures import chaos_picture
    chaos_picture(report, out / "chaos.png")
    print(json.dumps(totals, indent=1))
    print(f"wrote {out / 'chaos.json'}")
    bad = any(totals[k] for k in ("lost", "unexpected", "double_owned", "regressed", "crashes"))
    return 1 if bad else 0


def cmd_explore(args: argparse.Namespace) -> int:
    from missions.runner import RunOptions, run_scenario
    from missions.scenario import load_scenario

    names = [r.strip() for r in args.robots.split(",") if r.strip()]
    base = load_scenario("esric")
    known = [r.name for r in base.team]  # explore runs with robots of the ESRIC team
    bad = [r for r in names if r not in known]
    if bad or not names:
        from missions.cli import UserError

        raise UserError(f"--robots: unknown {bad or args.robots!r}; expected names from {sorted(known)}")
    team = [r for r in base.team if r.name in names]
    for r in team:
        # Exploration only: every robot explores, at its own top speed.
        r.type_values = {"exploration": 30.0, "recharge": 0.0}
    scn = base.model_copy(update={
        "name": f"explore-{args.world}", "seed": args.seed, "team": team,
        "world": base.world.model_copy(update={"generator": args.world}),
        "planner": base.planner.model_copy(update={"name": args.planner}),
    })
    if args.world != "lunar":
        # The desert world is centred on the origin: start the team there.
        for i, r in enumerate(scn.team):
            r.start = r.start.model_copy(update={"x": 1.5 * i, "y": 0.0})
        scn = scn.model_copy(update={"arena": [(-25, -25), (25, -25), (25, 25), (-25, 25)], "base": (0.0, 0.0)})
    opts = RunOptions(duration_s=args.duration, record=not args.no_record, out_dir=Path(args.out),
                      progress=not args.quiet, explore_only=True, stop_at_coverage=args.stop_at_coverage)
    s = run_scenario(scn, opts)
    if not args.quiet:
        c = s["coverage"]
        print(json.dumps({"coverage": {k: c[k] for k in ("area_m2", "final", "t90_s", "t95_s", "sweep_bound_s")},
                          "timing": s["timing"], "real_time_factor": s["real_time_factor"]}, indent=1))
        _print_time_budget(s)
        print(f"wrote {Path(args.out) / 'summary.json'}")
    return 0


def registered_parts() -> dict[str, list[str]]:
    """Every registry a scenario's names are checked against, with what it holds."""
    from autonomy.baselines import planner_names
    from autonomy.behaviours import behaviour_names
    from autonomy.pathcost import path_cost_names
    from autonomy.targets import target_generator_names
    from autonomy.task_sources import task_source_names
    from autonomy.tasks import kind_names
    from missions.control import mc_source_names
    from missions.evaluation import term_names
    from missions.recording import panel_names
    from robots.registry import names as robot_names
    from sim.faults import fault_names
    from worlds.generators import world_names

    return {
        "robots (team[i].kind)": robot_names(),
        "worlds (world.generator)": world_names(),
        "planners (planner.name)": planner_names(),
        "task kinds (team[i].type_values, mission.behaviours keys)": kind_names(),
        "behaviours (mission.behaviours values)": behaviour_names(),
        "task sources at mission control (mission.task_sources)": mc_source_names(),
        "task sources on the robots (mission.task_sources)": task_source_names(),
        "evaluation terms (mission.evaluation)": term_names(),
        "recording panels (mission.recording)": panel_names(),
        "fault kinds (faults[i].kind)": fault_names(),
        "path costs (mission.path_cost, mission.swaps[i].to)": path_cost_names(),
        "target generators (mission.targets, mission.swaps[i].to)": target_generator_names(),
    }


def cmd_missions(args: argparse.Namespace) -> int:
    from missions.scenario import available, load_scenario

    if args.parts:
        for what, names in registered_parts().items():
            print(f"{what}:\n  {', '.join(names)}")
        sys.stdout.flush()
        return 0

    for name, path in available().items():
        s = load_scenario(name)
        team = ", ".join(f"{r.name} ({r.kind})" for r in s.team)
        print(f"{name:10s} {s.description or ''}\n{'':10s} {s.duration_s / 3600:.1f} h, team: {team}; file: {path}")
    sys.stdout.flush()
    return 0
