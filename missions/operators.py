"""Mission control and its operators.

Mission control is one more node on the network (id ``mc``) with its own task-database
replica and no planner. At the start it seeds the rough ground-analysis grid. Robots send it
context images of rock candidates over the delayed, lossy link; an operator reviews each one
for ``review_time_s`` and decides whether the object is a rock worth analysing. The decision
is the ground truth (is there a science rock at the candidate?) flipped with probability
``error_rate``, drawn from the scenario seed. A "yes" creates a rock-analysis task.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Candidate:
    """A rock candidate as mission control hears of it.

    Attributes:
        task_id: The rock-candidate task the image answers.
        position: (x, y) of the candidate.
        size: Estimated size, metres.
        sender: Robot that took the image.
        image_bytes: Size of the image that arrived (0 when no camera was available).
    """

    task_id: str
    position: tuple[float, float]
    size: float
    sender: str
    image_bytes: int = 0


@dataclass(frozen=True)
class Decision:
    """An operator's verdict on a candidate."""

    candidate: Candidate
    time: float
    analyse: bool
    truth: bool
    operator: int


@dataclass(order=True)
class _Pending:
    done_at: float
    seq: int
    candidate: Candidate = field(compare=False)
    operator: int = field(compare=False)


class OperatorDesk:
    """A pool of operators reviewing candidates first come, first served.

    Args:
        count: Number of operators working in parallel.
        review_time_s: Seconds one review takes.
        error_rate: Probability that a verdict is wrong.
        truth: ``truth(position) -> bool``: whether a science rock is at the position.
        rng: Randomness for the errors (from the scenario seed).
    """

    def __init__(
        self,
        count: int,
        review_time_s: float,
        error_rate: float,
        truth: Callable[[tuple[float, float]], bool],
        rng: np.random.Generator,
    ) -> None:
        self.review_time_s = review_time_s
        self.error_rate = error_rate
        self.truth = truth
        self.rng = rng
        self._free_at = [0.0] * count
        self._queue: list[Candidate] = []
        self._pending: list[_Pending] = []
        self._seq = 0
        self._seen: set[str] = set()
        self.decisions: list[Decision] = []

    def submit(self, now: float, candidate: Candidate) -> bool:
        """Queue a candidate for review (a repeat of the same task is ignored)."""
        if candidate.task_id in self._seen:
            return False
        self._seen.add(candidate.task_id)
        self._queue.append(candidate)
        self._assign(now)
        return True

    def _assign(self, now: float) -> None:
        # Reviews are scheduled when they are queued: first come, first served, each on the
        # operator who is free first. Scheduling ahead keeps verdict times exact however
        # rarely the desk is polled.
        while self._queue:
            k = int(np.argmin(self._free_at))
            cand = self._queue.pop(0)
            done = max(now, self._free_at[k]) + self.review_time_s
            self._free_at[k] = done
            self._seq += 1
            heapq.heappush(self._pending, _Pending(done, self._seq, cand, k))

    def poll(self, now: float) -> list[Decision]:
        """Verdicts whose review finished by ``now``."""
        out = []
        while self._pending and self._pending[0].done_at <= now + 1e-9:
            p = heapq.heappop(self._pending)
            truth = bool(self.truth(p.candidate.position))
            wrong = bool(self.rng.random() < self.error_rate)
            d = Decision(p.candidate, p.done_at, truth != wrong, truth, p.operator)
            self.decisions.append(d)
            out.append(d)
        return out

    @property
    def backlog(self) -> int:
        """Candidates waiting or under review."""
        return len(self._queue) + len(self._pending)


def ground_grid(polygon: np.ndarray, spacing: float, inside: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Points of a regular grid with ``spacing`` inside the polygon, offset half a cell.

    Args:
        polygon: Arena polygon (N, 2).
        spacing: Grid spacing, metres.
        inside: ``inside(points) -> mask`` for the polygon.
    """
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)
    xs = np.arange(lo[0] + spacing / 2, hi[0], spacing)
    ys = np.arange(lo[1] + spacing / 2, hi[1], spacing)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    return pts[inside(pts)]


# ---------------------------------------------------------------------- levels of autonomy

#: s between an operator's repeated velocity goals while driving a robot (a joystick's
#: stream; each carries its end time, so a lost one costs nothing but a second).
DRIVE_RESEND_S = 1.0


class OperatorActions:
    """Scheduled operator actions (``operators.actions``): assignments and teleoperation.

    * **assign** — the named task goes to the named robot: mission control cancels it and
      creates the same task reserved for that robot (``params.robot``; the others' planners
      never take a task reserved for another), so the assignment travels as ordinary task
      database updates. A task already done is left (logged).
    * **drive** — from ``at_s`` to ``until_s`` mission control streams the velocity goal to
      the robot over its delayed link (``TELEOP_CHANNEL`` of
      :mod:`autonomy.connectivity`); the robot drops its task, its planner pauses, it
      follows the goals (stopping short of obstacles on its own map: assisted), and at the
      end it takes itself back.

    Args:
        actions: The scenario's ``operators.actions`` (validated).
        resolve: ``resolve(name) -> task id or None``: a fixture's key to its task.
    """

    def __init__(self, actions: list, resolve: Callable[[str], str | None] | None = None
                 ) -> None:
        self.actions = sorted(actions, key=lambda a: a.at_s)
        self.resolve = resolve or (lambda name: None)
        self.done: set[int] = set()
        self._next_send: dict[int, float] = {}
        #: Task id as named → the reserved copy's id (what the assignments made).
        self.assigned: dict[str, str] = {}

    def tick(self, mc, t: float) -> None:
        """Once a mission-control cycle: the actions now due."""
        import json

        from autonomy.connectivity import TELEOP_CHANNEL

        for i, a in enumerate(self.actions):
            if i in self.done or t < a.at_s:
                continue
            if a.assign is not None:
                self.done.add(i)
                self._assign(mc, t, a.assign.task, a.assign.robot)
                continue
            d = a.drive
            if t >= d.until_s:
                self.done.add(i)
                mc.log(t, "operator", f"operator released {d.robot}")
                continue
            if t < self._next_send.get(i, -math.inf):
                continue
            if i not in self._next_send:
                mc.log(t, "operator", f"operator drives {d.robot} (vx {d.vx:g}, vy {d.vy:g}, "
                       f"wz {d.wz:g}) until {d.until_s:g} s")
            self._next_send[i] = t + DRIVE_RESEND_S
            mc.node.send_app(d.robot, TELEOP_CHANNEL, json.dumps(
                {"vx": d.vx, "vy": d.vy, "wz": d.wz, "until": d.until_s, "sent": t}).encode())

    def _assign(self, mc, t: float, name: str, robot: str) -> None:
        from autonomy.tasks import Stage

        tid = self.resolve(name) or name
        task = mc.db.get(tid)
        if task is None:
            mc.log(t, "operator", f"operator assignment of {name} to {robot}: no such task")
            return
        if task.stage != Stage.LIVE:
            mc.log(t, "operator", f"operator assignment of {name} to {robot}: the task is "
                   f"already {task.stage.name.lower()}")
            return
        if task.params.get("robot") == robot:
            self.assigned[tid] = tid
            mc.log(t, "operator", f"operator assignment of {name} to {robot}: already its")
            return
        mc.db.cancel(tid)
        params = {**task.params, "robot": robot, "assigned_by": "operator", "replaces": tid}
        new = mc.create_task(task.kind, (task.x, task.y), params, task.duration)
        self.assigned[tid] = new.id
        mc.log(t, "operator", f"operator assigned {task.kind} {name} to {robot} "
               f"({tid} -> {new.id})")
