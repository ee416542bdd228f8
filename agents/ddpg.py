"""DDPG (and TD3, SAC) with separate actor and critic learning rates, and the plug-in controller of a saved policy.

Paper §V-VI: a DDPG agent [23] trained on the yaw channel y_4 = psi with observation x_r = [y_4, e, e_i], reward
10 if |e| < 0.01 else 1, actor rate alpha_a = 1e-4, critic rate alpha_c = 1e-3, gamma = 0.9, batch 64; then used
"beyond its environment" on roll and pitch (NOTES item 12).

Learning rates
--------------
stable-baselines3 has one ``learning_rate`` and writes it into every optimiser at each train step
(``_update_learning_rate``). :class:`DDPG`, :class:`TD3` and :class:`SAC` here take ``actor_learning_rate`` and
``critic_learning_rate`` (floats or SB3 schedules of the remaining progress) and override that method so the actor's
optimiser gets the actor rate and the critic's the critic rate. SAC's entropy-coefficient optimiser gets the actor
rate (the temperature is a policy-side quantity; SB3 gives it the common rate).

Controller
----------
:class:`PolicyController` has the controller protocol of :class:`quadsim.simulation.ClosedLoop` (``reset()``,
``virtual_acceleration(reference, y)``): PID (:class:`~quadsim.agents.pid.AttitudeAltitudePID`) on every channel,
the policy's normalised action times the axis limit (:func:`~quadsim.agents.pid.default_limits`) on one channel,
with the observation built exactly as ``QuadFault-v0`` builds it.
"""

from __future__ import annotations

import json
import logging
import os
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import stable_baselines3 as sb3
from stable_baselines3.common.utils import FloatSchedule, update_learning_rate

from quadsim.agents.pid import ANGLE_AXES, AXES, AttitudeAltitudePID, default_limits
from quadsim.control.feedback_linearization import channel_damping
from quadsim.envs.axis_task import OBSERVATIONS, AxisEstimator
from quadsim.envs.quad_fault import OBSERVATION_BOUND
from quadsim.physics.params import QuadParams
from quadsim.physics.rotations import wrap_angle

__all__ = [
    "ACTION_SCALINGS",
    "ALGORITHMS",
    "DDPG",
    "SAC",
    "TD3",
    "PolicyController",
    "PolicyLoadError",
    "action_scale",
    "check_policy_archive",
    "check_policy_file",
    "load_policy",
    "trained_axis_of",
    "trained_observation_of",
]

log = logging.getLogger(__name__)

Schedule = Callable[[float], float]


class PolicyLoadError(ValueError):
    """A policy file is missing, corrupt or does not fit the axis task."""


