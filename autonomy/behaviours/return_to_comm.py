"""``return_to_comm``: go to the nearest place the robot measured good coverage, send.

The task is the robot's own (``params["robot"]``), made by the ``return_to_comm`` task
source when a message must go and the link is down; the planner values it like any other
task (its type value against the path there). On the way the outbox sends as soon as the
radio reports a link; the robot holds at the comm point until mission control has
acknowledged the overdue messages — the source then closes the task and the robot goes back
to work. If it arrives and the link is still not there (the map was stale), it holds a
while and the task ends; the source picks the next good place on the refreshed map.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from autonomy.behaviours.base import Behaviour, GoTo, Step, Wait, approach, register_behaviour, xy
from autonomy.messages import Observation
from autonomy.tasks import Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig

#: Longest hold at the comm point for the acknowledgements (mission control's link has 5 s
#: of latency each way in the scenarios, and its queue is shared with the task sync), s.
HOLD_S = 40.0
#: m, how close to the comm point counts as there: within 1 m a robot coming from the
#: dead side stopped in the doorway, short of the link, and held there without one.
ARRIVE_M = 0.5


class ReturnToComm(Behaviour):
    """Within ``ARRIVE_M`` of the comm point, hold ``HOLD_S`` (the task closes sooner once
    sent)."""

    precise_stop = False

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        p, _u, _d = approach(task, obs)
        return [GoTo(xy(p), tol=ARRIVE_M), Wait(HOLD_S)]


register_behaviour("return_to_comm", ReturnToComm, builtin=True)
