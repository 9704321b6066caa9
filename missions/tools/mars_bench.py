"""The Mars analogue's comparisons: path costs and target generators side by side.

``python -m missions.tools.mars_bench --seeds 1-3 --duration 600 --out bench.json`` runs
``mars`` per seed with each path cost (``shortest``, ``risk_aware``, targets ``frontier``)
and each target generator (``frontier``, ``novelty``, path cost ``shortest``), and reports
per run:

* falls (and falls in the first 5 s: at the start poses), coverage, distance walked;
* stance slips, from the summary (``robots.<name>.slips``: :mod:`missions.slips`);
* science targets first seen and the time 80 % of them were (the summary's
  ``science.t80_science_s``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from missions.commands import _seeds
from missions.runner import Mission, RunOptions
from missions.scenario import load_scenario


def run_one(seed: int, duration: float, sets: list[str]) -> dict:
    """One ``mars`` run with the observers; its figures."""
    scn = load_scenario("mars", [f"seed={seed}", *sets])
    m = Mission(scn, RunOptions(duration_s=duration, record=False))
    s = m.run()
    sc = s["science"]
    falls_at_start = sum(1 for t, kind, _ in m.events if kind == "fall" and t < 5.0)
    return {
        "seed": seed, "set": sets, "coverage": s["coverage"]["final"],
        "falls": sum(r["falls"] for r in s["robots"].values()),
        "falls_at_start": falls_at_start,
        "fall_times_s": [round(t, 1) for t, kind, _ in m.events if kind == "fall"],
        "slips": sum(r["slips"] for r in s["robots"].values()),
        "distance_m": round(sum(r["distance_m"] for r in s["robots"].values()), 1),
        "explored": sum(r["tasks_done"].get("exploration", 0) for r in s["robots"].values()),
        "lost": s["reliability"]["lost"], "double_owned": s["reliability"]["double_owned"],
        "swaps": sum(1 for _t, kind, _ in m.events if kind == "swap"),
        "science_targets": sc["science_targets"], "seen": sc["science_seen"],
        "median_first_seen_s": sc["science_median_first_seen_s"], "t80_s": sc["t80_science_s"],
    }


VARIANTS = {
    "shortest+frontier": ["mission.path_cost=shortest", "mission.targets=frontier"],
    "risk_aware+frontier": ["mission.path_cost=risk_aware", "mission.targets=frontier"],
    "shortest+novelty": ["mission.path_cost=shortest", "mission.targets=novelty"],
    # Both drop-ins swapped in at 150 s (the run equals shortest+frontier until then).
    "swap@150": ["mission.path_cost=shortest", "mission.targets=frontier",
                 "mission.swaps=[{at_s: 150, part: path_cost, to: risk_aware},"
                 " {at_s: 150, part: targets, to: novelty}]"],
}


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module doc)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=_seeds, default="1-3")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    seeds = a.seeds  # the CLI's parser: '1-5', '1,3,7', checked
    rows = []
    for name in a.variants.split(","):
        for seed in seeds:
            row = {"variant": name, **run_one(seed, a.duration, VARIANTS[name])}
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    if a.out:
        a.out.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
