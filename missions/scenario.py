"""Scenario files: the schema, loading with clear errors, and ``--set`` overrides.

A scenario is YAML validated against typed models (pydantic, ``extra="forbid"``), so an
unknown key, a wrong type or an out-of-range value is reported with its path, e.g.
``team[1].weights.path: expected a number, got 'fast'``. Geometry that cannot work (a start
pose outside the world, an arena outside the terrain) is checked too.

Names are checked against the registries, the one list of each (so a kind added at run time
with its ``register...()`` validates too): robot kinds (``robots.registry``), planners
(``autonomy.baselines``), worlds (``worlds.generators``), fault kinds (``sim.faults``) and
task kinds (``autonomy.tasks``), e.g.
``esric.yaml: team[1].kind: unknown robot 'spott'; expected one of: anymal, husky, spot``.
No number may be infinite or NaN (a YAML ``1e309`` is inf), and seeds are unsigned 32-bit.
"""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from autonomy.seeding import SEED_MAX  # seeds are unsigned 32-bit; never masked
from worlds.indoor import FloorPlan

SCENARIO_DIR = Path(__file__).parent / "scenarios"


def check_positive(value: float) -> float:
    """A positive, finite number (the schema's ``Pos`` fields and the CLI's options).

    Raises:
        ValueError: ``value`` is not > 0, or is infinite or NaN.
    """
    v = float(value)
    # isfinite: "inf" would run forever, and "nan" compares false with everything.
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"expected a positive finite number, got {value!r}")
    return v


def check_seed(value: int) -> int:
    """A seed in ``0 .. 2**32 - 1``.

    Raises:
        ValueError: Out of range (never masked).
    """
    if not 0 <= value <= SEED_MAX:
        raise ValueError(f"expected a seed in 0..{SEED_MAX}, got {value!r}")
    return value


def _one_of(what: str, name: str, known: list[str]) -> str:
    return f"unknown {what} {name!r}; expected one of: {', '.join(known)}"


def _robot_kind(name: str) -> str:
    from robots import registry

    if name not in registry.names():
        raise ValueError(_one_of("robot", name, registry.names()))
    return name


def _planner_name(name: str) -> str:
    from autonomy.baselines import planner_names

    if name not in planner_names():
        raise ValueError(_one_of("planner", name, planner_names()))
    return name


def _world_name(name: str) -> str:
    from worlds.generators import world_names

    if name not in world_names():
        raise ValueError(_one_of("world", name, world_names()))
    return name


def _fault_kind(name: str) -> str:
    from sim.faults import fault_names

    if name not in fault_names():
        raise ValueError(_one_of("fault kind", name, fault_names()))
    return name


NonNeg = Annotated[float, Field(ge=0)]
Pos = Annotated[float, AfterValidator(check_positive)]
Frac = Annotated[float, Field(ge=0, le=1)]
Seed = Annotated[int, AfterValidator(check_seed)]
RobotKind = Annotated[str, AfterValidator(_robot_kind)]
PlannerName = Annotated[str, AfterValidator(_planner_name)]
WorldName = Annotated[str, AfterValidator(_world_name)]
FaultKind = Annotated[str, AfterValidator(_fault_kind)]


class ScenarioError(ValueError):
    """A scenario that cannot be loaded; the message names the field and what was expected."""


class _Strict(BaseModel):
    # allow_inf_nan=False: every float of every model (nested models, tuples, lists and
    # dict values included) must be finite.
    model_config = ConfigDict(extra="forbid", validate_default=True, allow_inf_nan=False)


class WorldSpec(_Strict):
    """Which world to generate (or load) and how big."""

    generator: WorldName = "lunar"
    seed: Seed | None = None
    size_m: Annotated[float, Field(ge=10, le=400)] = 52.0
    resolution_m: Annotated[float, Field(ge=0.02, le=1.0)] = 0.1
    craters: Annotated[int, Field(ge=0, le=200)] = 9
    rocks: Annotated[int, Field(ge=0, le=2000)] = 60
    science_fraction: Frac = 0.15
    habitat: bool = True
    deposits: Annotated[int, Field(ge=0, le=10)] = 1
    terrain_file: str | None = None
    #: Gravitational acceleration, m/s²: 9.81 Earth (ESRIC's hall), 1.62 Moon, 3.71 Mars.
    gravity_mps2: Annotated[float, Field(gt=0.5, le=30.0)] = 9.81


