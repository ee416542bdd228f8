"""Rendering one vehicle of a batch: offscreen frames (``rgb_array``, headless through EGL) or MuJoCo's viewer.

What can go wrong, and what the caller sees instead of a dead process:

* ``render_mode="human"`` without a usable display: MuJoCo's passive viewer initialises GLFW in C++ and, when that
  fails, ends the whole process ("ERROR: could not initialize GLFW", no exception). :func:`viewer_problem` probes
  GLFW first (the same GLFW library the viewer loads, through the ``glfw`` package: ``glfw.init()`` and a hidden
  1x1 window, which fail fast and return instead of exiting) and :func:`require_viewer` turns a failure into a
  :class:`RuntimeError` that says how to render headless.
* ``MUJOCO_GL`` names a back-end that cannot load, at import or at the first offscreen render:
  :class:`~quadsim.gl_backend.GLBackendError` (:mod:`quadsim.gl_backend`, whose names this module re-exports).

This module imports MuJoCo only where it renders, so that importing it leaves the back-end choice to
:mod:`quadsim`.
"""

from __future__ import annotations

import os
import re
import sys
import warnings
from collections.abc import Mapping

import numpy as np

from quadsim.gl_backend import GL_BACKENDS, GLBackendError, gl_backend_problem, import_mujoco, offscreen_renderer

__all__ = [
    "GL_BACKENDS",
    "GLBackendError",
    "VehicleRenderer",
    "gl_backend_problem",
    "import_mujoco",
    "offscreen_renderer",
    "require_viewer",
    "viewer_problem",
]

HEADLESS_HINT = (
    "on a headless machine render offscreen with render_mode='rgb_array' (MUJOCO_GL=egl, which quadsim chooses "
    "when MUJOCO_GL is unset and there is no display), or start a virtual display (xvfb-run)"
)


def viewer_problem(environ: Mapping[str, str] | None = None) -> str | None:
    """Why MuJoCo's viewer cannot open a window here, or None if it can.

    On Linux (and other X11/Wayland systems) no ``DISPLAY`` and no ``WAYLAND_DISPLAY`` is a problem at once;
    otherwise GLFW, through the ``glfw`` package the viewer itself uses, is initialised and a hidden 1x1 window
    created and destroyed: failures there return naming the display tried, followed by GLFW's own description
    (whose wording depends on how GLFW was built). On macOS the viewer raises its own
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
    shown = ", ".join(f"{name}={env[name]}" for name in ("DISPLAY", "WAYLAND_DISPLAY") if env.get(name))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # glfw reports its errors as GLFWError warnings
        if not glfw.init():
            return f"GLFW could not be initialised with {shown or 'no display'}" + _glfw_messages(caught)
        glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
        window = glfw.create_window(1, 1, "quadsim display probe", None, None)
        if not window:
            return f"GLFW could not open an OpenGL window on {shown or 'no display'}" + _glfw_messages(caught)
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

        Raises :class:`GLBackendError` (:func:`offscreen_renderer`) naming ``MUJOCO_GL`` and what provides the
        back-end if MuJoCo's offscreen renderer cannot start.
        """
        model = self.plant.get_model(vehicle)
        if self._renderer is None:
            self._renderer = offscreen_renderer(model, height=self.height, width=self.width)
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
