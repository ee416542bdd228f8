"""From the simulator to a vehicle: a learned policy as ONNX, the model-based controllers' gains as JSON and C.

The paper's controllers run on a UAV as discrete-time designs at the control period; a policy trained here has to
leave Python to fly. Two commands write what a flight controller needs, each with the layout, units and scaling it
was designed or trained with.

``quadsim export POLICY.zip --onnx OUT.onnx [--vecnormalize FILE]``
    The policy's deterministic action as an ONNX graph (:func:`export_policy`): input ``observation`` (batch, D)
    float32, output ``action`` (batch, A) float32, equal to stable-baselines3's ``model.predict(obs,
    deterministic=True)`` (SB3's own guide, "Exporting models": export the policy's actor, then add the
    post-processing ``predict`` applies to Box actions, which the exported network alone does not):

    * DDPG, TD3: ``a = unscale(actor.mu(obs))``; ``mu`` ends in tanh;
    * SAC: ``a = unscale(tanh(actor.mu(actor.latent_pi(obs))))``, the mean action of the squashed Gaussian;
    * PPO (and A2C): ``a = clip(action_net(mlp_extractor.forward_actor(obs)), low, high)``, the Gaussian's mean,
      clipped to the action space as ``predict`` does (``unscale(tanh(.))`` where the policy squashes, gSDE);

    with ``unscale(a) = low + (a + 1) (high - low) / 2`` from SB3's [-1, 1] to the action space, clipped to
    [low, high] (onnxruntime's float32 tanh can round a hair past +-1: -1.0000001 where torch gives -0.99999994,
    found on psi_sac). The observation is
    fed as the env gives it: neither SB3's ``predict`` nor the graph clips it to the space's bounds (the QuadFault
    envs clip every entry before the policy sees it: the vehicle must do the same). With ``--vecnormalize`` (the
    pickle of an SB3 ``VecNormalize`` the run trained under) the graph starts with its normalisation
    ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)``, so it still takes the raw observation.

    The ONNX file's ``metadata_props`` carry, each value JSON text (:data:`METADATA_KEYS`): the algorithm, the env id
    and keywords it was trained on (from the JSON beside the zip, ``NAME.json``, or the ``config.json`` of a
    ``quadsim train`` folder), the observation and action spaces, the observation entries' names and units, the
    normalisation, how the env turns the [-1, 1] action into physical commands, the policy's period, the versions it
    was trained and exported with, and the export's own check against ``predict`` (when onnxruntime is installed).
    :func:`read_metadata` reads them back. The TorchScript exporter (``torch.onnx.export(..., dynamo=False)``,
    opset 17) writes the graph: on the shipped policies it exports in 0.1-3.5 s without an extra dependency, one
    self-contained file; the default dynamo exporter needs onnxscript, took 4.7-13.7 s, writes the weights to a
    separate ``.data`` file by default and gave the same outputs (both 1.8e-7 / 9.5e-7 from torch on psi_td3 /
    rotors_ppo).

``quadsim export-gains [--preset paper|luukkonen | --airframe NAME] [--control-dt 0.01] --out DIR``
    ``DIR/quadsim_gains.json`` and ``DIR/quadsim_gains.h`` (:func:`controller_gains`, :func:`write_gains`): the PID
    gains of each axis exactly as :class:`~quadsim.agents.pid.AttitudeAltitudePID` designs them for that period
    (the loop's default controller), the feedback-linearisation constants of eq (27), the PI observer's discrete
    matrices and gains as :class:`~quadsim.simulation.ClosedLoop` builds them for the chosen fault channels and
    design method (``--observer-channels``, default the four actuator channels of the envs and campaigns;
    ``--observer-method place|lqr``), and the allocation (mixer) with the rotor thrust limits. ``--airframe`` takes
    an airframe preset or TOML file (:meth:`~quadsim.physics.airframe.Airframe.load`): a plus quad
    (:meth:`~quadsim.physics.airframe.Airframe.to_quad_params`) gets everything; any other layout gets what is
    defined for it today -- the effectiveness matrix, its (pseudo-)inverse, the rotor limits, eq (27)'s constants
    and the PID's Kp, Ki, Kd (they depend on mass, inertia and drag only) -- and the JSON's ``absent`` says which
    parts are missing and why.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import io
import json
import math
import os
import pickle
import platform
import sys
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "DEFAULT_OBSERVER_CHANNELS",
    "GAINS_FORMAT",
    "METADATA_KEYS",
    "ONNX_OPSET",
    "POLICY_FORMAT",
    "c_header",
    "check_onnx",
    "controller_gains",
    "deterministic_actor",
    "export_policy",
    "gains_main",
    "main",
    "read_metadata",
    "write_gains",
]

#: Format tags of the two outputs (bumped when their layout changes).
POLICY_FORMAT = "quadsim-policy-onnx/1"
GAINS_FORMAT = "quadsim-gains/1"
#: ONNX opset of the exported graph (TorchScript exporter).
ONNX_OPSET = 17
#: The keys of the ONNX ``metadata_props`` (each value is JSON text) and what they hold.
METADATA_KEYS = {
    "format": "the format tag, quadsim-policy-onnx/1",
    "algo": "ddpg, td3, sac or ppo",
    "source": "file name, size and SHA-256 of the policy zip, and the JSON the training metadata came from",
    "env_id": "the registered id the policy was trained on, null if no JSON says so",
    "env_kwargs": "the env's keywords: the id's registered defaults (quadsim.envs.ENV_IDS, at export) with those the "
    "training JSON records (QuadFault-v0's axis task: quadsim.experiments.training.make_env's)",
    "agent_dt": "the policy's period (s): one action per agent step, held meanwhile; null if unknown",
    "control_dt": "the env's control period (s): its PID, eq (27), observer and rate loop run at it; null if unknown",
    "observation_space": "low, high, shape and dtype of the observation (float32)",
    "observation_names": "one name per observation entry, null if unknown",
    "observation_units": "one unit per observation entry, null if unknown",
    "observation_preprocessing": "what the env does before the policy and what the graph does (clipping, formulas)",
    "normalization": "none, or the VecNormalize statistics baked into the graph",
    "action_space": "low, high, shape and dtype of the graph's output",
    "action_output": "how the graph's output is computed from the network (squash, unscale or clip)",
    "action_scaling": "how the env maps the [-1, 1] action to physical commands (mode, formula, limits, units)",
    "versions": "stable-baselines3, torch, onnx, quadsim and Python at export, and what the run was trained with",
    "check": "the export's comparison of onnxruntime with predict(obs, deterministic=True), null without onnxruntime",
}
#: The fault channels of the exported observer by default: the four actuator channels, as the envs
#: (``quadsim.envs.axis_task.ACTUATOR_CHANNELS``) and campaigns (``DEFAULT_OBSERVER_CHANNELS``) estimate them.
DEFAULT_OBSERVER_CHANNELS = ("T", "tau_phi", "tau_theta", "tau_psi")

_EXTRA_HINT = "install the optional extra: pip install 'quadsim[export]' (onnx, onnxruntime)"


# ====================================================================================================== policy
def _sidecar(path: Path) -> tuple[Path | None, dict[str, Any]]:
    """The training JSON of a policy: ``NAME.json`` beside ``NAME.zip``, else the folder's ``config.json``."""
    for candidate in (path.with_suffix(".json"), path.with_name("config.json")):
        if candidate.is_file():
            try:
                data = json.loads(candidate.read_text())
            except (OSError, ValueError) as exc:
                raise ValueError(f"{candidate}: not a readable JSON file ({exc})") from exc
            return candidate, data if isinstance(data, dict) else {}
    return None, {}


