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


def test_videos_default_to_640x480_and_may_be_larger_than_the_offscreen_buffer(rollout, tmp_path):
    path = save_video(rollout, tmp_path / "default.mp4", fps=1)
    assert iio.get_reader(str(path)).get_meta_data()["size"] == (640, 480)
    frames = render_frames(rollout, fps=1, width=800, height=608)  # the model's buffer is 640 x 480
    assert frames.shape == (2, 608, 800, 3) and frames.std() > 0


def test_a_bad_video_size_is_refused_before_anything_renders(rollout, tmp_path):
    from quadsim.simulation.video import parse_size

    assert parse_size("1280x720") == (1280, 720)
    bad = [
        ("640", "WIDTHxHEIGHT"), ("axb", "WIDTHxHEIGHT"), ("8x480", r"width must be an integer in \[16, 4096\]"),
        ("640x4100", r"height must be an integer in \[16, 4096\]"), ("644x480", "multiple of 8"),
    ]  # fmt: skip
    for text, match in bad:
        with pytest.raises(ValueError, match=match):
            parse_size(text)
    with pytest.raises(ValueError, match="multiple of 8"):
        save_video(rollout, tmp_path / "odd.mp4", width=642, height=480)
    assert not list(tmp_path.iterdir())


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
    reader = iio.get_reader(str(tmp_path / "videos" / videos[0]))
    assert reader.count_frames() == 10 and reader.get_meta_data()["size"] == (640, 480)  # 1 s at 10 fps, default size
    import rerun as rr

    roots = {c.entity_path.split("/")[2] for c in rr.chunk.RrdReader(tmp_path / "episodes.rrd").stream().to_chunks()
             if c.entity_path.startswith("/vehicles/")}  # fmt: skip
    assert roots == {"psi-clean-pid-s0-0", "psi-clean-policy-s0-0"}


def test_quadsim_evaluate_video_size(tmp_path, monkeypatch, capsys):
    from quadsim.cli import main

    argv = ["evaluate", "--axes", "psi", "--seeds", "1", "--setpoints", "1", "--duration", "0.5"]
    assert main([*argv, "--out", str(tmp_path / "a"), "--video", str(tmp_path / "v"), "--video-size", "160x120"]) == 0
    (first, *_) = sorted((tmp_path / "v").glob("*.mp4"))
    assert iio.get_reader(str(first)).get_meta_data()["size"] == (160, 120)
    capsys.readouterr()
    assert main([*argv, "--out", str(tmp_path / "b"), "--video", str(tmp_path / "w"), "--video-size", "160"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "error: video size must be WIDTHxHEIGHT in pixels (e.g. 640x480), got '160'"
    ]
    assert not (tmp_path / "w").exists() and not (tmp_path / "b").exists()
