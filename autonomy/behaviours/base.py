"""What a robot does at a task: behaviours, their steps, and the registry of behaviours.

A :class:`Behaviour` turns one task into a short list of :class:`Step` objects — go to a
stand-off, face the target, move the arm, wait, use an instrument, charge — and handles what
its instruments return (send the image to mission control, record a sample). An
:class:`Execution` runs the steps one after the other. Behaviours are registered by name
(:func:`register_behaviour`); a robot's ``AgentConfig.behaviours`` maps each task kind to
one (a kind without an entry gets ``visit``: go there and wait the task's duration).

A behaviour and its steps reach the robot only through a :class:`BehaviourContext`: its
navigator, request ids, the link to mission control, task creation, finish / give up, and
the robot's configuration — never the agent itself, so a new behaviour is one module and
one :func:`register_behaviour` call.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from autonomy.messages import (
    ArmPose,
    Command,
    ImageRequest,
    InstrumentRequest,
    Observation,
    Request,
    Result,
)
from autonomy.navigator import NavStatus
from autonomy.registry import Registry
from autonomy.tasks import Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig

#: Application channels to mission control: context images, and instrument results.
IMAGE_CHANNEL = "image"
RESULT_CHANNEL = "result"
#: An instrument that has not answered this long after the request is given up on (s).
INSTRUMENT_TIMEOUT_S = 10.0
#: Facing a target or moving the arm is given up after this long (s): the work goes on
#: from wherever the robot got to.
TURN_TIMEOUT_S = 20.0
ARM_TIMEOUT_S = 20.0
#: The arm is given at least this long to start moving before its "reached" flag counts (s).
ARM_SETTLE_S = 0.6
#: Charging stops at this charge fraction.
CHARGED = 0.98
#: A task whose goals were found blocked this many times is given up.
BLOCKED_GIVE_UP = 3


class BehaviourContext(Protocol):
    """The robot as a behaviour sees it, for one task."""

    #: The task being executed.
    task: Task
    #: The robot's id and configuration (``times``, ``arm``, ``arm_reach`` ...).
    robot_id: str
    config: AgentConfig
    #: Times this task's goals were found blocked (steps count them).
    blocked: int

    def navigate(self, obs: Observation, goal: tuple[float, float], tol: float
                 ) -> tuple[Command, NavStatus]:
        """The navigator's velocity goal toward ``goal`` (:meth:`Navigator.navigate`)."""

    def clear_path(self) -> None:
        """Drop the navigator's path: the next :meth:`navigate` plans afresh."""

    def face(self, obs: Observation, point: tuple[float, float]) -> tuple[Command, bool]:
        """Turn in place toward ``point``; True once facing it."""

    def request_image(self, target: tuple[float, float, float]) -> ImageRequest:
        """A context-camera request with a fresh id."""

    def request_instrument(self, instrument: str, target: tuple[float, float, float]
                           ) -> InstrumentRequest:
        """An instrument request (``xrf_rock``, ``xrf_ground``) with a fresh id."""

    def send_to_mission_control(self, channel: str, payload: bytes) -> None:
        """An application message to mission control (bulk class)."""

    def event(self, now: float, kind: str, text: str) -> None:
        """A line for the mission log."""

    def create_task(self, kind: str, pos: tuple[float, float], params: dict | None,
                    now: float, duration: float | None = None) -> Task:
        """A new task authored by this robot."""

    def area_seen(self, xy: tuple[float, float]) -> bool:
        """Whether the merged map has seen (nearly) all of the area round ``xy`` a viewpoint
        there would show."""

    def record_rock(self, task_id: str, composition: dict) -> None:
        """Keep a rock analysis for the robot's report."""

    def record_ground_sample(self, xy: tuple[float, float], value: float, now: float) -> bool:
        """Keep a ground sample (report, deposit outline; task sources may propose more);
        True when it is at or above the deposit threshold."""

    def begin_work(self) -> None:
        """The robot has arrived: the task stays first in its plan until it ends."""

    def finish(self, now: float, ok: bool = True) -> None:
        """The task is done (``ok``), or pointless: cancel it."""

    def give_up(self, now: float, why: str) -> None:
        """Release the task and avoid it for a while."""


# ---------------------------------------------------------------------- steps