def _algorithm(path: Path, sidecar: Mapping[str, Any]) -> str:
    """ddpg, td3, sac or ppo: the JSON's ``algo``, else the module of the zip's policy class."""
    import zipfile

    algo = sidecar.get("algo")
    if algo in ("ddpg", "td3", "sac", "ppo"):
        return str(algo)
    with zipfile.ZipFile(path) as archive:
        policy_class = json.loads(archive.read("data")).get("policy_class", {})
    module = str(policy_class.get("__module__", "")) if isinstance(policy_class, dict) else ""
    if ".sac." in module:
        return "sac"
    if ".td3." in module:
        return "td3"  # DDPG is TD3 with one critic: the same actor
    if module.endswith("common.policies"):
        return "ppo"  # ActorCriticPolicy (PPO, A2C): the same actor
    raise ValueError(f"{path}: unknown policy class module {module!r}; expected an SB3 DDPG/TD3/SAC/PPO policy")


def _load_model(path: Path, algo: str) -> Any:
    """The SB3 model of ``path`` on the CPU (quadsim's DDPG/TD3/SAC classes, SB3's PPO)."""
    from quadsim.agents.ddpg import ALGORITHMS, PolicyLoadError

    try:
        if algo == "ppo":
            from stable_baselines3 import PPO

            return PPO.load(path, device="cpu")
        return ALGORITHMS[algo].load(path, device="cpu")
    except Exception as exc:  # zipfile, pickle, torch: the same to the user
        raise PolicyLoadError(
            f"cannot load policy {path}: not a readable stable-baselines3 archive ({type(exc).__name__}: {exc})"
        ) from exc


def _vecnormalize(path: Path) -> Any:
    """The ``VecNormalize`` object of an SB3 ``VecNormalize.save`` pickle (its env is not needed to normalise).

    The file is unpickled: pass only files you trust (your own training run's)."""
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        with open(path, "rb") as fh:
            vn = pickle.load(fh)  # the user's own file, read as VecNormalize.load reads it
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError) as exc:
        raise ValueError(f"--vecnormalize {path}: not a readable VecNormalize pickle ({exc})") from exc
    if not isinstance(vn, VecNormalize):
        raise ValueError(f"--vecnormalize {path}: holds a {type(vn).__name__}, not a stable-baselines3 VecNormalize")
    return vn


def deterministic_actor(model: Any, *, vecnormalize: Any = None) -> Any:
    """A ``torch.nn.Module`` mapping a float32 observation batch (B, D) to ``model.predict(obs, deterministic=True)``.

    The module docstring gives the formula per algorithm. ``vecnormalize`` (an SB3 ``VecNormalize`` with
    ``norm_obs``) puts its observation normalisation in front.

    Raises
    ------
    ValueError
        For spaces other than a flat Box observation (no image) and a Box action, or a policy kind not covered.
    """
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.distributions import DiagGaussianDistribution, StateDependentNoiseDistribution
    from stable_baselines3.common.preprocessing import is_image_space

    policy = model.policy
    obs_space, act_space = policy.observation_space, policy.action_space
    if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1 or is_image_space(obs_space):
        raise ValueError(f"export: the observation space must be a flat Box, got {obs_space}")
    if not isinstance(act_space, spaces.Box) or len(act_space.shape) != 1:
        raise ValueError(f"export: the action space must be a flat Box, got {act_space}")
    tanh = False
    if hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):  # SAC: mean action through tanh
        actor = policy.actor
        core = torch.nn.Sequential(actor.features_extractor, actor.latent_pi, actor.mu)
        tanh, unscale = True, True
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):  # DDPG / TD3: mu ends in tanh
        actor = policy.actor
        core = torch.nn.Sequential(actor.features_extractor, actor.mu)
        unscale = True
    elif hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):  # PPO / A2C: the Gaussian's mean
        if not isinstance(policy.action_dist, DiagGaussianDistribution | StateDependentNoiseDistribution):
            raise ValueError(f"export: PPO action distribution {type(policy.action_dist).__name__} is not covered")
        core = _actor_critic_mean(policy)
        tanh = unscale = bool(policy.squash_output)
    else:
        raise ValueError(f"export: policy class {type(policy).__name__} is not a DDPG/TD3/SAC/PPO policy")
    norm = None
    if vecnormalize is not None:
        if not vecnormalize.norm_obs:
            norm = None
        else:
            rms = vecnormalize.obs_rms
            if np.shape(rms.mean) != obs_space.shape:
                raise ValueError(
                    f"--vecnormalize: statistics of shape {np.shape(rms.mean)}, the policy observes {obs_space.shape}"
                )
            norm = (np.asarray(rms.mean), np.asarray(rms.var), float(vecnormalize.epsilon),
                    float(vecnormalize.clip_obs))  # fmt: skip
    module = _deterministic_policy(core, tanh=tanh, unscale=unscale, low=act_space.low, high=act_space.high, norm=norm)
    return module.eval()


@functools.cache
def _torch_modules() -> tuple[type, type]:
    """The two torch modules of the export, defined on first use (torch is imported lazily)."""
    import torch

    class ActorCriticMean(torch.nn.Module):
        """PPO's action mean: action_net(mlp_extractor.forward_actor(features(obs)))."""

        def __init__(self, policy: Any) -> None:
            super().__init__()
            self.features = policy.pi_features_extractor
            self.mlp_extractor = policy.mlp_extractor
            self.action_net = policy.action_net

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return self.action_net(self.mlp_extractor.forward_actor(self.features(obs)))

    class DeterministicPolicy(torch.nn.Module):
        """[normalise] -> network -> [tanh] -> unscale to [low, high] or clip to it (module docstring)."""

        def __init__(self, core, *, tanh: bool, unscale: bool, low, high, norm) -> None:
            super().__init__()
            self.core, self.tanh, self.unscale = core, tanh, unscale
            self.register_buffer("low", torch.as_tensor(np.asarray(low, dtype=np.float32)))
            self.register_buffer("high", torch.as_tensor(np.asarray(high, dtype=np.float32)))
            self.normalise = norm is not None
            if norm is not None:
                mean, var, eps, clip = norm
                self.register_buffer("mean", torch.as_tensor(mean.astype(np.float32)))
                self.register_buffer("inv_std", torch.as_tensor((1.0 / np.sqrt(var + eps)).astype(np.float32)))
                self.clip_obs = float(clip)

        def forward(self, observation: torch.Tensor) -> torch.Tensor:
            x = observation.float()
            if self.normalise:
                x = torch.clamp((x - self.mean) * self.inv_std, -self.clip_obs, self.clip_obs)
            a = self.core(x)
            if self.tanh:
                a = torch.tanh(a)
            if self.unscale:
                a = self.low + 0.5 * (a + 1.0) * (self.high - self.low)
            # clip: predict's own for PPO; after unscale, a float32 tanh of a runtime may round a hair past +-1
            # (onnxruntime 1.32 gave -1.0000001 where torch gives -0.99999994), SB3's action is inside the space
            return torch.maximum(torch.minimum(a, self.high), self.low)

    return ActorCriticMean, DeterministicPolicy


