"""Rendering one vehicle of a batch: offscreen frames (``rgb_array``, headless through EGL) or MuJoCo's viewer.

What can go wrong, and what the caller sees instead of a dead process:

* ``render_mode="human"`` without a usable display: MuJoCo's passive viewer initialises GLFW in C++ and, when that
  fails, ends the whole process ("ERROR: could not initialize GLFW", no exception). :func:`viewer_problem` probes
  GLFW first (the same GLFW library the viewer loads, through the ``glfw`` package: ``glfw.init()`` and a hidden
  1x1 window, which fail fast and return instead of exiting) and :func:`require_viewer` turns a failure into a
  :class:`RuntimeError` that says how to render headless.
* ``MUJOCO_GL`` names a back-end whose library is missing (``osmesa`` without Debian's ``libosmesa6``: ``import
  mujoco`` fails inside PyOpenGL) or an unknown value: :func:`gl_backend_problem` explains the failure in one line
  (the variable, the back-end and the Debian package that provides it); :func:`import_mujoco` imports MuJoCo and
  raises :class:`GLBackendError` with that line, or, in the ``quadsim`` command, prints it and exits with status 2.

This module imports only the standard library and NumPy at its top, so that :func:`import_mujoco` can run before
anything imports MuJoCo.
"""

from __future__ import annotations

import os
import re
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = [
    "GL_BACKENDS",
    "GLBackendError",
    "VehicleRenderer",
    "gl_backend_problem",
    "import_mujoco",
    "require_viewer",
    "viewer_problem",
]

#: MUJOCO_GL value -> what provides it on Debian/Ubuntu (the values MuJoCo accepts on Linux).
GL_BACKENDS: dict[str, str] = {
    "egl": "the Debian packages libegl1 and libegl-mesa0",
    "osmesa": "the Debian package libosmesa6",
    "glfw": "a display (DISPLAY or WAYLAND_DISPLAY) and the glfw Python package",
    "glx": "a display (DISPLAY) and the Debian package libgl1",
}
#: Values MuJoCo reads as "no rendering" or "the default back-end" (glfw).
_DISABLED = ("disable", "disabled", "off", "false", "0")
_DEFAULT = ("", "enable", "enabled", "on", "true", "1")
HEADLESS_HINT = (
    "on a headless machine render offscreen with render_mode='rgb_array' (MUJOCO_GL=egl, which quadsim chooses "
    "when MUJOCO_GL is unset and there is no display), or start a virtual display (xvfb-run)"
)


class GLBackendError(ImportError):
    """MuJoCo could not load the OpenGL back-end that ``MUJOCO_GL`` names (the message says what provides it)."""


def gl_backend_problem(exc: BaseException | None = None, environ: Mapping[str, str] | None = None) -> str | None:
    """One line explaining why ``import mujoco`` failed with ``exc`` under the ``MUJOCO_GL`` of ``environ``.

    Returns None when ``MUJOCO_GL`` is unset or names the default or no back-end (the failure is then not a
    back-end choice; the caller re-raises ``exc``). An unknown value gets the list of allowed ones; a known one
    the Debian package that provides it and the headless alternative.
    """
    env = os.environ if environ is None else environ
    raw = env.get("MUJOCO_GL")
    if raw is None:
        return None
    value = raw.strip().lower()
    if value in _DISABLED or value in _DEFAULT:
        return None
    if value not in GL_BACKENDS:
        return (
            f"MUJOCO_GL={raw!r} is not an OpenGL back-end MuJoCo knows; allowed: {', '.join(GL_BACKENDS)} or "
            f"disable (unset MUJOCO_GL to let quadsim choose: egl without a display)"
        )
    other = "MUJOCO_GL=egl (libegl1 and libegl-mesa0)" if value != "egl" else "MUJOCO_GL=osmesa (libosmesa6)"
    detail = f" ({type(exc).__name__}: {exc})" if exc is not None and value not in ("osmesa",) else ""
    return (
        f"MuJoCo could not load the OpenGL back-end MUJOCO_GL={value}{detail}: it needs {GL_BACKENDS[value]}; "
        f"install that, or choose another back-end, e.g. {other}, or MUJOCO_GL=disable to run without rendering"
    )


def _in_command() -> bool:
    """Whether this process is the ``quadsim`` console command."""
    return bool(sys.argv) and Path(sys.argv[0]).stem == "quadsim"


def import_mujoco() -> None:
    """Import MuJoCo, which loads the OpenGL back-end ``MUJOCO_GL`` names; explain a back-end failure.

    Raises
    ------
    GLBackendError
        If the import fails and :func:`gl_backend_problem` explains it (the original error is its cause). In the
        ``quadsim`` command the line is printed to stderr instead and the process exits with status 2.
    """
    try:
        import mujoco  # noqa: F401
    except Exception as exc:
        problem = gl_backend_problem(exc)
        if problem is None:
            raise
        if _in_command():
            print(f"error: {problem}", file=sys.stderr)
            raise SystemExit(2) from None
        raise GLBackendError(problem) from exc