class Pose2D(_Strict):
    """A start pose on the ground."""

    x: float
    y: float
    yaw: float = 0.0


class Weights(_Strict):
    """Per-robot weights of the utility features (paper §2.2)."""

    type: NonNeg = 1.0
    path: NonNeg = 1.0
    battery: NonNeg = 1.0
    health: NonNeg = 10.0


class LidarSpec(_Strict):
    """Lidar pattern."""

    channels: Annotated[int, Field(ge=1, le=128)] = 16
    horizontal: Annotated[int, Field(ge=8, le=4096)] = 180
    vfov_deg: tuple[float, float] = (-25.0, 5.0)
    range_m: Annotated[float, Field(gt=0.5, le=200)] = 6.0
    rate_hz: Annotated[float, Field(gt=0, le=50)] = 2.0
    noise_m: NonNeg = 0.01
    dropout: Frac = 0.01


class RobotEntry(_Strict):
    """One robot of the team."""

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    kind: RobotKind
    start: Pose2D
    weights: Weights = Weights()
    type_values: dict[str, float] = Field(default_factory=dict)
    battery_start: Frac = 1.0
    lidar: LidarSpec = LidarSpec()
    #: Probability that its terrain classifier mislabels a ground hit (worlds with a
    #: ground-type map only; :mod:`autonomy.ground_classifier`).
    ground_confusion: Frac = 0.1
    #: The cautious slowdown in its low-level control (issue 13 item 6:
    #: ``robots/quadruped/caution.py``, with its kind's ``CAUTION`` thresholds); only kinds
    #: that declare one.
    caution: bool = False

    @field_validator("caution")
    @classmethod
    def _has_caution(cls, on: bool, info: ValidationInfo) -> bool:
        kind = info.data.get("kind")
        if on and kind is not None and caution_params(kind) is None:
            raise ValueError(f"a {kind} has no cautious slowdown; kinds with one: "
                             f"{', '.join(caution_kinds())}")
        return on

    @field_validator("type_values")
    @classmethod
    def _known_kinds(cls, tv: dict[str, float], info: ValidationInfo) -> dict[str, float]:
        from autonomy.tasks import kind_names
        from robots import registry

        known = kind_names()
        bad = [k for k in tv if k not in known]
        if bad:
            raise ValueError(_one_of("task kind", bad[0], known))
        kind = info.data.get("kind")  # absent when the kind itself was invalid
        if kind is None:
            return tv
        can = registry.capabilities(kind).task_kinds
        cannot = [k for k in tv if k not in can]
        if cannot:
            raise ValueError(f"a {kind} cannot do task kind {cannot[0]!r}; it can do: "
                             f"{', '.join(can)}")
        return tv


class UserRobotSpec(_Strict):
    """A user's own quadruped kind (robots/user): an MJCF and its mapping file.

    It is registered as it validates, before the team (declared after ``robots``), so a
    team entry can name it; ``mapping`` is relative to the scenario file and is kept
    absolute, so a worker that validates the scenario again registers it too.
    """

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    mapping: str

    @field_validator("mapping")
    @classmethod
    def _register(cls, mapping: str, info: ValidationInfo) -> str:
        from robots.user import register_user_quadruped

        name = info.data.get("name")
        if name is None:  # the name itself was invalid
            return mapping
        base = Path((info.context or {}).get("base_dir", "."))
        path = (base / mapping).resolve()
        register_user_quadruped(path, name)
        return str(path)


class LinkSpec(_Strict):
    """A class of network link."""

    latency_s: NonNeg = 0.05
    bandwidth_bps: Pos = 250_000.0
    loss: Frac = 0.0
    duplication: Frac = 0.0
    reorder: Frac = 0.0
    range_m: Pos | None = None


class Window(_Strict):
    """A time window [start_s, end_s)."""

    start_s: NonNeg
    end_s: NonNeg

    @model_validator(mode="after")
    def _ordered(self) -> Window:
        if self.end_s <= self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be after start_s ({self.start_s})")
        return self


class RandomBlackouts(_Strict):
    """Sudden full blackouts drawn from the scenario seed."""

    per_hour: NonNeg = 0.0
    mean_s: Pos = 60.0


