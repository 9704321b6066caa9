"""``ground_analysis``: grind the ground at a sampling point and read its TiO2 (XRF).

The sample is recorded (the robot's report, its deposit outline); the robot's task sources
see it too — ``dense_ground_samples`` proposes denser sampling round a positive one.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from autonomy.behaviours.base import (
    RESULT_CHANNEL,
    ArmTo,
    Behaviour,
    BehaviourContext,
    Face,
    GoTo,
    Measure,
    Step,
    Wait,
    approach,
    register_behaviour,
    xy,
)
from autonomy.messages import GroundSample, Observation, Result
from autonomy.tasks import Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig


class GroundAnalysis(Behaviour):
    """Stand the arm's reach off the point, face it, grind, XRF, stow."""

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        p, u, _dist = approach(task, obs)
        tp = xy(p)
        stand = p - u * config.arm_reach
        return [
            ArmTo("stowed"),
            GoTo(xy(stand), tol=0.3),
            Face(tp),
            ArmTo("grind", tp),
            Wait(config.times.ground_s),
            Measure("xrf_ground", (tp[0], tp[1], 0.0), on_result=self.deliver),
            ArmTo("stowed"),
        ]

    @staticmethod
    def deliver(ctx: BehaviourContext, result: Result, now: float) -> None:
        """Record the sample, send it to mission control, log a positive one."""
        t = ctx.task
        value = float(result.tio2) if isinstance(result, GroundSample) else 0.0
        positive = ctx.record_ground_sample((t.x, t.y), value, now)
        ctx.send_to_mission_control(RESULT_CHANNEL, json.dumps(
            {"task": t.id, "kind": "ground", "x": t.x, "y": t.y, "TiO2": value}).encode())
        if positive:
            ctx.event(now, "titanium", f"{ctx.robot_id} found TiO2 {value:.3f} at ({t.x:.1f}, {t.y:.1f})")


register_behaviour("ground_analysis", GroundAnalysis, builtin=True)