class Step:
    """One thing a behaviour does. :meth:`step` returns the command to hold this cycle, or
    None when the step is over (the execution moves to the next one at once).

    Attributes:
        t0: Sim time the step began (set by the :class:`Execution`).
        arrival: Whether completing this step means the robot is at the task: from then on
            its time counts as work on the task.
    """

    arrival = False

    def __init__(self) -> None:
        self.t0: float | None = None

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        raise NotImplementedError

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if k not in ("t0", "pending"))
        return f"{type(self).__name__}({fields})"


class GoTo(Step):
    """Drive to ``goal`` within ``tol`` metres. A blocked goal is replanned; the task is
    given up after ``BLOCKED_GIVE_UP`` blocks, or at once when the robot got stuck."""

    arrival = True

    def __init__(self, goal: tuple[float, float], tol: float = 0.5) -> None:
        super().__init__()
        self.goal = goal
        self.tol = tol

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        cmd, status = ctx.navigate(obs, self.goal, self.tol)
        if status in (NavStatus.MOVING, NavStatus.ESCAPING):
            return cmd
        if status == NavStatus.ARRIVED:
            return None
        if status == NavStatus.STUCK:
            ctx.give_up(obs.now, "stuck")
            return Command()
        ctx.blocked += 1
        ctx.clear_path()
        if ctx.blocked >= BLOCKED_GIVE_UP:
            ctx.give_up(obs.now, "no progress / no path")
        return Command()


class Face(Step):
    """Turn in place toward ``point`` (given up after ``TURN_TIMEOUT_S``)."""

    def __init__(self, point: tuple[float, float]) -> None:
        super().__init__()
        self.point = point

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        cmd, ok = ctx.face(obs, self.point)
        if not ok and obs.now - self.t0 < TURN_TIMEOUT_S:
            return cmd
        return None


class ArmTo(Step):
    """Move the arm to a named pose aiming at the surface under ``point`` (x, y).

    Dropped from the steps of a robot without an arm (``AgentConfig.arm``).
    """

    def __init__(self, pose: str, point: tuple[float, float] | None = None) -> None:
        super().__init__()
        self.pose = pose
        self.point = point

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        cmd = Command(arm=ArmPose(self.pose, self.point))
        dt = obs.now - self.t0
        if dt < ARM_SETTLE_S or (not obs.arm_reached and dt < ARM_TIMEOUT_S):
            return cmd
        return None


class Wait(Step):
    """Stand still for ``seconds`` (grinding, imaging, a generic task's duration)."""

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = seconds

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        if obs.now - self.t0 < self.seconds:
            return Command()
        return None


#: ``on_result(ctx, result, now)``: what a behaviour does with an instrument's answer.
ResultHandler = Callable[[BehaviourContext, Result, float], None]


class _Reading(Step):
    """Request a reading, wait for its result (``INSTRUMENT_TIMEOUT_S`` at most), hand it
    to ``on_result``."""

    def __init__(self, target: tuple[float, float, float], on_result: ResultHandler | None = None) -> None:
        super().__init__()
        self.target = target
        self.on_result = on_result
        self.pending: Request | None = None

    def request(self, ctx: BehaviourContext) -> Request:
        raise NotImplementedError

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        if self.pending is None:
            self.pending = self.request(ctx)
            return Command(requests=[self.pending])
        if self.pending.id not in obs.results:
            if obs.now - self.t0 > INSTRUMENT_TIMEOUT_S:  # the instrument never answered
                self.pending = None
                return None
            return Command()
        result = obs.results[self.pending.id]
        if self.on_result is not None:
            self.on_result(ctx, result, obs.now)
        self.pending = None
        return None


class Capture(_Reading):
    """An image of ``target`` with the context camera."""

    def request(self, ctx: BehaviourContext) -> Request:
        return ctx.request_image(self.target)


class Measure(_Reading):
    """A reading of ``instrument`` (``xrf_rock``, ``xrf_ground``) at ``target``."""

    def __init__(self, instrument: str, target: tuple[float, float, float],
                 on_result: ResultHandler | None = None) -> None:
        super().__init__(target, on_result)
        self.instrument = instrument

    def request(self, ctx: BehaviourContext) -> Request:
        return ctx.request_instrument(self.instrument, self.target)


