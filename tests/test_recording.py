"""Rerun recording: the .rrd verifies with the rerun CLI and holds every series, one row per control period."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from quadsim.benchmarks import recording as bench
from quadsim.faults import preset
from quadsim.physics.rotations import quat_wxyz_to_xyzw
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.recording import blueprint, fault_events, log_rollout, save_rrd, view

RERUN = Path(sys.executable).with_name("rerun")


@pytest.fixture(scope="module", autouse=True)
def rerun_home(tmp_path_factory) -> Iterator[dict[str, str]]:
    """Point the SDK's and the CLI's config and data folders at a temp dir (they write analytics settings there)."""
    home = tmp_path_factory.mktemp("rerun_home")
    env = {"XDG_CONFIG_HOME": str(home / "config"), "XDG_DATA_HOME": str(home / "data")}
    with pytest.MonkeyPatch.context() as mp:
        for key, value in env.items():
            mp.setenv(key, value)
        yield env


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


def _chunks(path: Path) -> dict[str, list]:
    by_entity: dict[str, list] = {}
    for chunk in rr.chunk.RrdReader(path).stream().to_chunks():
        by_entity.setdefault(chunk.entity_path, []).append(chunk)
    return by_entity


def _temporal(chunks: list):
    return [c for c in chunks if not c.is_static]


def test_rrd_verifies_with_the_cli(rrd, rerun_home):
    result = _rerun("rrd", "verify", str(rrd), env=rerun_home)
    assert result.returncode == 0, result.stderr
    assert "1 file verified" in result.stdout + result.stderr


def test_rrd_holds_every_entity_with_one_row_per_period(rrd, rollout):
    chunks = _chunks(rrd)
    k = rollout.t.size
    assert k == 100
    series = [
        f"/plots/outputs/{y}/{w}" for y in ("z", "phi", "theta", "psi") for w in ("reference", "true", "measured")
    ]
    series += [f"/plots/faults/{c}/{w}" for c in rollout.channels for w in ("true", "estimated")]
    series += [f"/plots/{what}/rotor{i}" for what in ("thrusts", "saturation") for i in range(1, 5)]
    series += ["/world/quad", "/world/quad/thrust"]
    for path in series:
        temporal = _temporal(chunks[path])
        assert sum(c.num_rows for c in temporal) == k, path
        assert all(c.timeline_names == ["sim_time"] for c in temporal), path
    for path in ("/world", "/world/quad/arms", "/world/quad/rotors", "/world/trail"):
        assert chunks[path] and all(c.is_static for c in chunks[path]), path


def test_pose_and_time_span_round_trip(rrd, rollout):
    (chunk,) = _temporal(_chunks(rrd)["/world/quad"])
    batch = chunk.to_record_batch().to_pydict()
    t = np.array([d.total_seconds() for d in batch["sim_time"]])
    np.testing.assert_allclose(t, rollout.t, atol=1e-9)
    assert t[0] == pytest.approx(0.0) and t[-1] == pytest.approx(0.99)
    translation = np.array([row[0] for row in batch["Transform3D:translation"]])
    quaternion = np.array([row[0] for row in batch["Transform3D:quaternion"]])
    np.testing.assert_allclose(translation, rollout.position, atol=1e-6)
    np.testing.assert_allclose(quaternion, quat_wxyz_to_xyzw(rollout.quat), atol=1e-6)  # float32 in the file


def test_fault_onsets_are_logged_as_events(rrd):
    (chunk,) = _temporal(_chunks(rrd)["/events/faults"])
    batch = chunk.to_record_batch().to_pydict()
    assert [d.total_seconds() for d in batch["sim_time"]] == [pytest.approx(0.5)]
    assert batch["TextLog:level"] == [["WARN"]]
    (text,) = batch["TextLog:text"][0]
    assert text.startswith("fault onset:") and all(c in text for c in ("T ", "tau_phi", "tau_theta", "tau_psi"))


def test_recording_id_is_deterministic_and_the_blueprint_is_in_the_file(rrd, rollout, schedule, tmp_path):
    onsets, labels = fault_events(schedule)
    again = save_rrd(rollout, tmp_path / "again.rrd", onsets=onsets, fault_labels=labels)
    first, second = rr.chunk.RrdReader(rrd), rr.chunk.RrdReader(again)
    assert [r.recording_id for r in first.recordings()] == [r.recording_id for r in second.recordings()]
    assert [r.application_id for r in first.recordings()] == ["quadsim"]
    assert len(first.blueprints()) == 1


def test_onsets_outside_the_rollout_are_left_out_and_labels_must_match(rollout, tmp_path):
    rec = rr.RecordingStream("quadsim-test", recording_id="onsets")
    rec.save(tmp_path / "onsets.rrd", default_blueprint=blueprint())
    log_rollout(rec, rollout, onsets=(0.2, 5.0))
    rec.flush()
    rec.disconnect()
    (chunk,) = _temporal(_chunks(tmp_path / "onsets.rrd")["/events/faults"])
    batch = chunk.to_record_batch().to_pydict()
    assert [d.total_seconds() for d in batch["sim_time"]] == [pytest.approx(0.2)]
    assert batch["TextLog:text"] == [["fault onset at 0.2 s"]]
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
    (chunk,) = _temporal(_chunks(save_rrd(crashed, tmp_path / "crash.rrd"))["/events/faults"])
    batch = chunk.to_record_batch().to_pydict()
    assert batch["TextLog:level"] == [["ERROR"]]
    assert batch["TextLog:text"] == [["stopped early: crash: hit the floor"]]
    assert [d.total_seconds() for d in batch["sim_time"]] == [pytest.approx(rollout.t[-1])]
