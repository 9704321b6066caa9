"""Cautious slowdown on vs off on a rough-ground stress course (issue 13 floor).

``python -m missions.tools.caution_bench --seeds 1-5 --out caution.json`` drives each
quadruped (the kinds whose trot has a cautious slowdown: ``robots/quadruped/caution.py``)
over each stress terrain and seed twice, with its kind's ``CAUTION`` parameters switched
on and with caution off, through the ESRIC turning schedule (arcs at 1.0-1.2 m/s, turns in
place at ±1 rad/s: what made the quadrupeds fall), for ``--duration`` sim seconds, without
stopping at a fall (the self-righting gets the robot up; a second fall counts again). Per
run: falls, time down, stance slips (:mod:`missions.slips`), caution triggers and distance.

The two runs of a pair differ only in ``controller.caution`` (set before the first tick);
terrain, start and commands are the same.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

import numpy as np

from missions.commands import _seeds
from missions.slips import StanceSlips
from robots.quadruped.caution import Caution
from sim.benchmarks import turning_schedule
from sim.drive import goal_at
from sim.runner import Runner
from sim.scene import Placement, build_scene
from worlds.generators import make_world

#: The stress course: the roughest test terrains (20 cm bumps, 10 cm steps) and the Mars
#: arena's own badlands (the ``tabernas`` generator, started on a slope, not the landing zone).
TERRAINS = ("bumps_20cm", "steps_10cm", "tabernas")
ROBOTS = ("spot", "anymal")


def _start(world, seed: int) -> tuple[float, float, float]:
    """Where the robot starts: the terrain's centre, or on Tabernas a seeded point 15-22 m
    from the base, toward the arena's middle (past the landing zone: on the badlands)."""
    if world.name != "tabernas":
        return (*world.terrain.center, 0.0)
    rng = np.random.default_rng(seed)
    cx, cy = world.base
    a, r = rng.uniform(0.1, 0.5 * np.pi - 0.1), rng.uniform(15.0, 22.0)
    return cx + r * np.cos(a), cy + r * np.sin(a), float(rng.uniform(-np.pi, np.pi))


def run_one(robot: str, terrain: str, seed: int, caution: bool, duration: float) -> dict:
    """One drive; its falls, slips and caution triggers."""
    world = make_world(terrain, seed)
    x, y, yaw = _start(world, seed)
    scene = build_scene(world, [Placement(robot, robot, x, y, yaw)])
    h = scene.robots[0]
    ctrl = h.controller
    if caution:
        params = importlib.import_module(f"robots.{robot}.constants").CAUTION
        ctrl.caution = Caution(params)
    slips = StanceSlips(scene.model, h.prefix, h.base_body)
    runner = Runner(scene)
    schedule = turning_schedule()
    state = {"falls": 0, "was": False, "down": 0.0, "last": None, "dist": 0.0}

    def command(t: float) -> None:
        g = goal_at(schedule, t % 120.0)
        ctrl.set_goal(g.vx, g.vy, g.wz)

    def book(t: float) -> None:
        fallen = bool(ctrl.fallen)
        if fallen and not state["was"]:
            state["falls"] += 1
        state["down"] += 0.1 if fallen else 0.0
        state["was"] = fallen
        xy = h.position(scene.data)[:2]
        if state["last"] is not None:
            state["dist"] += float(np.linalg.norm(xy - state["last"]))
        state["last"] = xy
        slips.update(scene.model, scene.data, fallen)

    runner.every("command", runner.control_dt, command)
    runner.every("bookkeeping", 0.1, book)
    runner.run(duration)
    return {"robot": robot, "terrain": terrain, "seed": seed, "caution": caution,
            "falls": state["falls"], "down_s": round(state["down"], 1),
            "slips": slips.count, "distance_m": round(state["dist"], 1),
            "triggers": ctrl.caution.triggers if ctrl.caution is not None else 0}


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module doc)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=_seeds, default="1-5")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--robots", default=",".join(ROBOTS))
    ap.add_argument("--terrains", default=",".join(TERRAINS))
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    seeds = a.seeds  # the CLI's parser: '1-5', '1,3,7', checked
    rows = []
    for robot in a.robots.split(","):
        for terrain in a.terrains.split(","):
            for seed in seeds:
                for caution in (False, True):
                    row = run_one(robot, terrain, seed, caution, a.duration)
                    rows.append(row)
                    print(json.dumps(row), file=sys.stderr, flush=True)
                    if a.out:
                        a.out.write_text(json.dumps(rows, indent=1))
    for robot in a.robots.split(","):
        for caution in (False, True):
            sel = [r for r in rows if r["robot"] == robot and r["caution"] == caution]
            print(f"{robot} caution {'on ' if caution else 'off'}: falls {sum(r['falls'] for r in sel)}, "
                  f"slips {sum(r['slips'] for r in sel)}, down {sum(r['down_s'] for r in sel):.0f} s, "
                  f"walked {sum(r['distance_m'] for r in sel):.0f} m over {len(sel)} runs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
