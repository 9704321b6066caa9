"""Where each robot's time goes, and the walks toward tasks a teammate finished first.

The mission feeds an :class:`EffortTracker` once per robot per control tick (the planning
job, 4 Hz) with what it already has at hand — the command the agent returned, the report's
``executing`` and the agent's log lines — so the tracker reads nothing of the agent's mind
and changes no decision. Time is sim time: each tick's state holds until the next tick.

A robot *pursues* a task from the agent's ``start`` log line for it until the next
``abort``/``done``/``cancel``/``give_up`` line (or the next ``start``). The metres and
seconds it walked during a pursuit (before it started working there) are kept per pursuit,
so the evaluation can count the walks that ended with the task already done by a teammate:
effort the paper's coordination exists to save (:func:`duplicated_effort`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from autonomy.messages import Command, Event

#: A commanded speed at or above this share of the top speed is "near top speed" (the top
#: speed the robot's autonomy allows itself: the mission passes the kind's top less its margin).
FAST_SHARE = 0.8
#: Below this share of the top speed the robot is standing (not walking).
STILL_SHARE = 0.05
#: Yaw-rate goal (rad/s) above which a standing robot is turning in place.
TURN_RAD_S = 0.05
#: The categories of :meth:`EffortTracker.time_budget`, in print order.
CATEGORIES = ("fast", "slowed", "turning", "working", "waiting", "replanning")
#: Log-line kinds that end a pursuit (autonomy/agent.py writes them).
_END_KINDS = frozenset({"abort", "done", "cancel", "give_up"})


@dataclass
class Pursuit:
    """One robot heading for (and maybe working at) one task.

    Attributes:
        robot: The robot.
        task_id: The task.
        t_start: Sim time of its ``start`` line.
        t_end: Sim time it ended (None while it goes on).
        end: The log-line kind that ended it (``done``, ``abort``, ...; ``end`` at the
            run's end).
        walk_m: Metres walked before working at the task.
        walk_s: Seconds spent before working at the task.
    """

    robot: str
    task_id: str
    t_start: float
    t_end: float | None = None
    end: str = ""
    walk_m: float = 0.0
    walk_s: float = 0.0


@dataclass
class _RobotState:
    top_speed: float
    t: float | None = None
    distance: float = 0.0
    category: str = "replanning"
    working: bool = False
    pursuit: Pursuit | None = None
    seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(CATEGORIES, 0.0))
    replans: int = 0


def classify(cmd: Command, top_speed: float, working: bool, pursuing: bool) -> str:
    """The category of one control tick (see :data:`CATEGORIES`).

    ``working`` (arrived and busy at a task) wins; a robot with no task is ``replanning``
    (its planner is choosing, or found nothing); otherwise the commanded velocity goal
    decides: near top speed, slowed, turning in place, or standing (``waiting``).
    """
    if working:
        return "working"
    if not pursuing:
        return "replanning"
    speed = math.hypot(cmd.vx, cmd.vy)
    if speed >= FAST_SHARE * top_speed:
        return "fast"
    if speed > STILL_SHARE * top_speed:
        return "slowed"
    if abs(cmd.wz) > TURN_RAD_S:
        return "turning"
    return "waiting"


def _task_of(ev: Event) -> str | None:
    """The task id in a ``start`` line: ``"<robot> starts <kind> <task id>"``."""
    parts = ev.text.split()
    return parts[3] if len(parts) >= 4 and parts[1] == "starts" else None


class EffortTracker:
    """Per-robot time budget and pursuits, fed once per control tick.

    Args:
        top_speeds: Robot name → top speed (m/s).
    """

    def __init__(self, top_speeds: dict[str, float]) -> None:
        self._robots = {n: _RobotState(v) for n, v in top_speeds.items()}
        self.pursuits: list[Pursuit] = []

    def tick(self, t: float, robot: str, distance: float, cmd: Command,
             executing: str | None, events: Iterable[Event] = ()) -> None:
        """One control tick of one live robot.

        Args:
            t: Sim time of the tick.
            robot: The robot.
            distance: Metres it has walked since the start (the simulator's odometry).
            cmd: The command its agent returned this tick (held until the next).
            executing: The task it is working at (report ``executing``), or None.
            events: The agent's log lines since the previous tick.
        """
        st = self._robots[robot]
        self._close_interval(st, t, distance)
        for ev in events:
            if ev.kind == "start":
                self._end(st, ev.time, "replaced")
                tid = _task_of(ev)
                if tid is not None:
                    st.pursuit = Pursuit(robot, tid, ev.time)
                    self.pursuits.append(st.pursuit)
            elif ev.kind in _END_KINDS:
                if ev.kind == "abort" and ev.text.endswith("replanned"):
                    st.replans += 1
                self._end(st, ev.time, ev.kind)
        st.working = executing is not None
        st.category = classify(cmd, st.top_speed, st.working, st.pursuit is not None)

    def stop(self, t: float, robot: str, distance: float) -> None:
        """The robot is not driven from ``t`` on (it died, or the run ended): its last
        interval and pursuit end there. Harmless to call again."""
        st = self._robots[robot]
        if st.t is not None:
            self._close_interval(st, t, distance)
            st.t = None
        self._end(st, t, "end")

    def finish(self, t: float, distances: dict[str, float]) -> None:
        """Close every robot's open interval and pursuit at the end of the run."""
        for name in self._robots:
            self.stop(t, name, distances.get(name, 0.0))

    def _close_interval(self, st: _RobotState, t: float, distance: float) -> None:
        if st.t is not None and t > st.t:
            dt, dd = t - st.t, max(distance - st.distance, 0.0)
            st.seconds[st.category] += dt
            if st.pursuit is not None and not st.working:
                st.pursuit.walk_s += dt
                st.pursuit.walk_m += dd
        st.t, st.distance = t, distance

    @staticmethod
    def _end(st: _RobotState, t: float, why: str) -> None:
        if st.pursuit is not None:
            st.pursuit.t_end, st.pursuit.end = t, why
            st.pursuit = None

    def time_budget(self, robot: str) -> dict[str, float]:
        """Seconds per category (:data:`CATEGORIES`) and the count of replanned aborts."""
        st = self._robots[robot]
        out: dict[str, float] = {k: round(v, 2) for k, v in st.seconds.items()}
        out["replanned_switches"] = st.replans
        return out


def duplicated_effort(completions: Iterable[tuple[float, str, str]],
                      executions: Iterable[tuple[str, str, float, float]],
                      pursuits: Iterable[Pursuit]) -> dict[str, float | int]:
    """Effort spent on tasks somebody else had already done, or did first.

    * ``done_twice``: tasks completed more than once; ``extra_completions``: every
      completion after the first.
    * ``duplicated_work_s``: work time (arrival to end) at a task by every robot that was not
      its first completer — those that also completed it later included (the figure the
      invariant checker once missed), and those that worked it and gave up.
    * ``duplicated_walk_m`` / ``duplicated_walk_s``: walking toward a task during a pursuit
      that ended at or after a teammate's (first) completion of it — the robot was heading
      for work that was already done.

    Args:
        completions: (time, robot, task id) of every completion by any robot.
        executions: (robot, task id, t0, t1) of every stretch of work at a task.
        pursuits: The robots' pursuits (:class:`Pursuit`).
    """
    first: dict[str, tuple[float, str]] = {}
    count: dict[str, int] = {}
    for t, robot, tid in sorted(completions):
        count[tid] = count.get(tid, 0) + 1
        first.setdefault(tid, (t, robot))
    work = 0.0
    for robot, tid, t0, t1 in executions:
        f = first.get(tid)
        if f is not None and f[1] != robot:
            work += max(t1 - t0, 0.0)
    walk_m = walk_s = 0.0
    for p in pursuits:
        f = first.get(p.task_id)
        if f is None or f[1] == p.robot or p.t_end is None:
            continue
        if f[0] <= p.t_end:
            walk_m += p.walk_m
            walk_s += p.walk_s
    return {
        "done_twice": sum(1 for n in count.values() if n > 1),
        "extra_completions": sum(n - 1 for n in count.values()),
        "duplicated_work_s": round(work, 2),
        "duplicated_walk_m": round(walk_m, 2),
        "duplicated_walk_s": round(walk_s, 2),
    }
