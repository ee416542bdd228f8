"""A stable-baselines3 policy of any registered env id as a campaign controller, at its env's command level.

A policy trained on an id of :data:`quadsim.envs.ENV_IDS` other than ``QuadFault-v0`` (whose one-axis policies fly
as :class:`quadsim.agents.ddpg.PolicyController`) commands the whole vehicle: collective thrust and body rates
(``action="thrust_rates"``: ``QuadFaultHover-v0``, ``QuadFaultTrack-v0``) or the rotor thrusts (``action="rotors"``:
``QuadFaultRotors-v0``). :class:`EnvPolicyController` flies it in the campaign's
:class:`~quadsim.simulation.ClosedLoop` as a :class:`~quadsim.control.protocols.CommandController` of that level:

* every ``agent_dt`` of the env (``control_periods`` control periods) it builds, per vehicle, the observation the
  env builds: the env's own :class:`~quadsim.envs.observation_modes.ObservationLayout` (that of an
  :class:`~quadsim.envs.axis_task.AxisTask` made with the env's keywords on the campaign's vehicle), filled by the
  env's own :func:`~quadsim.envs.observation_modes.state_array` (quaternion attitude; ``state_values`` for the
  matrix attitude) and clipped by the layout, as ``AxisTask`` does, from the true state the loop hands the controller
  (``state``: qpos and qvel of the plant), the start position, the env's target
  (:class:`~quadsim.envs.tasks.TaskTargets`), the observer's fault estimates (``fault_estimates``: the loop's
  ``f_hat[:, :4]``, as the env's ``observe_fault_estimates``) and the last action;
* asks the policy (``predict(obs, deterministic=True)``, one vehicle at a time: a batched ``predict`` differs from
  the single one in the last bits of float32, and a vehicle's flight must not depend on its chunk), clips the action
  to [-1, 1] and holds it for the agent step;
* returns the command of the env's action mode (:mod:`quadsim.envs.action_modes`): rotor thrusts
  f = ``hover_map(a, f_h, f_min, f_max)`` (level ``rotors``), or [T, omega*] = [``hover_map(a_0, m g, T_min,
  T_max)``, a_1..3 * ``RATE_LIMIT``] (level ``thrust_rates``; the loop's rate loop turns omega* into torques every
  period, as the env's mode does).

Flown with the env's faults on the same vehicle, the adapter's rotor thrusts are the env's bit for bit
(tests/test_campaign_levels.py). The target is the env's: the start (``hover`` and ``fault_recovery``: a campaign
draws no random target), the figure-eight about the start (``trajectory``), or for a set-point task the start at the
campaign reference's height and attitude; ``trajectory="random"`` (a target drawn per episode) is refused.

A policy file unpickles objects when it loads: :func:`load_env_policy` uses SB3's safest options (as
:func:`quadsim.agents.ddpg.load_policy`), but scoring a submission still runs its author's code (BENCHMARK.md).
"""

from __future__ import annotations

import functools
import inspect
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from quadsim.physics.airframe import Airframe
from quadsim.physics.params import QuadParams

__all__ = [
    "ENV_POLICY_ALGOS",
    "LEVEL_OF_ACTION",
    "EnvPolicyController",
    "env_settings",
    "level_of",
    "load_env_policy",
    "shared_env_policy",
    "shipped_env_policy",
    "trained_env_of",
]

#: The SB3 algorithms of a policy on a registered id (``ALGO:PATH@ENV_ID``).
ENV_POLICY_ALGOS = ("ppo", "sac", "td3", "ddpg")
#: The module of each algorithm's policy class in an SB3 archive's ``data`` (DDPG's is TD3's).
_POLICY_MODULES = {"ppo": "stable_baselines3.common.policies", "sac": "stable_baselines3.sac.",
                   "td3": "stable_baselines3.td3.", "ddpg": "stable_baselines3.td3."}  # fmt: skip
#: The command level of each env action mode (:data:`quadsim.control.protocols.COMMAND_LEVELS`).
LEVEL_OF_ACTION = {"axis": "virtual_acceleration", "virtual_accel": "virtual_acceleration",
                   "thrust_rates": "thrust_rates", "rotors": "rotors"}  # fmt: skip


