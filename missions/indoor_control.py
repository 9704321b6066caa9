"""Mission control's side of indoor missions: the outbox's receiver and the radiation desk.

* ``outbox_receiver`` — unwraps the robots' outbox messages (:mod:`autonomy.connectivity`),
  keeps each ``(robot, seq)`` once (a resent copy is acknowledged again, not used twice),
  acknowledges on ``ack``, records when it arrived (the wait times of the summary), and
  hands the inner message to the other sources (else a result goes to ``mc.results``).
* ``fixture_desk`` — the plant's valves and buttons (the world's panels, as the plant's
  drawings give them to mission control) become ``valve`` and ``button`` tasks at the
  start, sized to the team's arms: a valve stiffer than some robot's arm can turn
  (:func:`robots.manipulation.valve_torque_limit`) is reserved for the one robot that can
  (``params.robot``), or left to the planners among several; the robots' verified results
  are kept (:attr:`FixtureDesk.done`), and an operator's assignment may move a task later.
* ``radiation_desk`` — adds the robots' dose-track batches into the team's dose map
  (:class:`~autonomy.radiation_map.DoseMap`), keeps the dwell readings, and locates the
  sources on request (:func:`~autonomy.radiation_map.locate_sources`).

Both register with :func:`missions.control.register_mc_source`; a scenario names them in
``mission.task_sources``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from autonomy.behaviours import RESULT_CHANNEL
from autonomy.connectivity import ACK_CHANNEL, OUTBOX_CHANNEL, unwrap
from autonomy.radiation_map import POINT_KIND, TRACK_KIND, DoseMap
from missions.control import MissionControl, register_mc_source


@dataclass
class Receipt:
    """One outbox message as mission control received it."""

    robot: str
    seq: int
    channel: str
    created: float
    received: float
    dead: bool
    urgent: bool


@dataclass
class OutboxReceiver:
    """Unwrap, de-duplicate, acknowledge and dispatch outbox messages."""

    receipts: dict[tuple[str, int], Receipt] = field(default_factory=dict)
    duplicates: int = 0

    def start(self, mc: MissionControl) -> None:
        pass

    def on_message(self, mc: MissionControl, t: float, src: str, channel: str, payload: bytes) -> bool:
        if channel != OUTBOX_CHANNEL:
            return False
        head, inner, body = unwrap(payload)
        key = (src, int(head["seq"]))
        # Acknowledge every copy: the robot may have missed the first acknowledgement.
        mc.node.send_app(src, ACK_CHANNEL, json.dumps([key[1]]).encode())
        if key in self.receipts:
            self.duplicates += 1
            return True
        self.receipts[key] = Receipt(src, key[1], inner, float(head.get("t", t)), t,
                                     bool(head.get("dead")), bool(head.get("urgent")))
        for s in mc.sources:
            if s is not self and s.on_message(mc, t, src, inner, body):
                break
        else:
            if inner == RESULT_CHANNEL:
                mc.results.append(json.loads(body))
        return True

    def tick(self, mc: MissionControl, t: float) -> None:
        pass


#: s of a valve task's duration estimate for the planner: approach and engage ...
VALVE_BASE_S = 15.0
#: ... plus this per turn (the UR10 turns one in ~6 s, the Spot Arm in ~12 s).
VALVE_PER_TURN_S = 9.0
#: s, a button task's duration estimate (2.9 s UR10, 7.2 s Spot Arm, plus the stow).
BUTTON_S = 10.0


@dataclass
class FixtureDesk:
    """Valve and button tasks from the world's panels; their verified results.

    Attributes:
        tasks: Fixture key → task id.
        able: Fixture key → robots whose arm can work it.
        done: Task id → the verified result as received (``by``, ``t``, ``work_s``).
    """

    tasks: dict[str, str] = field(default_factory=dict)
    able: dict[str, list[str]] = field(default_factory=dict)
    done: dict[str, dict] = field(default_factory=dict)

    def start(self, mc: MissionControl) -> None:
        from robots.manipulation import valve_torque_limit
        from robots.registry import load

        fixtures = getattr(mc.world, "fixtures", None)
        if fixtures is None:
            return
        arms = {n: k for n, k in mc.team_kinds.items() if load(k).capabilities.arm}
        for f in fixtures():
            if f.kind == "valve":
                able = [n for n, k in arms.items() if valve_torque_limit(k) >= f.torque - 1e-9]
                duration = VALVE_BASE_S + VALVE_PER_TURN_S * f.turns
            else:
                able = list(arms)
                duration = BUTTON_S
            params = {"fixture": f.key, "normal": round(f.normal, 6), "proud": f.proud}
            if f.kind == "valve":
                params.update(turns=f.turns, torque_nm=f.torque)
            if len(able) == 1 and len(arms) > 1:
                params["robot"] = able[0]  # only its arm is strong enough
            self.able[f.key] = able
            task = mc.create_task(f.kind, (f.x, f.y), params, duration)
            self.tasks[f.key] = task.id
            who = ", ".join(able) or "no robot of the team"
            mc.log(0.0, "fixture", f"mc: {f.kind} {f.key} ({task.id}"
                   + (f", {f.torque:g} N m x {f.turns:g} turns" if f.kind == "valve" else "")
                   + f"): {who} can work it")

    def on_message(self, mc: MissionControl, t: float, src: str, channel: str, payload: bytes) -> bool:
        if channel != RESULT_CHANNEL:
            return False
        res = json.loads(payload)
        if res.get("kind") not in ("valve", "button"):
            return False
        if res["task"] not in self.done:
            self.done[res["task"]] = {**res, "by": src, "t": t}
            mc.log(t, "fixture", f"mc: {src} reports {res['kind']} {res['task']} "
                   f"{'verified' if res.get('verified') else 'NOT verified'}"
                   f" (work {res.get('work_s')} s)")
        mc.results.append(res)
        return True

    def tick(self, mc: MissionControl, t: float) -> None:
        pass


@dataclass
class RadiationDesk:
    """The team's dose map at mission control, from the robots' results."""

    map: DoseMap | None = None
    points: list[dict] = field(default_factory=list)
    batches: int = 0
    sensitivity: float = 3.0

    def start(self, mc: MissionControl) -> None:
        pass

    def on_message(self, mc: MissionControl, t: float, src: str, channel: str, payload: bytes) -> bool:
        if channel != RESULT_CHANNEL:
            return False
        res = json.loads(payload)
        kind = res.get("kind")
        if kind == POINT_KIND:
            self.points.append(res)
            mc.log(t, "radiation", f"mc: {res['by']} read {res['usv_h']} µSv/h at "
                   f"({res['x']:.1f}, {res['y']:.1f})")
            return True
        if kind != TRACK_KIND:
            return False
        if self.map is None:
            cell = float(res["cell"])
            self.map = DoseMap((0.0, 0.0, cell, cell), cell)
            self.map.origin = (float(res["origin"][0]), float(res["origin"][1]))
            self.sensitivity = float(res.get("k", 3.0))
        for iy, ix, c, s, sx, sy in res["rows"]:
            self._ensure(int(iy), int(ix))
            self.map.add_cell(int(iy), int(ix), float(c), float(s), float(sx), float(sy))
        self.batches += 1
        return True

    def _ensure(self, iy: int, ix: int) -> None:
        m = self.map
        ny, nx = m.counts.shape
        if iy < ny and ix < nx:
            return
        ny2, nx2 = max(ny, iy + 1), max(nx, ix + 1)
        for name in ("counts", "seconds", "sx", "sy"):
            a = getattr(m, name)
            b = np.zeros((ny2, nx2))
            b[:ny, :nx] = a
            setattr(m, name, b)

    def tick(self, mc: MissionControl, t: float) -> None:
        pass


def source_of(mc: MissionControl, cls: type):
    """Mission control's source of class ``cls`` (None when the scenario runs none)."""
    for s in mc.sources:
        if isinstance(s, cls):
            return s
    return None


register_mc_source("outbox_receiver", OutboxReceiver, builtin=True)
register_mc_source("radiation_desk", RadiationDesk, builtin=True)
register_mc_source("fixture_desk", FixtureDesk, builtin=True)
