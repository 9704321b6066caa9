"""One small registry, used by every kind of part a scenario can name.

Behaviours, task sources, mission-control task sources, evaluation terms and recording
panels are each a :class:`Registry`: ``register`` (with a type check, idempotent for the same
item), ``unregister`` (run-time additions only; what ships stays), ``names`` and ``get``,
whose error lists what exists — the scenario schema checks names against ``names()`` so the
error keeps its field path.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class UnknownPartError(KeyError, ValueError):
    """A name no registry entry has; the message lists the registered ones.

    Both a ``KeyError`` (a lookup failed) and a ``ValueError`` (a bad name was given), so
    callers of either convention catch it.
    """

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class Registry(Generic[T]):
    """Named parts of one kind.

    Args:
        what: What an entry is, for messages (``behaviour``, ``task source``).
        check: Whether an item may be registered (e.g. a subclass test).
        expected: What ``check`` wants, for its error (``a Behaviour subclass``).
        ordered: ``names()`` in registration order (else sorted).
    """

    def __init__(self, what: str, check: Callable[[object], bool] | None = None,
                 expected: str = "", ordered: bool = False) -> None:
        self.what = what
        self._check = check
        self._expected = expected
        self._ordered = ordered
        self._items: dict[str, T] = {}
        self._builtin: set[str] = set()

    def register(self, name: str, item: T, *, builtin: bool = False, replace: bool = False) -> T:
        """Add ``item`` as ``name`` (idempotent for the same item); returns it.

        Raises:
            ValueError: An empty name, or the name taken by another item (unless ``replace``).
            TypeError: An item ``check`` refuses.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.what} name must be a non-empty string, got {name!r}")
        if self._check is not None and not self._check(item):
            raise TypeError(f"{self.what} {name!r} must be {self._expected}, got {item!r}")
        old = self._items.get(name)
        if old is not None and old is not item and not replace:
            label = getattr(old, "__qualname__", repr(old))
            raise ValueError(f"{self.what} {name!r} already registered as {label}")
        self._items[name] = item
        if builtin:
            self._builtin.add(name)
        return item

    def unregister(self, name: str) -> None:
        """Remove an entry added at run time (tests); those that ship stay.

        Raises:
            ValueError: A shipped entry.
            UnknownPartError: An unknown name.
        """
        if name in self._builtin:
            raise ValueError(f"{self.what} {name!r} ships with fieldsim and cannot be unregistered")
        self.get(name)
        del self._items[name]

    def names(self) -> list[str]:
        """Registered names (sorted, or in registration order when ``ordered``)."""
        return list(self._items) if self._ordered else sorted(self._items)

    def get(self, name: str) -> T:
        """The entry registered as ``name``.

        Raises:
            UnknownPartError: The name is unknown; the message lists what exists.
        """
        try:
            return self._items[name]
        except KeyError:
            raise UnknownPartError(
                f"unknown {self.what} {name!r}; expected one of: {', '.join(self.names())}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._items
