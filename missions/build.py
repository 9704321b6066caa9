"""Building a run: the one place where scenario fields become runtime configurations.

Everything downstream (the robots' sim side, their autonomy, mission control, the network,
the evaluation) receives typed configs made here, never the scenario itself, so a field's
meaning is decided once.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from autonomy.agent import AgentConfig, StepTimes
from autonomy.codec import Keyring
from autonomy.mapping import GridSpec
from autonomy.network import LinkParams
from autonomy.seeding import stream
from autonomy.utility import Weights
from missions.scenario import LidarSpec, LinkSpec, RobotEntry, Scenario, ScenarioError
from robots.base import Capabilities
from sim.lidar import LidarPattern
from worlds.generators import LunarConfig, TabernasConfig, desert, lunar, make_world, tabernas
from worlds.terrain import World

if TYPE_CHECKING:
    from autonomy.keys import CreatorKeys

#: Task kinds an explore-only run keeps (frontier exploration, and going home to charge).
EXPLORE_ONLY_KINDS = ("exploration", "recharge")


def build_world(scn: Scenario) -> World:
    """Generate (or load) the scenario's world."""
    w = scn.world
    seed = scn.seed if w.seed is None else w.seed
    if w.terrain_file:
        from worlds.io import load_terrain

        grid = load_terrain(w.terrain_file)
        return World("file", seed, grid, base=grid.center)
    if w.generator == "lunar":
        cfg = LunarConfig(
            size=w.size_m, resolution=w.resolution_m, craters=w.craters, rocks=w.rocks,
            science_fraction=w.science_fraction, habitat=w.habitat, deposits=w.deposits,
        )
        return lunar(seed, cfg)
    if w.generator == "desert":
        return desert(seed, size=w.size_m, resolution=w.resolution_m)
    if w.generator == "indoor":
        from worlds.indoor import DEFAULT_PLAN, FloorPlan, build_indoor

        plan = scn.floor_plan or FloorPlan.model_validate(DEFAULT_PLAN)
        return build_indoor(plan, seed, resolution=w.resolution_m)
    if w.generator == "tabernas":
        # ``rocks`` are the float rocks; the outcrops come with the generator's defaults.
        return tabernas(seed, TabernasConfig(
            size=w.size_m, resolution=w.resolution_m, rocks=w.rocks,
            science_fraction=w.science_fraction, deposits=w.deposits))
    return make_world(w.generator, seed)


def link_params(spec: LinkSpec, blackouts: list[tuple[float, float]]) -> LinkParams:
    """The network model's parameters of one class of link."""
    return LinkParams(
        latency_s=spec.latency_s,
        bandwidth_Bps=spec.bandwidth_bps / 8.0,
        loss=spec.loss,
        duplicate=spec.duplication,
        # Reordering comes from jitter larger than the gap between frames.
        jitter_s=0.5 * spec.reorder,
        range_m=spec.range_m if spec.range_m is not None else math.inf,
        blackouts=tuple(blackouts),
    )


#: The reference planner's links: perfect and instant.
PERFECT_LINK = LinkParams(latency_s=0.0, bandwidth_Bps=math.inf)


def blackout_windows(scn: Scenario, duration: float) -> list[tuple[float, float]]:
    """The scheduled blackouts plus random ones drawn from the seed (Poisson arrivals)."""
    if not math.isfinite(duration):
        raise ScenarioError(f"duration_s: expected a finite number of seconds, got {duration}")
    out = [(b.start_s, b.end_s) for b in scn.comms.blackouts]
    rb = scn.comms.random_blackouts
    if rb.per_hour > 0:
        rng = stream(scn.seed, "blackouts")
        t = 0.0
        while True:
            t += float(rng.exponential(3600.0 / rb.per_hour))
            if t >= duration:
                break
            out.append((t, t + float(rng.exponential(rb.mean_s))))
    return sorted(out)


