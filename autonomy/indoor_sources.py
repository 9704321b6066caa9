"""Task sources of indoor missions: ``return_to_comm`` and ``radiation_survey``.

* ``return_to_comm`` — when a message must go (urgent, or waiting longer than
  ``comms.max_wait_s``) and the robot's radio has no link, a ``return_to_comm`` task at the
  nearest place its own connectivity map says is good (by the planner's path costs),
  reserved for the robot; closed once no overdue message waits any more (mission control
  acknowledged them).
* ``radiation_survey`` — ``radiation_mapping`` tasks on a lattice over the known, free
  floor of the merged map (every ``survey_spacing_m``), where none is planned or done yet.
  The lattice is dealt out among the team (point ``k`` to robot ``k mod n`` in team
  order): robots that map the same room at the same moment would otherwise each create a
  task at the same point before their replicas met. The merged map holds the team's tiles,
  so every robot sees (and creates its share of) the whole mapped floor.
"""

from __future__ import annotations

import math

import numpy as np

from autonomy.navigator import doorway_boxes
from autonomy.radiation_map import RadiationConfig
from autonomy.task_sources import TaskSource, TaskSourceContext, register_task_source
from autonomy.tasks import Stage

#: How often the survey source looks for new lattice points (s).
SURVEY_PERIOD_S = 5.0
#: A lattice point needs known, traversable cells this far round it (m): the path planner
#: keeps 0.45 m from obstacles.
SURVEY_CLEAR_M = 0.6
#: A comm point with another robot standing (tracked, slower than ``STANDING_MPS``) within
#: this is taken (m): robots that delivered stay at their points, and the trip of the next
#: robot there ended stuck behind them (ENRICH seed 1's drain: Spot at (9.1, 2.4), its
#: point 0.75 m from the parked Husky and ANYmal).
STANDING_ROBOT_M = 1.3
STANDING_MPS = 0.3
#: New survey tasks per cycle, at most.
SURVEY_MAX_NEW = 8


class ReturnToCommSource(TaskSource):
    """The robot's own trip back to good coverage, while one is needed."""

    def on_decide(self, ctx: TaskSourceContext, now: float) -> None:
        comms = getattr(ctx, "comms", None)
        if comms is None:
            return
        mine = [t for t in ctx.tasks() if t.kind == "return_to_comm" and t.stage == Stage.LIVE
                and t.params.get("robot") == ctx.robot_id]
        if not comms.must_send(now):
            for t in mine:
                ctx.cancel_task(t.id)
            return
        x, y = ctx.position()
        tracked = ctx.tracked_robots()
        standing = [(float(r[0]), float(r[1])) for r in tracked
                    if math.hypot(r[2], r[3]) < STANDING_MPS]
        if mine and not comms.link_ok and (
                not np.isfinite(ctx.path_distances((x, y), np.array([[mine[0].x, mine[0].y]]))[0])
                or any(math.hypot(mine[0].x - sx, mine[0].y - sy) < STANDING_ROBOT_M
                       for sx, sy in standing)):
            # The trip goes to another point, now: the robot gave it up (stuck on the way:
            # the point is avoided for a while, §3.12) or its map no longer reaches it, or
            # someone stands on the point (avoided below while still seen there). Kept, a
            # given-up trip blocked a new one while nobody could take it, and the robot stood
            # idle in the dead zone with its messages (ENRICH seed 4: Spot 180 s, and
            # ANYmal's 5 messages still queued when the drain ended).
            for t in mine:
                ctx.cancel_task(t.id)
            mine = []
        # Made only while the link is down; kept while overdue messages are still not
        # acknowledged (a frame sent on the way in may still be queued on the narrow link:
        # leaving at the first bar of signal lost it).
        if mine or comms.link_ok:
            return
        # Other robots' trips are in the replica: their comm points are left to them; so are
        # the places where the robot sees another robot standing.
        taken = [(t.x, t.y) for t in ctx.tasks() if t.kind == "return_to_comm"
                 and t.stage == Stage.LIVE and t.params.get("robot") != ctx.robot_id]
        keep_clear = doorway_boxes(ctx.config.slow_zones)
        goal = comms.map.nearest_good(x, y, comms.config.good_quality, ctx.path_distances,
                                      interior_m=comms.config.interior_m,
                                      avoid=taken + standing, keep_clear=keep_clear)
        if goal is None:
            return  # nowhere measured good yet: keep working, the messages keep
        comms.trips += 1
        ctx.create_task("return_to_comm", goal, {"robot": ctx.robot_id}, now, duration=1.0)


class RadiationSurvey(TaskSource):
    """``radiation_mapping`` tasks on a lattice over the mapped free floor."""

    def __init__(self) -> None:
        self._next = 0.0

    def on_decide(self, ctx: TaskSourceContext, now: float) -> None:
        if now < self._next:
            return
        self._next = now + SURVEY_PERIOD_S
        cfg = ctx.config.radiation or RadiationConfig()
        s = cfg.survey_spacing_m
        m = ctx.merged_map
        spec = m.spec
        cost = m.cost
        arena = ctx.config.arena
        x0, y0 = float(arena[:, 0].min()), float(arena[:, 1].min())
        x1, y1 = float(arena[:, 0].max()), float(arena[:, 1].max())
        xs = np.arange(x0 + s / 2, x1, s)
        ys = np.arange(y0 + s / 2, y1, s)
        r = int(math.ceil(SURVEY_CLEAR_M / spec.resolution))
        ny, nx = spec.shape
        team = list(ctx.config.team) or [ctx.robot_id]
        me, n = (team.index(ctx.robot_id) if ctx.robot_id in team else 0), len(team)
        made = 0
        for j, y in enumerate(ys):
            for i, x in enumerate(xs):
                if (j * len(xs) + i) % n != me:
                    continue  # another robot's share of the lattice
                iy, ix = spec.cell_of(np.array([[x, y]]))
                iy, ix = int(iy[0]), int(ix[0])
                if not (r <= iy < ny - r and r <= ix < nx - r) or not ctx.arena_mask[iy, ix]:
                    continue
                win = cost[iy - r: iy + r + 1, ix - r: ix + r + 1]
                if not np.isfinite(win).all():
                    continue  # unknown or next to an obstacle
                if ctx.live_near("radiation_mapping", np.array([x, y]), s / 2, include_done=True):
                    continue
                ctx.create_task("radiation_mapping", (float(x), float(y)), {}, now,
                                duration=cfg.dwell_s)
                made += 1
                if made >= SURVEY_MAX_NEW:
                    return


register_task_source("return_to_comm", ReturnToCommSource, builtin=True)
register_task_source("radiation_survey", RadiationSurvey, builtin=True)
