"""Rerun recording: the .rrd passes quadsim's check and the rerun CLI's, and holds every signal of the rollout at
each control period, read back through Rerun's reader (rerun_checks)."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from quadsim.benchmarks import recording as bench
from quadsim.faults import preset
from quadsim.physics.mixer import ROTOR_DIRECTIONS
from quadsim.physics.params import QuadParams
from quadsim.physics.rotations import quat_wxyz_to_xyzw
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.recording import blueprint, check_rrd, fault_events, log_rollout, save_rrd, view

from rerun_checks import TIMELINE, entities, layout, read_rows, read_series, read_static, timelines

RERUN = Path(sys.executable).with_name("rerun")


pytestmark = pytest.mark.usefixtures("rerun_home")


@pytest.fixture(scope="module")
def schedule(rerun_home):
    return preset("paper-1", time_shift=-49.5)  # every fault starts at 0.5 s


@pytest.fixture(scope="module")
def rollout(schedule):
    return simulate(SimulationConfig(duration=1.0, faults=schedule))


@pytest.fixture(scope="module")
def rrd(rollout, schedule, tmp_path_factory) -> Path:
    onsets, labels = fault_events(schedule)
    return save_rrd(rollout, tmp_path_factory.mktemp("rrd") / "rollout.rrd", onsets=onsets, fault_labels=labels)


def _rerun(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    cmd = [str(RERUN)] if RERUN.is_file() else [sys.executable, "-m", "rerun"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, env={**os.environ, **env}, timeout=60)


def _series_entities(rollout) -> dict[str, tuple[np.ndarray, str]]:
    """Every series entity of a recording of ``rollout``: the signal it must hold and its legend name."""
    out = {}
    for i, (y, unit) in enumerate((("z", "m"), ("phi", "rad"), ("theta", "rad"), ("psi", "rad"))):
        for key, what in (("reference", "reference"), ("y_true", "true"), ("y_meas", "measured")):
            out[f"/plots/outputs/{y}/{what}"] = (getattr(rollout, key)[:, i], f"{y} {what} ({unit})")
    units = {"T": "N", "tau_phi": "N m", "tau_theta": "N m", "tau_psi": "N m"}
    for j, c in enumerate(rollout.channels):
        out[f"/plots/faults/{c}/true"] = (rollout.f_true[:, j], f"{c} fault true ({units[c]})")
        out[f"/plots/faults/{c}/estimated"] = (rollout.f_hat[:, j], f"{c} fault estimated ({units[c]})")
    for i in range(4):
        out[f"/plots/thrusts/rotor{i + 1}"] = (rollout.thrusts[:, i], f"rotor {i + 1} thrust (N)")
        clipped = (rollout.saturation[:, i] != 0).astype(float)
        out[f"/plots/saturation/rotor{i + 1}"] = (clipped, f"rotor {i + 1} clipped (1 = yes)")
    return out


def test_rrd_passes_the_check_and_the_cli_verifier(rrd, rollout, rerun_home):
    check_rrd(rrd, application_id="quadsim", entities=[*_series_entities(rollout), "/world/quad", "/events/faults"])
    result = _rerun("rrd", "verify", str(rrd), env=rerun_home)
    assert result.returncode == 0, result.stderr


def test_every_series_holds_the_rollout_signal_at_each_period(rrd, rollout):
    assert rollout.t.size == 100 and len(rollout.channels) == 4
    assert timelines(rrd) == {TIMELINE}
    series = _series_entities(rollout)
    assert {e for e in entities(rrd) if e.startswith("/plots/")} == set(series)
    for path, (signal, label) in series.items():
        t, values = read_series(rrd, path, rr.Scalars.descriptor_scalars())
        np.testing.assert_allclose(t, rollout.t, atol=1e-9, err_msg=path)
        np.testing.assert_array_equal(values[:, 0], signal, err_msg=path)
        assert read_static(rrd, path, rr.SeriesLines.descriptor_names()) == [label]
    t, arrows = read_series(rrd, "/world/quad/thrust", rr.Arrows3D.descriptor_vectors())  # (K, 4 rotors, 3)
    np.testing.assert_allclose(t, rollout.t, atol=1e-9)
    np.testing.assert_allclose(arrows[..., 2], 0.05 * rollout.thrusts, rtol=1e-6)  # 0.05 m per N, float32
    assert not arrows[..., :2].any()


def test_static_geometry_and_trail(rrd, rollout):
    arm = QuadParams.preset("paper").L * ROTOR_DIRECTIONS
    (z_up,) = rr.ViewCoordinates.RIGHT_HAND_Z_UP.as_component_batches()
    assert read_static(rrd, "/world", rr.ViewCoordinates.descriptor_xyz()) == z_up.as_arrow_array().to_pylist()
    np.testing.assert_allclose(read_static(rrd, "/world/quad/arms", rr.LineStrips3D.descriptor_strips()),
                               [arm[[0, 2]], arm[[1, 3]]], rtol=1e-6)  # fmt: skip
    np.testing.assert_allclose(read_static(rrd, "/world/quad/rotors", rr.Boxes3D.descriptor_centers()), arm, rtol=1e-6)
    labels = read_static(rrd, "/world/quad/rotors", rr.Boxes3D.descriptor_labels())
    assert labels == ["rotor 1", "rotor 2", "rotor 3", "rotor 4"]
    np.testing.assert_allclose(read_static(rrd, "/world/quad/thrust", rr.Arrows3D.descriptor_origins()), arm, rtol=1e-6)
    (trail,) = read_static(rrd, "/world/trail", rr.LineStrips3D.descriptor_strips())
    np.testing.assert_allclose(trail, rollout.position, rtol=1e-6)
    for path, descriptor in (("/world/quad/arms", rr.LineStrips3D.descriptor_strips()),
                             ("/world/trail", rr.LineStrips3D.descriptor_strips())):  # fmt: skip
        assert read_rows(rrd, path, descriptor)[0].size == 0, f"{path} is static"


def test_pose_and_time_span_round_trip(rrd, rollout):
    t, translation = read_series(rrd, "/world/quad", rr.Transform3D.descriptor_translation())
    t_q, quaternion = read_series(rrd, "/world/quad", rr.Transform3D.descriptor_quaternion())
    np.testing.assert_allclose(t, rollout.t, atol=1e-9)
    np.testing.assert_array_equal(t_q, t)
    assert t[0] == pytest.approx(0.0) and t[-1] == pytest.approx(0.99)
    np.testing.assert_allclose(translation[:, 0], rollout.position, atol=1e-6)
    np.testing.assert_allclose(quaternion[:, 0], quat_wxyz_to_xyzw(rollout.quat), atol=1e-6)  # float32 in the file


def _events(path: Path) -> tuple[list[float], list[str], list[str]]:
    """Times (s), levels and texts of the events of ``path``, one per row."""
    t, texts = read_rows(path, "/events/faults", rr.TextLog.descriptor_text())
    t_levels, levels = read_rows(path, "/events/faults", rr.TextLog.descriptor_level())
    np.testing.assert_array_equal(t, t_levels)
    assert all(len(row) == 1 for row in texts + levels)
    return t.tolist(), [row[0] for row in levels], [row[0] for row in texts]


def test_fault_onsets_are_logged_as_events(rrd):
    times, levels, (text,) = _events(rrd)
    assert times == [pytest.approx(0.5)] and levels == ["WARN"]
    assert text.startswith("fault onset:") and all(c in text for c in ("T ", "tau_phi", "tau_theta", "tau_psi"))


def test_recording_id_is_deterministic_and_the_blueprint_is_in_the_file(rrd, rollout, schedule, tmp_path):
    onsets, labels = fault_events(schedule)
    again = save_rrd(rollout, tmp_path / "again.rrd", onsets=onsets, fault_labels=labels)
    first, second = rr.chunk.RrdReader(rrd), rr.chunk.RrdReader(again)
    assert [r.recording_id for r in first.recordings()] == [r.recording_id for r in second.recordings()]
    assert [r.application_id for r in first.recordings()] == ["quadsim"]
    assert [b.application_id for b in first.blueprints()] == ["quadsim"]
    # The layout the viewer opens on: the 3D flight and the events, then every plot of the module docstring.
    root = layout(rrd)
    assert [(v.kind, v.name, v.origin) for v in root.views()] == [
        ("3D", "flight (m)", "world"),
        ("TextLog", "events", "events"),
        ("TimeSeries", "z (m)", "plots/outputs/z"),
        ("TimeSeries", "phi (rad)", "plots/outputs/phi"),
        ("TimeSeries", "theta (rad)", "plots/outputs/theta"),
        ("TimeSeries", "psi (rad)", "plots/outputs/psi"),
        ("TimeSeries", "faults: true vs estimated", "plots/faults"),
        ("TimeSeries", "rotor thrusts (N)", "plots/thrusts"),
        ("TimeSeries", "saturation (1 = clipped)", "plots/saturation"),
    ]


def test_onsets_outside_the_rollout_are_left_out_and_labels_must_match(rollout, tmp_path):
    rec = rr.RecordingStream("quadsim-test", recording_id="onsets")
    rec.save(tmp_path / "onsets.rrd", default_blueprint=blueprint())
    log_rollout(rec, rollout, onsets=(0.2, 5.0))
    rec.flush()
    rec.disconnect()
    times, levels, texts = _events(tmp_path / "onsets.rrd")
    assert times == [pytest.approx(0.2)] and levels == ["WARN"] and texts == ["fault onset at 0.2 s"]
    with pytest.raises(ValueError, match="one label per onset"):
        log_rollout(rr.RecordingStream("quadsim-test", recording_id="bad"), rollout, onsets=(0.2,), fault_labels=())


def test_view_of_a_missing_file_says_so(tmp_path):
    with pytest.raises(FileNotFoundError, match="no Rerun recording"):
        view(tmp_path / "missing.rrd")


def test_benchmark_smoke():
    record = bench.run(duration=0.2, rounds=1, frame_periods=10)
    assert record["periods"] == 20
    assert record["save_rrd_s"] > 0 and record["ratio"] > 0 and record["frame_speedup"] > 0


def test_an_early_stop_is_logged_as_an_error_event(rollout, tmp_path):
    crashed = replace(rollout, terminated="crash: hit the floor")
    times, levels, texts = _events(save_rrd(crashed, tmp_path / "crash.rrd"))
    assert levels == ["ERROR"] and texts == ["stopped early: crash: hit the floor"]
    assert times == [pytest.approx(rollout.t[-1])]
