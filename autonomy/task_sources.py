"""Where a robot's own tasks come from: task sources, registered by name.

A task source watches what the robot perceives and decides and proposes tasks — or closes
them once pointless. The robot runs the sources named in ``AgentConfig.task_sources``:

* ``frontiers`` — every ``FRONTIER_PERIOD_S``, exploration tasks at the merged map's
  frontiers (unless one is already near), and closes exploration tasks whose area has been
  seen (the latter even on a robot that is no explorer: the team's tasks stay current);
* ``rock_candidates`` — rock candidates detected on the robot's own map after each scan
  become ``rock_candidate`` tasks (``AgentConfig.detect_rocks``);
* ``dense_ground_samples`` — a positive ground sample proposes dense samples round it
  (:class:`autonomy.science.DepositMapper`): those inside the arena not yet planned become
  ``ground_analysis`` tasks.

A source sees the robot through a narrow :class:`TaskSourceContext` and reacts to three
hooks — :meth:`TaskSource.on_scan`, :meth:`TaskSource.on_decide`,
:meth:`TaskSource.on_ground_sample` — each a no-op by default.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from autonomy.frontiers import FrontierConfig, find_targets
from autonomy.mapping import GridMap
from autonomy.registry import Registry
from autonomy.rocks import RockConfig, RockTracker
from autonomy.tasks import Stage, Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig

#: How often the frontier source looks for frontiers and seen exploration tasks (s).
FRONTIER_PERIOD_S = 4.0
#: At most this many frontier targets (best first) are considered per cycle.
FRONTIER_TARGETS_MAX = 40
#: A frontier within this of a live exploration task adds nothing (m).
FRONTIER_NEAR_M = 3.0
#: A rock candidate within this of an earlier rock task (done ones too) is that rock (m).
ROCK_NEAR_M = 1.0
#: A dense sample within this of a planned or done ground analysis is already planned (m).
DENSE_NEAR_M = 0.5


class TaskSourceContext(Protocol):
    """The robot as a task source sees it."""

    robot_id: str
    config: AgentConfig
    #: The robot's own map (its scans only) and its merged view (with the team's tiles).
    own_map: GridMap
    merged_map: GridMap
    #: Cells of the map grid inside the mission area.
    arena_mask: np.ndarray
    #: How frontiers are found and when a viewpoint's area counts as seen.
    frontier_config: FrontierConfig

    def tasks(self) -> Iterable[Task]:
        """The robot's replica of the task database."""

    def tracked_robots(self) -> np.ndarray:
        """Other robots the robot's own perception tracks now, rows (x, y, vx, vy); empty
        without a tracker. What it sees, not what it was told."""

    def live_near(self, kind: str, xy: np.ndarray, radius: float, include_done: bool) -> bool:
        """Whether a task of ``kind`` (not cancelled; done too when ``include_done``) lies
        within ``radius`` of ``xy``."""

    def area_seen(self, xy: tuple[float, float]) -> bool:
        """Whether the merged map has seen (nearly) all of the area a viewpoint at ``xy``
        would show."""

    def create_task(self, kind: str, pos: tuple[float, float], params: dict | None,
                    now: float, duration: float | None = None) -> Task:
        """A new task authored by this robot (logged)."""

    def cancel_task(self, task_id: str) -> None:
        """Close a pointless task."""


class TaskSource:
    """Proposes (or closes) the robot's own tasks. Override the hooks it needs."""

    name = ""

    def on_scan(self, ctx: TaskSourceContext, window: Any, now: float) -> None:
        """A scan went into the own map; ``window`` is the part it changed (or None)."""

    def on_decide(self, ctx: TaskSourceContext, now: float) -> None:
        """The start of a decision cycle, before the task node ticks."""

    def on_ground_sample(self, ctx: TaskSourceContext, xy: tuple[float, float], value: float,
                         proposals: list[tuple[float, float]], now: float) -> None:
        """A ground sample was recorded; ``proposals`` are the dense samples it calls for."""