def viewer_problem(environ: Mapping[str, str] | None = None) -> str | None:
    """Why MuJoCo's viewer cannot open a window here, or None if it can.

    On Linux (and other X11/Wayland systems) no ``DISPLAY`` and no ``WAYLAND_DISPLAY`` is a problem at once;
    otherwise GLFW, through the ``glfw`` package the viewer itself uses, is initialised and a hidden 1x1 window
    created and destroyed: failures there return with GLFW's own description. On macOS the viewer raises its own
    ``RuntimeError`` (it needs ``mjpython``), so no probe is made there.
    """
    env = os.environ if environ is None else environ
    if sys.platform == "darwin":
        return None
    if sys.platform != "win32" and not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY"):
        return "there is no display (neither DISPLAY nor WAYLAND_DISPLAY is set)"
    try:
        import glfw
    except Exception as exc:  # the package or its shared library is missing
        return f"the glfw Python package cannot be loaded ({type(exc).__name__}: {exc})"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # glfw reports its errors as GLFWError warnings
        if not glfw.init():
            return "GLFW could not be initialised" + _glfw_messages(caught)
        glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
        window = glfw.create_window(1, 1, "quadsim display probe", None, None)
        if not window:
            return "GLFW could not open an OpenGL window" + _glfw_messages(caught)
        glfw.destroy_window(window)
        glfw.default_window_hints()
    return None


def _glfw_messages(caught: list[warnings.WarningMessage]) -> str:
    """GLFW's error descriptions (``(65550) b'X11: Failed to open display :99'`` -> ``X11: Failed to ...``)."""
    texts = [re.sub(r"^\(\d+\) b?['\"](.*)['\"]$", r"\1", str(w.message)) for w in caught]
    return f": {'; '.join(texts)}" if texts else ""


def require_viewer(environ: Mapping[str, str] | None = None) -> None:
    """Raise :class:`RuntimeError` if MuJoCo's viewer cannot open a window (:func:`viewer_problem`)."""
    problem = viewer_problem(environ)
    if problem is not None:
        raise RuntimeError(f"render_mode='human' needs a display for MuJoCo's viewer, but {problem}; {HEADLESS_HINT}")


class VehicleRenderer:
    """Renders one vehicle of a :class:`~quadsim.physics.batch_plant.BatchPlant`: offscreen frames or the MuJoCo
    viewer."""

    def __init__(self, plant, *, width: int, height: int) -> None:
        self.plant = plant
        self.width, self.height = width, height
        self._renderer = self._viewer = self._data = None

    def rgb_array(self, vehicle: int) -> np.ndarray:
        """An (height, width, 3) uint8 frame of ``vehicle`` from its ``chase`` camera.

        Raises :class:`RuntimeError` naming ``MUJOCO_GL`` and the headless back-ends if MuJoCo's offscreen
        renderer cannot start.
        """
        model = self.plant.get_model(vehicle)
        if self._renderer is None:
            import mujoco  # quadsim/__init__.py chose MUJOCO_GL=egl on a headless machine

            try:
                self._renderer = mujoco.Renderer(model, self.height, self.width)
            except Exception as exc:  # the GL back-end is the usual culprit on headless machines
                chosen = os.environ.get("MUJOCO_GL", "unset (glfw)")
                raise RuntimeError(
                    f"offscreen rendering failed with MUJOCO_GL={chosen} ({type(exc).__name__}: {exc}); on a "
                    "headless machine set MUJOCO_GL=egl (Debian libegl1 and libegl-mesa0) or MUJOCO_GL=osmesa "
                    "(Debian libosmesa6) before importing mujoco"
                ) from exc
        self._data = self.plant.get_data(vehicle, self._data)
        self._renderer.update_scene(self._data, camera="chase")
        return self._renderer.render()

    def show(self, vehicle: int) -> None:
        """Show ``vehicle`` in MuJoCo's passive viewer.

        Raises :class:`RuntimeError` (:func:`require_viewer`) before the first window if there is no usable
        display, instead of letting the viewer end the process.
        """
        if self._viewer is None:
            require_viewer()
            import mujoco.viewer

            self._data = self.plant.get_data(vehicle, self._data)
            self._viewer = mujoco.viewer.launch_passive(self.plant.get_model(vehicle), self._data)
        else:
            self._data = self.plant.get_data(vehicle, self._data)
        self._viewer.sync()

    def close(self) -> None:
        """Release the offscreen renderer and close the viewer window (if any)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
