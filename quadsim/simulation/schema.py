"""Validation of parsed TOML tables against a schema, with the key path of every bad key in the error.

A schema maps each allowed key to a type (``str``, ``int``, ``float`` (any real number), ``bool``, ``list``,
``dict``, ``object`` for anything) or to a nested schema (a sub-table). Scenario files
(:mod:`quadsim.simulation.scenario`) and campaign files (:mod:`quadsim.campaigns.spec`) use it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, TypeVar

__all__ = ["check_keys", "prefixed"]

T = TypeVar("T")


def check_keys(table: Mapping[str, Any], schema: Mapping[str, Any], path: str, *, what: str = "scenario") -> None:
    """Raise ValueError naming ``path.key`` for an unknown key or a value of the wrong type (``what``: the
    document's name, used when ``path`` is empty)."""
    if not isinstance(table, Mapping):
        raise ValueError(f"{path or what}: expected a table, got {type(table).__name__}")
    for key, value in table.items():
        where = f"{path}.{key}" if path else key
        if key not in schema:
            raise ValueError(f"{where}: unknown key; allowed: {sorted(schema)}")
        kind = schema[key]
        if isinstance(kind, dict):
            check_keys(value, kind, where, what=what)
        elif kind is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{where}: expected a number, got {value!r}")
        elif (kind is not object and not isinstance(value, kind)) or (kind is int and isinstance(value, bool)):
            raise ValueError(f"{where}: expected {kind.__name__}, got {value!r}")


def prefixed(path: str, fn: Callable[[], T]) -> T:
    """``fn()``, with ``path: `` put before the message of a ValueError it raises."""
    try:
        return fn()
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
