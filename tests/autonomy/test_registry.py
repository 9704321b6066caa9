"""The one registry every kind of named part uses."""

from __future__ import annotations

import pytest

from autonomy.registry import Registry, UnknownPartError


def test_register_get_names_and_the_errors_that_name_what_exists() -> None:
    reg: Registry[type] = Registry("widget", lambda c: isinstance(c, type), "a class")
    reg.register("b", int, builtin=True)
    reg.register("a", str)
    assert reg.names() == ["a", "b"] and reg.get("a") is str and "a" in reg
    assert reg.register("a", str) is str  # idempotent for the same item
    with pytest.raises(ValueError, match="already registered"):
        reg.register("a", float)
    reg.register("a", float, replace=True)
    with pytest.raises(TypeError, match="must be a class"):
        reg.register("c", 3)
    with pytest.raises(ValueError, match="non-empty"):
        reg.register("", int)
    with pytest.raises(UnknownPartError, match="unknown widget 'z'; expected one of: a, b") as err:
        reg.get("z")
    assert isinstance(err.value, KeyError) and isinstance(err.value, ValueError)
    with pytest.raises(ValueError, match="ships with fieldsim"):
        reg.unregister("b")
    reg.unregister("a")
    assert reg.names() == ["b"]
    with pytest.raises(UnknownPartError):
        reg.unregister("a")


def test_an_ordered_registry_keeps_registration_order() -> None:
    reg: Registry[int] = Registry("term", ordered=True)
    for name in ("zeta", "alpha", "mid"):
        reg.register(name, 1)
    assert reg.names() == ["zeta", "alpha", "mid"]
