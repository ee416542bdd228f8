"""Live episodes in Rerun (quadsim.envs.live_rerun): the wrappers stream every step with the offline layout."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import rerun as rr

import quadsim  # noqa: F401  registers QuadFault-v0
from quadsim.envs.live_rerun import RerunLive, RerunLiveVector
from quadsim.simulation.recording import check_rrd

from rerun_checks import read_rows, read_series


@pytest.fixture(autouse=True)
def rerun_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))


def _times(path: Path, entity: str) -> np.ndarray:
    """The times (s) of ``entity``'s rows: poses for a ``world/quad``, events for an ``events/faults``, else a
    series."""
    if entity.endswith("world/quad"):
        return read_series(path, entity, rr.Transform3D.descriptor_translation())[0]
    if entity.endswith("events/faults"):
        return read_rows(path, entity, rr.TextLog.descriptor_text())[0]
    return read_series(path, entity, rr.Scalars.descriptor_scalars())[0]


def test_single_env_streams_every_step_and_does_not_change_the_env(tmp_path):
    kwargs = {"faults": "paper-1", "episode_steps": 12}
    live = RerunLive(gym.make("quadsim:QuadFault-v0", **kwargs), path=tmp_path / "live.rrd", flush_every=5)
    plain = gym.make("quadsim:QuadFault-v0", **kwargs)
    steps = 0
    for episode in range(2):
        a, _ = live.reset(seed=episode)
        b, _ = plain.reset(seed=episode)
        np.testing.assert_array_equal(a, b)
        done = False
        while not done:
            action = np.array([0.3 * np.sin(steps)], dtype=np.float32)
            a, ra, term, trunc, _ = live.step(action)
            b, rb, *_ = plain.step(action)
            np.testing.assert_array_equal(a, b)
            assert ra == rb
            steps += 1
            done = term or trunc
    live.close()
    path = tmp_path / "live.rrd"
    check_rrd(path, application_id="quadsim-live")
    t = _times(path, "/world/quad")
    assert steps == 24 and t.size == steps
    dt = np.diff(t)
    assert dt[0] > 0 and np.allclose(dt, dt[0], rtol=0, atol=1e-9)  # sim_time runs on across episodes
    np.testing.assert_array_equal(_times(path, "/plots/outputs/psi/measured"), t)
    np.testing.assert_array_equal(_times(path, "/plots/faults/T/estimated"), t)
    assert _times(path, "/events/faults").size == 2  # the episode starts (each ended by its time limit)


def test_vector_env_streams_each_env_under_its_vehicle_tree(tmp_path):
    envs = gym.make_vec("quadsim:QuadFault-v0", num_envs=3, vectorization_mode="vector_entry_point", episode_steps=4)
    live = RerunLiveVector(envs, path=tmp_path / "vec.rrd", flush_every=3)
    live.reset(seed=0)
    for _ in range(10):
        live.step(np.zeros((3, 1), dtype=np.float32))
    live.close()
    path = tmp_path / "vec.rrd"
    check_rrd(path, application_id="quadsim-live")
    for i in range(3):
        assert _times(path, f"/vehicles/{i}/world/quad").size == 10
        assert _times(path, f"/vehicles/{i}/events/faults").size == 1 + 2 * 2  # a start, then (end, start) at 4, 8
    assert _times(path, "/world/quad").size == 0


def test_where_the_stream_goes_must_be_said(tmp_path):
    env = gym.make("quadsim:QuadFault-v0")
    with pytest.raises(ValueError, match="give a recording, a path"):
        RerunLive(env)
    with pytest.raises(ValueError, match="not both"):
        RerunLive(env, recording=rr.RecordingStream("x"), path=tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="flush_every must be an integer >= 1"):
        RerunLive(env, path=tmp_path / "y.rrd", flush_every=0)
