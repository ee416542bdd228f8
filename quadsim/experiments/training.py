"""Train a policy on ``QuadFault-v0`` with DDPG, TD3 or SAC through one entry point (paper §V-VI).

``quadsim train --axis psi --algo ddpg --config paper --out DIR [--resume] [--total-steps N] [--seed S]``

(``quadsim train --env ID --algo ppo|sac --out DIR`` trains the baselines of the other registered ids:
:mod:`quadsim.experiments.baselines`.)

Configs (:data:`CONFIGS`)
-------------------------
``paper``
    The paper's settings (§VI, NOTES items 6-8): actor rate 1e-4, critic rate 1e-3, gamma 0.9, batch 64, the paper
    reward (10 if |e| < 0.01 else 1), observation [y, e, integral e], 100-s episodes of 1000 agent steps (0.1 s)
    with a random set-point each, training stopped after 51 episodes (51 000 env steps). Not printed in the paper
    and chosen here: [64, 64] actor and critic (ReLU, SB3 default), Gaussian exploration noise of sigma 0.1 on the
    normalised action (uncorrelated; the agent period of 0.1 s is long against the yaw time constant Izz/Ar =
    0.044 s, so OU correlation buys nothing), tau 0.005, a 1e6-transition buffer, 1000 uniform-random warm-up steps,
    one gradient step per env step.
    Training flies without faults and with the PI observer and FTC off (``observer=False``): without faults they
    should change nothing. They were switched off because, before ``ClosedLoop`` made the yaw continuous (commit
    f9446dd), an exploring agent spinning past +-pi made the observer's estimates diverge and the FTC crash the
    vehicle ~14 s into each 100-s episode; the shipped policy and every number in the report were trained this
    way. Evaluation flies the default loop (observer and FTC on).
``fast``
    What reached the yaw spec on this machine at 1-ms physics (seed 0: 16 000 env steps; at the 10-ms default
    seed 0 did not within 24 000, docs/explanation/learning.md, "Training to spec"): the same networks, critic rate,
    gamma and batch, but an actor rate of 1e-3 (with the paper's 1e-4 the best policy of a 30 000-step run still crept
    into the 0.01-rad band too slowly on 1 of 9 evaluation set-points), 15-s episodes (150 agent steps: a 100-s episode
    spends 95 % of its steps at a settled set-point, so short episodes see ten times more set-point changes per env
    step), the ``dense`` reward (-|e| - 0.01 a^2) and a larger noise (sigma 0.3). At most 24 000 env steps; stops as
    soon as the in-training evaluation meets the spec on its nine set-points spread over [-pi/2, pi/2] (five were too
    few: a policy passing them kept a 0.011-rad offset near -1 rad).
``batch``
    ``fast`` on 8 envs stepped as one batch (:class:`~quadsim.envs.sb3_vec_env.QuadFaultVecEnv`), 8 gradient
    steps per vector step: the replay ratio of ``fast`` (one update per transition), with the simulation's cost
    shared by 8 envs. ``--n-envs N`` sets the number of envs of any config.
``noise``
    ``batch`` for flights with sensor noise: the envs fly with
    :data:`~quadsim.simulation.disturbances.DEFAULT_SENSOR_NOISE_STD` on y, the agent observes the
    :class:`~quadsim.envs.axis_task.AxisEstimator`'s Kalman estimate of its axis instead of the raw measurement
    (``observation="estimate"``, recorded in ``config.json`` so that ``PolicyController.from_path`` feeds the policy
    the same), and the in-training evaluation flies with that noise too: the spec it stops on is the spec with noise.
``noise-band``
    ``noise`` with ``band_bonus`` 0.1: the reward of a step that ends inside the 0.01-rad band gets 0.1 on top of
    the dense -|e| (the paper reward's band, its slope kept). With the dense reward alone the policies kept
    steady-state errors of 0.008-0.009 rad on some set-points (the slope there is 100 times smaller than at 1 rad)
    and crept into the band after 5 s; with the bonus, seeds 0, 1 and 2 settled to 0.001-0.003 rad on average and
    met every target of ``quadsim evaluate --noise`` (docs/explanation/learning.md).

Evaluation during training
--------------------------
Every ``eval_every`` env steps the deterministic policy flies the fixed set-points ``eval_setpoints`` from hover
for ``eval_duration`` s through :func:`quadsim.experiments.evaluation.score_controller` (the code ``quadsim
evaluate`` uses,
no noise, no fault). The spec is met when every run settles to |e| < 0.01 within 5 s and stays there. The best
evaluated model is kept (``best_model.zip``: most runs settled, then the lowest worst steady-state error);
``stop_on_spec`` ends the run at the first evaluation meeting the spec.

Output folder
-------------
``config.json`` (the exact config, algorithm, axis, seed, versions and the command), ``checkpoint.zip`` +
``replay_buffer.pkl`` + ``state.json`` (the latest checkpoint, every ``checkpoint_every`` steps; ``state.json`` is
the training log: episode returns, evaluations, best model, wall time), ``best_model.zip``, ``final_model.zip``,
``summary.json`` (training curve: episode returns, evaluations, steps and wall time to the spec; this session's
``time_split`` of the training wall time, ``env_step_s`` stepping the envs and ``update_s`` in SB3's ``train()``,
its gradient steps ``updates`` and the evaluation time ``eval_wall_time_s``, not counted in ``wall_time_s``),
TensorBoard logs under ``tb/`` and ``checkpoints/step-<N>/`` (the last :data:`KEEP_CHECKPOINTS` complete checkpoints).

Checkpoints survive ``kill -9``
-------------------------------
A checkpoint is written whole into ``checkpoints/.tmp-<N>-<pid>/`` (model, replay buffer, state, the best model so
far and ``manifest.json`` with every file's size and SHA-256, each file fsynced), then renamed to
``checkpoints/step-<N>/`` in one step: a folder of that name is always complete. Only then are its files
published to the top level (hard links, each moved into place with ``os.replace``) and the oldest complete folders
removed. Every other file (``best_model.zip``, ``final_model.zip``, ``summary.json``, ``config.json``) is written to
a temporary file and moved into place, so no run ever leaves a half-written file under a final name.
``--resume`` (:func:`latest_checkpoint`) takes the newest ``step-<N>`` folder whose files match its manifest
(skipping, with a warning, one that does not), checks that the model's step counter, the state and the replay
buffer's row count agree, restores the top-level files and ``best_model.zip`` from it (the killed run's later
best model is dropped with the rest of its steps), removes temporary leftovers, and trains to the same total:
weights, optimisers, step counter, replay buffer, episode count and evaluation history continue; the episode
that was running when the run stopped restarts. TensorBoard keeps the killed run's points after the checkpoint.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import logging
import math
import os
import platform
import shlex
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CHECKPOINTS",
    "CONFIGS",
    "KEEP_CHECKPOINTS",
    "CheckpointError",
    "TrainConfig",
    "latest_checkpoint",
    "main",
    "train",
    "verify_checkpoint",
    "write_checkpoint",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """Every training setting (module docstring). Steps are env (agent) steps of ``agent_dt`` s."""

    name: str
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    gamma: float = 0.9
    batch_size: int = 64
    net_arch: tuple[int, ...] = (64, 64)
    reward: str = "paper"
    episode_steps: int = 1000
    agent_dt: float = 0.1
    observer: bool = False  # PI observer and FTC in the training env (no fault is injected in training)
    noise: str = "gaussian"  # "gaussian", "ou" or "none" (DDPG, TD3; SAC explores through its entropy)
    noise_sigma: float = 0.1  # std of the noise on the normalised action
    tau: float = 0.005
    buffer_size: int = 1_000_000
    learning_starts: int = 1000
    train_freq: int = 1
    gradient_steps: int = 1
    max_episodes: int | None = 51
    total_steps: int = 51_000
    eval_every: int = 5000
    eval_setpoints: tuple[float, ...] = (-1.57, -1.15, -0.95, -0.55, -0.15, 0.2, 0.6, 1.05, 1.57)
    eval_duration: float = 15.0
    stop_on_spec: bool = False
    checkpoint_every: int = 5000
    n_envs: int = 1  # envs stepped as one batch (QuadFaultVecEnv); train_freq counts vector steps of n_envs each
    observation: str = "measurement"  # the env's observation keyword: "measurement" (paper) or "estimate"
    sensor_noise: bool = False  # train with DEFAULT_SENSOR_NOISE_STD on y (else no noise)
    eval_noise: bool = False  # the in-training evaluation flies with DEFAULT_SENSOR_NOISE_STD
    band_bonus: float = 0.0  # added to the reward of a step whose observed |e| < the env's tolerance (0.01)

    def __post_init__(self) -> None:
        if self.noise not in ("gaussian", "ou", "none"):
            raise ValueError(f"TrainConfig.noise must be 'gaussian', 'ou' or 'none', got {self.noise!r}")
        from quadsim.envs.axis_task import OBSERVATIONS

        if self.observation not in OBSERVATIONS:
            raise ValueError(f"TrainConfig.observation must be one of {OBSERVATIONS}, got {self.observation!r}")
        if not (math.isfinite(self.band_bonus) and self.band_bonus >= 0):
            raise ValueError(f"TrainConfig.band_bonus must be a finite number >= 0, got {self.band_bonus!r}")
        for name in ("batch_size", "episode_steps", "total_steps", "eval_every", "checkpoint_every", "n_envs"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)!r}")


CONFIGS: dict[str, TrainConfig] = {
    "paper": TrainConfig(name="paper"),
    "fast": TrainConfig(
        name="fast",
        actor_lr=1e-3,
        reward="dense",
        episode_steps=150,
        noise_sigma=0.3,
        learning_starts=500,
        max_episodes=None,
        total_steps=24_000,
        eval_every=2000,
        checkpoint_every=4000,
        stop_on_spec=True,
    ),
}
#: ``batch``: ``fast`` with 8 envs stepped as one batch and 8 gradient steps per vector step (replay ratio 1, as
#: ``fast``): the same learning per env step, the simulation 8 envs at a time (docs/explanation/learning.md, "Training
#: to spec").
CONFIGS["batch"] = dataclasses.replace(CONFIGS["fast"], name="batch", n_envs=8, gradient_steps=8)
#: ``noise``: ``batch`` with the default sensor noise in training and in the in-training evaluation, and the
#: :class:`~quadsim.envs.axis_task.AxisEstimator`'s estimate as the observation (docs/explanation/learning.md,
#: "Learning-oriented control"): the policy for flights with sensor noise, on yaw as trained and on roll and pitch.
CONFIGS["noise"] = dataclasses.replace(
    CONFIGS["batch"], name="noise", observation="estimate", sensor_noise=True, eval_noise=True
)
CONFIGS["noise-band"] = dataclasses.replace(CONFIGS["noise"], name="noise-band", band_bonus=0.1)


def _atomic_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_json_default))
    os.replace(tmp, path)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _finite(value: float) -> float | str:
    return value if math.isfinite(value) else "inf"


def _atomic_model(model: Any, path: Path) -> None:
    tmp = path.with_name(path.stem + ".tmp.zip")
    model.save(tmp)
    os.replace(tmp, path)


#: Folder of the complete checkpoints under a run's output folder, and how many of them are kept.
CHECKPOINTS = "checkpoints"
KEEP_CHECKPOINTS = 2
#: The files of a checkpoint folder besides ``manifest.json`` (``best_model.zip`` only once there is one).
CHECKPOINT_FILES = ("checkpoint.zip", "replay_buffer.pkl", "state.json")
#: What published checkpoint files and interrupted writes leave behind in an output folder.
_LEFTOVERS = ("*.tmp", "*.tmp.zip", "*.tmp.pkl", ".*.publish")


class CheckpointError(ValueError):
    """A training checkpoint is incomplete, corrupt or inconsistent (the message names the folder or file)."""


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _fsync(path: Path) -> None:
    """Flush ``path`` (a file or a folder's entries) to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _publish(source: Path, target: Path) -> None:
    """Make ``target`` a copy of ``source`` (a hard link if the file system has them) in one ``os.replace``."""
    tmp = target.with_name(f".{target.name}.publish")
    tmp.unlink(missing_ok=True)
    try:
        os.link(source, tmp)
    except OSError:
        shutil.copyfile(source, tmp)
    os.replace(tmp, target)


def write_checkpoint(model: Any, model_dir: Path, state: dict) -> Path:
    """Write a checkpoint of ``model`` (weights, optimisers, replay buffer), ``state`` and the best model so far.

    The folder ``model_dir/checkpoints/step-<N>`` appears complete or not at all; then its files are published to
    ``model_dir`` and all but the newest :data:`KEEP_CHECKPOINTS` folders are removed (module docstring). A
    checkpoint at a step that already has a whole one is not rewritten (a damaged one is). Returns the folder.
    """
    root = model_dir / CHECKPOINTS
    root.mkdir(exist_ok=True)
    steps = int(model.num_timesteps)
    final = root / f"step-{steps:012d}"
    if final.is_dir():  # one left from a run resumed before it: kept only if whole (a damaged one is rewritten)
        try:
            verify_checkpoint(final)
        except CheckpointError:
            shutil.rmtree(final)
    if not final.is_dir():
        tmp = root / f".tmp-{steps}-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        model.save(tmp / "checkpoint.zip")
        model.save_replay_buffer(tmp / "replay_buffer.pkl")
        (tmp / "state.json").write_text(json.dumps(state, indent=1, default=_json_default))
        best = model_dir / "best_model.zip"
        if best.is_file():
            shutil.copyfile(best, tmp / "best_model.zip")
        names = [p.name for p in sorted(tmp.iterdir())]
        manifest = {
            "num_timesteps": steps,
            "files": {name: {"size": (tmp / name).stat().st_size, "sha256": _sha256(tmp / name)} for name in names},
        }
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1))
        for name in [*names, "manifest.json"]:
            _fsync(tmp / name)
        _fsync(tmp)
        os.rename(tmp, final)
        _fsync(root)
    for name in CHECKPOINT_FILES:
        _publish(final / name, model_dir / name)
    _fsync(model_dir)
    for old in sorted(root.glob("step-*"))[:-KEEP_CHECKPOINTS]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def verify_checkpoint(folder: Path) -> dict:
    """The manifest of checkpoint ``folder`` after checking every file against it (size, SHA-256).

    Raises
    ------
    CheckpointError
        If the manifest is missing or unreadable, a required file is missing, or a file's size or hash differs;
        the message names the file.
    """
    try:
        manifest = json.loads((folder / "manifest.json").read_text())
        files = manifest["files"]
        int(manifest["num_timesteps"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"checkpoint {folder}: manifest.json is missing or unreadable ({exc})") from exc
    for name in CHECKPOINT_FILES:
        if name not in files:
            raise CheckpointError(f"checkpoint {folder}: manifest.json lists no {name}")
    for name, expected in files.items():
        path = folder / name
        if not path.is_file():
            raise CheckpointError(f"checkpoint {folder}: {name} is missing")
        if path.stat().st_size != expected["size"] or _sha256(path) != expected["sha256"]:
            raise CheckpointError(
                f"checkpoint file {path} does not match its manifest (size {path.stat().st_size}, expected "
                f"{expected['size']}): corrupt or changed after it was written"
            )
    return manifest


def latest_checkpoint(model_dir: Path) -> Path | None:
    """The newest complete checkpoint folder under ``model_dir`` (:func:`verify_checkpoint`), None if there is none.

    A folder that fails verification is skipped with a warning. Raises :class:`CheckpointError` if there are
    checkpoint folders and none verifies.
    """
    folders = sorted((model_dir / CHECKPOINTS).glob("step-*"), reverse=True)
    problems = []
    for folder in folders:
        try:
            verify_checkpoint(folder)
        except CheckpointError as exc:
            log.warning("skipping a damaged checkpoint: %s", exc)
            problems.append(str(exc))
            continue
        return folder
    if problems:
        raise CheckpointError(
            f"train --resume: no complete checkpoint under {model_dir / CHECKPOINTS}: " + "; ".join(problems)
        )
    return None


def _remove_leftovers(model_dir: Path) -> None:
    """Temporary files and folders a killed run left behind (never read: they are not under a final name)."""
    for pattern in _LEFTOVERS:
        for path in model_dir.glob(pattern):
            path.unlink(missing_ok=True)
    for tmp in (model_dir / CHECKPOINTS).glob(".tmp-*"):
        shutil.rmtree(tmp, ignore_errors=True)


def _check_restored(folder: Path, model: Any, state: dict, manifest: dict) -> None:
    """The model's step counter, the state's and the manifest's agree; the replay buffer holds those steps (one
    vector step fewer when the callback stopped the run at that step: SB3 stores a transition after its callback)."""
    steps = int(model.num_timesteps)
    if not (steps == int(state.get("num_timesteps", -1)) == int(manifest["num_timesteps"])):
        raise CheckpointError(
            f"checkpoint {folder} is inconsistent: model at {steps} env steps, state.json at "
            f"{state.get('num_timesteps')}, manifest at {manifest['num_timesteps']}"
        )
    buffer = model.replay_buffer
    rows = buffer.buffer_size if buffer.full else buffer.pos
    expected = min(steps // buffer.n_envs, buffer.buffer_size)
    if state.get("stopped_at") == steps and not buffer.full:
        expected -= 1  # the step that stopped the run (episode limit, spec) was counted, never stored
    if rows != expected:
        raise CheckpointError(
            f"checkpoint file {folder / 'replay_buffer.pkl'} holds {rows} rows of {buffer.n_envs} envs, expected "
            f"{expected} for {steps} env steps"
        )


def make_env(*, axis: str, config: TrainConfig):
    """The training env: ``config.n_envs`` envs of ``QuadFault-v0`` on ``axis`` in one batch
    (:class:`~quadsim.envs.sb3_vec_env.QuadFaultVecEnv`, env i seeded seed + i by SB3) with the config's reward and
    episode length, observation and sensor noise, no fault; :class:`~stable_baselines3.common.vec_env.VecMonitor`
    records the episodes."""
    from stable_baselines3.common.vec_env import VecMonitor

    from quadsim.envs.sb3_vec_env import QuadFaultVecEnv
    from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD

    env = QuadFaultVecEnv(
        config.n_envs,
        axis=axis,
        reward=config.reward,
        episode_steps=config.episode_steps,
        agent_dt=config.agent_dt,
        observer=config.observer,
        ftc=config.observer,
        observation=config.observation,
        sensor_noise_std=DEFAULT_SENSOR_NOISE_STD if config.sensor_noise else (0.0, 0.0, 0.0, 0.0),
    )
    return VecMonitor(_with_band_bonus(env, config.band_bonus) if config.band_bonus else env)


def _timed(venv, split: dict[str, float]):
    """``venv`` with the wall time of its ``step_wait`` added to ``split["env_step_s"]``."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class Timed(VecEnvWrapper):
        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            start = time.perf_counter()
            result = self.venv.step_wait()
            split["env_step_s"] += time.perf_counter() - start
            return result

    return Timed(venv)


def _with_band_bonus(venv, bonus: float):
    """``venv`` with ``bonus`` added to the reward of every env whose step ended with |e| < tolerance (the env's
    ``info["in_tolerance"]``): the paper reward's band on top of the dense reward's slope (``band_bonus``)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class BandBonus(VecEnvWrapper):
        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            obs, reward, done, infos = self.venv.step_wait()
            in_band = np.asarray(self.venv.last_info["in_tolerance"], dtype=np.float32)
            return obs, reward + np.float32(bonus) * in_band, done, infos

    return BandBonus(venv)


def evaluate_in_training(model: Any, *, axis: str, config: TrainConfig) -> dict[str, Any]:
    """Fly ``config.eval_setpoints`` with the deterministic policy (no fault; sensor noise if ``config.eval_noise``):
    spec met, RMSE."""
    from quadsim.agents.ddpg import PolicyController
    from quadsim.experiments.evaluation import EvalSettings, score_controller

    settings = EvalSettings(duration=config.eval_duration)
    runs = score_controller(
        lambda: PolicyController(model, axis=axis, agent_dt=config.agent_dt, observation=config.observation),
        axis=axis,
        setpoints=config.eval_setpoints,
        noise=config.eval_noise,
        seed=0,
        settings=settings,
    )
    settled = int(sum(r["settled_5s"] for r in runs))
    return {
        "settled": settled,
        "runs": len(runs),
        "spec_met": settled == len(runs),
        "rmse": float(np.mean([r["rmse"] for r in runs])),
        "worst_settling_time": _finite(max(r["settling_time"] for r in runs)),
        "max_steady_error": float(max(r["steady_error"] for r in runs)),
    }


def _callback(
    *, model_dir: Path, axis: str, config: TrainConfig, state: dict, total: int, progress: bool, timing: dict
):
    """The training callback: progress bar, episode count and stop, evaluation, best model, checkpoints; adds this
    session's time in SB3's ``train()`` (``update_s``), gradient steps (``updates``) and evaluation time
    (``eval_s``) to ``timing``."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class TrainingCallback(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(
                total=total, initial=self.num_timesteps, desc="training", unit=" steps", disable=not progress
            )
            self.t0 = time.perf_counter() - state["wall_time_s"]
            self.last_eval = self.num_timesteps
            self.last_checkpoint = self.num_timesteps
            self.checkpoint_due = False
            self.rollout_end: float | None = None

        def _on_rollout_end(self) -> None:
            # SB3 trains (when past learning_starts) between the end of a rollout and the start of the next
            self.rollout_end = time.perf_counter()
            if self.num_timesteps > self.model.learning_starts:
                timing["updates"] += self.model.gradient_steps

        def _on_rollout_start(self) -> None:
            if self.rollout_end is not None:
                timing["update_s"] += time.perf_counter() - self.rollout_end
                self.rollout_end = None
            # SB3 stores a step's transition after the step's callback and trains after the rollout: here, at the
            # start of the next rollout, the step counter, the replay buffer and the weights agree.
            if self.checkpoint_due:
                self.checkpoint_due = False
                self.checkpoint()

        def _wall(self) -> float:
            return time.perf_counter() - self.t0

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            keep_going = True
            for info in self.locals.get("infos", []):
                if "episode" in info:
                    state["episodes"] += 1
                    ret = float(info["episode"]["r"])
                    state["episode_returns"].append([self.num_timesteps, ret])
                    self.logger.record("rollout/episodes", state["episodes"])
                    self.bar.set_postfix(episodes=state["episodes"], ret=f"{ret:.0f}")
                    if config.max_episodes is not None and state["episodes"] >= config.max_episodes:
                        keep_going = False
            if self.num_timesteps - self.last_eval >= config.eval_every:
                self.last_eval = self.num_timesteps
                keep_going &= self._evaluate()
            if self.num_timesteps - self.last_checkpoint >= config.checkpoint_every:
                self.last_checkpoint = self.num_timesteps
                self.checkpoint_due = True
            if not keep_going:  # SB3 does not store the transition of the step that stops the run
                state["stopped_at"] = self.num_timesteps
            return keep_going

        def _evaluate(self) -> bool:
            t = time.perf_counter()
            result = evaluate_in_training(self.model, axis=axis, config=config)
            self.t0 += time.perf_counter() - t  # evaluation time is not training time
            timing["eval_s"] += time.perf_counter() - t
            result |= {"steps": self.num_timesteps, "episodes": state["episodes"], "wall_time_s": self._wall()}
            state["evaluations"].append(result)
            for key in ("settled", "rmse"):
                self.logger.record(f"eval/{key}", result[key])
            log.info("evaluation at %d steps: %d/%d settled, rmse %.4f", result["steps"], result["settled"],
                     result["runs"], result["rmse"])  # fmt: skip
            score = [result["settled"], -result["max_steady_error"]]
            if state["best_score"] is None or score > state["best_score"]:
                state["best_score"] = score
                state["best_steps"] = self.num_timesteps
                _atomic_model(self.model, model_dir / "best_model.zip")
            if result["spec_met"] and state["spec"] is None:
                state["spec"] = {k: result[k] for k in ("steps", "episodes", "wall_time_s")}
                log.info("spec met after %d env steps, %.1f s of training", result["steps"], result["wall_time_s"])
                if config.stop_on_spec:
                    return False
            return True

        def checkpoint(self) -> None:
            state["wall_time_s"] = self._wall()
            state["num_timesteps"] = self.num_timesteps
            write_checkpoint(self.model, model_dir, state)

        def _on_training_end(self) -> None:
            if self.rollout_end is not None:
                timing["update_s"] += time.perf_counter() - self.rollout_end
            state["wall_time_s"] = self._wall()
            self.bar.close()

    return TrainingCallback()


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
    }


def train(
    *,
    out: str | os.PathLike,
    axis: str = "psi",
    algo: str = "ddpg",
    config: str | TrainConfig = "paper",
    seed: int = 0,
    total_steps: int | None = None,
    resume: bool = False,
    progress: bool = True,
    tensorboard: bool = True,
    command: str | None = None,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train ``algo`` on ``QuadFault-v0``'s ``axis`` task with ``config``; write the output folder (module docstring).

    Parameters
    ----------
    out
        Output folder (created).
    axis, algo
        Env axis (``"psi"`` in the paper) and ``"ddpg"``, ``"td3"`` or ``"sac"``.
    config
        A name in :data:`CONFIGS` or a :class:`TrainConfig`; ``overrides`` replaces some of its fields.
    seed
        Seeds the model, the env and the action noise (one torch thread: runs repeat exactly).
    total_steps
        Env-step budget (default: the config's); the episode limit and ``stop_on_spec`` may stop earlier.
    resume
        Continue from the newest complete checkpoint under ``out/checkpoints`` (:func:`latest_checkpoint`: step
        counter, replay buffer, episode count, evaluations, best model); ``FileNotFoundError`` if there is none,
        :class:`CheckpointError` if none verifies or its parts disagree.

    Returns
    -------
    dict
        The ``summary.json`` content.
    """
    import torch
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    from quadsim.agents.ddpg import ALGORITHMS

    torch.set_num_threads(1)  # fastest for [64, 64] networks on this machine (DESIGN.md)
    if algo not in ALGORITHMS:
        raise ValueError(f"train: algo must be one of {sorted(ALGORITHMS)}, got {algo!r}")
    cfg = CONFIGS[config] if isinstance(config, str) else config
    if isinstance(config, str) and config not in CONFIGS:
        raise ValueError(f"train: config must be one of {sorted(CONFIGS)}, got {config!r}")
    if overrides:
        cfg = dataclasses.replace(cfg, **overrides)
    if total_steps is not None:
        cfg = dataclasses.replace(cfg, total_steps=int(total_steps))
    model_dir = Path(out)
    model_dir.mkdir(parents=True, exist_ok=True)
    cls = ALGORITHMS[algo]
    timing = {"env_step_s": 0.0, "update_s": 0.0, "eval_s": 0.0, "updates": 0}  # this session's
    env = _timed(make_env(axis=axis, config=cfg), timing)
    tb_dir = str(model_dir / "tb") if tensorboard and _has_tensorboard() else None

    if resume:
        folder = latest_checkpoint(model_dir)
        if folder is None:
            raise FileNotFoundError(
                f"train --resume: no checkpoint under {model_dir / CHECKPOINTS}; start without --resume"
            )
        saved = json.loads((model_dir / "config.json").read_text())
        if saved["algo"] != algo or saved["axis"] != axis:
            raise ValueError(f"train --resume: {model_dir} holds a {saved['algo']} run on {saved['axis']}")
        manifest = verify_checkpoint(folder)
        try:
            model = cls.load(folder / "checkpoint.zip", env=env, device="cpu", tensorboard_log=tb_dir)
            model.load_replay_buffer(folder / "replay_buffer.pkl")
            state = json.loads((folder / "state.json").read_text())
        except Exception as exc:  # verified bytes that still do not load: another SB3 version, say
            raise CheckpointError(f"checkpoint {folder} does not load ({type(exc).__name__}: {exc})") from exc
        _check_restored(folder, model, state, manifest)
        _remove_leftovers(model_dir)
        for name in CHECKPOINT_FILES:  # a run killed while publishing left a mix of two checkpoints here
            _publish(folder / name, model_dir / name)
        if (folder / "best_model.zip").is_file():
            _publish(folder / "best_model.zip", model_dir / "best_model.zip")
        else:
            (model_dir / "best_model.zip").unlink(missing_ok=True)  # found after the checkpoint by the killed run
        model.set_random_seed(seed + model.num_timesteps)
        log.info("resumed from %s at %d env steps, %d episodes", folder, model.num_timesteps, state["episodes"])
    else:
        n = env.action_space.shape[0]
        noise = None
        if cfg.noise == "gaussian" and algo != "sac":
            noise = NormalActionNoise(np.zeros(n), cfg.noise_sigma * np.ones(n))
        elif cfg.noise == "ou" and algo != "sac":
            noise = OrnsteinUhlenbeckActionNoise(np.zeros(n), cfg.noise_sigma * np.ones(n), dt=cfg.agent_dt)
        kwargs: dict[str, Any] = {"action_noise": noise} if algo != "sac" else {}
        model = cls(
            "MlpPolicy",
            env,
            actor_learning_rate=cfg.actor_lr,
            critic_learning_rate=cfg.critic_lr,
            gamma=cfg.gamma,
            batch_size=cfg.batch_size,
            tau=cfg.tau,
            buffer_size=min(cfg.buffer_size, cfg.total_steps),
            learning_starts=cfg.learning_starts,
            train_freq=cfg.train_freq,
            gradient_steps=cfg.gradient_steps,
            policy_kwargs={"net_arch": list(cfg.net_arch)},
            tensorboard_log=tb_dir,
            seed=seed,
            device="cpu",
            **kwargs,
        )
        state = {"episodes": 0, "episode_returns": [], "evaluations": [], "best_score": None, "best_steps": None,
                 "spec": None, "wall_time_s": 0.0, "num_timesteps": 0}  # fmt: skip
        _atomic_json(
            model_dir / "config.json",
            {"algo": algo, "axis": axis, "seed": seed, "config": dataclasses.asdict(cfg), "versions": _versions(),
             "command": command or f"quadsim train --axis {axis} --algo {algo} --config {cfg.name} --out "
             f"{shlex.quote(str(model_dir))} --seed {seed} --total-steps {cfg.total_steps}"},
        )  # fmt: skip

    remaining = cfg.total_steps - model.num_timesteps
    done_episodes = cfg.max_episodes is not None and state["episodes"] >= cfg.max_episodes
    done_spec = cfg.stop_on_spec and state["spec"] is not None
    callback = _callback(model_dir=model_dir, axis=axis, config=cfg, state=state, total=cfg.total_steps,
                         progress=progress, timing=timing)  # fmt: skip
    steps_before = model.num_timesteps
    start = time.perf_counter()
    if remaining > 0 and not done_episodes and not done_spec:
        model.learn(total_timesteps=remaining, callback=callback, reset_num_timesteps=not resume, tb_log_name=algo)
        callback.checkpoint()
    elapsed = time.perf_counter() - start
    _atomic_model(model, model_dir / "final_model.zip")
    summary = {
        "algo": algo,
        "axis": axis,
        "seed": seed,
        "config": cfg.name,
        "env_steps": model.num_timesteps,
        "episodes": state["episodes"],
        "wall_time_s": state["wall_time_s"],
        "steps_per_s_this_session": (model.num_timesteps - steps_before) / elapsed if elapsed > 0 else None,
        "time_split": {key: round(timing[key], 2) for key in ("env_step_s", "update_s")},
        "eval_wall_time_s": round(timing["eval_s"], 2),
        "updates": timing["updates"],
        "spec": state["spec"],
        "best_model_steps": state["best_steps"],
        "final_evaluation": state["evaluations"][-1] if state["evaluations"] else None,
        "evaluations": state["evaluations"],
        "episode_returns": state["episode_returns"],
    }
    _atomic_json(model_dir / "summary.json", summary)
    env.close()
    return summary


def _has_tensorboard() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        log.warning("tensorboard is not installed: no TensorBoard logs")
        return False
    return True


def main(argv: Sequence[str] | None = None) -> int:
    """``quadsim train``: train a policy on QuadFault-v0 (DDPG, TD3 or SAC) and write it with its config."""
    parser = argparse.ArgumentParser(prog="quadsim train", description=main.__doc__)
    parser.add_argument(
        "--env",
        default=None,
        help="a registered id other than QuadFault-v0 (quadsim.envs.ENV_IDS): train the PPO or SAC baseline on it "
        "(quadsim.experiments.baselines; --axis, --config, --resume, --checkpoint-every do not apply)",
    )
    parser.add_argument("--axis", default="psi", choices=("z", "phi", "theta", "psi"))
    parser.add_argument("--algo", default=None, choices=("ddpg", "td3", "sac", "ppo"), help="default ddpg (ppo: --env)")
    parser.add_argument("--config", default="paper", choices=sorted(CONFIGS))
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--resume", action="store_true", help="continue from the newest complete checkpoint under OUT/checkpoints"
    )
    parser.add_argument("--total-steps", type=int, default=None, help="env-step budget (default: the config's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=None, help="envs stepped as one batch (default: the config's)")
    parser.add_argument(
        "--checkpoint-every", type=int, default=None, help="env steps between checkpoints (default: the config's)"
    )
    parser.add_argument(
        "--eval-episodes", type=int, default=None, help="--env: episodes of each evaluation (default 64)"
    )
    parser.add_argument(
        "--airframe",
        default=None,
        help="--env: the vehicle flown in training and evaluation, passed as the env's airframe= (a preset of "
        "quadsim.physics.airframe.AIRFRAME_PRESETS, e.g. crazyflie2x, or a .toml file; default the env's plus quad)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    command = "quadsim train " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    if args.env is not None and args.env != "QuadFault-v0":
        from quadsim.experiments.baselines import train_baseline

        if args.resume or args.checkpoint_every is not None:
            parser.error("--resume and --checkpoint-every apply to QuadFault-v0's training, not to --env baselines")
        summary = train_baseline(
            env_id=args.env, out=args.out, algo=args.algo or "ppo", seed=args.seed, total_steps=args.total_steps,
            n_envs=args.n_envs, eval_episodes=args.eval_episodes, airframe=args.airframe,
            progress=not args.no_progress, command=command,
        )  # fmt: skip
        brief = {k: summary[k] for k in ("env_id", "airframe", "algo", "env_steps", "wall_time_s")}
        print(json.dumps(brief | {"best": summary["best"], "final": summary["final"]}))
        return 0
    if args.algo == "ppo":
        parser.error("--algo ppo trains the --env baselines; QuadFault-v0's axis task trains with ddpg, td3 or sac")
    if args.airframe is not None:
        parser.error("--airframe applies to the --env baselines; QuadFault-v0's axis training flies the paper's quad")
    summary = train(
        out=args.out,
        axis=args.axis,
        algo=args.algo or "ddpg",
        config=args.config,
        seed=args.seed,
        total_steps=args.total_steps,
        resume=args.resume,
        progress=not args.no_progress,
        command=command,
        overrides={
            key: value
            for key, value in (("n_envs", args.n_envs), ("checkpoint_every", args.checkpoint_every))
            if value is not None
        }
        or None,
    )
    brief = {k: summary[k] for k in ("algo", "config", "env_steps", "episodes", "wall_time_s", "spec")}
    print(json.dumps(brief | {"final_evaluation": summary["final_evaluation"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