class _SeparateLearningRates:
    """Mixin for SB3 off-policy algorithms: one learning rate for the actor, another for the critic.

    Parameters
    ----------
    policy, env
        As in stable-baselines3.
    actor_learning_rate, critic_learning_rate
        Adam step sizes (float or schedule of the remaining progress 1 -> 0). Paper §VI: 1e-4 and 1e-3.
    **kwargs
        Every other argument of the SB3 algorithm except ``learning_rate``.
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        *,
        actor_learning_rate: float | Schedule = 1e-4,
        critic_learning_rate: float | Schedule = 1e-3,
        **kwargs: Any,
    ) -> None:
        if "learning_rate" in kwargs:
            raise ValueError(
                f"{type(self).__name__}: pass actor_learning_rate and critic_learning_rate instead of learning_rate"
            )
        # Set before the SB3 constructor: it calls _setup_model, which reads them.
        self.actor_learning_rate = actor_learning_rate
        self.critic_learning_rate = critic_learning_rate
        super().__init__(policy, env, learning_rate=critic_learning_rate, **kwargs)

    def _setup_model(self) -> None:
        self.actor_lr_schedule = FloatSchedule(self.actor_learning_rate)
        self.critic_lr_schedule = FloatSchedule(self.critic_learning_rate)
        super()._setup_model()
        # SB3 builds both optimisers with lr_schedule(1) (the critic rate here): give the actor its own from the start.
        update_learning_rate(self.actor.optimizer, self.actor_lr_schedule(1.0))

    def _update_learning_rate(self, optimizers: list | Any) -> None:
        progress = self._current_progress_remaining
        actor_lr = self.actor_lr_schedule(progress)
        critic_lr = self.critic_lr_schedule(progress)
        self.logger.record("train/actor_learning_rate", actor_lr)
        self.logger.record("train/critic_learning_rate", critic_lr)
        for optimizer in optimizers if isinstance(optimizers, list) else [optimizers]:
            update_learning_rate(optimizer, critic_lr if optimizer is self.critic.optimizer else actor_lr)


class DDPG(_SeparateLearningRates, sb3.DDPG):
    """SB3 DDPG (TD3 with one critic, policy delay 1, no target smoothing) with separate actor and critic rates."""


class TD3(_SeparateLearningRates, sb3.TD3):
    """SB3 TD3 with separate actor and critic rates."""


class SAC(_SeparateLearningRates, sb3.SAC):
    """SB3 SAC with separate actor and critic rates (the entropy coefficient uses the actor rate)."""


#: Algorithm name -> class, the ``--algo`` choices of ``quadsim train``.
ALGORITHMS: dict[str, type] = {"ddpg": DDPG, "td3": TD3, "sac": SAC}


def trained_axis_of(path: Path) -> str:
    """The ``axis`` of the JSON beside a policy file, psi if there is none or it has none."""
    sidecar = path.with_suffix(".json")
    try:
        axis = json.loads(sidecar.read_text()).get("axis", "psi") if sidecar.is_file() else "psi"
    except (OSError, ValueError):
        axis = "psi"
    return axis if axis in AXES else "psi"


def trained_observation_of(path: Path) -> str:
    """The env's ``observation`` a policy was trained with: ``config.observation`` (or ``observation``) of the JSON
    beside it (``NAME.json`` for ``NAME.zip``, as shipped), else of the ``config.json`` of its folder (a ``quadsim
    train`` output folder); ``"measurement"`` (the paper's) if there is none or it has none.

    Raises
    ------
    PolicyLoadError
        If the JSON names an observation that is not one of :data:`~quadsim.envs.axis_task.OBSERVATIONS`.
    """
    sidecar = path.with_suffix(".json")
    if not sidecar.is_file():
        sidecar = path.with_name("config.json")
    try:
        data = json.loads(sidecar.read_text()) if sidecar.is_file() else {}
    except (OSError, ValueError):
        data = {}
    config = data.get("config") if isinstance(data, dict) else None
    value = (config.get("observation") if isinstance(config, dict) else None) or (
        data.get("observation") if isinstance(data, dict) else None
    )
    if value is None:
        return "measurement"
    if value not in OBSERVATIONS:
        raise PolicyLoadError(f"{sidecar}: observation must be one of {OBSERVATIONS}, got {value!r}")
    return value


def _algorithm_of(path: Path) -> str:
    """Algorithm of a saved SB3 zip: the ``algo`` of the JSON beside it, else the policy class's module."""
    sidecar = path.with_suffix(".json")
    if sidecar.is_file():
        try:
            algo = json.loads(sidecar.read_text()).get("algo")
        except (OSError, ValueError):
            algo = None
        if algo in ALGORITHMS:
            return algo
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    module = str(data.get("policy_class", {}).get("__module__", ""))
    if ".sac." in module:
        return "sac"
    if ".td3." in module:
        return "ddpg"  # DDPG and TD3 share TD3Policy; for prediction the two are the same
    raise PolicyLoadError(f"unknown policy class module {module!r}")


#: Members every stable-baselines3 model archive holds (``BaseAlgorithm.save``).
SB3_MEMBERS = ("data", "policy.pth")


def check_policy_file(path: str | Path) -> Path:
    """``path`` as a Path once checked before anything in it is unpickled: against the digest list beside it where
    there is one (a shipped policy that is not the shipped file) and as a whole SB3 archive
    (:func:`check_policy_archive`); PolicyLoadError naming the file otherwise."""
    from quadsim.assets import PolicyDigestError, check_policy_digest

    path = Path(path)
    if path.is_file():
        try:
            check_policy_digest(path)
        except PolicyDigestError as exc:
            raise PolicyLoadError(str(exc)) from None
    check_policy_archive(path)
    return path


def check_policy_archive(path: str | os.PathLike) -> None:
    """Check that ``path`` is a whole stable-baselines3 model archive, without loading torch weights.

    The file must exist, be a zip archive whose members all pass their CRC check (a truncated or half-copied file
    fails here), and hold SB3's ``data`` (JSON) and ``policy.pth`` members (another zip fails here).

    Raises
    ------
    PolicyLoadError
        Naming the path and what is wrong with it.
    """
    path = Path(path)
    if not path.is_file():
        raise PolicyLoadError(f"policy file {path} does not exist (train one with `quadsim train --out DIR`)")
    what = "a stable-baselines3 policy .zip (written by `quadsim train` or model.save)"
    try:
        if not zipfile.is_zipfile(path):
            raise PolicyLoadError(f"policy file {path} is not a zip archive (truncated or not {what})")
        with zipfile.ZipFile(path) as archive:
            missing = [m for m in SB3_MEMBERS if m not in archive.namelist()]
            if missing:
                raise PolicyLoadError(f"policy file {path} lacks the member(s) {missing}: it is not {what}")
            bad = archive.testzip()
            if bad is not None:
                raise PolicyLoadError(f"policy file {path} is corrupt: member {bad!r} fails its CRC check")
            json.loads(archive.read("data"))
    except PolicyLoadError:
        raise
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error) as exc:  # JSON errors are ValueErrors
        raise PolicyLoadError(f"policy file {path} is corrupt ({type(exc).__name__}: {exc}); expected {what}") from exc


