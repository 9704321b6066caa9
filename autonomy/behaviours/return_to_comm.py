"""``return_to_comm``: go to the nearest place the robot measured good coverage, send.

The task is the robot's own (``params["robot"]``), made by the ``return_to_comm`` task
source when a message must go and the link is down; the planner values it like any other
task (its type value against the path there). On the way the outbox sends as soon as the
radio reports a link; the robot holds at the comm point until mission control has
acknowledged the overdue messages — the source then closes the task and the robot goes back
to work. Arriving within ``ARRIVE_M`` is not enough: while its radio still reports no link
it drives on to the comm point itself until the link is good (:class:`SeekLink`; the drain
found robots holding 0.5 m short of the entry hall's doorway, outside the covered room,
with nothing sent). If
it is there and the link is still not (the map was stale), it holds a while and the task
ends; the source picks the next good place on the refreshed map.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from autonomy.behaviours.base import (
    Behaviour,
    BehaviourContext,
    GoTo,
    Step,
    Wait,
    approach,
    register_behaviour,
    xy,
)
from autonomy.messages import Command, Observation
from autonomy.navigator import NavStatus
from autonomy.tasks import Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig

#: Longest hold at the comm point for the acknowledgements (mission control's link has 5 s
#: of latency each way in the scenarios, and its queue is shared with the task sync), s.
HOLD_S = 40.0
#: m, how close to the comm point counts as there: within 1 m a robot coming from the
#: dead side stopped in the doorway, short of the link, and held there without one.
ARRIVE_M = 0.5
#: m, the tolerance :class:`SeekLink` asks of each of its goals.
SEEK_TOL_M = 0.1
#: m, how far past the comm point :class:`SeekLink` goes on, per try, while the link is not
#: good (along the way it came: from the dead side, further into the covered room) ...
SEEK_STEP_M = 0.6
#: ... and how many tries past the point.
SEEK_STEPS = 3
#: s, how long :class:`SeekLink` tries before the hold takes over.
SEEK_S = 30.0


class SeekLink(Step):
    """Drive on toward ``goal`` while the radio reports a link worse than ``quality`` (the
    comm map's "good": at the first bar of signal the fading loses half the frames); once
    there and still without it, on past the point along the way the robot came, up to
    ``SEEK_STEPS`` × ``SEEK_STEP_M``. Over once the link is that good, the tries are used
    up, the way is blocked, or ``SEEK_S`` has passed."""

    def __init__(self, goal: tuple[float, float], quality: float) -> None:
        super().__init__()
        self.goal = goal
        self.quality = quality
        self.goals: list[tuple[float, float]] | None = None

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        if obs.link is None or obs.link >= self.quality or obs.now - self.t0 > SEEK_S:
            return None
        if self.goals is None:
            d = np.array(self.goal) - np.array([obs.x, obs.y])
            n = float(np.linalg.norm(d))
            u = d / n if n > 1e-6 else np.array([math.cos(obs.yaw), math.sin(obs.yaw)])
            self.goals = [xy(np.array(self.goal) + k * SEEK_STEP_M * u) for k in range(SEEK_STEPS + 1)]
        while self.goals:
            cmd, status = ctx.navigate(obs, self.goals[0], SEEK_TOL_M)
            if status in (NavStatus.MOVING, NavStatus.ESCAPING):
                return cmd
            if status != NavStatus.ARRIVED:
                return None  # blocked or stuck: the hold takes over
            self.goals.pop(0)
            ctx.clear_path()
        return None


class ReturnToComm(Behaviour):
    """Within ``ARRIVE_M`` of the comm point, on to the point while there is no link, then
    hold ``HOLD_S`` (the task closes sooner once sent)."""

    #: A precise stop: with the fast follower's 1 m goal tolerance the robot stopped a metre
    #: short of the comm point, outside the covered room.
    precise_stop = True

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        p, _u, _d = approach(task, obs)
        good = config.comms.good_quality if config.comms is not None else 0.0
        return [GoTo(xy(p), tol=ARRIVE_M), SeekLink(xy(p), good), Wait(HOLD_S)]


register_behaviour("return_to_comm", ReturnToComm, builtin=True)
