"""The quadsim command line: the main job (validation), params, model export and the benchmark."""

from __future__ import annotations

import json

import mujoco
import pytest

from quadsim.cli import main


def test_validate_writes_plot_and_summary(tmp_path, capsys):
    assert main(["validate", "--out", str(tmp_path), "--cases", "2", "--quiet"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["cases"] == 2 and summary["passed"] is True
    assert summary["max_position_error_m"] <= summary["position_tolerance_m"]
    assert summary["newton_euler_vs_lagrange_rad_s2"] <= 1e-9 and summary["hover_drift_10s_m"] <= 1e-6
    assert (tmp_path / "validation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "PASS" in (tmp_path / "summary.md").read_text()
    assert "PASS" in capsys.readouterr().out


def test_params_table(capsys):
    assert main(["params", "--preset", "luukkonen"]) == 0
    out = capsys.readouterr().out
    assert "| Ax | 0.25 | kg/s |" in out


def test_model_export_compiles(tmp_path):
    path = tmp_path / "quad.xml"
    assert main(["model", "--out", str(path)]) == 0
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nu == 10 and model.key("hover").ctrl[0] == pytest.approx(0.468 * 9.81 / 4)


def test_bench_prints_one_json_line(capsys):
    main(["bench", "physics", "--steps", "200", "--rounds", "1"])
    record = json.loads(capsys.readouterr().out.strip())
    assert record["benchmark"] == "physics" and record["steps"] == 200
    assert record["ratio"] > 0 and record["engine_ratio"] > 0


def test_bad_arguments_exit_with_usage(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["validate", "--out", "x", "--cases", "0"])
    assert exc.value.code == 2
    assert "must be an integer >= 1" in capsys.readouterr().err


def test_closed_loop_bench_prints_one_json_line(capsys):
    main(["bench", "closed_loop", "--duration", "0.5", "--rounds", "1", "--env-steps", "3"])
    record = json.loads(capsys.readouterr().out.strip())
    assert record["benchmark"] == "closed_loop" and record["periods"] == 50
    assert record["ratio"] > 0 and record["env_steps_per_s"] > 0
