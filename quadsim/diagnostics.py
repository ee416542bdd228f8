"""What a bug report needs: the versions of quadsim's key dependencies, the OpenGL back-end in effect and whether
offscreen rendering works (``quadsim info``; ``.ci/run`` prints the same before the tests).

The versions are the installed distributions' (:func:`importlib.metadata.version`), so a missing optional one (the
``ray`` extra) reads "not installed" instead of failing.
"""

from __future__ import annotations

import os
import platform
import sys
from importlib import metadata

__all__ = ["KEY_DEPENDENCIES", "dependency_versions", "info_lines", "rendering_status"]

#: Distributions whose version decides how quadsim behaves (name on the registry).
KEY_DEPENDENCIES = (
    "mujoco", "numpy", "scipy", "gymnasium", "stable-baselines3", "torch", "dm-control", "PyOpenGL", "rerun-sdk",
    "pyarrow", "ray", "control", "shimmy", "numba",
)  # fmt: skip


def dependency_versions(names: tuple[str, ...] = KEY_DEPENDENCIES) -> dict[str, str]:
    """``{distribution: version}`` for ``names``, with ``"not installed"`` for the missing ones."""
    versions = {}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def rendering_status() -> tuple[str, str]:
    """``(MUJOCO_GL in effect, "yes" or "no (why)")``: whether an offscreen frame renders here
    (:func:`quadsim.gl_backend.probe_offscreen`)."""
    from quadsim.gl_backend import GLBackendError, probe_offscreen

    backend = os.environ.get("MUJOCO_GL", "unset (MuJoCo's default, glfw)")
    try:
        probe_offscreen()
    except GLBackendError as exc:
        return backend, f"no ({exc})"
    return backend, "yes"


def info_lines(*, render: bool = True) -> list[str]:
    """The lines of ``quadsim info``: quadsim, Python and platform, each key dependency, and (``render``) the GL
    back-end and whether offscreen rendering works."""
    from quadsim import __version__

    lines = [f"quadsim {__version__}", f"python {platform.python_version()} ({sys.executable})"]
    lines.append(f"platform {platform.platform()}")
    lines += [f"{name} {version}" for name, version in dependency_versions().items()]
    if render:
        backend, works = rendering_status()
        lines += [f"MUJOCO_GL {backend}", f"offscreen rendering {works}"]
    return lines
