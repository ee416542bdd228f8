"""Training survives kill -9: complete checkpoints only, checked on load, and --resume continues from the last."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadsim.agents.ddpg import load_policy
from quadsim.cli import main
from quadsim.experiments.training import (
    CHECKPOINT_FILES,
    CHECKPOINTS,
    KEEP_CHECKPOINTS,
    CheckpointError,
    _sha256,
    latest_checkpoint,
    train,
    verify_checkpoint,
)

QUADSIM = Path(sys.executable).with_name("quadsim")
# Tiny in-process runs: short episodes, no evaluation, a checkpoint every 100 env steps.
TINY = {"episode_steps": 100, "learning_starts": 50, "eval_every": 10**6, "checkpoint_every": 100}


def _leftovers(out: Path) -> list[Path]:
    found = [p for p in out.rglob("*") if "tb" not in p.relative_to(out).parts]
    return [p for p in found if ".tmp" in p.name or p.name.endswith(".publish")]


def _assert_consistent(out: Path, steps: int) -> dict:
    """The newest checkpoint verifies, holds ``steps``, and the top-level files are its files."""
    folder = latest_checkpoint(out)
    assert folder is not None and folder.name == f"step-{steps:012d}"
    manifest = verify_checkpoint(folder)
    for name in CHECKPOINT_FILES:
        assert _sha256(out / name) == manifest["files"][name]["sha256"], name
    model = load_policy(out / "checkpoint.zip")
    assert model.num_timesteps == steps
    model.load_replay_buffer(out / "replay_buffer.pkl")  # SB3's public API, as a resumed run loads it
    rows = model.replay_buffer.size()  # transitions per env
    assert rows == min(steps // model.n_envs, model.buffer_size)  # the buffer holds every step it has room for
    state = json.loads((out / "state.json").read_text())
    assert state["num_timesteps"] == steps
    assert state["episodes"] == len(state["episode_returns"])
    ends = [s for s, _ in state["episode_returns"]]
    assert ends == sorted(set(ends)) and all(0 < s <= steps for s in ends)
    assert len(list((out / CHECKPOINTS).glob("step-*"))) <= KEEP_CHECKPOINTS
    assert not _leftovers(out), _leftovers(out)
    return state


def test_sigkill_part_way_then_resume_completes_consistently(tmp_path):
    out = tmp_path / "run"
    total = 1000
    cmd = [str(QUADSIM), "train", "--config", "fast", "--total-steps", str(total), "--checkpoint-every", "200",
           "--out", str(out), "--no-progress", "--seed", "1"]  # fmt: skip
    env = os.environ | {"PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 300
        while not list((out / CHECKPOINTS).glob("step-*")):
            assert proc.poll() is None, "training ended before its first checkpoint:\n" + proc.stdout.read().decode()
            assert time.monotonic() < deadline, "no checkpoint within 300 s"
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "summary.json").exists(), "the run must be killed part-way"

    resumed_from = latest_checkpoint(out)
    assert resumed_from is not None
    log_at_kill = json.loads((resumed_from / "state.json").read_text())
    assert 0 < log_at_kill["num_timesteps"] < total

    result = subprocess.run([*cmd, "--resume"], env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert json.loads(result.stdout.strip().splitlines()[-1])["env_steps"] == total
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_steps"] == total

    state = _assert_consistent(out, total)
    # The log goes on from the checkpoint: nothing of the killed run after it, nothing lost before it.
    n = len(log_at_kill["episode_returns"])
    assert state["episode_returns"][:n] == log_at_kill["episode_returns"]
    assert all(s > log_at_kill["num_timesteps"] for s, _ in state["episode_returns"][n:])
    assert summary["episodes"] == state["episodes"]


def test_damaged_newest_checkpoint_is_skipped_and_leftovers_removed(tmp_path, caplog):
    out = tmp_path / "run"
    train(out=out, config="fast", total_steps=200, overrides=TINY, progress=False, tensorboard=False)
    folders = sorted((out / CHECKPOINTS).glob("step-*"))
    assert [f.name for f in folders] == ["step-000000000100", "step-000000000200"]
    buffer = folders[-1] / "replay_buffer.pkl"
    buffer.write_bytes(buffer.read_bytes()[:1000])  # a damaged disk, or a copy cut short
    # What a run killed while writing and publishing leaves: a temporary folder and files, a mixed top level.
    (out / CHECKPOINTS / ".tmp-300-999").mkdir()
    (out / CHECKPOINTS / ".tmp-300-999" / "checkpoint.zip").write_bytes(b"PK half")
    (out / "best_model.tmp.zip").write_bytes(b"PK half")
    (out / ".state.json.publish").write_text("{")
    (out / "state.json").write_text("{ half")

    assert latest_checkpoint(out) == folders[0]
    assert "replay_buffer.pkl does not match its manifest" in caplog.text
    summary = train(out=out, config="fast", total_steps=300, overrides=TINY, progress=False, tensorboard=False,
                    resume=True)  # fmt: skip
    assert summary["env_steps"] == 300
    _assert_consistent(out, 300)


def test_resume_with_only_damaged_checkpoints_names_the_file(tmp_path, capsys):
    out = tmp_path / "run"
    train(out=out, config="fast", total_steps=100, overrides=TINY, progress=False, tensorboard=False)
    (folder,) = (out / CHECKPOINTS).glob("step-*")
    (folder / "checkpoint.zip").write_bytes(b"not a model")
    with pytest.raises(CheckpointError, match=r"checkpoint\.zip does not match its manifest"):
        latest_checkpoint(out)
    argv = ["train", "--config", "fast", "--total-steps", "200", "--out", str(out), "--no-progress", "--resume"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and str(folder / "checkpoint.zip") in err[0], err


def test_resume_without_checkpoints_says_so(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint under"):
        train(out=tmp_path, config="fast", total_steps=10, resume=True, progress=False, tensorboard=False)