class Charge(Step):
    """Dock and charge until ``CHARGED`` or for ``seconds`` at most."""

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = seconds

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        if obs.battery < CHARGED and obs.now - self.t0 < self.seconds:
            return Command(charging=True)
        return None


# ---------------------------------------------------------------------- behaviours


class Behaviour:
    """The work done for one kind of task: builds the steps, handles the results.

    Attributes:
        name: The registered name (set by :func:`register_behaviour`).
        precise_stop: Whether its goals need a precise stop (False: the navigator's fast
            follower flows through them, as exploration viewpoints do).
    """

    name = ""
    precise_stop = True

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        """The steps for ``task``, seen from the robot's pose in ``obs``."""
        raise NotImplementedError


def approach(task: Task, obs: Observation) -> tuple[np.ndarray, np.ndarray, float]:
    """(task position, unit vector from the robot toward it, distance) — the robot's
    heading when it stands on the task."""
    here = np.array([obs.x, obs.y])
    p = np.array([task.x, task.y])
    d = p - here
    dist = float(np.linalg.norm(d))
    u = d / dist if dist > 1e-6 else np.array([math.cos(obs.yaw), math.sin(obs.yaw)])
    return p, u, dist


def xy(p: np.ndarray) -> tuple[float, float]:
    """A point as a tuple of floats."""
    return (float(p[0]), float(p[1]))


class Execution:
    """A task being executed: its behaviour's steps, run in order until the last ends.

    Attributes:
        task: The task.
        behaviour: Its behaviour.
        steps: The steps (arm steps dropped on a robot without an arm).
        work_t0: When the robot arrived (the first :class:`GoTo` ended), or None.
    """

    def __init__(self, task: Task, behaviour: Behaviour, steps: list[Step], ctx: BehaviourContext) -> None:
        self.task = task
        self.behaviour = behaviour
        self.steps = steps
        self.ctx = ctx
        self.i = 0
        self.work_t0: float | None = None

    @classmethod
    def start(cls, task: Task, behaviour: Behaviour, obs: Observation, ctx: BehaviourContext
              ) -> Execution:
        steps = behaviour.build(task, obs, ctx.config)
        if not ctx.config.arm:
            steps = [s for s in steps if not isinstance(s, ArmTo)]
        return cls(task, behaviour, steps, ctx)

    @property
    def current(self) -> Step | None:
        """The step being run, or None when all are done."""
        return self.steps[self.i] if self.i < len(self.steps) else None

    def step(self, obs: Observation) -> Command:
        """This cycle's command; the task is finished once the last step ends."""
        now = obs.now
        while self.i < len(self.steps):
            s = self.steps[self.i]
            if s.t0 is None:
                s.t0 = now
            cmd = s.step(self.ctx, obs)
            if cmd is not None:
                return cmd
            self.i += 1
            if s.arrival and self.work_t0 is None:
                # Arrived: from here on the time is work on the task (duplicated if others do it).
                self.work_t0 = now
                self.ctx.begin_work()
        self.ctx.finish(now, ok=True)
        return Command()


# ---------------------------------------------------------------------- registry


_BEHAVIOURS: Registry[type[Behaviour]] = Registry(
    "behaviour", lambda c: isinstance(c, type) and issubclass(c, Behaviour), "a Behaviour subclass")


def register_behaviour(name: str, cls: type[Behaviour], *, builtin: bool = False) -> type[Behaviour]:
    """Register a behaviour class under ``name`` (idempotent for the same class)."""
    return _BEHAVIOURS.register(name, cls, builtin=builtin)


def unregister_behaviour(name: str) -> None:
    """Remove a behaviour added at run time (for tests); those that ship stay."""
    _BEHAVIOURS.unregister(name)


def behaviour_names() -> list[str]:
    """Registered behaviours, sorted."""
    return _BEHAVIOURS.names()


def behaviour_class(name: str) -> type[Behaviour]:
    """The class registered as ``name``.

    Raises:
        UnknownPartError: For an unknown name (a ``ValueError``); the message lists the
            registered ones.
    """
    return _BEHAVIOURS.get(name)


def make_behaviour(name: str, **kwargs: Any) -> Behaviour:
    """A new instance of the behaviour registered as ``name``."""
    b = behaviour_class(name)(**kwargs)
    b.name = name
    return b