def env_settings(env_id: str) -> dict[str, Any]:
    """Every keyword of the env ``env_id`` (one of :data:`quadsim.envs.ENV_IDS`): its registered keywords over
    :class:`~quadsim.envs.axis_task.AxisTask`'s defaults; ValueError naming the allowed ids."""
    from quadsim.envs import ENV_IDS
    from quadsim.envs.axis_task import TASK_KEYWORDS, AxisTask

    if not isinstance(env_id, str) or env_id not in ENV_IDS:
        raise ValueError(f"env: must be one of {list(ENV_IDS)}, got {env_id!r}")
    defaults = {k: p.default for k, p in inspect.signature(AxisTask.__init__).parameters.items() if k in TASK_KEYWORDS}
    return {**defaults, **ENV_IDS[env_id]}


def level_of(env_id: str) -> str:
    """The command level of a policy of ``env_id``: that of its action mode."""
    return LEVEL_OF_ACTION[env_settings(env_id)["action"]]


def shipped_env_policy(algo: str, env_id: str) -> str:
    """The shipped policy of ``algo`` trained on ``env_id`` (the ``.zip`` of ``quadsim/assets/policies`` whose JSON
    names that ``env_id`` and ``algo``), checked against its listed digest; ValueError naming what is shipped."""
    from quadsim.assets import check_policy_digest, shipped_policy

    folder = shipped_policy("ddpg").parent
    shipped = {}
    for sidecar in sorted(folder.glob("*.json")):
        try:
            meta = json.loads(sidecar.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(meta, dict) and "env_id" in meta and sidecar.with_suffix(".zip").is_file():
            shipped[(meta.get("algo"), meta["env_id"])] = sidecar.with_suffix(".zip")
    path = shipped.get((algo, env_id))
    if path is None:
        names = ", ".join(f"{a}:shipped@{e}" for a, e in sorted(shipped)) or "none"
        raise ValueError(f"this installation ships no {algo} policy of {env_id}; shipped: {names}")
    check_policy_digest(path)
    return str(path)


def trained_env_of(path: str | os.PathLike) -> str | None:
    """The ``env_id`` of the JSON beside a policy file (``NAME.json`` for ``NAME.zip``, else the ``config.json`` of
    its folder), None if there is none."""
    path = Path(path)
    for sidecar in (path.with_suffix(".json"), path.with_name("config.json")):
        if sidecar.is_file():
            try:
                meta = json.loads(sidecar.read_text())
            except (OSError, ValueError):
                continue
            env_id = meta.get("env_id") or meta.get("env") if isinstance(meta, dict) else None
            if isinstance(env_id, str):
                return env_id
    return None


def load_env_policy(path: str | os.PathLike, *, algo: str) -> Any:
    """Load a policy of a registered id for prediction on the CPU, with SB3's safest options.

    As :func:`quadsim.agents.ddpg.load_policy`: the file is checked against the digest list beside it (the shipped
    policies) and as a whole SB3 archive before anything is unpickled, the pickled entries prediction does not use
    are replaced unread (``custom_objects``: :data:`quadsim.agents.ddpg.PREDICTION_ONLY_OBJECTS`), no system
    information is printed, and SB3 reads the weights with ``torch.load(weights_only=True)``; the policy class and
    the spaces are still unpickled (a submission is code). ``algo`` must be the archive's (its policy class).

    Raises
    ------
    quadsim.agents.ddpg.PolicyLoadError
        Naming the file: not the listed one, not a whole archive, another algorithm's, or unreadable.
    """
    import stable_baselines3 as sb3

    from quadsim.agents.ddpg import PREDICTION_ONLY_OBJECTS, PolicyLoadError, check_policy_file

    if algo not in ENV_POLICY_ALGOS:
        raise ValueError(f"algo: must be one of {list(ENV_POLICY_ALGOS)}, got {algo!r}")
    path = check_policy_file(path)
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    module = str(data.get("policy_class", {}).get("__module__", "")) if isinstance(data, dict) else ""
    if not module.startswith(_POLICY_MODULES[algo]):
        raise PolicyLoadError(f"policy file {path} holds a policy of {module or 'no known class'}, not a {algo} one")
    pickled = {k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}
    replaced = {k: v for k, v in PREDICTION_ONLY_OBJECTS.items() if k in pickled}
    cls = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "ddpg": sb3.DDPG}[algo]
    try:
        return cls.load(path, device="cpu", custom_objects=replaced, print_system_info=False)
    except Exception as exc:  # zipfile, pickle, torch and JSON errors all mean the same to the user
        raise PolicyLoadError(
            f"cannot load policy {path}: not a readable stable-baselines3 archive ({type(exc).__name__}: {exc})"
        ) from exc