#: Entries of an SB3 archive's ``data`` that prediction does not use, and what :func:`load_policy` puts in their
#: place when the archive holds them pickled (SB3's ``custom_objects``): schedules and lambdas, the exploration
#: noise, the buffers' classes and the training loop's state. SB3 then never unpickles them.
PREDICTION_ONLY_OBJECTS: dict[str, Any] = {
    "learning_rate": 0.0, "actor_learning_rate": 0.0, "critic_learning_rate": 0.0,
    "lr_schedule": FloatSchedule(0.0), "actor_lr_schedule": FloatSchedule(0.0),
    "critic_lr_schedule": FloatSchedule(0.0), "clip_range": FloatSchedule(0.0), "clip_range_vf": None,
    "action_noise": None, "replay_buffer_class": None, "rollout_buffer_class": None, "train_freq": 1,
    "_last_obs": None, "_last_original_obs": None, "_last_episode_starts": None, "ep_info_buffer": None,
    "ep_success_buffer": None,
}  # fmt: skip


def _pickled_entries(path: Path) -> set[str]:
    """The keys of an SB3 archive's ``data`` stored pickled (cloudpickle, base64, under ``:serialized:``)."""
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    return {k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}


def load_policy(path: str | os.PathLike, *, algo: str | None = None) -> Any:
    """Load a saved SB3 model (``.zip``) for prediction on the CPU.

    Loading runs code of the file's author: SB3 stores what JSON cannot hold (the policy class, the spaces, the
    schedules, ...) pickled with cloudpickle in the archive's ``data``, and unpickling runs what the pickle names.
    This loads with SB3's own safest options: the pickled entries prediction does not use are replaced unread
    (``custom_objects``, :data:`PREDICTION_ONLY_OBJECTS`), no system information is printed, and the weights are
    read by SB3 with ``torch.load(weights_only=True)``. The policy class, the observation and action spaces and
    ``policy_kwargs`` (where pickled) are still unpickled: load only files you trust (BENCHMARK.md, "Submissions
    are code"). A file listed in a digest list beside it (the shipped policies:
    :func:`quadsim.assets.check_policy_digest`) must match its listed SHA-256 before anything is read.

    Raises
    ------
    PolicyLoadError
        If the file is missing, is not the file its digest list names, is not a whole SB3 archive
        (:func:`check_policy_archive`), cannot be loaded, or its spaces are not those of ``QuadFault-v0``
        (observation of shape (3,), action of shape (1,)). The message names the path.
    """
    path = check_policy_file(path)
    try:
        name = algo or _algorithm_of(path)
        cls = ALGORITHMS[name]
        replaced = {k: v for k, v in PREDICTION_ONLY_OBJECTS.items() if k in _pickled_entries(path)}
        model = cls.load(path, device="cpu", custom_objects=replaced, print_system_info=False)
    except PolicyLoadError as exc:
        raise PolicyLoadError(f"cannot load policy {path}: {exc}") from exc
    except Exception as exc:  # zipfile, pickle, torch and JSON errors all mean the same to the user
        raise PolicyLoadError(
            f"cannot load policy {path}: not a readable stable-baselines3 archive ({type(exc).__name__}: {exc})"
        ) from exc
    if model.observation_space.shape != (3,) or model.action_space.shape != (1,):
        raise PolicyLoadError(
            f"policy {path} has observation shape {model.observation_space.shape} and action shape "
            f"{model.action_space.shape}; a QuadFault-v0 policy has (3,) and (1,)"
        )
    return model


