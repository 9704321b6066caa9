"""``rock_analysis``: grind a rock's flank, image it close up, read its composition (XRF)."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from autonomy.behaviours.base import (
    RESULT_CHANNEL,
    ArmTo,
    Behaviour,
    BehaviourContext,
    Capture,
    Face,
    GoTo,
    Measure,
    Step,
    Wait,
    approach,
    register_behaviour,
    xy,
)
from autonomy.messages import Observation, Result, RockComposition
from autonomy.tasks import Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig


class RockAnalysis(Behaviour):
    """Arm stowed, stand off the rock by the arm's reach (more for a big rock), face it,
    grind, close-up image, XRF, stow; the composition goes to mission control."""

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        times = config.times
        p, u, _dist = approach(task, obs)
        tp = xy(p)
        r = 0.5 * float(task.params.get("size", 0.4))
        off = max(config.arm_reach, r + 0.7)
        stand = p - u * off
        # Grind the rock's near flank, half a radius in from its centre, near its top.
        tool = p - u * 0.5 * r
        aim = xy(tool)
        return [
            ArmTo("stowed"),
            GoTo(xy(stand), tol=0.25),
            Face(tp),
            ArmTo("grind", aim),
            Wait(times.grind_s),
            ArmTo("closeup", aim),
            Wait(times.closeup_s),
            Capture((tp[0], tp[1], 0.0)),
            ArmTo("grind", aim),
            Wait(times.xrf_s),
            Measure("xrf_rock", (tp[0], tp[1], 0.0), on_result=self.deliver),
            ArmTo("stowed"),
        ]

    @staticmethod
    def deliver(ctx: BehaviourContext, result: Result, now: float) -> None:
        """Keep the composition and send it to mission control."""
        t = ctx.task
        comp = dict(result.composition) if isinstance(result, RockComposition) else {}
        ctx.record_rock(t.id, comp)
        ctx.send_to_mission_control(RESULT_CHANNEL, json.dumps(
            {"task": t.id, "kind": "rock", "x": t.x, "y": t.y, "composition": comp}).encode())
        ctx.event(now, "xrf", f"{ctx.robot_id} analysed rock {t.id}: {comp}")


register_behaviour("rock_analysis", RockAnalysis, builtin=True)