def _actor_critic_mean(policy: Any) -> Any:
    return _torch_modules()[0](policy)


def _deterministic_policy(core: Any, **kwargs: Any) -> Any:
    return _torch_modules()[1](core, **kwargs)


def _space(space: Any) -> dict[str, Any]:
    return {"shape": list(space.shape), "dtype": str(space.dtype), "low": space.low.tolist(),
            "high": space.high.tolist()}  # fmt: skip


#: Names of each part of a QuadFault observation (quadsim.envs.observation_modes) and their units.
_PART_LABELS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "position": (("x", "y", "z"), ("m",) * 3),
    "velocity": (("x", "y", "z"), ("m/s",) * 3),
    "body_rates": (("p", "q", "r"), ("rad/s",) * 3),
    "position_error": (("x", "y", "z"), ("m",) * 3),
    "velocity_error": (("x", "y", "z"), ("m/s",) * 3),
    "attitude_error": (("phi", "theta", "psi"), ("rad",) * 3),
    "gyro": (("p", "q", "r"), ("rad/s",) * 3),
    "fault_estimates": (("T", "tau_phi", "tau_theta", "tau_psi"), ("N", "N m", "N m", "N m")),
}
_SENSOR_UNITS = {"z": "m", "x": "m", "y": "m", "z_baro": "m", "phi": "rad", "theta": "rad", "psi": "rad",
                 "psi_mag": "rad"}  # fmt: skip