#: How a policy's action in [-1, 1] becomes the axis' virtual acceleration (:func:`action_scale`).
ACTION_SCALINGS = ("matched", "limit")


def action_scale(params: QuadParams, axis: str, trained_axis: str = "psi", scaling: str = "matched") -> float:
    """v per unit action on ``axis`` (m/s^2 or rad/s^2) for a policy trained on ``trained_axis``.

    ``"limit"``: the axis' own limit (:func:`~quadsim.agents.pid.default_limits`), as the env scales it while
    training. ``"matched"``: the trained axis' limit times a_axis / a_trained, the ratio of the channels' damping
    rates (Ar/Ixx against Ar/Izz; :func:`~quadsim.control.feedback_linearization.channel_damping`), so that one
    action gives the axis the same steady rate, v / a, as on the axis the policy learned: the heavily damped
    channels ``s_ddot = -a s_dot + v`` then look alike to it. On the trained axis both are its limit. Capped at
    the axis' limit.
    """
    limits = default_limits(params)
    if scaling == "limit" or axis == trained_axis:
        return float(limits[axis][1])
    damping = dict(zip(AXES, channel_damping(params), strict=True))
    matched = limits[trained_axis][1] * damping[axis] / damping[trained_axis]
    return float(min(matched, limits[axis][1]))


