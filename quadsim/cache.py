"""A disk cache of computed arrays, for designs that cost seconds and are the same in every process.

The observer's pole placement (python-control's ``place``: SciPy's ``place_poles``, whose YT iterations run to
their limit on the decoupled augmented system) takes 1.5 s of every first ``gym.make`` in a new process; its result
depends only on its inputs and on the libraries that compute it. :func:`cached_array` keys an array by a SHA-256 of
its inputs' bytes, shapes and dtypes and of those libraries' versions, stores it as ``.npy`` (no pickle) in
:func:`cache_dir` and returns the stored one when the same inputs come again: the same bits as computing it.

Where: ``$QUADSIM_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/quadsim``, else ``~/.cache/quadsim``. A folder that
cannot be written (a read-only home) only means computing every time; a file that cannot be read as the array the
caller expects (cut short, another shape, non-finite) is computed again and replaced. Writes are atomic (a temporary
file renamed into place), so processes that design at once never read half a file. Delete the folder to clear it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

__all__ = ["cache_dir", "cached_array"]


def cache_dir() -> Path:
    """The cache folder (module docstring), not created."""
    explicit = os.environ.get("QUADSIM_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "quadsim"


def _digest(kind: str, inputs: Sequence[np.ndarray], versions: Sequence[str]) -> str:
    h = hashlib.sha256(kind.encode())
    for value in versions:
        h.update(b"\0" + value.encode())
    for array in inputs:
        a = np.ascontiguousarray(array)
        h.update(f"\0{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def cached_array(
    kind: str,
    inputs: Sequence[np.ndarray],
    compute: Callable[[], np.ndarray],
    *,
    shape: tuple[int, ...],
    versions: Sequence[str] = (),
) -> np.ndarray:
    """``compute()`` (a finite float64 array of ``shape``), or the one stored for the same ``kind``, ``inputs`` and
    library ``versions`` (module docstring)."""
    path = cache_dir() / kind / f"{_digest(kind, inputs, versions)}.npy"
    try:
        stored = np.load(path, allow_pickle=False)
    except Exception:  # missing, cut short, a broken header (NumPy's header parser may raise anything): recompute
        stored = None
    if stored is not None and stored.shape == shape and stored.dtype == np.float64 and np.all(np.isfinite(stored)):
        return stored
    value = np.asarray(compute(), dtype=np.float64)
    if value.shape == shape and np.all(np.isfinite(value)):
        _store(path, value)
    return value


def _store(path: Path, value: np.ndarray) -> None:
    """Write ``value`` to ``path`` atomically; nothing where the folder cannot be written."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    except OSError:  # a read-only or full cache: computed every time
        return
    try:
        with os.fdopen(fd, "wb") as f:
            np.save(f, value, allow_pickle=False)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
