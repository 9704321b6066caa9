"""``recharge``: go to the charging spot and charge until full (or the time is up)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from autonomy.behaviours.base import Behaviour, Charge, GoTo, Step, approach, register_behaviour, xy
from autonomy.messages import Observation
from autonomy.tasks import Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig


class Recharge(Behaviour):
    """Within 1.5 m of the charger, dock for ``times.recharge_s`` at most."""

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        p, _u, _dist = approach(task, obs)
        return [GoTo(xy(p), tol=1.5), Charge(config.times.recharge_s)]


register_behaviour("recharge", Recharge, builtin=True)