class PolicyController:
    """A trained policy on one axis, PID (:class:`AttitudeAltitudePID`) on the others: the ClosedLoop protocol.

    Every ``agent_dt`` (0.1 s, ten control periods) the policy sees ``[y_axis, e, integral e]`` built as in
    ``QuadFault-v0`` (y and e wrapped to [-pi, pi) on angles; e clipped to the env's bound; the integral over the
    agent period, ``sum e_k agent_dt`` over the agent steps after the first, clipped at +-``integral_limit``) and
    its action a in [-1, 1] sets the axis' virtual acceleration v = a * :attr:`action_scale` (rad/s^2 or m/s^2), held
    until the next agent step. On the axis it was trained on the scale is that axis' limit, as in the env; on
    another it is matched to the trained axis' dynamics (:func:`action_scale`, ``action_scaling="matched"``, the
    default): with the axis' own limit instead (``"limit"``) the yaw policy on roll falls into a +-0.04 rad limit
    cycle, with the matched scale it settles (docs/explanation/learning.md). The integral is not reset when
    the set-point changes (the env has one set-point an episode).

    With ``observation="estimate"`` (a policy trained with ``QuadFault-v0(observation="estimate")``) y in that
    observation is the :class:`~quadsim.envs.axis_task.AxisEstimator`'s estimate of the axis, updated every control
    period from the measurement and the virtual acceleration applied, exactly as the env computes it; the PID on
    the other axes still sees the measurement. :meth:`from_path` takes the observation from the policy's JSON
    (:func:`trained_observation_of`), so a policy flies with the observation it was trained with.

    Parameters
    ----------
    model
        A loaded SB3 model (anything with ``predict(obs, deterministic=True)``).
    axis
        Channel the policy drives: ``"psi"`` (as trained) or ``"z"``, ``"phi"``, ``"theta"`` (NOTES item 12).
    params
        Vehicle parameters (PID design and the axis limit); default the ``paper`` preset.
    control_dt, agent_dt
        Control period of the loop and the policy's period (s); agent_dt a multiple of control_dt.
    integral_limit
        Clip of the observed error integral (units x s), as the env's.
    trained_axis, action_scaling
        Axis the policy was trained on and how its action is scaled here (:func:`action_scale`).
    observation
        ``"measurement"`` (default, the paper's) or ``"estimate"``: what the policy was trained to observe
        (:data:`~quadsim.envs.axis_task.OBSERVATIONS`).
    """

    def __init__(
        self,
        model: Any,
        *,
        axis: str = "psi",
        params: QuadParams | None = None,
        control_dt: float = 0.01,
        agent_dt: float = 0.1,
        integral_limit: float = 100.0,
        trained_axis: str = "psi",
        action_scaling: str = "matched",
        observation: str = "measurement",
    ) -> None:
        if axis not in AXES:
            raise ValueError(f"PolicyController: axis must be one of {AXES}, got {axis!r}")
        if trained_axis not in AXES:
            raise ValueError(f"PolicyController: trained_axis must be one of {AXES}, got {trained_axis!r}")
        if action_scaling not in ACTION_SCALINGS:
            raise ValueError(
                f"PolicyController: action_scaling must be one of {ACTION_SCALINGS}, got {action_scaling!r}"
            )
        if observation not in OBSERVATIONS:
            raise ValueError(f"PolicyController: observation must be one of {OBSERVATIONS}, got {observation!r}")
        ratio = agent_dt / control_dt
        if not (agent_dt > 0 and control_dt > 0 and abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1):
            raise ValueError(
                f"PolicyController: agent_dt ({agent_dt}) must be a positive multiple of control_dt ({control_dt})"
            )
        self.model = model
        self.axis = axis
        self.axis_index = AXES.index(axis)
        self.params = params or QuadParams.preset("paper")
        self.pid = AttitudeAltitudePID(self.params, control_dt)
        self.action_scale = action_scale(self.params, axis, trained_axis, action_scaling)
        self.agent_dt = float(agent_dt)
        self.hold = round(ratio)
        self.integral_limit = float(integral_limit)
        self._angle = axis in ANGLE_AXES
        self._bound = OBSERVATION_BOUND[axis]
        self.observation_mode = observation
        self.control_dt = float(control_dt)
        self.estimator: AxisEstimator | None = None  # built on the first measurement (its number of rows)
        self.reset()

    @classmethod
    def from_path(
        cls,
        path: str | os.PathLike,
        *,
        axis: str = "psi",
        params: QuadParams | None = None,
        control_dt: float = 0.01,
        agent_dt: float = 0.1,
        algo: str | None = None,
        action_scaling: str = "matched",
        observation: str | None = None,
    ) -> PolicyController:
        """Load ``path`` (:func:`load_policy`, clear error if missing or corrupt) and wrap it for ``axis``; the
        axis it was trained on is the ``axis`` of the JSON beside it (psi if there is none), and so is the
        observation (:func:`trained_observation_of`) unless ``observation`` is given."""
        model = load_policy(path, algo=algo)
        log.debug("loaded policy %s for axis %s", path, axis)
        observation = observation or trained_observation_of(Path(path))
        return cls(model, axis=axis, params=params, control_dt=control_dt, agent_dt=agent_dt,
                   trained_axis=trained_axis_of(Path(path)), action_scaling=action_scaling,
                   observation=observation)  # fmt: skip

    def reset(self, ids: np.ndarray | None = None) -> None:
        """New flight (of vehicles ``ids``; default all): PID state, the error integral and the held action cleared.

        The per-vehicle state takes the number of rows of the first measurement after a full reset.
        """
        self.pid.reset(ids)
        if ids is None or self.integral is None:
            self._k = self.integral = self.action = self.observation = None
            self.estimator = None
            return
        if self.estimator is not None:
            self._fresh[ids] = True  # the estimate restarts at the vehicle's next measurement
        self._k[ids] = 0
        self.integral[ids] = 0.0
        self.action[ids] = 0.0
        self.observation[ids] = 0.0

    def _wrap(self, value: np.ndarray) -> np.ndarray:
        return wrap_angle(value) if self._angle else value

    def virtual_acceleration(
        self, reference: np.ndarray, y: np.ndarray, *, rates: np.ndarray | None = None
    ) -> np.ndarray:
        """v = [v_z, v_phi, v_theta, v_psi] (m/s^2, rad/s^2): PID's, the policy's on :attr:`axis`; (4,) or (N, 4).

        Every ``hold`` periods of a vehicle the policy sees its observation (all such vehicles in one ``predict``
        call) and its action is held until the next agent step. ``rates`` (the Controller protocol's optional
        estimated rates, NaN where none) go to the PID's derivative terms, as for
        :meth:`AttitudeAltitudePID.virtual_acceleration`; the policy's observation does not change.
        """
        v = np.array(self.pid.virtual_acceleration(reference, y, rates=rates), dtype=float)
        y2, r2 = np.atleast_2d(y), np.broadcast_to(np.atleast_2d(reference), np.atleast_2d(y).shape)
        n = y2.shape[0]
        if self.integral is None:
            self._k = np.zeros(n, dtype=np.int64)
            self.integral, self.action = np.zeros(n), np.zeros(n)
            self.observation = np.zeros((n, 3), dtype=np.float32)
            if self.observation_mode == "estimate":
                damping = float(channel_damping(self.params)[self.axis_index])
                self.estimator = AxisEstimator(damping=damping, dt=self.control_dt, n=n, angle=self._angle)
                self._fresh = np.ones(n, dtype=bool)
        i = self.axis_index
        y_seen = y2[:, i]
        if self.estimator is not None:  # as the env: start at the measurement, then correct every period
            if self._fresh.any():
                self.estimator.reset(self._fresh, y_seen[self._fresh])
                self._fresh[:] = False
            y_seen = self.estimator.correct(y_seen)
        due = self._k % self.hold == 0
        if due.any():
            y_axis = y_seen[due]
            e = self._wrap(r2[due, i] - y_axis)
            # the env adds e * agent_dt after each agent step, not at reset
            grown = np.clip(self.integral[due] + e * self.agent_dt, -self.integral_limit, self.integral_limit)
            self.integral[due] = np.where(self._k[due] > 0, grown, self.integral[due])
            e_obs = np.clip(e, -self._bound, self._bound)
            obs = np.stack([self._wrap(y_axis), e_obs, self.integral[due]], axis=1).astype(np.float32)
            self.observation[due] = obs
            action, _ = self.model.predict(obs, deterministic=True)
            self.action[due] = np.clip(np.asarray(action, dtype=float).reshape(-1), -1.0, 1.0)
        self._k += 1
        if self.estimator is not None:
            self.estimator.predict(self.action * self.action_scale)
        if v.ndim == 1:
            v[i] = self.action[0] * self.action_scale
        else:
            v[:, i] = self.action * self.action_scale
        return v
