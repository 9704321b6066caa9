"""Foundation benchmarks: velocity tracking, terrain survival, and the loop's real-time factor.

``bench_locomotion`` scores every robot on the flat-ground commands and keeps it walking
for 120 s on each test terrain. ``bench_sim`` measures, side by side in one run, bare
``mj_step`` against physics plus all controllers on the ESRIC-sized lunar terrain.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor

import mujoco
import numpy as np

from robots.registry import load, names
from sim.drive import Segment, drive, tracking_stats
from sim.runner import Runner
from sim.scene import Placement, build_scene
from worlds.generators import TEST_TERRAINS, LunarConfig, lunar, make_world, slope

TRACK_SECONDS = 14.0
SETTLE_SECONDS = 4.0
SURVIVE_SECONDS = 120.0
SLOW_WALKER = 0.6  # m/s: a top speed below this gets the scaled command set
# The hexapod's extra survival terrains: the slopes its wave gait is for (issue 13).
HEXAPOD_SLOPES = {"slope_15deg": 15.0, "slope_20deg": 20.0}
# The hexapod's flat-ground tracking floors (checked in the bench output): every command's
# mean within 5 % (vx and wz), gait-averaged vx RMS within 0.03 m/s, no fall. Looser in
# relative terms than the quadrupeds' 2 % because its speeds are 4x smaller: 5 % of
# 0.1 m/s is 5 mm/s.
HEXAPOD_FLOORS = {"mean_rel_error": 0.05, "rms_vx_mps": 0.03}


def tracking_commands(top_speed: float) -> list[tuple[float, float, float]]:
    """The issue's command set: vx 0.3, 0.6, 1.0, top speed; yaw 0.5; vx 0.6 with yaw 0.5.

    A walker slower than 0.6 m/s (the hexapod) gets the same shape scaled to it: vx at
    1/4, 1/2, 3/4 and all of its top speed; yaw 0.3; half its top speed with yaw 0.3.
    """
    if top_speed < SLOW_WALKER:
        speeds = [round(f * top_speed, 3) for f in (0.25, 0.5, 0.75, 1.0)]
        half = round(0.5 * top_speed, 3)
        return [(v, 0.0, 0.0) for v in speeds] + [(0.0, 0.0, 0.3), (half, 0.0, 0.3)]
    speeds = sorted({0.3, 0.6, min(1.0, top_speed), top_speed})
    return [(v, 0.0, 0.0) for v in speeds] + [(0.0, 0.0, 0.5), (0.6, 0.0, 0.5)]


def terrains_for(robot: str) -> list[str]:
    """The survival terrains of ``robot``: the test terrains, and for the hexapod its slopes."""
    extra = [t for t in HEXAPOD_SLOPES if t not in TEST_TERRAINS] if robot == "hexapod" else []
    return [*TEST_TERRAINS, *extra]


def turning_schedule() -> list[Segment]:
    """Turning at speed (the traced ESRIC falls): arcs at 1.0-1.2 m/s and 0.5 rad/s, turns
    in place at ±1 rad/s, tight arcs at 0.4 m/s and 0.8 rad/s, over 120 s."""
    return [Segment(0, 1.0, 0, 0.5), Segment(20, 0.0, 0, 1.0), Segment(30, 1.2, 0, -0.45),
            Segment(50, 0.4, 0, 0.8), Segment(70, 0.0, 0, -1.0), Segment(80, 0.8, 0, 0.6),
            Segment(100, 1.0, 0, -0.5)]


#: Terrains the quadrupeds also survive :func:`turning_schedule` on.
TURNING_TERRAINS = ("bumps_10cm", "rocks")
#: Worlds and seeds whose start poses (:func:`esric_team_placements`) a robot must stand on.
START_WORLDS = ("desert",)
START_SEEDS = (1, 2, 3, 4, 5)
START_SECONDS = 10.0


def _terrain(name: str):
    if name in HEXAPOD_SLOPES:
        return slope(0, HEXAPOD_SLOPES[name])
    return make_world(name, 0)


def tracking_floors(robot: str) -> dict[str, float] | None:
    """The floors a robot's flat-ground tracking is held to (None: the docs' quadruped table)."""
    return HEXAPOD_FLOORS if robot == "hexapod" else None


def _floor_check(robot: str, tracks: list[dict]) -> dict | None:
    floors = tracking_floors(robot)
    if floors is None:
        return None
    worst_rel = 0.0
    worst_rms = 0.0
    for t in tracks:
        for k in ("vx", "wz"):
            want = t["cmd"][k]
            if want:
                worst_rel = max(worst_rel, abs(t["mean"][k] - want) / abs(want))
                worst_rms = max(worst_rms, t["rms"][k] if k == "vx" else 0.0)
    ok = (worst_rel <= floors["mean_rel_error"] and worst_rms <= floors["rms_vx_mps"]
          and not any(t["fell"] for t in tracks))
    return {**floors, "worst_mean_rel_error": round(worst_rel, 4),
            "worst_rms_vx_mps": round(worst_rms, 4), "pass": ok}


def survival_schedule() -> list[Segment]:
    """Circles of 1.5–2 m radius at several speeds, so 120 s stay on a 24 m patch."""
    return [Segment(0, 0.5, 0, 0.25), Segment(40, 0.8, 0, 0.4), Segment(80, 0.3, 0, -0.2)]


def _track_one(args: tuple[str, tuple[float, float, float]]) -> dict:
    robot, cmd = args
    world = make_world("flat", 0)
    # Start off-centre on the side that keeps a circle or a straight line on the patch.
    start = (-9.0, 0.0, 0.0) if cmd[2] == 0 else (0.0, 0.0, 0.0)
    res = drive(world, robot, [Segment(0.0, *cmd)], TRACK_SECONDS, start=start)
    stats = tracking_stats(res, settle=SETTLE_SECONDS)
    return {
        "cmd": {"vx": cmd[0], "vy": cmd[1], "wz": cmd[2]},
        "mean": stats["mean"],
        "rms": stats["rms"],
        "fell": res.fell_at is not None,
    }


def _survive_one(args: tuple[str, str]) -> dict:
    robot, terrain = args
    schedule = survival_schedule()
    if terrain.startswith("turn:"):
        terrain, schedule = terrain[5:], turning_schedule()
    res = drive(_terrain(terrain), robot, schedule, SURVIVE_SECONDS, start=(0, 0, 0))
    up = res.fell_at if res.fell_at is not None else float(res.times[-1] + 0.01)
    return {"upright_s": round(float(up), 2), "fell": res.fell_at is not None}


def _start_one(args: tuple[str, str, int]) -> dict:
    """Stand ``START_SECONDS`` at the robot's ESRIC start pose on a world (no goal)."""
    robot, world_name, seed = args
    world = make_world(world_name, seed)
    place = {p.kind: p for p in esric_team_placements(world)}.get(robot)
    if place is None:  # a kind the ESRIC team lacks stands where Spot would
        place = esric_team_placements(world)[0]
    res = drive(world, robot, [Segment(0.0)], START_SECONDS, start=(place.x, place.y, place.yaw))
    return {"world": world_name, "seed": seed, "fell": res.fell_at is not None,
            "fell_at": None if res.fell_at is None else round(float(res.fell_at), 2)}


