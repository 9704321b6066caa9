"""What the mission knows of one robot's mind: the reports it received, folded together.

The mission never reads an agent's attributes; it asks for an
:class:`~autonomy.messages.AgentReport` (the port's third message) and keeps here what the
evaluation, the invariant checker and the recording need. Creations, completions and
executions wait in ``pending_*`` until the checker takes them, so the checker sees them at
the times it always did (its snapshots), however often reports arrive.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from autonomy.messages import AgentReport, Event, PlanStep
from autonomy.tasks import Task


@dataclass
class AgentLedger:
    """The folded reports of one robot."""

    robot: str
    explorer: bool = False
    completed: list[tuple[float, str, str]] = field(default_factory=list)
    ground_samples: list[tuple[float, float, float]] = field(default_factory=list)
    analysed_rocks: list[tuple[str, dict]] = field(default_factory=list)
    pending_created: list[str] = field(default_factory=list)
    pending_completed: list[tuple[float, str, str]] = field(default_factory=list)
    pending_executions: list[tuple[str, float, float]] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    executing: str | None = None
    plan: tuple[PlanStep, ...] = ()
    path: np.ndarray | None = None
    map_bytes_sent: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    tasks: tuple[Task, ...] = ()
    observed: np.ndarray | None = None
    merged_observed: np.ndarray | None = None

    def fold(self, rep: AgentReport) -> AgentReport:
        """Take in a report; returns it (for its requested parts)."""
        self.explorer = rep.explorer
        self.completed += rep.completed
        self.ground_samples += rep.ground_samples
        self.analysed_rocks += rep.analysed_rocks
        self.pending_created += rep.created
        self.pending_completed += rep.completed
        self.pending_executions += rep.executions
        self.events += rep.events
        self.executing = rep.executing
        self.plan = rep.plan
        self.path = rep.path
        self.map_bytes_sent = rep.map_bytes_sent
        self.rejected = rep.rejected
        if rep.tasks is not None:
            self.tasks = rep.tasks
        mask = rep.observed_mask()
        if mask is not None:
            self.observed = mask
        merged = rep.merged_mask()
        if merged is not None:
            self.merged_observed = merged
        return rep

    def take_events(self) -> list[Event]:
        """The log lines received since the last call."""
        out, self.events = self.events, []
        return out
