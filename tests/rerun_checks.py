"""Checks of Rerun recordings shared by the test modules: the rerun CLI's verdict, and a file's chunks by entity.

Tests that call the CLI point its config and data folders at a temp dir first (fixture ``rerun_home`` of each
module, or ``monkeypatch.setenv`` of ``XDG_CONFIG_HOME`` and ``XDG_DATA_HOME``): it writes settings there.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import rerun as rr

__all__ = ["entity_chunks", "verified"]

RERUN = Path(sys.executable).with_name("rerun")


def verified(path: Path) -> bool:
    """Whether ``rerun rrd verify`` accepts ``path`` as one whole recording."""
    cmd = [str(RERUN)] if RERUN.is_file() else [sys.executable, "-m", "rerun"]
    done = subprocess.run([*cmd, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    return done.returncode == 0 and "1 file verified" in done.stdout + done.stderr


def entity_chunks(path: Path) -> dict[str, list]:
    """The chunks of the recording at ``path``, by entity path."""
    by_entity: dict[str, list] = {}
    for chunk in rr.chunk.RrdReader(path).stream().to_chunks():
        by_entity.setdefault(chunk.entity_path, []).append(chunk)
    return by_entity