def _observation_names(task: Any) -> tuple[list[str], list[str]]:
    """(names, units) of every entry of an :class:`~quadsim.envs.axis_task.AxisTask`'s observation."""
    names: list[str] = []
    units: list[str] = []
    for part, size, _ in task.layout.parts:
        if part == "axis":
            unit = "m" if task.axis == "z" else "rad"
            labels = (f"y_{task.axis}", f"e_{task.axis}", f"integral_e_{task.axis}")
            part_units = (unit, unit, f"{unit} s")
            names += list(labels)
            units += list(part_units)
            continue
        if part == "attitude":
            labels = ("w", "x", "y", "z") if size == 4 else tuple(f"R{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))
            part_units = ("",) * size
        elif part == "outputs":
            labels = tuple(task.sensors)
            part_units = tuple(_SENSOR_UNITS[s] for s in labels)
        elif part == "output_error":
            labels = tuple(task.sensors[:size])
            part_units = tuple(_SENSOR_UNITS[s] for s in labels)
        elif part == "last_action":
            labels = tuple(str(i) for i in range(size))
            part_units = ("",) * size
        else:
            labels, part_units = _PART_LABELS[part]
        names += [f"{part}_{label}" for label in labels]
        units += list(part_units)
    return names, units


def _training_env(sidecar: Mapping[str, Any]) -> tuple[str | None, dict[str, Any]]:
    """(env id, env keywords) of the run a policy's JSON describes ((None, {}) if it does not)."""
    from quadsim.envs import ENV_ID, ENV_IDS

    config = sidecar.get("config") if isinstance(sidecar.get("config"), dict) else {}
    env_id = sidecar.get("env_id")
    if env_id is None and "axis" in sidecar:
        env_id = ENV_ID  # quadsim.experiments.training trains QuadFault-v0's axis task
    if env_id is None:
        return None, {}
    if env_id not in ENV_IDS:
        raise ValueError(f"the policy's JSON names env id {env_id!r}; quadsim registers {sorted(ENV_IDS)}")
    kwargs = dict(ENV_IDS[env_id])
    if env_id == ENV_ID:  # the keywords of quadsim.experiments.training.make_env
        from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD

        observer = bool(config.get("observer", False))
        kwargs |= {
            "axis": sidecar.get("axis", "psi"),
            "observation": config.get("observation") or sidecar.get("observation") or "measurement",
            "agent_dt": float(config.get("agent_dt", 0.1)),
            "reward": config.get("reward", "paper"),
            "episode_steps": int(config.get("episode_steps", 1000)),
            "observer": observer,
            "ftc": observer,
            "sensor_noise_std": list(DEFAULT_SENSOR_NOISE_STD if config.get("sensor_noise") else (0.0,) * 4),
        }
    if sidecar.get("airframe") is not None:  # the vehicle the policy was trained on (quadsim train --airframe)
        kwargs["airframe"] = sidecar["airframe"]
    return str(env_id), kwargs


def _action_scaling(task: Any) -> dict[str, Any]:
    """How the env turns the [-1, 1] action into physical commands (quadsim.envs.action_modes)."""
    from quadsim.agents.ddpg import action_scale
    from quadsim.agents.pid import AXES
    from quadsim.envs.action_modes import RATE_GAIN, RATE_LIMIT

    mode = task.action_mode
    params = task.params
    airframe = mode.airframe
    units = {"z": "m/s^2", "phi": "rad/s^2", "theta": "rad/s^2", "psi": "rad/s^2"}
    vehicle = "QuadParams preset paper (the env's default params)" if airframe is None else f"airframe {airframe.name}"
    out: dict[str, Any] = {"mode": mode.name, "vehicle": vehicle}
    # The plus quad's per-rotor numbers are one float each; an airframe's, one per rotor (quadsim.envs.action_modes).
    hover, low, high = (np.asarray(x, dtype=float).tolist() if np.ndim(x) else float(x) for x in mode.rotor)
    piecewise = "f = f_h + a (f_max - f_h) for a >= 0, f_h + a (f_h - f_min) for a < 0 (a = 0 hovers)"
    if mode.name == "axis":
        axis = task.axis
        out |= {
            "axis": axis,
            "formula": f"v_{axis} = a * v_max, then eq (27) with PID on the other axes; a clipped to [-1, 1]",
            "v_max": float(mode.accel_limit[AXES.index(axis)]),
            "unit": units[axis],
            "matched_v_max": {
                a: action_scale(params, a, axis, "matched") for a in AXES
            },  # PolicyController on another axis (NOTES item 12)
            "matched_note": "quadsim flies an axis policy on another axis with v_max scaled by the ratio of the "
            "channels' damping rates (quadsim.agents.ddpg.action_scale, action_scaling='matched')",
        }
    elif mode.name == "virtual_accel":
        out |= {"formula": "v = a * v_max on [z, phi, theta, psi], then eq (27)",
                "v_max": mode.accel_limit.tolist(), "unit": [units[a] for a in AXES]}  # fmt: skip
    elif mode.name == "thrust_rates":
        rates = {
            "rate_limit": RATE_LIMIT.tolist(), "rate_unit": "rad/s", "rate_gain_K": RATE_GAIN,
            "inertia_J": [float(v) for v in params.inertia], "damping_D": mode.damping.tolist(),
        }  # fmt: skip
        tracked = "omega* = a_1..3 * rate_limit, tracked by tau = J (K (omega* - omega) + D omega) + omega x J omega "
        if airframe is None:
            out |= {"formula": "T = 4 f(a_0) with " + piecewise + "; " + tracked + "every control period",
                    "f_h": hover, "f_min": low, "f_max": high, "thrust_unit": "N"} | rates  # fmt: skip
        else:  # the collective about m g, between the rotors' summed limits
            t_h, t_min, t_max = (float(x) for x in mode.collective)
            out |= {
                "formula": "T = T_h + a_0 (T_max - T_h) for a_0 >= 0, T_h + a_0 (T_h - T_min) for a_0 < 0; " + tracked
                + "every control period",
                "T_h": t_h, "T_min": t_min, "T_max": t_max, "thrust_unit": "N",
            } | rates  # fmt: skip
    elif mode.name == "rotors":
        rotor = "f_i = f(a_i) with " + piecewise + ", rotor i's thrust (N); "
        if airframe is None:
            out |= {"formula": rotor + "u = M f (the mixer, eq 8)", "f_h": hover, "f_min": low, "f_max": high,
                    "thrust_unit": "N", "mixer_M": mode.mixer.matrix.tolist()}  # fmt: skip
        else:
            out |= {"formula": rotor + "u = B f (the airframe's effectiveness), allocated back to the rotors",
                    "f_h": hover, "f_min": low, "f_max": high, "thrust_unit": "N",
                    "effectiveness_B": airframe.effectiveness().tolist()}  # fmt: skip
    return out


def _preprocessing(task: Any) -> dict[str, Any]:
    text = {
        "clipping": "the env clips every entry to the observation space's bounds before the policy sees it; the "
        "graph does not clip (nor does SB3's predict)",
    }
    if any(part == "axis" for part, _, _ in task.layout.parts):
        text["formula"] = (
            f"[y, e, integral e] of axis {task.axis} every agent step: y (wrapped to [-pi, pi) on angles; the "
            "AxisEstimator's estimate with observation='estimate'), e = r - y (wrapped on angles; clipped to the "
            "bound of y), integral e = sum of e * agent_dt over the agent steps after the first (of the unclipped "
            "e), clipped at +-integral_limit (the bound of the third entry)"
        )
        text["y"] = (
            "the AxisEstimator's Kalman estimate of the axis (observation='estimate')"
            if task.observation == "estimate"
            else "the measured axis (observation='measurement', the paper's)"
        )
    return text


def _versions(sidecar: Mapping[str, Any]) -> dict[str, Any]:
    import stable_baselines3
    import torch

    import quadsim

    out: dict[str, Any] = {
        "quadsim": quadsim.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "python": platform.python_version(),
    }
    try:
        import onnx

        out["onnx"] = onnx.__version__
    except ImportError:
        pass
    try:
        import onnxruntime

        out["onnxruntime"] = onnxruntime.__version__
    except ImportError:
        pass
    out["trained_with"] = sidecar.get("versions")
    return out


def _check_observations(space: Any, *, n: int = 512, seed: int = 0) -> np.ndarray:
    """Held-out observations of a Box: uniform draws inside, zeros, the bounds and twice the bounds (float32)."""
    rng = np.random.default_rng(seed)
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    finite_low = np.where(np.isfinite(low), low, -10.0)
    finite_high = np.where(np.isfinite(high), high, 10.0)
    inside = rng.uniform(finite_low, finite_high, size=(n, low.size))
    edges = np.stack([np.zeros_like(low), finite_low, finite_high, 2 * finite_low, 2 * finite_high])
    mixed = np.where(rng.random((64, low.size)) < 0.5, finite_low, finite_high)  # corners
    return np.concatenate([inside, edges, mixed, 1.5 * mixed]).astype(np.float32)


def check_onnx(model_bytes: bytes | str | os.PathLike, model: Any, observations: np.ndarray, *,
               vecnormalize: Any = None) -> dict[str, Any]:  # fmt: skip
    """Run an exported policy in onnxruntime on ``observations`` and compare with ``model.predict(obs,
    deterministic=True)`` (on the normalised observation with ``vecnormalize``): the largest absolute difference."""
    import onnxruntime as ort

    source = model_bytes if isinstance(model_bytes, bytes) else str(model_bytes)
    session = ort.InferenceSession(source, providers=["CPUExecutionProvider"])
    obs = np.asarray(observations, dtype=np.float32)
    (got,) = session.run(["action"], {"observation": obs})
    seen = vecnormalize.normalize_obs(obs) if vecnormalize is not None else obs
    want, _ = model.predict(seen, deterministic=True)
    return {
        "observations": len(obs),
        "max_abs_error": float(np.max(np.abs(np.asarray(got, dtype=np.float64) - want))),
        "against": "model.predict(obs, deterministic=True)",
        "onnxruntime": ort.__version__,
    }


def export_policy(
    policy: str | os.PathLike,
    onnx_path: str | os.PathLike,
    *,
    vecnormalize: str | os.PathLike | None = None,
    check: bool = True,
) -> dict[str, Any]:
    """Write ``policy``'s deterministic action as ONNX with its training metadata (module docstring).

    Parameters
    ----------
    policy
        An SB3 ``.zip`` (DDPG, TD3, SAC, PPO), with its training JSON beside it if there is one.
    onnx_path
        Output ``.onnx`` (written whole or not at all).
    vecnormalize
        The SB3 ``VecNormalize`` pickle of the training run, if it normalised observations.
    check
        Compare onnxruntime with ``predict`` on held-out observations (skipped when onnxruntime is missing).

    Returns
    -------
    dict
        The metadata written (values decoded).

    Raises
    ------
    quadsim.agents.ddpg.PolicyLoadError
        A missing, corrupt or foreign policy file.
    ValueError
        Spaces or a policy kind that cannot be exported, a bad VecNormalize file, or an export that disagrees with
        ``predict`` by more than 1e-5.
    ModuleNotFoundError
        Without the ``onnx`` package (the ``export`` extra).
    """
    import onnx
    import torch

    from quadsim.agents.ddpg import check_policy_archive

    path = Path(policy)
    check_policy_archive(path)
    sidecar_path, sidecar = _sidecar(path)
    algo = _algorithm(path, sidecar)
    model = _load_model(path, algo)
    vn = _vecnormalize(Path(vecnormalize)) if vecnormalize is not None else None
    module = deterministic_actor(model, vecnormalize=vn)
    obs_space, act_space = model.observation_space, model.action_space
    dummy = torch.zeros((2, obs_space.shape[0]), dtype=torch.float32)
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        # the TorchScript exporter is deprecated in favour of dynamo, which needs onnxscript (module docstring)
        warnings.filterwarnings(
            "ignore", message=".*legacy TorchScript-based ONNX export.*", category=DeprecationWarning
        )
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"torch\.onnx\.")
        torch.onnx.export(
            module, (dummy,), buffer, input_names=["observation"], output_names=["action"],
            dynamic_axes={"observation": {0: "batch"}, "action": {0: "batch"}}, opset_version=ONNX_OPSET,
            dynamo=False,
        )  # fmt: skip
    graph = onnx.load_from_string(buffer.getvalue())
    onnx.checker.check_model(graph)

    env_id, env_kwargs = _training_env(sidecar)
    names = units = agent_dt = control_dt = None
    preprocessing: dict[str, Any] = {
        "clipping": "unknown env: SB3's predict and the graph take the observation as given (no clipping)"
    }
    scaling: dict[str, Any] | None = None
    if env_id is not None:
        from quadsim.envs.quad_fault import QuadFaultEnv

        layout_kwargs = {k: v for k, v in env_kwargs.items() if k not in ("sensor_noise_std",)}
        env = QuadFaultEnv(**layout_kwargs)
        try:
            task = env.task
            if task.observation_space.shape != obs_space.shape or task.action_space.shape != act_space.shape:
                raise ValueError(
                    f"policy {path} observes {obs_space.shape} and acts {act_space.shape}, but {env_id} with "
                    f"{layout_kwargs} has {task.observation_space.shape} and {task.action_space.shape}"
                )
            names, units = _observation_names(task)
            agent_dt, control_dt = float(task.agent_dt), float(task.loop.control_dt)
            preprocessing = _preprocessing(task)
            scaling = _action_scaling(task)
        finally:
            env.close()
    if vn is not None and vn.norm_obs:
        normalization: dict[str, Any] = {
            "kind": "VecNormalize",
            "in_graph": True,
            "formula": "clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs), before the network",
            "mean": np.asarray(vn.obs_rms.mean).tolist(),
            "var": np.asarray(vn.obs_rms.var).tolist(),
            "epsilon": float(vn.epsilon),
            "clip_obs": float(vn.clip_obs),
        }
    else:
        normalization = {"kind": "none", "note": "quadsim's training does not normalise observations"}
    if module.unscale:
        output = (
            "low + (a + 1) (high - low) / 2 of the network's a in [-1, 1]"
            + (" (a = tanh of the mean action)" if module.tanh else " (the actor ends in tanh)")
            + ", clipped to [low, high] against float32 rounding"
        )
    else:
        output = "the Gaussian's mean action clipped to [low, high], as SB3's predict clips it"
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    metadata: dict[str, Any] = {
        "format": POLICY_FORMAT,
        "algo": algo,
        "source": {
            "file": path.name,
            "bytes": path.stat().st_size,
            "sha256": digest,
            "training_json": sidecar_path.name if sidecar_path else None,
        },
        "env_id": env_id,
        "env_kwargs": env_kwargs or None,
        "agent_dt": agent_dt,
        "control_dt": control_dt,
        "observation_space": _space(obs_space),
        "observation_names": names,
        "observation_units": units,
        "observation_preprocessing": preprocessing,
        "normalization": normalization,
        "action_space": _space(act_space),
        "action_output": output,
        "action_scaling": scaling,
        "versions": _versions(sidecar),
        "check": None,
    }
    if check:
        try:
            import onnxruntime  # noqa: F401
        except ImportError:
            pass
        else:
            result = check_onnx(graph.SerializeToString(), model, _check_observations(obs_space), vecnormalize=vn)
            if not result["max_abs_error"] <= 1e-5:
                raise ValueError(
                    f"export of {path}: onnxruntime differs from predict by {result['max_abs_error']:.3g} > 1e-5"
                )
            metadata["check"] = result
    graph.producer_name = "quadsim"
    graph.doc_string = (
        f"{algo} policy {path.name}: observation (batch, {obs_space.shape[0]}) float32 -> action "
        f"(batch, {act_space.shape[0]}) float32 = predict(obs, deterministic=True); metadata_props: JSON values"
    )
    onnx.helper.set_model_props(graph, {key: json.dumps(value) for key, value in metadata.items()})
    out = Path(onnx_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_bytes(graph.SerializeToString())
    os.replace(tmp, out)
    return metadata


def read_metadata(onnx_path: str | os.PathLike) -> dict[str, Any]:
    """The ``metadata_props`` of an exported policy, each value decoded from JSON."""
    import onnx

    graph = onnx.load(str(onnx_path), load_external_data=False)
    out: dict[str, Any] = {}
    for prop in graph.metadata_props:
        try:
            out[prop.key] = json.loads(prop.value)
        except ValueError:
            out[prop.key] = prop.value
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``quadsim export POLICY.zip --onnx OUT.onnx``: a policy's deterministic action as ONNX with its metadata."""
    parser = argparse.ArgumentParser(prog="quadsim export", description=main.__doc__)
    parser.add_argument("policy", type=Path, help="SB3 policy .zip (DDPG, TD3, SAC, PPO), its training JSON beside it")
    parser.add_argument("--onnx", type=Path, required=True, help="output .onnx file")
    parser.add_argument(
        "--vecnormalize", type=Path, default=None,
        help="the VecNormalize pickle of the training run (its normalisation goes into the graph); only trusted files",
    )  # fmt: skip
    parser.add_argument("--no-check", action="store_true", help="skip the onnxruntime check against predict")
    args = parser.parse_args(argv)
    try:
        metadata = export_policy(args.policy, args.onnx, vecnormalize=args.vecnormalize, check=not args.no_check)
    except ModuleNotFoundError as exc:
        if exc.name not in ("onnx", "onnxruntime"):
            raise
        print(f"error: quadsim export needs {exc.name}: {_EXTRA_HINT}", file=sys.stderr)
        return 2
    check = metadata["check"]
    if check:
        checked = f"onnxruntime = predict to {check['max_abs_error']:.1e} on {check['observations']} observations"
    else:
        checked = "not checked (--no-check)" if args.no_check else "not checked (onnxruntime not installed)"
    print(f"wrote {args.onnx} ({metadata['algo']}, env {metadata['env_id']}); {checked}")
    return 0


# ====================================================================================================== gains
def _entry(value: Any, unit: str, doc: str) -> dict[str, Any]:
    """One exported quantity: its value (a number or nested lists), shape, unit and meaning."""
    array = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"export-gains: {doc} is not finite")
    return {"value": array.tolist() if array.ndim else float(array), "shape": list(array.shape), "unit": unit,
            "doc": doc}  # fmt: skip


