"""Rendering fails with an exception, never by ending the process: no display, missing OpenGL back-ends."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import quadsim  # registers QuadFault-v0
from quadsim.envs.rendering import viewer_problem
from quadsim.gl_backend import GL_BACKENDS, GLBackendError, gl_backend_problem, import_mujoco

GL_BACKEND = Path(quadsim.__file__).with_name("gl_backend.py")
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
    assert problem is not None and problem.startswith("GLFW could not") and f"DISPLAY={display}" in problem


def test_check_env_without_display_carries_on():
    """gymnasium's check_env with its defaults may make the env in every declared render mode (gymnasium 1.4 does):
    whatever it tries, the process ends normally, and a human-mode attempt surfaces as quadsim's RuntimeError, never
    as MuJoCo's viewer ending the process."""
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
        print("process carried on")
        """,
        HEADLESS,
    )
    assert result.returncode == 0, result.stderr
    assert "could not initialize GLFW" not in result.stderr
    out = result.stdout
    assert "process carried on" in out, out + result.stderr
    assert "check_env passed" in out or "RuntimeError: render_mode='human' needs a display" in out, out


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


def _assert_one_error_line(result: subprocess.CompletedProcess, value: str) -> None:
    """The command's contract: exit 2, stderr one line ``error: ...`` naming MUJOCO_GL and its value, no
    traceback."""
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].startswith("error: ") and "MUJOCO_GL" in lines[0] and value in lines[0], lines[0]


# A back-end whose library fails at import (as PyOpenGL 3 did): a stand-in ``mujoco`` package whose import raises
# what a missing libOSMesa raised, first on the path of a process that then runs quadsim's import_mujoco.
FAKE_MUJOCO = "raise ImportError('Unable to load OpenGL library: libOSMesa.so.8: cannot open shared object file')\n"
IMPORT_FIRST = """
import sys
sys.argv[0] = {argv0!r}
sys.path.insert(0, {fake!r})
from quadsim.gl_backend import GLBackendError, import_mujoco
try:
    import_mujoco()
except GLBackendError as exc:
    print("GLBackendError:", exc)
    print("cause:", type(exc.__cause__).__name__)
