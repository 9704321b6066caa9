"""Mission control: its task node, its operators and the task sources it runs.

Mission control is one more node of the team's network (id ``mc``), behind the narrow,
delayed link. What it adds to the team's work comes from small registered **task sources**
(the scenario's ``mission.task_sources`` names them; the robots run their own, see
:mod:`autonomy.task_sources`):

* ``ground_grid`` — the rough grid of ground-analysis points over the arena, created at the
  start when some robot can analyse the ground;
* ``operator_review`` — context images of rock candidates go to the operators' desk; a
  confirmed candidate becomes a ``rock_analysis`` task.

A new source is a class with ``start`` / ``on_message`` / ``tick`` hooks and one
:func:`register_mc_source` line.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Protocol

import numpy as np

from autonomy.agent import MAP_CHANNEL
from autonomy.agent_sync import NodeConfig, RobotState, TaskNode
from autonomy.behaviours import IMAGE_CHANNEL, RESULT_CHANNEL
from autonomy.codec import Keyring, Priority
from autonomy.mapping import GridMap
from autonomy.mapshare import MapShare
from autonomy.network import MC, Transport
from autonomy.registry import Registry
from autonomy.utility import RobotProfile
from missions.metrics import points_in_polygon
from missions.operators import Candidate, OperatorActions, OperatorDesk, ground_grid

#: Mission control's link is narrow and delayed: it digests each robot no more often.
MC_SYNC_PERIOD_S = 15.0


class MissionControlSource(Protocol):
    """A task source at mission control."""

    def start(self, mc: MissionControl) -> None:
        """Called once, before the first tick."""

    def on_message(self, mc: MissionControl, t: float, src: str, channel: str, payload: bytes) -> bool:
        """Handle an application payload; True when it was this source's. Raise
        ``ValueError``/``KeyError``/``TypeError`` for a malformed one (counted, logged)."""

    def tick(self, mc: MissionControl, t: float) -> None:
        """Once a mission-control cycle, after the inbox."""


_MC_SOURCES: Registry[Callable[[], MissionControlSource]] = Registry(
    "mission-control task source", callable, "a factory of MissionControlSource")


def register_mc_source(name: str, factory: Callable[[], MissionControlSource], *,
                       builtin: bool = False) -> None:
    """Register a mission-control task source under ``name`` (a scenario can then name it)."""
    _MC_SOURCES.register(name, factory, builtin=builtin)


def unregister_mc_source(name: str) -> None:
    """Remove a source added at run time (tests); those that ship stay."""
    _MC_SOURCES.unregister(name)


def mc_source_names() -> list[str]:
    """Registered mission-control task sources."""
    return _MC_SOURCES.names()


def make_mc_source(name: str) -> MissionControlSource:
    """A new source by name.

    Raises:
        UnknownPartError: Unknown name; the message lists what exists.
    """
    return _MC_SOURCES.get(name)()


class MissionControl:
    """Mission control's node, desk and sources.

    Args:
        transport: Its radio (at the base).
        base: Where it stands.
        team: Robot names (each digested every ``MC_SYNC_PERIOD_S``).
        keyring: The team's keys (None: unsigned).
        authorized: Ids allowed to create tasks.
        desk: The operators.
        arena: The mission area polygon.
        grid_spacing: Spacing of the rough ground grid (m).
        ground_duration_s: Duration of a ground analysis (s).
        analysis_duration_s: Duration of a rock analysis's measurement (s).
        sources: Task sources, in order.
        ground_grid_wanted: Whether some robot values ground analysis.
        log: ``log(t, kind, text)`` for the mission log.
        team_map: An empty map on the team's grid that the robots' map uplinks fill
            (:class:`autonomy.mapshare.MapUplink`), or None when they send none.
        map_digest_period_s: Seconds between the digests it sends each robot so that tiles
            lost on the link are sent again.
        world: The world (sources that read the plant's drawings: its panels' fixtures).
        actions: Scheduled operator actions (:class:`~missions.operators.OperatorActions`);
            None: none (ESRIC).
        team_kinds: Robot name → robot kind (sources that size work to the team's arms).
    """

    def __init__(self, transport: Transport, base: tuple[float, float], team: list[str],
                 keyring: Keyring | None, authorized: set[str], desk: OperatorDesk,
                 arena: np.ndarray, grid_spacing: float, ground_duration_s: float,
                 analysis_duration_s: float, sources: list[MissionControlSource],
                 ground_grid_wanted: bool, log: Callable[[float, str, str], None],
                 team_map: GridMap | None = None, map_digest_period_s: float = 60.0,
                 world: object | None = None, team_kinds: dict[str, str] | None = None,
                 actions: OperatorActions | None = None) -> None:
        self.node = TaskNode(MC, RobotProfile(MC, {}), None, transport,
                             NodeConfig(peer_sync_period_s={r: MC_SYNC_PERIOD_S for r in team}),
                             keyring=keyring, authorized=authorized)
        self.base = base
        self.desk = desk
        self.arena = arena
        self.grid_spacing = grid_spacing
        self.ground_duration_s = ground_duration_s
        self.analysis_duration_s = analysis_duration_s
        self.ground_grid_wanted = ground_grid_wanted
        self.sources = sources
        self.log = log
        self.world = world
        self.team_kinds = dict(team_kinds or {})
        self.actions = actions
        #: The rough ground grid's points (empty when no source made one).
        self.grid_points = np.zeros((0, 2))
        #: Science results received (rock compositions, ground samples).
        self.results: list[dict] = []
        #: When a list (the recording sets one), the context images as received after the
        #: link — ``("image", t, task id, robot, image bytes)`` — and the operators'
        #: verdicts — ``("verdict", t, task id, operator, analyse, truth)``; the reader drains it.
        self.image_hook: list[tuple] | None = None
        #: The team's map as mission control holds it: only what the uplinks delivered.
        self.team_map = MapShare(MC, team_map) if team_map is not None else None
        self.team = list(team)
        self.map_digest_period_s = map_digest_period_s
        self._next_digest = map_digest_period_s
        for s in sources:
            s.start(self)

    @property
    def db(self):
        """Mission control's replica of the task database."""
        return self.node.db

    @property
    def decode_errors(self):
        """Rejected frames and payloads, by reason."""
        return self.node.decode_errors

    def create_task(self, kind: str, pos: tuple[float, float], params: dict, duration: float):
        """Create a task authored by mission control."""
        return self.node.create_task(kind, pos, params, duration)

    def tick(self, t: float) -> None:
        """Sync, then the inbox through the sources, then each source's cycle."""
        self.node.tick(t, RobotState(self.base[0], self.base[1]))
        for src, channel, payload in self.node.app_inbox:
            try:
                if channel == MAP_CHANNEL:
                    if self.team_map is not None:
                        self.team_map.receive(payload)
                    continue
                for s in self.sources:
                    if s.on_message(self, t, src, channel, payload):
                        break
                else:
                    if channel == RESULT_CHANNEL:
                        self.results.append(json.loads(payload))
            except (ValueError, KeyError, TypeError) as exc:
                self.node.decode_errors["app"] += 1
                self.log(t, "reject", f"mc rejected a {channel} payload from {src}: {exc}")
        self.node.app_inbox.clear()
        if self.team_map is not None and t >= self._next_digest:
            self._next_digest = t + self.map_digest_period_s
            digest = self.team_map.make_digest()
            for r in self.team:
                self.node.send_app(r, MAP_CHANNEL, digest, Priority.BULK)
        for s in self.sources:
            s.tick(self, t)
        if self.actions is not None:
            self.actions.tick(self, t)

    def relay(self, t: float) -> None:
        """A sync-only cycle (the end of a run)."""
        self.node.tick(t, RobotState(self.base[0], self.base[1]))


class GroundGrid:
    """The rough grid of ground-analysis points, created once at the start."""

    def start(self, mc: MissionControl) -> None:
        if not mc.ground_grid_wanted:
            return
        pts = ground_grid(mc.arena, mc.grid_spacing, lambda p: points_in_polygon(p, mc.arena))
        mc.grid_points = pts
        for p in pts:
            mc.create_task("ground_analysis", (float(p[0]), float(p[1])), {"grid": True},
                           mc.ground_duration_s)

    def on_message(self, mc: MissionControl, t: float, src: str, channel: str, payload: bytes) -> bool:
        return False

    def tick(self, mc: MissionControl, t: float) -> None:
        pass


class OperatorReview:
    """Context images to the operators; a confirmed rock becomes a ``rock_analysis`` task."""

    def start(self, mc: MissionControl) -> None:
        pass

    def on_message(self, mc: MissionControl, t: float, src: str, channel: str, payload: bytes) -> bool:
        if channel != IMAGE_CHANNEL:
            return False
        # Wire form of a context image: 2-byte header length, JSON header, image bytes.
        n = int.from_bytes(payload[:2], "big")
        head = json.loads(payload[2: 2 + n])
        cand = Candidate(str(head["task"]), (float(head["x"]), float(head["y"])),
                         float(head.get("size", 0.0)), src, len(payload) - 2 - n)
        if mc.desk.submit(t, cand):
            mc.log(t, "operator", f"mc received a context image of {cand.task_id} from {src}")
            if mc.image_hook is not None:
                mc.image_hook.append(("image", t, cand.task_id, src, bytes(payload[2 + n:])))
        return True

    def tick(self, mc: MissionControl, t: float) -> None:
        for dec in mc.desk.poll(t):
            verdict = "analyse" if dec.analyse else "skip"
            if mc.image_hook is not None:
                mc.image_hook.append(("verdict", t, dec.candidate.task_id, dec.operator,
                                      bool(dec.analyse), bool(dec.truth)))
            mc.log(t, "operator", f"operator {dec.operator} on {dec.candidate.task_id}: {verdict} "
                   f"(truth: {'science rock' if dec.truth else 'not of interest'})")
            if dec.analyse:
                c = dec.candidate
                mc.create_task("rock_analysis", c.position, {"size": c.size, "candidate": c.task_id},
                               mc.analysis_duration_s)


register_mc_source("ground_grid", GroundGrid, builtin=True)
register_mc_source("operator_review", OperatorReview, builtin=True)


# Indoor missions' sources (outbox_receiver, radiation_desk) register themselves.
from missions import indoor_control  # noqa: E402, F401