_V_UNITS = "m/s^2 (z), rad/s^2 (phi, theta, psi)"


def _pid_section(damping: np.ndarray, control_dt: float, loop_pid: Any = None) -> dict[str, Any]:
    """The PID entries: the loop's own gains (``loop_pid``, an AttitudeAltitudePID) or design_pid on ``damping``."""
    from quadsim.agents.pid import AXES, DEFAULT_BANDWIDTH, design_pid

    if loop_pid is not None:
        g = loop_pid.pid.gains
        kp, ki, kd = (np.asarray(x, dtype=float).reshape(4) for x in (g.kp, g.ki, g.kd))
        tau = np.broadcast_to(np.asarray(g.derivative_tau, dtype=float), (4,))
        lo, hi = np.asarray(g.output_min, dtype=float).reshape(4), np.asarray(g.output_max, dtype=float).reshape(4)
        wraps = np.broadcast_to(loop_pid.pid.angle, (4,)).astype(bool).tolist()
    else:
        from quadsim.agents.pid import PIDGains

        kp, ki, kd = np.array([design_pid(float(d), DEFAULT_BANDWIDTH[a], control_dt)
                               for a, d in zip(AXES, damping, strict=True)]).T  # fmt: skip
        tau = np.full(4, PIDGains(kp=0, ki=0, kd=0, output_min=-1, output_max=1).derivative_tau)
        wraps = [a == "psi" for a in AXES]
        lo = hi = None
    section: dict[str, Any] = {
        "axes": list(AXES),
        "law": "v_k = Kp e_k + Ki I_k - Kd d_k, e = r - y, I_{k+1} = I_k + e_k dt (conditional integration: I holds "
        "while v sits at a limit and e pushes further), d_k = d_{k-1} + alpha ((y_k - y_{k-1}) / dt - d_{k-1}) with "
        "alpha = dt / (derivative_tau + dt) (derivative on measurement; an estimated rate may replace d), v clipped to "
        "[output_min, output_max]; e and y_k - y_{k-1} wrapped to [-pi, pi) where wrap_angle",
        "design": "python-control place on the ZOH model of s_ddot = -damping s_dot + v with the error integral, "
        "poles exp(-bandwidth (1, 1.25, 1.5) dt) (quadsim.agents.pid.design_pid)",
        "bandwidth": _entry([DEFAULT_BANDWIDTH[a] for a in AXES], "rad/s", "closed-loop bandwidth per axis"),
        "damping": _entry(damping, "1/s", "channel damping Az/m, Ar/Ixx, Ar/Iyy, Ar/Izz after eq (27)"),
        "kp": _entry(kp, "1/s^2", "proportional gain per axis (v per unit error)"),
        "ki": _entry(ki, "1/s^3", "integral gain per axis"),
        "kd": _entry(kd, "1/s", "derivative gain per axis (on the measured rate)"),
        "derivative_tau": _entry(tau, "s", "time constant of the derivative's first-order filter"),
        "wrap_angle": wraps,
    }
    if lo is not None:
        section["output_min"] = _entry(lo, _V_UNITS, "lower limit of v per axis")
        section["output_max"] = _entry(hi, _V_UNITS, "upper limit of v per axis")
    return section