def bench_locomotion(robots: list[str] | None = None, workers: int | None = None) -> dict:
    """Tracking on flat ground and 120 s survival on each test terrain, for each robot."""
    robots = robots or names()
    workers = workers or min(2, os.cpu_count() or 1)
    track_jobs = [(r, c) for r in robots for c in tracking_commands(load(r).capabilities.top_speed)]
    surv_jobs = [(r, t) for r in robots for t in terrains_for(r)]
    surv_jobs += [(r, f"turn:{t}") for r in robots if load(r).capabilities.legged
                  and load(r).capabilities.top_speed >= SLOW_WALKER for t in TURNING_TERRAINS]
    start_jobs = [(r, w, s) for r in robots for w in START_WORLDS for s in START_SEEDS]
    with ProcessPoolExecutor(workers) as pool:
        tracks = list(pool.map(_track_one, track_jobs))
        survs = list(pool.map(_survive_one, surv_jobs))
        starts = list(pool.map(_start_one, start_jobs))
    out: dict = {"robots": {r: {"tracking": [], "terrain": {}, "starts": []} for r in robots}}
    for (r, _), t in zip(track_jobs, tracks, strict=True):
        out["robots"][r]["tracking"].append(t)
    for (r, terrain), s in zip(surv_jobs, survs, strict=True):
        out["robots"][r]["terrain"][terrain] = s
    for (r, _w, _s), st in zip(start_jobs, starts, strict=True):
        out["robots"][r]["starts"].append(st)
    for r in robots:
        check = _floor_check(r, out["robots"][r]["tracking"])
        if check is not None:
            out["robots"][r]["floors"] = check
    out["settings"] = {
        "track_seconds": TRACK_SECONDS,
        "settle_seconds": SETTLE_SECONDS,
        "survive_seconds": SURVIVE_SECONDS,
        "start_seconds": START_SECONDS,
        "gait_average_window_s": 1.0,
    }
    return out


def esric_team_placements(world) -> list[Placement]:
    """Spot, ANYmal and the Husky side by side at the world's base, fanned out north-east."""
    bx, by = world.base
    return [
        Placement("spot", "spot", bx + 1.5, by, 0.3),
        Placement("anymal", "anymal", bx, by + 1.5, 1.2),
        Placement("husky", "husky", bx + 1.0, by + 3.0, 0.75),
    ]