def creator_keys(scn: Scenario, ids: list[str], own: str | None = None) -> CreatorKeys | None:
    """The writers' Ed25519 creation keys: from ``security.keys_dir`` (relative paths from
    the working directory), else derived from the seed when ``security.sign_creations``
    (not secret: a simulation convenience), else None (creations unsigned).

    ``own``: a process that runs one writer only (a robot's autonomy process) loads every
    public key and that writer's private key alone; None: every private key (the whole team
    simulated in one process).
    """
    sec = scn.security
    if sec.keys_dir:
        from autonomy.keys import KeyFileError, load_key_dir

        try:
            return load_key_dir(sec.keys_dir, ids, None if own is None else [own])
        except KeyFileError as e:
            raise ScenarioError(f"security.keys_dir: {e}") from None
    if sec.sign_creations:
        from autonomy.keys import derive_keys

        keys = derive_keys(scn.seed, ids)
        return keys if own is None else keys.for_node(own)
    return None


def keyring(scn: Scenario, ids: list[str], own: str | None = None) -> Keyring | None:
    """The team's keys: the HMAC keyring of the frame layer and, when the scenario signs
    creations, the writers' Ed25519 keys (None when the scenario signs nothing); ``own`` as
    in :func:`creator_keys`."""
    keys = scn.security.keyring
    creators = creator_keys(scn, ids, own)
    if not keys:
        return None if creators is None else Keyring({}, creators, frames=False)
    missing = [k for k in ids if k not in keys]
    if missing:
        raise ScenarioError(f"security.keyring: missing keys for {missing}")
    try:
        return Keyring({k: bytes.fromhex(v) for k, v in keys.items()}, creators)
    except ValueError:
        raise ScenarioError("security.keyring: expected hexadecimal keys") from None


def lidar_pattern(lp: LidarSpec) -> LidarPattern:
    """A robot's mapping lidar."""
    return LidarPattern(
        channels=lp.channels, vfov=(math.radians(lp.vfov_deg[0]), math.radians(lp.vfov_deg[1])),
        h_samples=lp.horizontal, max_range=lp.range_m, rate_hz=lp.rate_hz,
        range_noise=lp.noise_m, dropout=lp.dropout,
    )


def step_times(scn: Scenario) -> StepTimes:
    """Durations of the behaviours' steps."""
    tt = scn.task_times
    return StepTimes(tt.rock_candidate_image_s, tt.rock_analysis_grind_s,
                     tt.rock_analysis_closeup_s, tt.xrf_measure_s, tt.ground_analysis_s,
                     tt.recharge_s)


def map_spec(world: World, cell: float) -> GridSpec:
    """The grid every robot maps on (the world's bounds at the mapping cell size)."""
    bounds = tuple(float(b) for b in world.terrain.bounds)
    return GridSpec.from_bounds(bounds, cell)


def science_config(scn: Scenario, arena: np.ndarray) -> tuple[tuple[float, float], float, float]:
    """(ground-grid origin, dense spacing, titanium threshold) for deposit outlining."""
    origin = (float(arena[:, 0].min() + scn.science.ground_grid_m / 2),
              float(arena[:, 1].min() + scn.science.ground_grid_m / 2))
    return origin, scn.science.dense_spacing_m, scn.science.titanium_threshold


