"""Videos (the video extra): quadsim.simulation.video renders a rollout to mp4; Gymnasium's RecordVideo works."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import quadsim  # noqa: F401  registers QuadFault-v0
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.video import render_frames, save_video

iio = pytest.importorskip("imageio.v2", reason="the video extra (pip install 'quadsim[video]') is not installed")


@pytest.fixture(scope="module")
def rollout():
    return simulate(SimulationConfig(duration=2.0), lambda t: np.array([1.0, 0.0, 0.0, 0.5]))


def test_frames_follow_the_rollout(rollout):
    frames = render_frames(rollout, fps=2, width=64, height=48)
    assert frames.shape == (4, 48, 64, 3) and frames.dtype == np.uint8  # t = 0, 0.5, 1, 1.5 s (periods to 1.99 s)
    assert frames.std() > 0
    with pytest.raises(ValueError, match="camera must be one of"):
        render_frames(rollout, camera="nose")


def test_save_video_writes_a_readable_mp4(rollout, tmp_path):
    path = save_video(rollout, tmp_path / "flight.mp4", fps=2, width=64, height=48)
    reader = iio.get_reader(str(path))
    assert reader.count_frames() == 4 and reader.get_meta_data()["size"] == (64, 48)
    assert not list(tmp_path.glob(".*.tmp.mp4"))


def test_gymnasium_record_video_works_through_the_extra(tmp_path):
    env = gym.make("quadsim:QuadFault-v0", render_mode="rgb_array", episode_steps=3, width=64, height=48)
    env = gym.wrappers.RecordVideo(
        env, str(tmp_path / "videos"), episode_trigger=lambda episode: True, disable_logger=True
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    reader = iio.get_reader(str(video))
    # the episode's frames at the env's size: its three steps, and the reset frame where the wrapper captures it
    assert 3 <= reader.count_frames() <= 4 and reader.get_meta_data()["size"] == (64, 48)
    assert np.asarray(reader.get_data(0)).std() > 0


def test_quadsim_evaluate_writes_a_video_and_a_recording_per_episode(tmp_path, monkeypatch):
    from quadsim.experiments.evaluation import main as evaluate_main

    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    argv = ["--axes", "psi", "--seeds", "1", "--setpoints", "1", "--duration", "1", "--out", str(tmp_path / "out"),
            "--video", str(tmp_path / "videos"), "--rerun", str(tmp_path / "episodes.rrd")]  # fmt: skip
    assert evaluate_main(argv) == 0
    videos = sorted(p.name for p in (tmp_path / "videos").glob("*.mp4"))
    assert videos == ["psi-clean-pid-s0-0.mp4", "psi-clean-policy-s0-0.mp4"]
    assert iio.get_reader(str(tmp_path / "videos" / videos[0])).count_frames() == 10  # 1 s at 10 fps
    import rerun as rr

    roots = {c.entity_path.split("/")[2] for c in rr.chunk.RrdReader(tmp_path / "episodes.rrd").stream().to_chunks()
             if c.entity_path.startswith("/vehicles/")}  # fmt: skip
    assert roots == {"psi-clean-pid-s0-0", "psi-clean-policy-s0-0"}