# Velocity goals of the speed benchmark: 0.5 m/s with slight turns away from each other, so
# over its 22 s the three paths fan out and stay on the terrain (an earlier 0.1 rad/s
# turn for all three walked ANYmal off the west edge at ~25 s).
BENCH_GOALS = {"spot": (0.5, 0.0, -0.02), "anymal": (0.5, 0.0, 0.02), "husky": (0.5, 0.0, 0.0)}


def bench_sim(
    seconds: float = 20.0, block_ticks: int = 50, resolution: float | None = None
) -> dict:
    """Real-time factors of bare physics and of physics + controllers, measured interleaved.

    The team first walks for 2 s so contacts are realistic. Then blocks of
    ``block_ticks`` control periods alternate: the full stack, then bare ``mj_step`` on a
    copy of the data as it was at the stack block's start, replaying the controls the
    stack wrote (so both blocks step the same trajectory; frozen controls let the robots
    sag into a different, cheaper contact state). Alternating blocks puts both
    measurements under the same machine load. The factors come from the median block
    (this machine is shared: a block that another process interrupted is an outlier, and
    a median ignores it where a total would not); the totals are reported beside them,
    and the same medians in CPU time (``*_cpu``: time given to other processes left out).

    Args:
        seconds: Sim seconds measured (after the 2 s warm-up).
        block_ticks: Control periods per block.
        resolution: Terrain sample spacing, m (default: the ESRIC world's 0.1 m).
    """
    world = lunar(1, LunarConfig(resolution=resolution)) if resolution else make_world("lunar", 1)
    scene = build_scene(world, esric_team_placements(world))
    for r in scene.robots:
        r.controller.set_goal(*BENCH_GOALS[r.name])
    runner = Runner(scene)
    runner.run(2.0)
    m, d = scene.model, scene.data
    # The bare-physics blocks run on a copy of the data: restoring the stack's own data
    # from a saved state left its kinematics and sensors (derived, not state) at the bare
    # block's end, and the controllers' first tick read those — ANYmal fell at 3.7 s of
    # every run, so the stack measured a fallen robot. On a copy the stack runs on as in
    # a real run, and each bare block still starts from the stack block's start state.
    bare = mujoco.MjData(m)
    stack_blocks: list[float] = []
    pure_blocks: list[float] = []
    # The same blocks in this thread's CPU time: time the machine gave to other processes
    # does not count there. Under heavy load the wall-clock medians are biased against
    # the longer (stack) blocks, which are interrupted more often.
    stack_cpu: list[float] = []
    pure_cpu: list[float] = []
    cpu = time.thread_time
    # The controls the stack wrote, tick by tick: the bare block replays them, so it steps
    # the very same trajectory (bit for bit) and only the controllers' cost differs.
    ctrls = np.empty((block_ticks, m.nu))
    block_s = block_ticks * runner.control_dt
    while len(stack_blocks) * block_s < seconds - 1e-9:
        mujoco.mj_copyData(bare, m, d)
        c0, t0 = cpu(), time.perf_counter()
        for k in range(block_ticks):
            runner.tick()
            ctrls[k] = d.ctrl
        stack_blocks.append(time.perf_counter() - t0)
        stack_cpu.append(cpu() - c0)
        c0, t0 = cpu(), time.perf_counter()
        for k in range(block_ticks):
            bare.ctrl[:] = ctrls[k]
            mujoco.mj_step(m, bare, runner.substeps)
        pure_blocks.append(time.perf_counter() - t0)
        pure_cpu.append(cpu() - c0)
    if not np.array_equal(bare.qpos, d.qpos):
        raise RuntimeError("bench sim: the bare replay left the stack's trajectory")
    sim_s = len(stack_blocks) * block_s
    stack_med = float(np.median(stack_blocks))
    pure_med = float(np.median(pure_blocks))
    pure = block_s / pure_med
    stack = block_s / stack_med
    ticks = block_ticks
    fallen = [r.name for r in scene.robots if r.controller.fallen]
    return {
        "world": {
            "name": "lunar",
            "shape": list(world.terrain.shape),
            "resolution": world.terrain.resolution,
        },
        "robots": [r.name for r in scene.robots],
        "sim_seconds": round(sim_s, 3),
        "blocks": len(stack_blocks),
        "pure_rtf": round(pure, 2),
        "stack_rtf": round(stack, 2),
        "overhead_ratio": round(stack / pure, 3),
        "pure_rtf_total": round(sim_s / sum(pure_blocks), 2),
        "stack_rtf_total": round(sim_s / sum(stack_blocks), 2),
        "physics_us_per_step": round(pure_med / (ticks * runner.substeps) * 1e6, 1),
        "controller_us_per_tick": round((stack_med - pure_med) / ticks * 1e6, 1),
        "overhead_ratio_cpu": round(float(np.median(pure_cpu)) / float(np.median(stack_cpu)), 3),
        "controller_cpu_us_per_tick": round(
            (float(np.median(stack_cpu)) - float(np.median(pure_cpu))) / ticks * 1e6, 1),
        "fallen": fallen,
    }
