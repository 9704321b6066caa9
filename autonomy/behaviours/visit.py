"""``visit``: the generic behaviour — go to the task, wait its duration, done.

The fallback for a task kind with no behaviour of its own in ``AgentConfig.behaviours``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from autonomy.behaviours.base import Behaviour, GoTo, Step, Wait, approach, register_behaviour, xy
from autonomy.messages import Observation
from autonomy.tasks import Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig


class Visit(Behaviour):
    """Within 0.5 m of the task, stand for ``task.duration`` seconds."""

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        p, _u, _dist = approach(task, obs)
        return [GoTo(xy(p), tol=0.5), Wait(task.duration)]


register_behaviour("visit", Visit, builtin=True)
