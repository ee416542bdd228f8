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


def test_batch_and_vector_env_benches_print_one_json_line_each(capsys):
    main(["bench", "batch", "--sizes", "1", "3", "--duration", "0.3", "--rounds", "1"])
    record = json.loads(capsys.readouterr().out.strip())
    assert record["benchmark"] == "batch" and [row["n"] for row in record["sizes"]] == [1, 3]
    assert all(row["ratio"] > 0 and row["aggregate_real_time_factor"] > 0 for row in record["sizes"])
    main(["bench", "vector_env", "--sizes", "2", "--steps", "3", "--rounds", "1"])
    record = json.loads(capsys.readouterr().out.strip())
    assert record["benchmark"] == "vector_env" and record["sizes"][0]["env_steps_per_s"] > 0


def test_campaign_bench_prints_the_local_line(capsys):
    main(["bench", "campaign", "--runs", "8", "--rounds", "1", "--no-ray"])
    lines = capsys.readouterr().out.strip().splitlines()
    record = json.loads(lines[-1])
    assert record["benchmark"] == "campaign" and record["runs"] == 8
    assert record["local_w2"]["runs_per_s"] > 0 and record["ratio_local_w1_to_loop"] > 0


def test_validate_sweep_dt_writes_the_table_and_the_cheapest_setting(tmp_path, capsys):
    from quadsim.physics.validation import cheapest_step, sweep_physics_step

    rows = sweep_physics_step(2, settings=(("RK4", 0.001), ("RK4", 0.01), ("Euler", 0.005)), cost_duration=0.5)
    assert [r["meets_tolerance"] for r in rows] == [True, True, False]
    assert rows[0]["cost_vs_rk4_1ms"] == 1.0 and rows[0]["max_position_error_m"] < rows[1]["max_position_error_m"]
    # the choice among the accurate settings (costs are wall time: a synthetic table, no timing asserted)
    table = [{"meets_tolerance": ok, "us_per_simulated_s": c} for ok, c in ((True, 9.0), (True, 2.0), (False, 1.0))]
    assert cheapest_step(table) is table[1] and cheapest_step([table[2]]) is None
    assert main(["validate", "--sweep-dt", "--out", str(tmp_path), "--cases", "1", "--quiet"]) == 0
    assert "Cheapest setting within 1e-05 m and 1e-05 rad: RK4 at" in (tmp_path / "sweep_dt.md").read_text()


def test_airframes_prints_the_presets_and_the_controllability_table(capsys):
    assert main(["airframes"]) == 0
    out = capsys.readouterr().out
    assert "| `crazyflie2x` |" in out and "| `firefly` |" in out
    rows = {tuple(line.split()[:3]): line.split()[3:] for line in out.splitlines() if line.startswith("firefly")}
    assert rows[("firefly", "PNPNPN", "1")][1] == "no" and rows[("firefly_ppnnpn", "PPNNPN", "1")][1] == "yes"


def test_model_for_an_airframe_has_a_rotor_actuator_per_rotor(tmp_path, capsys):
    path = tmp_path / "firefly.xml"
    assert main(["model", "--airframe", "firefly", "--motor-lag", "up", "--out", str(path)]) == 0
    model = mujoco.MjModel.from_xml_path(str(path))
    names = [model.actuator(i).name for i in range(model.nu)]
    assert sum(name.startswith("rotor") for name in names) == 6, names
    assert main(["model", "--airframe", "firefly", "--out", str(path)]) == 2  # two time constants: choose one
    assert "motor_lag" in capsys.readouterr().err


def test_view_web_serves_on_loopback_and_stops_on_ctrl_c(tmp_path):
    """``quadsim view FILE --web``: the banner names the URL and that it listens on 127.0.0.1; Ctrl-C ends it, and
    the viewer process with it."""
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    import numpy as np

    from quadsim.simulation import SimulationConfig, simulate
    from quadsim.simulation.recording import save_rrd

    path = save_rrd(simulate(SimulationConfig(duration=0.2), lambda t: np.array([1.0, 0, 0, 0])), tmp_path / "f.rrd")
    env = {**__import__("os").environ, "XDG_CONFIG_HOME": str(tmp_path / "c"), "XDG_DATA_HOME": str(tmp_path / "d")}
    command = [str(Path(sys.executable).with_name("quadsim")), "view", str(path), "--web", "--port", "0"]
    # Ctrl-C as in a terminal: a process started in the background of a non-interactive shell (as CI may run this)
    # inherits SIGINT ignored, and Python keeps it ignored
    interruptible = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731
    proc = subprocess.Popen([*command, "--grpc-port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, preexec_fn=interruptible)  # fmt: skip
    try:
        lines = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not any("Ctrl-C" in line for line in lines):
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
        banner = "".join(lines)
        assert "http://127.0.0.1:" in banner and "127.0.0.1" in banner, banner + proc.stderr.read()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
