"""Live episodes in Rerun (quadsim.envs.live_rerun): the wrappers stream every step with the offline layout."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import rerun as rr

import quadsim  # noqa: F401  registers QuadFault-v0
from quadsim.envs.live_rerun import RerunLive, RerunLiveVector

from rerun_checks import verified


@pytest.fixture(autouse=True)
def rerun_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))


def _temporal_rows(path: Path) -> dict[str, int]:
    rows: dict[str, int] = {}
    for chunk in rr.chunk.RrdReader(path).stream().to_chunks():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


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
    assert verified(tmp_path / "live.rrd")
    rows = _temporal_rows(tmp_path / "live.rrd")
    assert rows["/world/quad"] == steps == 24
    assert rows["/plots/outputs/psi/measured"] == steps and rows["/plots/faults/T/estimated"] == steps
    assert rows["/events/faults"] == 2  # the two episode starts (each ended by its time limit, no termination)


def test_vector_env_streams_each_env_under_its_vehicle_tree(tmp_path):
    envs = gym.make_vec("quadsim:QuadFault-v0", num_envs=3, vectorization_mode="vector_entry_point", episode_steps=4)
    live = RerunLiveVector(envs, path=tmp_path / "vec.rrd", flush_every=3)
    live.reset(seed=0)
    for _ in range(10):
        live.step(np.zeros((3, 1), dtype=np.float32))
    live.close()
    assert verified(tmp_path / "vec.rrd")
    rows = _temporal_rows(tmp_path / "vec.rrd")
    for i in range(3):
        assert rows[f"/vehicles/{i}/world/quad"] == 10
        assert rows[f"/vehicles/{i}/events/faults"] == 1 + 2 * 2  # the first start, then (end, start) at 4 and 8
    assert "/world/quad" not in rows


def test_where_the_stream_goes_must_be_said(tmp_path):
    env = gym.make("quadsim:QuadFault-v0")
    with pytest.raises(ValueError, match="give a recording, a path"):
        RerunLive(env)
    with pytest.raises(ValueError, match="not both"):
        RerunLive(env, recording=rr.RecordingStream("x"), path=tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="flush_every must be an integer >= 1"):
        RerunLive(env, path=tmp_path / "y.rrd", flush_every=0)
