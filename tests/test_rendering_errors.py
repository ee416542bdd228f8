"""Rendering fails with an exception, never by ending the process: no display, missing OpenGL back-ends."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import pytest

import quadsim  # registers QuadFault-v0
from quadsim.envs.rendering import GL_BACKENDS, gl_backend_problem, viewer_problem

RENDERING = Path(quadsim.envs.__file__).with_name("rendering.py")
# The environment of a headless process that chose no back-end (importing mujoco here set PYOPENGL_PLATFORM).
HEADLESS = {
    k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL", "PYOPENGL_PLATFORM")
}


def _run(code: str, env: dict[str, str], timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], env=env, capture_output=True, text=True, timeout=timeout
    )


def test_human_mode_without_display_raises(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="needs a display") as info:
        gym.make("QuadFault-v0", render_mode="human")
    assert "rgb_array" in str(info.value) and "MUJOCO_GL=egl" in str(info.value)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="X11 display probe")
def test_unreachable_display_is_found_by_the_glfw_probe(monkeypatch):
    display = ":7331"
    if Path("/tmp/.X11-unix/X7331").exists():
        pytest.skip("an X server listens on :7331")
    monkeypatch.setenv("DISPLAY", display)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    problem = viewer_problem()
    assert problem is not None and "GLFW could not be initialised" in problem and display in problem


def test_check_env_without_display_raises_instead_of_exiting():
    """gymnasium's check_env with its defaults makes the env in every declared render mode: the rgb_array check
    runs (headless through EGL) and the human one raises RuntimeError; the process ends normally."""
    result = _run(
        """
        import gymnasium as gym
        from gymnasium.utils.env_checker import check_env
        import quadsim  # noqa: F401

        try:
            check_env(gym.make("QuadFault-v0").unwrapped)
        except RuntimeError as exc:
            print("RuntimeError:", exc)
        else:
            print("check_env passed")
        """,
        HEADLESS,
    )
    assert result.returncode == 0, result.stderr
    assert "could not initialize GLFW" not in result.stderr
    assert "RuntimeError: render_mode='human' needs a display" in result.stdout, result.stdout + result.stderr


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("osmesa", "libosmesa6"),
        ("egl", "libegl1 and libegl-mesa0"),
        ("glfw", "a display"),
        ("bogus", "allowed: egl, osmesa, glfw, glx or disable"),
    ],
)
def test_gl_backend_problem_names_the_variable_and_the_package(value, expected):
    line = gl_backend_problem(AttributeError("x"), {"MUJOCO_GL": value})
    assert line is not None and f"MUJOCO_GL={value}" in line.replace("'", "") and expected in line
    assert "\n" not in line


@pytest.mark.parametrize("environ", [{}, {"MUJOCO_GL": "disable"}, {"MUJOCO_GL": ""}])
def test_gl_backend_problem_leaves_other_failures_alone(environ):
    assert gl_backend_problem(ImportError("x"), environ) is None


def test_gl_backends_cover_the_linux_values():
    assert set(GL_BACKENDS) == {"egl", "osmesa", "glfw", "glx"}


def _osmesa_installed() -> bool:
    if shutil.which("dpkg-query") is None:
        pytest.skip("no dpkg: cannot tell whether libosmesa6 is installed")
    status = subprocess.run(
        ["dpkg-query", "-W", "-f=${Status}", "libosmesa6"], capture_output=True, text=True, check=False
    )
    return status.returncode == 0 and "install ok installed" in status.stdout


# import_mujoco as the first thing a process runs (the rendering module loaded by its path, before quadsim and
# mujoco): in the quadsim command (argv[0] ends in quadsim) and in a library.
IMPORT_FIRST = """
import importlib.util, sys
sys.argv[0] = {argv0!r}
spec = importlib.util.spec_from_file_location("rendering_first", {path!r})
rendering = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rendering)
try:
    rendering.import_mujoco()
except rendering.GLBackendError as exc:
    print("GLBackendError:", exc)
"""


@pytest.mark.parametrize("value", ["osmesa", "bogus"])
def test_missing_gl_backend_in_the_command_is_one_line(value):
    if value == "osmesa" and _osmesa_installed():
        pytest.skip("libosmesa6 is installed: MUJOCO_GL=osmesa loads")
    code = IMPORT_FIRST.format(argv0=str(Path(sys.executable).with_name("quadsim")), path=str(RENDERING))
    result = _run(code, HEADLESS | {"MUJOCO_GL": value})
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].startswith("error: ") and "MUJOCO_GL" in lines[0] and value in lines[0]


def test_missing_gl_backend_in_a_library_raises_gl_backend_error():
    if _osmesa_installed():
        pytest.skip("libosmesa6 is installed: MUJOCO_GL=osmesa loads")
    code = IMPORT_FIRST.format(argv0="python", path=str(RENDERING))
    result = _run(code, HEADLESS | {"MUJOCO_GL": "osmesa"})
    assert result.returncode == 0, result.stderr
    assert "GLBackendError: MuJoCo could not load the OpenGL back-end MUJOCO_GL=osmesa" in result.stdout
    assert "libosmesa6" in result.stdout


def test_quadsim_command_with_unknown_gl_backend_prints_one_line():
    result = subprocess.run(
        [str(Path(sys.executable).with_name("quadsim")), "params"],
        env=HEADLESS | {"MUJOCO_GL": "bogus"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert result.stderr.strip().startswith("error: MUJOCO_GL='bogus'")
