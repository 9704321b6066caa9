"""Robot registry: ``load(name)`` returns what the scene needs to build and drive a robot.

Each robot package exposes the same three things (see ``robots/base.py``): its
``CAPABILITIES``, a ``build_spec()`` model builder and a ``make_controller`` factory. The
registry imports a package only when it is asked for, so listing robots is cheap.

This is the one list of robot kinds: the scenario schema, the CLI's choices and the tests
read it. A test (or a plug-in) adds a kind at run time with :func:`register`, passing a
:class:`RobotDefinition`, a module (or any object) exposing the three names, or a module's
dotted path; :func:`unregister` takes it out again.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import mujoco

from robots.base import Capabilities, LocomotionController

#: name → the package's dotted path (imported on first use) or a registered definition.
ROBOTS: dict[str, str | RobotDefinition | Any] = {
    "spot": "robots.spot",
    "anymal": "robots.anymal",
    "husky": "robots.husky",
    "spot_arm": "robots.spot_arm",
    "hexapod": "robots.hexapod",
}


class UnknownRobotError(ValueError):
    """Raised for a robot name that the registry does not know."""


@dataclass(frozen=True)
class RobotDefinition:
    """A robot kind as the scene and the runner use it.

    Attributes:
        name: Registry name.
        capabilities: What the robot can do.
        build_spec: Returns a fresh stand-alone ``MjSpec`` with one root body ``base``.
        make_controller: ``(model, prefix, height_fn) -> LocomotionController``.
        caution: The cautious slowdown's parameters its controller takes (``CAUTION`` in
            the kind's package or its ``constants``), or None: it has none.
    """

    name: str
    capabilities: Capabilities
    build_spec: Callable[[], mujoco.MjSpec]
    make_controller: Callable[..., LocomotionController]
    caution: Any = None


_BUILTIN = frozenset(ROBOTS)


def names() -> list[str]:
    """Names of the registered robot kinds (the ones that ship and any registered), sorted."""
    return sorted(ROBOTS)


def register(name: str, definition: RobotDefinition | ModuleType | str | Any,
             *, replace: bool = False) -> None:
    """Add a robot kind.

    Args:
        name: The kind's name (scenario ``team[i].kind``, CLI ``--robot``).
        definition: A :class:`RobotDefinition`; a module or object exposing
            ``CAPABILITIES``, ``build_spec`` and ``make_controller``; or a module's dotted
            path (imported on first :func:`load`).
        replace: Allow replacing an existing entry (never a robot that ships).

    Raises:
        ValueError: The name is taken (and ``replace`` is False or it ships), or the
            definition lacks one of the three names.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"robot name must be a non-empty string, got {name!r}")
    if name in ROBOTS and (not replace or name in _BUILTIN):
        raise ValueError(f"robot {name!r} is already registered")
    if not isinstance(definition, RobotDefinition | str):
        missing = [a for a in ("CAPABILITIES", "build_spec", "make_controller")
                   if not hasattr(definition, a)]
        if missing:
            raise ValueError(f"robot {name!r}: the definition lacks {', '.join(missing)}")
    ROBOTS[name] = definition


def unregister(name: str) -> None:
    """Remove a registered robot kind (for tests); the kinds that ship cannot be removed.

    Raises:
        ValueError: ``name`` ships with fieldsim.
        UnknownRobotError: ``name`` is not registered.
    """
    if name in _BUILTIN:
        raise ValueError(f"robot {name!r} ships with fieldsim and cannot be unregistered")
    if name not in ROBOTS:
        raise UnknownRobotError(f"unknown robot {name!r}; expected one of: {', '.join(names())}")
    del ROBOTS[name]


def capabilities(name: str) -> Capabilities:
    """The capabilities of robot kind ``name`` (see :func:`load`)."""
    return load(name).capabilities


def load(name: str) -> RobotDefinition:
    """The robot definition for ``name``.

    Raises:
        UnknownRobotError: The name is unknown; the message lists what exists.
    """
    if name not in ROBOTS:
        raise UnknownRobotError(f"unknown robot {name!r}; expected one of: {', '.join(names())}")
    entry = ROBOTS[name]
    if isinstance(entry, RobotDefinition):
        return entry
    mod = importlib.import_module(entry) if isinstance(entry, str) else entry
    caution = getattr(mod, "CAUTION", None)
    if caution is None and isinstance(entry, str):
        try:
            caution = getattr(importlib.import_module(f"{entry}.constants"), "CAUTION", None)
        except ImportError:
            caution = None
    return RobotDefinition(
        name=name,
        capabilities=mod.CAPABILITIES,
        build_spec=mod.build_spec,
        make_controller=mod.make_controller,
        caution=caution,
    )
