"""The OpenGL back-end MuJoCo renders with (``MUJOCO_GL``), and one clear error when it cannot load.

``MUJOCO_GL`` may name a back-end whose library is missing (``osmesa`` without Debian's ``libosmesa6``, ``egl``
without ``libegl1``) or an unknown value. Depending on the installed MuJoCo and PyOpenGL the failure comes at
``import mujoco`` (PyOpenGL 3 loads the library there) or at the first offscreen render (PyOpenGL 4 loads it
lazily). Either way the caller gets one exception, :class:`GLBackendError`, whose message
(:func:`gl_backend_problem`) names the variable, the back-end and the Debian package that provides it, with the
original error as its ``__cause__``:

* :func:`import_mujoco` refuses an unknown value before MuJoCo reads it and explains an import failure (in the
  ``quadsim`` command it prints the line ``error: ...`` and exits with status 2, since it runs before the command's
  own error handling);
* :func:`offscreen_renderer` explains a failure to start the offscreen renderer (the ``quadsim`` command prints it
  as ``error: ...`` and exits with status 2, :func:`quadsim.cli.main`).

This module imports only the standard library at its top, so that :func:`import_mujoco` can run before anything
imports MuJoCo.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from pathlib import Path

__all__ = [
    "GL_BACKENDS",
    "GLBackendError",
    "gl_backend_problem",
    "import_mujoco",
    "offscreen_renderer",
    "probe_offscreen",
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


class GLBackendError(ImportError, RuntimeError):
    """MuJoCo could not load the OpenGL back-end that ``MUJOCO_GL`` names (the message says what provides it).

    Raised at ``import mujoco`` or at the first offscreen render, whichever layer fails on the installed versions;
    the original error is its ``__cause__``. It is an :class:`ImportError` (what an import failure raised before)
    and a :class:`RuntimeError` (what a render failure raised before), so either ``except`` keeps working.
    """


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
    detail = f" ({type(exc).__name__}: {_first_line(exc)})" if exc is not None else ""
    return (
        f"MuJoCo could not load the OpenGL back-end MUJOCO_GL={value}{detail}: it needs {GL_BACKENDS[value]}; "
        f"install that, or choose another back-end, e.g. {other}, or MUJOCO_GL=disable to run without rendering"
    )


def _first_line(exc: BaseException, limit: int = 240) -> str:
    """The first line of ``exc``'s text, at most ``limit`` characters (the message stays one line)."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _in_command() -> bool:
    """Whether this process is the ``quadsim`` console command."""
    return bool(sys.argv) and Path(sys.argv[0]).stem == "quadsim"


def _fail(problem: str, cause: BaseException | None) -> None:
    """Raise :class:`GLBackendError` with ``problem`` (cause chained); in the ``quadsim`` command, print it as one
    line and exit with status 2 instead."""
    if _in_command():
        print(f"error: {problem}", file=sys.stderr)
        raise SystemExit(2) from None
    raise GLBackendError(problem) from cause


def import_mujoco() -> None:
    """Import MuJoCo, which reads ``MUJOCO_GL`` (and, with some PyOpenGL versions, loads its library); explain a
    back-end failure.

    An unknown ``MUJOCO_GL`` value is refused here, before MuJoCo reads it, whatever MuJoCo itself would do with it.

    Raises
    ------
    GLBackendError
        If ``MUJOCO_GL`` is unknown, or the import fails and :func:`gl_backend_problem` explains it (the original
        error is its cause). In the ``quadsim`` command the line is printed to stderr instead and the process exits
        with status 2.
    """
    raw = os.environ.get("MUJOCO_GL")
    if raw is not None and raw.strip().lower() not in (*GL_BACKENDS, *_DISABLED, *_DEFAULT):
        _fail(gl_backend_problem(None), None)
    try:
        import mujoco  # noqa: F401
    except Exception as exc:
        problem = gl_backend_problem(exc)
        if problem is None:
            raise
        _fail(problem, exc)


def offscreen_renderer(model, *, height: int, width: int):
    """A :class:`mujoco.Renderer` of ``model`` (``height`` x ``width`` pixels), or :class:`GLBackendError` saying
    why the OpenGL back-end could not start (the original error is its cause).

    The message is :func:`gl_backend_problem`'s when ``MUJOCO_GL`` names a back-end, otherwise one that names
    ``MUJOCO_GL`` and the headless back-ends.
    """
    import mujoco  # quadsim/__init__.py chose MUJOCO_GL=egl on a headless machine

    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # the GL back-end is the usual culprit on headless machines
        problem = gl_backend_problem(exc)
        if problem is None:
            chosen = os.environ.get("MUJOCO_GL", "unset (glfw)")
            problem = (
                f"offscreen rendering failed with MUJOCO_GL={chosen} ({type(exc).__name__}: {exc}); on a headless "
                "machine set MUJOCO_GL=egl (Debian libegl1 and libegl-mesa0) or MUJOCO_GL=osmesa (Debian "
                "libosmesa6) before importing mujoco"
            )
        raise GLBackendError(problem) from exc


def probe_offscreen(*, size: int = 8) -> None:
    """Start MuJoCo's offscreen renderer on an empty model and render one ``size`` x ``size`` frame.

    Lets a command that renders late (after flying) fail before it flies, and :func:`quadsim.diagnostics` report
    whether rendering works.

    Raises
    ------
    GLBackendError
        As :func:`offscreen_renderer` (the back-end cannot start) or when the first frame fails.
    """
    import mujoco

    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    with offscreen_renderer(model, height=size, width=size) as renderer:
        try:
            renderer.update_scene(mujoco.MjData(model))
            renderer.render()
        except Exception as exc:
            raise GLBackendError(
                gl_backend_problem(exc) or f"offscreen rendering failed ({type(exc).__name__}: {_first_line(exc)})"
            ) from exc
