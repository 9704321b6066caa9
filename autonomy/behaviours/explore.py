"""``explore``: walk to an exploration viewpoint; close the task once its area is seen."""

from __future__ import annotations

from typing import TYPE_CHECKING

from autonomy.behaviours.base import Behaviour, BehaviourContext, GoTo, Step, register_behaviour
from autonomy.messages import Command, Observation
from autonomy.tasks import Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig


class GoToViewpoint(GoTo):
    """A :class:`GoTo` that stops as soon as the viewpoint is pointless: the merged map (the
    robot's own scans and its team's tiles) has seen the area on the way, so the task is
    closed (cancelled, not completed) instead of walked to."""

    def step(self, ctx: BehaviourContext, obs: Observation) -> Command | None:
        if ctx.area_seen((ctx.task.x, ctx.task.y)):
            ctx.finish(obs.now, ok=False)
            return Command()
        return super().step(ctx, obs)


class Explore(Behaviour):
    """Go within 1.5 m of the viewpoint; arriving is the whole task."""

    # No precise stop: the robot flows from one frontier to the next.
    precise_stop = False

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        return [GoToViewpoint((float(task.x), float(task.y)), tol=1.5)]


register_behaviour("explore", Explore, builtin=True)