class MapUplinkSpec(_Strict):
    """Each robot's own map tiles to mission control, in small frames at a slow rate.

    Mission control's link is narrow (20 kbit/s in ESRIC): a 2 500 B frame every 5 s is a
    fifth of each robot's link and holds it for 1 s, so claims and images do not wait long
    behind it. At ~10 B a mapped cell, that is ~50 cells/s a robot: mission control's map
    lags the robots' (at 10 s it held 22 % of the arena when the team had mapped 55 %).
    """

    period_s: Pos = 5.0
    max_bytes: Annotated[int, Field(ge=600, le=100_000)] = 2500
    digest_period_s: Pos = 60.0


class CommsSpec(_Strict):
    """Communication conditions."""

    robots: LinkSpec = LinkSpec()
    mission_control: LinkSpec = LinkSpec(latency_s=5.0, bandwidth_bps=20_000.0, loss=0.02)
    #: The team's map at mission control (None: mission control holds no map).
    map_uplink: MapUplinkSpec | None = MapUplinkSpec()
    blackouts: list[Window] = Field(default_factory=list)
    random_blackouts: RandomBlackouts = RandomBlackouts()


class AssignSpec(_Strict):
    """An operator's assignment: ``task`` (a task id such as ``mc:3``, or a fixture's key
    such as ``pump_panel/valve/drain``) goes to the robot ``robot``."""

    task: Annotated[str, Field(min_length=1)]
    robot: Annotated[str, Field(min_length=1)]


class DriveSpec(_Strict):
    """Assisted teleoperation: the operator drives ``robot`` with these velocity goals (its
    body frame: m/s, m/s, rad/s) over the mission-control link until ``until_s``."""

    robot: Annotated[str, Field(min_length=1)]
    vx: Annotated[float, Field(ge=-1.5, le=1.5)] = 0.0
    vy: Annotated[float, Field(ge=-1.0, le=1.0)] = 0.0
    wz: Annotated[float, Field(ge=-1.0, le=1.0)] = 0.0
    until_s: Pos


class OperatorAction(_Strict):
    """One scheduled operator action (levels of autonomy): at ``at_s``, either ``assign``
    or ``drive``."""

    at_s: NonNeg
    assign: AssignSpec | None = None
    drive: DriveSpec | None = None

    @model_validator(mode="after")
    def _one(self) -> OperatorAction:
        if (self.assign is None) == (self.drive is None):
            raise ValueError("expected exactly one of assign: {task, robot} or drive: "
                             "{robot, vx, vy, wz, until_s}")
        if self.drive is not None and self.drive.until_s <= self.at_s:
            raise ValueError(f"drive.until_s: {self.drive.until_s:g} s is not after at_s "
                             f"({self.at_s:g} s)")
        return self


class OperatorSpec(_Strict):
    """Mission control's operators (``actions``: scheduled assignments and teleoperation;
    none by default, as in ESRIC)."""

    count: Annotated[int, Field(ge=1, le=20)] = 1
    review_time_s: NonNeg = 30.0
    error_rate: Frac = 0.05
    actions: list[OperatorAction] = Field(default_factory=list)


class PlannerSpec(_Strict):
    """The task planner every robot runs."""

    name: PlannerName = "paper"
    depth: Annotated[int, Field(ge=1, le=8)] = 3
    period_s: Pos = 1.0
    lease_s: Pos = 30.0


class TaskTimes(_Strict):
    """Durations of the task steps, seconds of sim time (realistic defaults)."""

    rock_candidate_image_s: NonNeg = 8.0
    rock_analysis_grind_s: NonNeg = 60.0
    rock_analysis_closeup_s: NonNeg = 10.0
    xrf_measure_s: NonNeg = 60.0
    ground_analysis_s: NonNeg = 45.0
    recharge_s: NonNeg = 600.0


class ScienceSpec(_Strict):
    """Ground sampling and deposit outlining."""

    ground_grid_m: Annotated[float, Field(ge=1, le=50)] = 8.0
    dense_spacing_m: Annotated[float, Field(ge=0.5, le=20)] = 2.0
    titanium_threshold: Annotated[float, Field(ge=0, le=1)] = 0.04
    xrf_noise: NonNeg = 0.003


class MappingSpec(_Strict):
    """Mapping and coverage."""

    range_m: Pos = 5.0
    cell_m: Annotated[float, Field(ge=0.05, le=2)] = 0.2


