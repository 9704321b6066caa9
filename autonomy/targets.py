"""Exploration target generators, registered by name.

A target generator turns the robot's merged map into exploration targets (viewpoints,
best first): ``generator(gmap, arena, frontier_config) -> list[FrontierTarget]``. The
``frontiers`` task source turns them into ``exploration`` tasks. The scenario names one
(``mission.targets``); a scheduled swap may change it mid-run.

* ``frontier`` — :func:`autonomy.frontiers.find_targets` (docs/design.md §5.5): the default,
  bit-identical to before;
* ``novelty`` — :class:`autonomy.novelty.NoveltyTargets`: the frontier targets whose
  surroundings look least like what was seen so far;
* ``sweep`` — :class:`autonomy.sweep.SweepTargets`: frontier chunks one mapping range long,
  gain counted over the whole mapping range (for the ``paper+sweep`` planner; registered
  at the end of this module).

Contract (``missions/tools/conformance.py``): every target a known, traversable cell
inside the arena with unknown ground round it; the same map gives the same targets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from autonomy.frontiers import FrontierConfig, FrontierTarget, find_targets
from autonomy.novelty import NoveltyTargets
from autonomy.registry import Registry

TargetGenerator = Callable[[Any, np.ndarray, FrontierConfig | None], list[FrontierTarget]]


@dataclass(frozen=True)
class TargetContext:
    """What a target generator may know of its robot.

    Attributes:
        kind: The robot kind.
        ground_labels: () -> (ny, nx) int8 own ground-type labels (-1 unknown), or None.
    """

    kind: str = ""
    ground_labels: Callable[[], np.ndarray] | None = None


class FrontierTargets:
    """The ``frontier`` generator: :func:`~autonomy.frontiers.find_targets`, unchanged."""

    def __init__(self, ctx: TargetContext | None = None) -> None:
        self.ctx = ctx

    def __call__(self, gmap, arena: np.ndarray,
                 config: FrontierConfig | None = None) -> list[FrontierTarget]:
        return find_targets(gmap, arena, config)


_GENERATORS: Registry[type] = Registry(
    "target generator", lambda c: isinstance(c, type) and callable(c),
    "a class whose instances are target generators")


def register_target_generator(name: str, cls: type, *, builtin: bool = False) -> type:
    """Register a target generator class ``cls(ctx: TargetContext)`` under ``name``."""
    return _GENERATORS.register(name, cls, builtin=builtin)


def unregister_target_generator(name: str) -> None:
    """Remove a generator added at run time (tests); those that ship stay."""
    _GENERATORS.unregister(name)


def target_generator_names() -> list[str]:
    """Registered target generators, sorted."""
    return _GENERATORS.names()


def make_target_generator(name: str, ctx: TargetContext | None = None) -> TargetGenerator:
    """A new instance of the generator registered as ``name``.

    Raises:
        UnknownPartError: An unknown name; the message lists the known ones.
    """
    return _GENERATORS.get(name)(ctx or TargetContext())


register_target_generator("frontier", FrontierTargets, builtin=True)
register_target_generator("novelty", NoveltyTargets, builtin=True)

#: The default (ESRIC's, and every scenario's that names none).
DEFAULT_TARGETS = "frontier"

# The ``sweep`` generator (and the ``paper+sweep`` planner) of autonomy/sweep.py.
from autonomy import sweep as _sweep  # noqa: E402

_sweep.register()
