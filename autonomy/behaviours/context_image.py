"""``context_image``: a context image of a rock candidate, sent to mission control.

The image is what the operators look at to decide whether the rock is worth an analysis
(``missions/operators.py``); it goes out on ``IMAGE_CHANNEL`` with a small JSON header.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from autonomy.behaviours.base import (
    IMAGE_CHANNEL,
    Behaviour,
    BehaviourContext,
    Capture,
    Face,
    GoTo,
    Step,
    Wait,
    approach,
    register_behaviour,
    xy,
)
from autonomy.messages import ImageResult, Observation, Result
from autonomy.tasks import Task

if TYPE_CHECKING:
    from autonomy.agent import AgentConfig


class ContextImage(Behaviour):
    """Stand 1.5–2.5 m off the rock, face it, hold still for the exposure, take the image."""

    def build(self, task: Task, obs: Observation, config: AgentConfig) -> list[Step]:
        p, u, dist = approach(task, obs)
        tp = xy(p)
        # A context image needs the rock in view within a few metres, not a precise stop.
        stand = p - u * min(2.5, max(dist, 1.5))
        return [
            GoTo(xy(stand), tol=1.2),
            Face(tp),
            Wait(config.times.image_s),
            Capture((tp[0], tp[1], 0.0), on_result=self.deliver),
        ]

    @staticmethod
    def deliver(ctx: BehaviourContext, result: Result, now: float) -> None:
        """Send the image to mission control: a 2-byte header length, the JSON header
        (task, position, size, author), the PNG bytes (empty without a camera)."""
        t = ctx.task
        img = result.data if isinstance(result, ImageResult) else b""
        head = json.dumps({"task": t.id, "x": t.x, "y": t.y,
                           "size": t.params.get("size", 0.0), "by": ctx.robot_id}).encode()
        ctx.send_to_mission_control(IMAGE_CHANNEL, len(head).to_bytes(2, "big") + head + bytes(img))
        ctx.event(now, "image", f"{ctx.robot_id} sent a context image of {t.id} ({len(img)} B)")


register_behaviour("context_image", ContextImage, builtin=True)