class FaultSpec(_Strict):
    """One fault injected at a sim time."""

    kind: FaultKind
    at_s: NonNeg
    robot: str | None = None
    duration_s: Pos | None = None
    severity: Frac = 0.5
    groups: list[list[str]] | None = None
    wipe: bool = True


class SecuritySpec(_Strict):
    """Message authentication.

    ``keyring``: hex HMAC keys of the frame layer (every frame carries its sender's MAC).
    ``keys_dir``: a directory of per-writer Ed25519 keys (``<id>.key``, ``<id>.pub``, made by
    ``fieldsim keygen``): every robot and mission control signs the tasks it creates and
    accepts a new task only with its creator's signature. ``sign_creations``: the same with
    keys derived from the scenario seed when no ``keys_dir`` is given (a test and simulation
    convenience, not security: the seed gives away every key). Neither: creations are not
    signed, exactly as before.
    """

    keyring: dict[str, str] = Field(default_factory=dict)
    keys_dir: str | None = None
    sign_creations: bool = False
    intruders: Annotated[int, Field(ge=0, le=10)] = 0


def _task_source(name: str) -> str:
    from autonomy.task_sources import task_source_names
    from missions.control import mc_source_names

    known = sorted(set(task_source_names()) | set(mc_source_names()))
    if name not in known:
        raise ValueError(_one_of("task source", name, known))
    return name


def _behaviour(name: str) -> str:
    from autonomy.behaviours import behaviour_names

    if name not in behaviour_names():
        raise ValueError(_one_of("behaviour", name, behaviour_names()))
    return name


def _task_kind(name: str) -> str:
    from autonomy.tasks import kind_names

    if name not in kind_names():
        raise ValueError(_one_of("task kind", name, kind_names()))
    return name


def _term(name: str) -> str:
    from missions.evaluation import term_names

    if name not in term_names():
        raise ValueError(_one_of("evaluation term", name, term_names()))
    return name


def _panel(name: str) -> str:
    from missions.recording import panel_names

    if name not in panel_names():
        raise ValueError(_one_of("recording panel", name, panel_names()))
    return name


def _robot_sources() -> list[str]:
    from autonomy.task_sources import DEFAULT_TASK_SOURCES

    return list(DEFAULT_TASK_SOURCES)


def _behaviours() -> dict[str, str]:
    from autonomy.behaviours import DEFAULT_BEHAVIOURS

    return dict(DEFAULT_BEHAVIOURS)


def _path_cost(name: str) -> str:
    from autonomy.pathcost import path_cost_names

    if name not in path_cost_names():
        raise ValueError(_one_of("path cost", name, path_cost_names()))
    return name


def _targets(name: str) -> str:
    from autonomy.targets import target_generator_names

    if name not in target_generator_names():
        raise ValueError(_one_of("target generator", name, target_generator_names()))
    return name


def caution_params(kind: str):
    """The cautious slowdown's parameters a robot kind declares
    (:attr:`robots.registry.RobotDefinition.caution`), or None: its controller has none, or
    the kind is unknown (the team check names that)."""
    from robots import registry

    if kind not in registry.ROBOTS:
        return None
    return registry.load(kind).caution


def caution_kinds() -> list[str]:
    """The robot kinds whose controller has a cautious slowdown."""
    from robots import registry

    return [k for k in registry.names() if caution_params(k) is not None]


def _caution(name: str) -> str:
    if name not in ("on", "off"):
        raise ValueError(f"unknown caution setting {name!r}; expected one of: on, off")
    return name


#: The parts a scheduled swap may change, and the check of each one's names. ``caution``
#: is the low-level control's (the sim side of the robot), the others the autonomy's.
SWAPPABLE_PARTS = {"path_cost": _path_cost, "targets": _targets, "caution": _caution}

TaskSourceName = Annotated[str, AfterValidator(_task_source)]
PathCostName = Annotated[str, AfterValidator(_path_cost)]
TargetsName = Annotated[str, AfterValidator(_targets)]
BehaviourName = Annotated[str, AfterValidator(_behaviour)]
TaskKindName = Annotated[str, AfterValidator(_task_kind)]
TermName = Annotated[str, AfterValidator(_term)]
PanelName = Annotated[str, AfterValidator(_panel)]