class Frontiers(TaskSource):
    """Exploration tasks from the merged map's frontiers; closes those already seen."""

    def __init__(self) -> None:
        self._next = 0.0

    def on_decide(self, ctx: TaskSourceContext, now: float) -> None:
        if now < self._next:
            return
        self._next = now + FRONTIER_PERIOD_S
        # Close exploration tasks whose area has been seen: walking there would be wasted.
        for t in list(ctx.tasks()):
            if t.kind == "exploration" and t.stage == Stage.LIVE and ctx.area_seen((t.x, t.y)):
                ctx.cancel_task(t.id)
        if not ctx.config.explorer:
            return
        # The robot's target generator (``mission.targets``); a context without one gets
        # the frontiers themselves.
        generate = getattr(ctx, "target_generator", None) or find_targets
        targets = generate(ctx.merged_map, ctx.arena_mask, ctx.frontier_config)
        for tg in targets[:FRONTIER_TARGETS_MAX]:
            if not ctx.live_near("exploration", tg.xy, FRONTIER_NEAR_M, include_done=False):
                ctx.create_task("exploration", (float(tg.xy[0]), float(tg.xy[1])),
                                {"gain": tg.gain}, now, duration=0.5)


class RockCandidates(TaskSource):
    """``rock_candidate`` tasks from the rocks detected on the own map's changed window."""

    def __init__(self) -> None:
        self.tracker = RockTracker(RockConfig())

    def on_scan(self, ctx: TaskSourceContext, window: Any, now: float) -> None:
        if window is None or not ctx.config.detect_rocks:
            return
        for cand in self.tracker.update(ctx.own_map, window, now):
            if not ctx.live_near("rock_candidate", cand.xy, ROCK_NEAR_M, include_done=True):
                ctx.create_task(
                    "rock_candidate", (float(cand.xy[0]), float(cand.xy[1])),
                    {"size": round(float(cand.size), 3), "height": round(float(cand.height), 3)},
                    now, duration=ctx.config.times.image_s,
                )


class DenseGroundSamples(TaskSource):
    """``ground_analysis`` tasks at the dense samples a positive sample calls for."""

    def on_ground_sample(self, ctx: TaskSourceContext, xy: tuple[float, float], value: float,
                         proposals: list[tuple[float, float]], now: float) -> None:
        spec = ctx.own_map.spec
        for q in proposals:
            iy, ix = spec.cell_of(np.array([q]))
            if ctx.live_near("ground_analysis", np.asarray(q), DENSE_NEAR_M, include_done=True):
                continue  # already planned (the rough grid, or another dense sample)
            if spec.contains_cell(iy, ix)[0] and ctx.arena_mask[int(iy[0]), int(ix[0])]:
                ctx.create_task("ground_analysis", q, {"dense": True}, now,
                                duration=ctx.config.times.ground_s)


# ---------------------------------------------------------------------- registry


_SOURCES: Registry[type[TaskSource]] = Registry(
    "task source", lambda c: isinstance(c, type) and issubclass(c, TaskSource), "a TaskSource subclass")


def register_task_source(name: str, cls: type[TaskSource], *, builtin: bool = False) -> type[TaskSource]:
    """Register a task source class under ``name`` (idempotent for the same class)."""
    return _SOURCES.register(name, cls, builtin=builtin)


def unregister_task_source(name: str) -> None:
    """Remove a task source added at run time (for tests); those that ship stay."""
    _SOURCES.unregister(name)


def task_source_names() -> list[str]:
    """Registered task sources, sorted."""
    return _SOURCES.names()


def task_source_class(name: str) -> type[TaskSource]:
    """The class registered as ``name``.

    Raises:
        UnknownPartError: For an unknown name (a ``ValueError``); the message lists the
            registered ones.
    """
    return _SOURCES.get(name)


def make_task_source(name: str, **kwargs: Any) -> TaskSource:
    """A new instance of the task source registered as ``name``."""
    src = task_source_class(name)(**kwargs)
    src.name = name
    return src


register_task_source("frontiers", Frontiers, builtin=True)
register_task_source("rock_candidates", RockCandidates, builtin=True)
register_task_source("dense_ground_samples", DenseGroundSamples, builtin=True)

#: The sources a robot runs by default (``AgentConfig.task_sources``).
DEFAULT_TASK_SOURCES: tuple[str, ...] = ("frontiers", "rock_candidates", "dense_ground_samples")

# Indoor missions' sources (return_to_comm, radiation_survey) register themselves.
from autonomy import indoor_sources  # noqa: E402, F401
