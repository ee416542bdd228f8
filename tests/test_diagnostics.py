"""``quadsim info`` and ``quadsim --version``: what a bug report needs, read from the installed distributions."""

from __future__ import annotations

from importlib import metadata

import pytest

import quadsim
from quadsim.cli import main
from quadsim.diagnostics import KEY_DEPENDENCIES, dependency_versions, info_lines


def test_versions_are_the_installed_distributions():
    versions = dependency_versions()
    assert set(versions) == set(KEY_DEPENDENCIES)
    assert versions["mujoco"] == metadata.version("mujoco") and versions["numpy"] == metadata.version("numpy")
    assert dependency_versions(("no-such-distribution-xyz",)) == {"no-such-distribution-xyz": "not installed"}


def test_info_prints_every_key_dependency_and_the_rendering_status(capsys):
    assert main(["info"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"quadsim {quadsim.__version__}"
    for name in KEY_DEPENDENCIES:
        assert any(line.startswith(f"{name} ") for line in lines), name
    assert any(line.startswith("MUJOCO_GL ") for line in lines)
    (rendering,) = [line for line in lines if line.startswith("offscreen rendering ")]
    assert rendering in ("offscreen rendering yes",) or rendering.startswith("offscreen rendering no (")


def test_info_reports_a_failing_backend_instead_of_failing(monkeypatch):
    import mujoco

    def refuse(*args, **kwargs):
        raise RuntimeError("no GL here")

    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(mujoco, "Renderer", refuse)
    lines = info_lines()
    assert "MUJOCO_GL osmesa" in lines
    (rendering,) = [line for line in lines if line.startswith("offscreen rendering ")]
    assert rendering.startswith("offscreen rendering no (") and "libosmesa6" in rendering


def test_version_flag(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"quadsim {quadsim.__version__}"