class SwapSpec(_Strict):
    """A scheduled swap of one part while the mission runs.

    Attributes:
        at_s: Sim time of the swap (before the mission's end).
        part: Which part: ``path_cost``, ``targets`` or ``caution`` (the low-level
            control's cautious slowdown; a swap to every robot skips kinds without one).
        to: The registered name to swap in (``on`` / ``off`` for ``caution``).
        robot: One robot of the team, or None: every robot.
    """

    at_s: NonNeg
    part: str
    to: str
    robot: str | None = None

    @field_validator("to", mode="before")
    @classmethod
    def _yaml_switch(cls, v: object) -> object:
        # YAML reads a bare on / off as a boolean (the caution switch's names).
        return {True: "on", False: "off"}.get(v, v) if isinstance(v, bool) else v

    @model_validator(mode="after")
    def _known(self) -> SwapSpec:
        check = SWAPPABLE_PARTS.get(self.part)
        if check is None:
            raise ValueError(f"part: unknown part {self.part!r}; expected one of: "
                             f"{', '.join(SWAPPABLE_PARTS)}")
        try:
            check(self.to)
        except ValueError as e:
            raise ValueError(f"to: {e}") from None
        return self


class MissionSpec(_Strict):
    """The mission's parts, each a registered name (the defaults are ESRIC's).

    Attributes:
        task_sources: Where tasks come from: mission control's (``ground_grid``,
            ``operator_review``; :mod:`missions.control`) and the robots' own
            (``frontiers``, ``rock_candidates``, ``dense_ground_samples``;
            :mod:`autonomy.task_sources`).
        behaviours: Task kind → the behaviour that executes it (:mod:`autonomy.behaviours`);
            kinds without one use ``visit`` (go there, wait the task's duration).
        evaluation: Summary sections (:mod:`missions.evaluation`).
        recording: Recording panels (:mod:`missions.recording`).
        path_cost: The robots' path cost (:mod:`autonomy.pathcost`: ``shortest``,
            ``risk_aware``).
        targets: The robots' exploration target generator (:mod:`autonomy.targets`:
            ``frontier``, ``novelty``).
        swaps: Parts swapped while running (:class:`SwapSpec`), e.g. ``{at_s: 600, part:
            path_cost, to: risk_aware}``.
    """

    task_sources: list[TaskSourceName] = Field(default_factory=lambda: [
        "ground_grid", "operator_review", *_robot_sources()])
    behaviours: dict[TaskKindName, BehaviourName] = Field(default_factory=lambda: _behaviours())
    evaluation: list[TermName] = Field(default_factory=lambda: [
        "coverage", "robots", "tasks", "science", "comms", "reliability"])
    recording: list[PanelName] = Field(default_factory=lambda: [
        "robots", "coverage", "tasks", "paths", "lidar", "utilities", "maps", "log"])
    path_cost: PathCostName = "shortest"
    targets: TargetsName = "frontier"
    swaps: list[SwapSpec] = Field(default_factory=list)


class IndoorSpec(_Strict):
    """The robots' side of an indoor mission: the outbox and return-to-comm
    (:mod:`autonomy.connectivity`), the dosimeter and radiation mapping
    (:mod:`autonomy.radiation_map`)."""

    good_quality: Frac = 0.3
    send_quality: Frac = 0.05
    max_wait_s: Pos = 180.0
    resend_s: Pos = 12.0
    connectivity_cell_m: Pos = 1.0
    dosimeter_cps_per_usv_h: Pos = 3.0
    dose_cell_m: Pos = 1.0
    dose_batch_s: Pos = 60.0
    survey_spacing_m: Pos = 3.0
    dwell_s: Pos = 10.0
    alarm_usv_h: Pos = 20.0
    #: s the mission's end may take for the robots to bring their queued messages back
    #: to mission control (they stop work, go to good coverage, send); 0: none.
    drain_s: NonNeg = 300.0
    #: m/s, the speed the robots keep to within ``sill_margin_m`` of a door sill or a
    #: cable ramp of the floor plan (the drawings: Spot trotting over the lab's 3 cm sill
    #: at 1.3 m/s fell, seed 1); 0: no limit.
    sill_speed_mps: NonNeg = 0.5
    sill_margin_m: NonNeg = 0.8
    #: m, another robot's lidar returns this close stop a robot's turn in place (it steps
    #: away instead; a Husky turning against a standing ANYmal swept its legs away); 0: the
    #: outdoor guard (0.75 m, turning kept slow).
    turn_guard_m: NonNeg = 1.0