def _fl_section(m: float, g: float, inertia: Sequence[float]) -> dict[str, Any]:
    from quadsim.control.feedback_linearization import MIN_TILT_COSINE

    return {
        "equation": "T = m (g + v_z) / max(cos phi cos theta, min_tilt_cosine), tau_phi = Ixx v_phi, "
        "tau_theta = Iyy v_theta, tau_psi = Izz v_psi (eq 27 with gravity, NOTES erratum 3)",
        "m": _entry(m, "kg", "mass"),
        "g": _entry(g, "m/s^2", "gravity"),
        "inertia": _entry(list(inertia), "kg m^2", "Ixx, Iyy, Izz"),
        "min_tilt_cosine": _entry(MIN_TILT_COSINE, "", "floor of cos phi cos theta (tilt beyond ~84 deg)"),
    }


def _observer_section(params: Any, control_dt: float, channels: Sequence[str], method: str) -> dict[str, Any]:
    """The PI observer of ClosedLoop for ``channels`` on the paper's model (quadsim.simulation.loop)."""
    from quadsim.agents.pi_observer import default_poles, design_pi_observer
    from quadsim.control.augmented import augment
    from quadsim.faults import Channel, ChannelGroup
    from quadsim.physics.linear_model import INPUT_NAMES, STATE_NAMES, linear_model
    from quadsim.physics.model import HOVER_HEIGHT

    if method not in ("place", "lqr"):
        raise ValueError(f"export-gains: observer_method must be 'place' or 'lqr', got {method!r}")
    parsed = [Channel.parse(c, field_name="observer_channels") for c in channels]
    act = [c for c in parsed if c.group is ChannelGroup.ACTUATOR]
    sen = [c for c in parsed if c.group is ChannelGroup.SENSOR]
    if len(act) + len(sen) != len(parsed):
        raise ValueError(
            "export-gains: observer_channels must be actuator or sensor channels (T, tau_phi, ..., z, ...)"
        )
    plant = linear_model(params, dt=control_dt)
    system = augment(plant, actuator_channels=act, sensor_channels=sen)
    design = design_pi_observer(system, method=method)
    state_names = list(STATE_NAMES) + ([f"filter_{o}" for o in plant.outputs] if system.has_filter else [])
    x0 = np.zeros(system.n + system.r)
    x0[STATE_NAMES.index("z")] = HOVER_HEIGHT
    if system.has_filter:
        x0[plant.n + list(plant.outputs).index("z")] = HOVER_HEIGHT
    gamma = np.vstack([system.B_o, np.zeros((system.r, system.B_o.shape[1]))])
    poles = design.poles
    section: dict[str, Any] = {
        "model": "paper (8 states, ZOH at control_dt; quadsim.physics.linear_model)",
        "method": method,
        "design": "pole placement L_bar = place(A_bar^T, C_bar^T, poles)^T"
        if method == "place"
        else "dual discrete LQR L_bar = dlqr(A_bar^T, C_bar^T, Q, R)[0]^T with Q = diag(1 (states), 1e4 (faults)), "
        "R = 1e-4 I",
        "fault_channels": [c.value for c in system.channels],
        "actuator_channels": [c.value for c in system.actuator_channels],
        "sensor_channels": [c.value for c in system.sensor_channels],
        "state_names": list(STATE_NAMES),
        "observer_state_names": state_names + [f"f_{c.value}" for c in system.channels],
        "inputs": list(INPUT_NAMES),
        "outputs": list(plant.outputs),
        "update": "xi = [x_hat, f_hat]; xi_{k+1} = Phi xi_k + Gamma (u_k - u_trim) + L_bar y_k with Phi = A_bar - "
        "L_bar C_bar (eq 33), u_k the physical input sent in period k (after FTC: u = u_cmd - f_a_hat), y_k the "
        "measured [z, phi, theta, psi] (psi continuous: unwrapped across +-pi); f_hat of xi_{k+1} is used in period "
        "k + 1. FTC: u = u_cmd - f_a_hat (input side), y_c = y_f - f_s_hat (output side)",
        "u_trim": _entry(plant.u_trim, "N, N m", "input at hover [m g, 0, 0, 0]"),
        "A_d": _entry(plant.A, "1, s (mixed: state units)", "plant state matrix (8 x 8), ZOH"),
        "B_d": _entry(plant.B, "state units per N or N m", "plant input matrix (8 x 4), ZOH"),
        "C": _entry(plant.C, "", "plant output matrix (4 x 8)"),
        "E": _entry(system.E_o, "state units per fault unit", "fault input matrix of the observer's system (F_a)"),
        "A_o": _entry(system.A_o, "", "observer's system matrix (= A_d without the sensor-fault filter)"),
        "B_o": _entry(system.B_o, "", "observer's input matrix (= B_d without the filter)"),
        "C_o": _entry(system.C_o, "", "observer's output matrix (= C without the filter)"),
        "A_bar": _entry(system.A_bar, "", "fault-extended [[A_o, E_o], [0, I_r]] (eq 31)"),
        "C_bar": _entry(system.C_bar, "", "fault-extended [C_o, 0]"),
        "L_P": _entry(design.L_P, "", "proportional gain (n_o x p)"),
        "L_I": _entry(design.L_I, "", "integral (fault) gain (r x p)"),
        "L_bar": _entry(design.L_bar, "", "augmented observer gain [L_P; L_I]"),
        "Phi": _entry(design.error_matrix, "", "A_bar - L_bar C_bar, the update's state matrix"),
        "Gamma": _entry(gamma, "", "[B_o; 0], the update's input matrix"),
        "x0": _entry(x0, "state units", "initial xi: hover at the start height HOVER_HEIGHT, zero fault estimate"),
        "poles_real": _entry(poles.real, "", "eig(A_bar - L_bar C_bar), real parts (sorted by modulus)"),
        "poles_imag": _entry(poles.imag, "", "eig(A_bar - L_bar C_bar), imaginary parts"),
        "spectral_radius": _entry(design.spectral_radius, "", "max |pole| (< 1: the estimate converges)"),
    }
    if system.M is not None:
        section["M"] = _entry(system.M, "", "sensor-fault filter gain of eq (29)")
    if method == "place":
        section["requested_poles"] = _entry(default_poles(system.n + system.r), "", "the design's poles (z-plane)")
    return section