"""


@pytest.fixture
def failing_mujoco_import(tmp_path) -> str:
    package = tmp_path / "fake" / "mujoco"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text(FAKE_MUJOCO)
    return str(tmp_path / "fake")


def _import_first(argv0: str, fake: str, value: str) -> subprocess.CompletedProcess:
    # quadsim.gl_backend is loaded by its path, so that importing it does not import quadsim (and mujoco) first
    code = IMPORT_FIRST.format(argv0=argv0, fake=fake).replace(
        "from quadsim.gl_backend import GLBackendError, import_mujoco",
        "import importlib.util\n"
        f"spec = importlib.util.spec_from_file_location('gl_backend', {str(GL_BACKEND)!r})\n"
        "gl_backend = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(gl_backend)\n"
        "GLBackendError, import_mujoco = gl_backend.GLBackendError, gl_backend.import_mujoco",
    )
    return _run(code, HEADLESS | {"MUJOCO_GL": value})


def test_import_failure_in_a_library_raises_gl_backend_error(failing_mujoco_import):
    result = _import_first("python", failing_mujoco_import, "osmesa")
    assert result.returncode == 0, result.stderr
    assert "GLBackendError: MuJoCo could not load the OpenGL back-end MUJOCO_GL=osmesa" in result.stdout
    assert "libosmesa6" in result.stdout and "cause: ImportError" in result.stdout, result.stdout


@pytest.mark.parametrize("value", ["osmesa", "bogus"])
def test_import_failure_in_the_command_is_one_line(failing_mujoco_import, value):
    argv0 = str(Path(sys.executable).with_name("quadsim"))
    _assert_one_error_line(_import_first(argv0, failing_mujoco_import, value), value)


def test_unknown_backend_is_refused_before_mujoco_reads_it(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "bogus")
    with pytest.raises(GLBackendError, match=r"MUJOCO_GL='bogus' is not an OpenGL back-end.*allowed: egl"):
        import_mujoco()


class _NoGL(Exception):
    """What a back-end whose library is missing raises at the first render (PyOpenGL 4's NullFunctionError)."""


@pytest.fixture
def failing_renderer(monkeypatch):
    """MuJoCo's offscreen renderer fails to start, as it does with MUJOCO_GL=osmesa and no libosmesa6 under
    PyOpenGL 4."""
    import mujoco

    def refuse(*args, **kwargs):
        raise _NoGL("Attempt to call an undefined function OSMesaCreateContextExt")

    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(mujoco, "Renderer", refuse)


def _assert_render_error(info: pytest.ExceptionInfo) -> None:
    assert isinstance(info.value.__cause__, _NoGL)
    text = str(info.value)
    assert "MUJOCO_GL=osmesa" in text and "libosmesa6" in text and "MUJOCO_GL=egl" in text and "\n" not in text


def test_render_failure_in_the_env_raises_gl_backend_error(failing_renderer):
    env = gym.make("QuadFault-v0", render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(GLBackendError) as info:
        env.render()
    _assert_render_error(info)
    assert isinstance(info.value, RuntimeError)  # what a render failure raised before: `except RuntimeError` holds
    env.close()


def test_render_failure_in_a_video_raises_gl_backend_error(failing_renderer):
    from quadsim.simulation import SimulationConfig, simulate
    from quadsim.simulation.video import iter_frames

    rollout = simulate(SimulationConfig(duration=0.1), lambda t: np.array([1.0, 0.0, 0.0, 0.0]))
    with pytest.raises(GLBackendError) as info:
        next(iter(iter_frames(rollout)))
    _assert_render_error(info)


def test_render_failure_in_the_command_is_one_line(failing_renderer, tmp_path, capsys):
    from quadsim.cli import main

    out = tmp_path / "eval"
    status = main(["evaluate", "--video", str(out / "videos"), "--out", str(out), "--seeds", "1", "--axes", "psi"])
    captured = capsys.readouterr()
    assert status == 2, captured
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "MUJOCO_GL=osmesa" in lines[0], captured.err
    assert not out.exists()  # refused before anything was flown or written


# End to end on this machine, through whichever layer fails with the installed MuJoCo and PyOpenGL (the import with
# PyOpenGL 3, the first render with PyOpenGL 4): the same contract.
RENDER_IN_A_LIBRARY = """
try:
    import gymnasium as gym
    import quadsim
    env = gym.make("QuadFault-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
except ImportError as exc:
    from quadsim.gl_backend import GLBackendError  # importable without mujoco
    print(type(exc).__name__ + ":", exc, "| cause:", type(exc.__cause__).__name__)
    print("is GLBackendError:", isinstance(exc, GLBackendError))
else:
    print("rendered")
"""


def test_missing_osmesa_in_a_library_raises_gl_backend_error():
    if _osmesa_installed():
        pytest.skip("libosmesa6 is installed: MUJOCO_GL=osmesa loads")
    result = _run(RENDER_IN_A_LIBRARY, HEADLESS | {"MUJOCO_GL": "osmesa"})
    assert result.returncode == 0, result.stderr
    assert "GLBackendError: MuJoCo could not load the OpenGL back-end MUJOCO_GL=osmesa" in result.stdout, result.stdout
    assert "libosmesa6" in result.stdout and "is GLBackendError: True" in result.stdout
    assert "| cause: NoneType" not in result.stdout  # the original error is chained


def test_missing_osmesa_in_the_command_is_one_line(tmp_path):
    if _osmesa_installed():
        pytest.skip("libosmesa6 is installed: MUJOCO_GL=osmesa loads")
    command = [str(Path(sys.executable).with_name("quadsim")), "evaluate", "--video", str(tmp_path / "v")]
    result = subprocess.run(
        [*command, "--out", str(tmp_path / "e"), "--seeds", "1", "--axes", "psi"],
        env=HEADLESS | {"MUJOCO_GL": "osmesa"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    _assert_one_error_line(result, "osmesa")
    assert "libosmesa6" in result.stderr and not (tmp_path / "e").exists()


def test_quadsim_command_with_unknown_gl_backend_prints_one_line():
    result = subprocess.run(
        [str(Path(sys.executable).with_name("quadsim")), "params"],
        env=HEADLESS | {"MUJOCO_GL": "bogus"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    _assert_one_error_line(result, "bogus")
    assert result.stderr.strip().startswith("error: MUJOCO_GL='bogus'")