class Scenario(_Strict):
    """A whole mission."""

    name: Annotated[str, Field(min_length=1)]
    description: str = ""
    seed: Seed = 1
    duration_s: Pos = 14_400.0
    world: WorldSpec = WorldSpec()
    arena: list[tuple[float, float]] | None = None
    base: tuple[float, float] | None = None
    mapping: MappingSpec = MappingSpec()
    #: Users' own quadruped kinds, registered before ``team`` is checked (field order).
    robots: list[UserRobotSpec] = Field(default_factory=list)
    team: Annotated[list[RobotEntry], Field(min_length=1)]
    operators: OperatorSpec = OperatorSpec()
    comms: CommsSpec = CommsSpec()
    planner: PlannerSpec = PlannerSpec()
    task_times: TaskTimes = TaskTimes()
    science: ScienceSpec = ScienceSpec()
    faults: list[FaultSpec] = Field(default_factory=list)
    security: SecuritySpec = SecuritySpec()
    stop_at_coverage: Frac | None = None
    mission: MissionSpec = MissionSpec()
    #: The building of an indoor world (``world.generator: indoor``; worlds/indoor.py).
    floor_plan: FloorPlan | None = None
    indoor: IndoorSpec | None = None

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        names = [r.name for r in self.team]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"team: robot names must be unique, repeated: {dupes}")
        if self.arena is not None and len(self.arena) < 3:
            raise ValueError("arena: expected a polygon of at least 3 points")
        for i, f in enumerate(self.faults):
            if f.robot is not None and f.robot not in names:
                raise ValueError(f"faults[{i}].robot: {f.robot!r} is not in the team {names}")
        if self.floor_plan is not None:
            if self.world.generator != "indoor":
                raise ValueError("floor_plan: only an indoor world has one (world.generator: "
                                 f"indoor), got {self.world.generator!r}")
            for i, r in enumerate(self.team):
                if self.floor_plan.room_at(r.start.x, r.start.y) is None:
                    raise ValueError(f"team[{i}].start: ({r.start.x}, {r.start.y}) is not "
                                     "inside any room of the floor plan")
        for i, a in enumerate(self.operators.actions):
            part = a.assign or a.drive
            which = "assign" if a.assign is not None else "drive"
            if part.robot not in names:
                raise ValueError(f"operators.actions[{i}].{which}.robot: {part.robot!r} is not "
                                 f"in the team {names}")
        for i, sw in enumerate(self.mission.swaps):
            if sw.robot is not None and sw.robot not in names:
                raise ValueError(f"mission.swaps[{i}].robot: {sw.robot!r} is not in the team {names}")
            if sw.part == "caution" and sw.robot is not None:
                kind = next(r.kind for r in self.team if r.name == sw.robot)
                if caution_params(kind) is None:
                    raise ValueError(f"mission.swaps[{i}].robot: {sw.robot!r} (a {kind}) has no "
                                     "cautious slowdown")
            check_swap_time(i, sw.at_s, self.duration_s)
        return self


def check_swap_time(i: int, at_s: float, duration_s: float) -> None:
    """A swap must fall inside the mission.

    Raises:
        ValueError: ``at_s`` at or after the end (the message names the field).
    """
    if at_s >= duration_s:
        raise ValueError(f"mission.swaps[{i}].at_s: {at_s:g} s is not before the mission's end "
                         f"({duration_s:g} s)")


# ---------------------------------------------------------------------------- loading

_TYPE_WORDS = {
    "float_parsing": "expected a number",
    "float_type": "expected a number",
    "finite_number": "expected a finite number",
    "int_parsing": "expected a whole number",
    "int_type": "expected a whole number",
    "int_from_float": "expected a whole number",
    "bool_parsing": "expected true or false",
    "bool_type": "expected true or false",
    "string_type": "expected a string",
    "missing": "required field is missing",
    "extra_forbidden": "unknown field",
    "list_type": "expected a list",
    "dict_type": "expected a mapping",
    "model_type": "expected a mapping",
}


def _loc(parts: tuple) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out or "(top level)"