def _allocation_plus(params: Any) -> dict[str, Any]:
    from quadsim.physics.mixer import ROTOR_DIRECTIONS, ROTOR_SPIN, Mixer

    mixer = Mixer(params)
    return {
        "layout": "plus (NOTES.md): rotor 1 on +x, 2 on -y, 3 on -x, 4 on +y; 1 and 3 counter-clockwise",
        "equation": "u = [T, tau_phi, tau_theta, tau_psi] = M f (eq 8), f = M^-1 u (eq 26), f clipped to "
        "[thrust_min, thrust_max]",
        "n_rotors": 4,
        "rotor_positions": _entry(params.L * ROTOR_DIRECTIONS, "m", "rotor hubs in the body frame (4 x 3)"),
        "rotor_spins": ROTOR_SPIN.astype(int).tolist(),
        "matrix": _entry(mixer.matrix, "1 (T row), m (torque rows)", "allocation (mixer) matrix M: u = M f"),
        "inverse": _entry(mixer.inverse, "1, 1/m", "its exact inverse: f = M^-1 u"),
        "thrust_min": _entry(np.full(4, params.thrust_min), "N", "lowest rotor thrust k omega_min^2"),
        "thrust_max": _entry(np.full(4, params.thrust_max), "N", "highest rotor thrust k omega_max^2"),
        "hover_thrusts": _entry(np.full(4, params.hover_thrust / 4), "N", "rotor thrusts at hover, m g / 4"),
        "kf": _entry(np.full(4, params.k), "N s^2/rad^2", "thrust coefficient, f = kf w^2"),
        "km": _entry(np.full(4, params.b), "N m s^2/rad^2", "drag-torque coefficient"),
        "omega_min": _entry(params.omega_min, "rad/s", "lowest rotor speed"),
        "omega_max": _entry(params.omega_max, "rad/s", "highest rotor speed"),
    }


def _allocation_airframe(airframe: Any) -> dict[str, Any]:
    B = airframe.effectiveness()
    square = B.shape[0] == B.shape[1]
    inverse = np.linalg.inv(B) if square else np.linalg.pinv(B)
    return {
        "layout": f"{airframe.n_rotors} rotors at rotor_positions, spins rotor_spins (+1 counter-clockwise)",
        "equation": "u = [T, tau_x, tau_y, tau_z] = B f; f = B^+ u "
        + ("(exact inverse)" if square else "(minimum-norm pseudo-inverse B^T (B B^T)^-1)")
        + ", f clipped to [thrust_min, thrust_max] (quadsim.physics.allocation redistributes what saturates)",
        "n_rotors": airframe.n_rotors,
        "rotor_positions": _entry(airframe.positions, "m", f"rotor hubs in the body frame ({airframe.n_rotors} x 3)"),
        "rotor_spins": [int(s) for s in airframe.rotor_spins],
        "matrix": _entry(B, "1 (T row), m (torque rows)", "effectiveness matrix B (Airframe.effectiveness)"),
        "inverse": _entry(inverse, "1, 1/m", "its inverse" if square else "its pseudo-inverse"),
        "thrust_min": _entry(airframe.thrust_min, "N", "lowest rotor thrusts kf omega_min^2"),
        "thrust_max": _entry(airframe.thrust_max, "N", "highest rotor thrusts kf omega_max^2"),
        "hover_thrusts": _entry(airframe.hover_thrusts(), "N", "rotor thrusts at hover (Airframe.hover_thrusts)"),
        "kf": _entry(airframe.kf_array, "N s^2/rad^2", "thrust coefficients, f = kf w^2"),
        "km": _entry(airframe.km_array, "N m s^2/rad^2", "drag-torque coefficients"),
        "omega_min": _entry(airframe.omega_min, "rad/s", "lowest rotor speed"),
        "omega_max": _entry(airframe.omega_max, "rad/s", "highest rotor speed"),
    }


def controller_gains(
    *,
    preset: str | None = None,
    airframe: str | os.PathLike | Any = None,
    control_dt: float = 0.01,
    observer_channels: Sequence[str] = DEFAULT_OBSERVER_CHANNELS,
    observer_method: str = "place",
) -> dict[str, Any]:
    """Everything a flight controller needs of the model-based loop at period ``control_dt`` (module docstring).

    Parameters
    ----------
    preset
        A :class:`~quadsim.physics.params.QuadParams` preset (default ``paper`` when no airframe is given).
    airframe
        An :class:`~quadsim.physics.airframe.Airframe`, a preset name or a TOML file, instead of ``preset``.
    control_dt
        Control period (s), > 0: the PID and observer are discretised at it.
    observer_channels, observer_method
        The fault channels the PI observer estimates and its design (``place`` or ``lqr``), as
        ``SimulationConfig.observer_channels`` / ``observer_method`` give them to the loop.

    Returns
    -------
    dict
        The JSON content: ``vehicle``, ``control_dt``, ``pid``, ``feedback_linearization``, ``observer``,
        ``allocation`` and ``absent`` (part -> why it is missing); each quantity a ``{value, shape, unit, doc}``.
    """
    from quadsim.agents.pid import AttitudeAltitudePID
    from quadsim.control.feedback_linearization import channel_damping
    from quadsim.physics.airframe import Airframe
    from quadsim.physics.params import PRESETS, QuadParams

    if isinstance(control_dt, bool) or not (isinstance(control_dt, int | float) and math.isfinite(control_dt)
                                            and control_dt > 0):  # fmt: skip
        raise ValueError(f"export-gains: control_dt must be a finite number > 0 s, got {control_dt!r}")
    control_dt = float(control_dt)
    if preset is not None and airframe is not None:
        raise ValueError("export-gains: give preset or airframe, not both")
    if preset is not None and preset not in PRESETS:
        raise ValueError(f"export-gains: preset must be one of {sorted(PRESETS)}, got {preset!r}")
    frame = None
    if airframe is not None:
        frame = airframe if isinstance(airframe, Airframe) else Airframe.load(airframe)
    absent: dict[str, str] = {}
    out: dict[str, Any] = {"format": GAINS_FORMAT, "control_dt": _entry(control_dt, "s", "control period")}
    params = None
    if frame is None:
        name = preset or "paper"
        params = QuadParams.preset(name)
        out["vehicle"] = {"preset": name, "plus_quad": True, "source": "QuadParams.preset (quadsim params --preset)"}
    else:
        why = frame.plus_quad_mismatch()
        out["vehicle"] = {"airframe": frame.name, "plus_quad": not why, "n_rotors": frame.n_rotors,
                          "source": "Airframe.load (quadsim airframes)", "description": frame.description}  # fmt: skip
        if not why:
            params = frame.to_quad_params()
            out["vehicle"]["quad_params"] = "Airframe.to_quad_params()"
        else:
            out["vehicle"]["not_plus_because"] = why
    if params is not None:
        loop_pid = AttitudeAltitudePID(params, control_dt)  # what ClosedLoop builds by default, one vehicle
        out["pid"] = _pid_section(channel_damping(params), control_dt, loop_pid)
        out["feedback_linearization"] = _fl_section(params.m, params.g, params.inertia)
        out["observer"] = _observer_section(params, control_dt, observer_channels, observer_method)
        out["allocation"] = _allocation_plus(params)
        if frame is not None:  # the same matrix through the N-rotor description
            out["allocation"]["matches_airframe_effectiveness"] = bool(
                np.allclose(frame.effectiveness(), out["allocation"]["matrix"]["value"], rtol=1e-12, atol=0.0)
            )
        out["absent"] = absent
        return out

    out["allocation"] = _allocation_airframe(frame)
    layout = (
        f"the closed loop (quadsim.simulation.ClosedLoop), its mixer and the linear model take QuadParams, which "
        f"describes the paper's plus quad only; {frame.name!r} is not one ({out['vehicle']['not_plus_because']})"
    )
    if frame.is_diagonal:
        Ixx, Iyy, Izz = np.diag(frame.inertia_matrix).tolist()
        Az, Ar = frame.linear_drag[2], frame.rotational_drag
        damping = np.array([Az / frame.mass, Ar / Ixx, Ar / Iyy, Ar / Izz])
        out["pid"] = _pid_section(damping, control_dt)
        out["pid"]["note"] = "Kp, Ki, Kd by design_pid on the damping from mass, inertia and drag, as for a plus quad"
        out["feedback_linearization"] = _fl_section(frame.mass, frame.g, (Ixx, Iyy, Izz))
        absent["pid.output_min"] = absent["pid.output_max"] = (
            "quadsim.agents.pid.default_limits derives the limits of v from the plus layout (arm L, four rotors, "
            "k and b); " + layout
        )
    else:
        absent["pid"] = absent["feedback_linearization"] = (
            "eq (27) and the PID design assume a diagonal inertia (tau = diag(I) v); this airframe's inertia has "
            "products of inertia"
        )
    absent["observer"] = "the PI observer is designed on the linear model of QuadParams inside the loop; " + layout
    out["absent"] = absent
    return out


