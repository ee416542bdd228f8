"""Atomic file writes: a file appears whole at its path or not at all, and a failed write leaves the old one.

:func:`replacing` hands out a temporary path beside the target (a hidden name ending in the target's suffix, so
writers that pick a format by extension still do); when the block ends without an error the temporary file is
fsynced and moved over the target with :func:`os.replace`; on an error it is removed. Used by every save of the
package: rollouts, recordings, videos, evaluation reports.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["replacing"]


@contextmanager
def replacing(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path to write instead of ``path`` (its folder created), moved over ``path`` once complete."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.tmp{path.suffix}")
    try:
        yield tmp
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