def format_validation_error(err: ValidationError, source: str) -> str:
    """One line per problem: ``source: path: what was expected, got what``."""
    lines = []
    for e in err.errors():
        loc = _loc(tuple(p for p in e["loc"] if not str(p).startswith("function-after")))
        msg = _TYPE_WORDS.get(e["type"], e["msg"])
        if e["type"] == "extra_forbidden":
            msg = "unknown field (check the spelling; see missions/scenarios/esric.yaml)"
        elif e["type"] == "literal_error":
            msg = f"expected one of {e['ctx']['expected']}"
        elif e["type"] in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
            msg = e["msg"].replace("Input should be", "expected a value")
        elif e["type"] == "value_error":
            msg = str(e["ctx"]["error"]) if "ctx" in e else e["msg"]
        got = e.get("input")
        if e["type"] not in ("missing", "value_error") and not isinstance(got, dict | list):
            msg += f", got {got!r}"
        lines.append(f"{source}: {msg}" if loc == "(top level)" else f"{source}: {loc}: {msg}")
    return "; ".join(lines)


def available() -> dict[str, Path]:
    """Scenario names that ship, with their files."""
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.yaml"))}


def resolve(name_or_path: str) -> Path:
    """The file of a shipped scenario name, or the given path.

    Raises:
        ScenarioError: Neither a shipped name nor an existing file; lists the names.
    """
    ships = available()
    if name_or_path in ships:
        return ships[name_or_path]
    p = Path(name_or_path)
    if p.is_file():
        return p
    raise ScenarioError(
        f"unknown scenario {name_or_path!r}: not a shipped mission ({', '.join(ships) or 'none'}) "
        "nor an existing file"
    )


_SET_RE = re.compile(r"^([A-Za-z_][\w]*(?:\[\d+\])*)(?:\.([A-Za-z_][\w]*(?:\[\d+\])*))*$")


def _split_key(key: str) -> list[str | int]:
    parts: list[str | int] = []
    for seg in key.split("."):
        m = re.fullmatch(r"([A-Za-z_]\w*)((?:\[\d+\])*)", seg)
        if m is None:
            if seg.isdigit():
                parts.append(int(seg))
                continue
            raise ScenarioError(f"--set {key}: expected a dotted path like team[1].weights.path")
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts


def apply_override(raw: dict, assignment: str) -> None:
    """Apply one ``key=value`` override (value parsed as YAML) to the raw scenario dict.

    Raises:
        ScenarioError: Malformed assignment, or a path through a missing list element.
    """
    if "=" not in assignment:
        raise ScenarioError(f"--set {assignment!r}: expected key=value, e.g. planner.depth=2")
    key, _, value_text = assignment.partition("=")
    key = key.strip()
    try:
        value = yaml.safe_load(value_text) if value_text.strip() else None
    except yaml.YAMLError:
        raise ScenarioError(f"--set {key}: the value {value_text!r} is not valid YAML") from None
    parts = _split_key(key)
    node: Any = raw
    for i, p in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(p, int):
            if not isinstance(node, list) or p >= len(node):
                raise ScenarioError(f"--set {key}: {_loc(tuple(parts[: i + 1]))} does not exist")
            node = node[p]
        else:
            if not isinstance(node, dict):
                raise ScenarioError(f"--set {key}: {_loc(tuple(parts[:i]))} is not a mapping")
            if p not in node or node[p] is None:
                node[p] = [] if isinstance(nxt, int) else {}
            node = node[p]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last > len(node):
            raise ScenarioError(f"--set {key}: index {last} is out of range")
        if last == len(node):
            node.append(value)
        else:
            node[last] = value
    else:
        if not isinstance(node, dict):
            raise ScenarioError(f"--set {key}: {_loc(tuple(parts[:-1]))} is not a mapping")
        node[last] = value


def load_raw(path: Path) -> dict:
    """Parse a scenario file to a dict.

    Raises:
        ScenarioError: Unreadable file, bad YAML, or not a mapping.
    """
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenarioError(f"{path}: not valid YAML{where}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: expected a mapping at the top level, got {type(raw).__name__}")
    return raw


def load_scenario(name_or_path: str, overrides: list[str] | None = None) -> Scenario:
    """Load, override and validate a scenario.

    Args:
        name_or_path: A shipped name (``esric``) or a YAML file.
        overrides: ``key=value`` assignments applied before validation.

    Raises:
        ScenarioError: With every problem's field path.
    """
    path = resolve(name_or_path)
    raw = load_raw(path)
    raw = copy.deepcopy(raw)
    for a in overrides or []:
        apply_override(raw, a)
    try:
        return Scenario.model_validate(raw, context={"base_dir": path.parent})
    except ValidationError as err:
        raise ScenarioError(format_validation_error(err, path.name)) from None