def _c_name(*parts: str) -> str:
    return "QUADSIM_" + "_".join(p.upper() for p in parts)


def _comment(text: str) -> str:
    """``text`` safe inside a C comment."""
    return text.replace("*/", "* /")


def _c_value(value: Any) -> str:
    if isinstance(value, list):
        return "{" + ", ".join(_c_value(v) for v in value) + "}"
    text = repr(float(value))  # the shortest decimal that reads back as the same double
    return text if any(c in text for c in ".en") else text + ".0"


def c_header(gains: Mapping[str, Any]) -> str:
    """``quadsim_gains.h``: every quantity of :func:`controller_gains` as a ``static const double`` array (scalars as
    ``static const double``), its shape, unit and meaning in a comment; absent parts named with the reason."""
    lines = [
        "/* quadsim_gains.h -- written by `quadsim export-gains` (quadsim.experiments.export); do not edit.",
        f" * format {gains['format']}; vehicle: {_comment(json.dumps(gains['vehicle']))}",
        " * Every value is a double with the shape and unit in its comment; arrays are row-major.",
        " * Axes [z, phi, theta, psi]; inputs u = [T (N), tau_phi, tau_theta, tau_psi (N m)]. */",
        "#ifndef QUADSIM_GAINS_H",
        "#define QUADSIM_GAINS_H",
        "",
    ]

    def emit(section: str, key: str, entry: Mapping[str, Any]) -> None:
        name = _c_name(section, key) if section else _c_name(key)
        shape = entry["shape"]
        dims = "".join(f"[{n}]" for n in shape)
        unit = entry["unit"] or "1"
        size = f"shape ({', '.join(map(str, shape))})" if shape else "scalar"
        lines.append(f"/* {_comment(entry['doc'])}; {size}, unit {_comment(unit)} */")
        lines.append(f"static const double {name}{dims} = {_c_value(entry['value'])};")

    emit("", "control_dt", gains["control_dt"])
    for section in ("pid", "feedback_linearization", "observer", "allocation"):
        lines.append("")
        if section not in gains:
            lines.append(f"/* {section}: absent -- {_comment(gains['absent'].get(section, ''))} */")
            continue
        body = gains[section]
        lines.append(f"/* ---- {section} ---- */")
        for key, value in body.items():
            if isinstance(value, dict) and {"value", "shape", "unit"} <= set(value):
                emit(section, key, value)
            elif isinstance(value, str):
                lines.append(f"/* {key}: {_comment(value)} */")
            elif isinstance(value, list) and value and all(isinstance(v, bool) for v in value):
                lines.append(f"/* {key} per entry: 1 = yes */")
                lines.append(f"static const int {_c_name(section, key)}[{len(value)}] = {{"
                             + ", ".join(str(int(v)) for v in value) + "};")  # fmt: skip
            elif isinstance(value, list) and value and all(isinstance(v, int) for v in value):
                lines.append(f"static const int {_c_name(section, key)}[{len(value)}] = {{"
                             + ", ".join(str(v) for v in value) + "};")  # fmt: skip
            elif isinstance(value, int) and not isinstance(value, bool):
                lines.append(f"#define {_c_name(section, key)} {value}")
            else:
                lines.append(f"/* {key}: {_comment(json.dumps(value))} */")
    for part, why in gains.get("absent", {}).items():
        if "." in part:
            lines.append(f"/* {part}: absent -- {_comment(why)} */")
    lines += ["", "#endif /* QUADSIM_GAINS_H */", ""]
    return "\n".join(lines)


def write_gains(gains: Mapping[str, Any], out: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``out/quadsim_gains.json`` and ``out/quadsim_gains.h`` (each whole or not at all)."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in (
        ("quadsim_gains.json", json.dumps(gains, indent=1) + "\n"),
        ("quadsim_gains.h", c_header(gains)),
    ):
        target = folder / name
        tmp = folder / f".{name}.tmp"
        tmp.write_text(text)
        os.replace(tmp, target)
        written.append(target)
    return written[0], written[1]


def gains_main(argv: Sequence[str] | None = None) -> int:
    """``quadsim export-gains --out DIR``: PID, eq (27), PI observer and mixer of a vehicle as JSON and a C header."""
    from quadsim.physics.params import PRESETS

    parser = argparse.ArgumentParser(prog="quadsim export-gains", description=gains_main.__doc__)
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--preset", choices=sorted(PRESETS), default=None, help="vehicle preset (default paper)")
    which.add_argument("--airframe", default=None, help="an airframe preset (quadsim airframes) or .toml file")
    parser.add_argument("--control-dt", type=float, default=0.01, help="control period (s, default 0.01)")
    parser.add_argument(
        "--observer-channels", default=",".join(DEFAULT_OBSERVER_CHANNELS),
        help="comma-separated fault channels the PI observer estimates (default T,tau_phi,tau_theta,tau_psi)",
    )  # fmt: skip
    parser.add_argument("--observer-method", choices=("place", "lqr"), default="place", help="default place")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    args = parser.parse_args(argv)
    channels = tuple(c.strip() for c in args.observer_channels.split(",") if c.strip())
    gains = controller_gains(preset=args.preset, airframe=args.airframe, control_dt=args.control_dt,
                             observer_channels=channels, observer_method=args.observer_method)  # fmt: skip
    json_path, header = write_gains(gains, args.out)
    missing = f"; absent: {', '.join(gains['absent'])}" if gains["absent"] else ""
    print(f"wrote {json_path} and {header}{missing}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