@functools.lru_cache(maxsize=8)
def shared_env_policy(path: str, algo: str) -> Any:
    """A policy loaded once per process (``predict`` keeps no state: the chunks of a worker share it)."""
    return load_env_policy(path, algo=algo)


class EnvPolicyController:
    """A policy of a registered env id flying N vehicles at its env's command level (module docstring).

    Parameters
    ----------
    model
        A loaded SB3 model (``predict(obs, deterministic=True)``) of ``env_id``'s spaces on this vehicle.
    env_id
        The id it was trained on (:data:`quadsim.envs.ENV_IDS`; not ``QuadFault-v0``, whose policies command one
        axis: :class:`quadsim.agents.ddpg.PolicyController`).
    design
        The campaign's vehicle design: the plus quad's :class:`QuadParams` or an :class:`Airframe` (the env's
        ``params=`` or ``airframe=``): the action limits, the rotors and the observation's width come from it.
    control_dt
        The loop's control period (s): the env's (``control_dt``, 0.01 s), which ``agent_dt`` is a multiple of.

    Attributes
    ----------
    command_level
        ``"rotors"`` or ``"thrust_rates"``: that of the env's action mode.
    observation
        (N, D) float32: the last observation each vehicle's policy saw.
    """

    def __init__(
        self, model: Any, *, env_id: str, design: QuadParams | Airframe | None = None, control_dt: float = 0.01
    ) -> None:
        from quadsim.envs.action_modes import RATE_LIMIT
        from quadsim.envs.axis_task import AxisTask

        settings = env_settings(env_id)
        level = LEVEL_OF_ACTION[settings["action"]]
        if level == "virtual_acceleration":
            raise ValueError(
                f"env: {env_id} commands virtual accelerations (action {settings['action']!r}); its policies fly as "
                "quadsim.agents.ddpg.PolicyController (ALGO:PATH in a campaign, ALGO in ddpg, td3, sac)"
            )
        if settings["observation"] != "state":
            raise ValueError(
                f"env: {env_id} observes {settings['observation']!r}; the campaign adapter builds the 'state' "
                "observation (the true state the loop hands a controller)"
            )
        if settings["task"] == "trajectory" and settings["trajectory"] != "figure8":
            raise ValueError(f"env: {env_id} draws a random trajectory per episode; a campaign flies 'figure8' only")
        if not (np.isfinite(control_dt) and abs(control_dt - settings["control_dt"]) <= 1e-12 * control_dt):
            raise ValueError(
                f"control_dt: the policy of {env_id} was trained at control_dt = {settings['control_dt']} s; the "
                f"campaign flies {control_dt} s"
            )
        design = design if design is not None else QuadParams.preset("paper")
        vehicle = {"airframe": design} if isinstance(design, Airframe) else {"params": design}
        keywords = {k: v for k, v in settings.items() if k not in ("params", "airframe", "faults")}
        # the env's own task on this vehicle, for its layout and action mode (one vehicle: a small batch, once)
        task = AxisTask(n=1, nthread=1, **keywords, **vehicle)
        if model.observation_space.shape != task.observation_space.shape or model.action_space.shape != (
            task.action_mode.dim,
        ):
            raise ValueError(
                f"policy: observation shape {model.observation_space.shape} and action shape "
                f"{model.action_space.shape}, but {env_id} on this vehicle has {task.observation_space.shape} and "
                f"({task.action_mode.dim},)"
            )
        self.model = model
        self.env_id = env_id
        self.command_level = level
        self.layout = task.layout
        self.mode = task.action_mode
        self.task_name = task.task_name
        self.position_task = task.position_task
        self.attitude = task.attitude
        self.hold = task.control_periods
        self.control_dt = float(control_dt)
        self._target_keywords = {k: settings[k] for k in ("target_range", "period", "trajectory")}
        self._rate_limit = RATE_LIMIT
        self.targets = None
        self.observation: np.ndarray | None = None
        self.reset()

    def reset(self, ids: np.ndarray | None = None) -> None:
        """New flights (of vehicles ``ids``; default all): the held action, the last action and the start cleared;
        the start is each vehicle's position at its next command (the loop's first period after the reset)."""
        if ids is None or self.observation is None:
            self._k = self.action = self.home = self.observation = None
            return
        self._k[ids] = 0
        self.action[ids] = 0.0
        self._fresh[ids] = True

    def _start(self, n: int) -> None:
        self._k = np.zeros(n, dtype=np.int64)
        self.action = np.zeros((n, self.mode.dim))
        self.home = np.zeros((n, 3))
        self._fresh = np.ones(n, dtype=bool)
        self.observation = np.zeros((n, self.layout.space.shape[0]), dtype=np.float32)

    def _target(self, reference: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p*, v*, [phi*, theta*, psi*]) of every vehicle at times ``t``: AxisTask.target_state's."""
        from quadsim.envs.tasks import TaskTargets, position_target

        n = len(t)
        if self.position_task:
            if self.targets is None or len(self.targets.home) != n:
                self.targets = TaskTargets(self.task_name, self.home, **self._target_keywords)
            self.targets.home = self.home
            return position_target(self.targets, t)
        p_star = self.home.copy()
        p_star[:, 2] = reference[:, 0]
        return p_star, np.zeros((n, 3)), np.array(reference[:, 1:], dtype=float)

    def command(
        self, reference: np.ndarray, y: np.ndarray, *, state: np.ndarray, fault_estimates: np.ndarray
    ) -> np.ndarray:
        """The command of every vehicle: (N, R) rotor thrusts (N) or (N, 4) [T (N), p*, q*, r* (rad/s)].

        ``state`` (N, 13) is the true state the period starts from [p, quat (w x y z), v, omega (body)] and
        ``fault_estimates`` (N, 4) the observer's [T, tau_phi, tau_theta, tau_psi] estimates (both filled by the
        loop). Every ``agent_dt`` of a vehicle its policy sees the env's observation and its action is held.
        """
        from quadsim.envs.action_modes import hover_map
        from quadsim.envs.observation_modes import state_observation

        state = np.asarray(state, dtype=float)
        n = len(state)
        if self.observation is None:
            self._start(n)
        if self._fresh.any():
            self.home[self._fresh] = state[self._fresh, 0:3]
            self._fresh[:] = False
        due = self._k % self.hold == 0
        if due.any():
            t = self._k * self.control_dt
            qpos, qvel = np.ascontiguousarray(state[:, 0:7]), np.ascontiguousarray(state[:, 7:13])
            target = self._target(np.atleast_2d(reference), t)
            # the env's own observation function (envs.observation_modes.state_observation, as AxisTask builds it)
            obs, _ = state_observation(self.layout, self.attitude, qpos, qvel, self.home, target,
                                       np.asarray(fault_estimates, dtype=float), self.action)  # fmt: skip
            for i in np.nonzero(due)[0]:  # one vehicle a call (module docstring)
                action, _ = self.model.predict(obs[i : i + 1], deterministic=True)
                self.action[i] = np.clip(np.asarray(action, dtype=float).reshape(-1), -1.0, 1.0)
            self.observation[due] = obs[due]
        self._k += 1
        a = self.action
        if self.command_level == "rotors":
            return hover_map(a, *self.mode.rotor)
        return np.column_stack([hover_map(a[:, 0], *self.mode.collective), a[:, 1:] * self._rate_limit])