def agent_config(scn: Scenario, entry: RobotEntry, cap: Capabilities, *, planner: str,
                 world: World, arena: np.ndarray, base: tuple[float, float],
                 explore_only: bool = False) -> AgentConfig:
    """One robot's autonomy configuration from its team entry and its kind's capabilities.

    Type values name only kinds the robot can do (the schema checks that); an entry without
    any gives every capability 10. The autonomy keeps a margin below the controller's
    limits (``Capabilities.speed_margin``, ``yaw_margin``): turning fast, or trotting at
    full speed on crater walls, was where the quadrupeds fell.
    """
    tv = dict(entry.type_values) or {k: 10.0 for k in cap.task_kinds}
    tv = {k: v for k, v in tv.items() if k in cap.task_kinds}
    if explore_only:
        tv = {k: v for k, v in tv.items() if k in EXPLORE_ONLY_KINDS}
    explorer = "exploration" in tv and tv["exploration"] >= 0.5 * max(tv.values())
    # Battery per metre at top speed: the datasheet power over the battery energy.
    per_m = (cap.power_idle_w + cap.power_per_mps_w * cap.top_speed) / (
        3600.0 * cap.battery_wh * cap.top_speed)
    mission = scn.mission
    return AgentConfig(
        robot_id=entry.name, top_speed=cap.speed_margin * cap.top_speed,
        top_yaw_rate=cap.yaw_margin * cap.top_yaw_rate,
        type_values=tv,
        weights=Weights(entry.weights.type, entry.weights.path, entry.weights.battery,
                        entry.weights.health),
        base=base, arena=arena, map_bounds=tuple(float(b) for b in world.terrain.bounds),
        cell=scn.mapping.cell_m, mapping_range=scn.mapping.range_m, max_step=cap.max_step_m,
        planner=planner,
        depth=scn.planner.depth, plan_period_s=scn.planner.period_s, lease_s=scn.planner.lease_s,
        explorer=explorer, detect_rocks=not explore_only,
        arm=cap.arm, times=step_times(scn),
        science=science_config(scn, arena),
        battery_per_m=per_m, team=tuple(r.name for r in scn.team),
        behaviours=dict(mission.behaviours),
        task_sources=tuple(s for s in mission.task_sources if s in robot_task_source_names()),
        comms=comms_config(scn), radiation=radiation_config(scn),
        slow_zones=slow_zones(scn, world), turn_guard_m=scn.indoor.turn_guard_m if scn.indoor else 0.0,
        legged=cap.legged, kind=entry.kind, path_cost=mission.path_cost, targets=mission.targets,
        map_uplink=(up.period_s, up.max_bytes) if (up := scn.comms.map_uplink) else None,
    )


def indoor_parts(world: World):
    """(radio model, radiation field) of an indoor world; (None, None) for others."""
    plan = getattr(world, "plan", None)
    if plan is None:
        return None, None
    from sim.radiation import RadiationField
    from sim.radio import RadioModel

    return RadioModel(plan, world.walls), RadiationField(plan, world.walls)


def comms_config(scn: Scenario):
    """The robots' outbox and return-to-comm settings (None outside indoor missions)."""
    if scn.indoor is None:
        return None
    from autonomy.connectivity import CommsConfig

    i = scn.indoor
    return CommsConfig(i.good_quality, i.send_quality, i.max_wait_s, i.resend_s,
                       i.connectivity_cell_m)


def slow_zones(scn: Scenario, world: World) -> tuple[tuple[float, float, float, float, float], ...]:
    """Door sills and cable ramps of an indoor world's floor plan, inflated by
    ``indoor.sill_margin_m``, with ``indoor.sill_speed_mps`` (empty outside indoor missions
    or with no limit)."""
    plan = getattr(world, "plan", None)
    if scn.indoor is None or plan is None or scn.indoor.sill_speed_mps <= 0:
        return ()
    from worlds.indoor import floor_features

    m, v = scn.indoor.sill_margin_m, scn.indoor.sill_speed_mps
    return tuple((b.xmin - m, b.ymin - m, b.xmax + m, b.ymax + m, v)
                 for b, _h, _shape in floor_features(plan))


def radiation_config(scn: Scenario):
    """The robots' radiation-mapping settings (None outside indoor missions)."""
    if scn.indoor is None:
        return None
    from autonomy.radiation_map import RadiationConfig

    i = scn.indoor
    return RadiationConfig(i.dosimeter_cps_per_usv_h, i.dose_cell_m, i.dose_batch_s,
                           i.survey_spacing_m, i.dwell_s, i.alarm_usv_h)


def robot_task_source_names() -> list[str]:
    """Task sources that run on the robots (the rest run at mission control)."""
    from autonomy.task_sources import task_source_names

    return task_source_names()
