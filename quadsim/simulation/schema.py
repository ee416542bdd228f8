"""Validation of parsed TOML tables against a schema, with the key path of every bad key in the error.

:func:`load_document` reads such a file, or one shipped in ``quadsim/assets/FOLDER`` by name.

A schema maps each allowed key to a type (``str``, ``int``, ``float`` (any real number), ``bool``, ``list``,
``dict``, ``object`` for anything) or to a nested schema (a sub-table). Scenario files
(:mod:`quadsim.simulation.scenario`) and campaign files (:mod:`quadsim.campaigns.spec`) use it.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

__all__ = ["check_keys", "load_document", "prefixed", "shipped_documents"]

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


def shipped_documents(folder: str) -> tuple[str, ...]:
    """Names of the TOML documents shipped in ``quadsim/assets/{folder}``."""
    path = resources.files("quadsim.assets").joinpath(folder)
    if not path.is_dir():
        return ()
    return tuple(sorted(p.name[: -len(".toml")] for p in path.iterdir() if p.name.endswith(".toml")))


def load_document(source: str | Path, folder: str, what: str, parse: Callable[[dict, str, Path | None], T]) -> T:
    """``parse(data, name, base_dir)`` of a TOML file, or of the document shipped in ``quadsim/assets/{folder}``
    under the name ``source`` (base_dir None); a file's errors are prefixed with its path.

    Raises FileNotFoundError for a missing file, ValueError for invalid TOML or what ``parse`` rejects.
    """
    path = Path(source)
    names = shipped_documents(folder)
    if path.suffix != ".toml" and str(source) in names:  # a shipped name may hold a dot (quadsim-ftc-v1.1)
        text = resources.files("quadsim.assets").joinpath(folder, f"{source}.toml").read_text()
        return parse(tomllib.loads(text), str(source), None)
    if not path.is_file():
        raise FileNotFoundError(f"no {what} file {path} (shipped {what}s: {', '.join(names)})")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    return prefixed(str(path), lambda: parse(data, path.stem, path.parent))
