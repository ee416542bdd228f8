"""``quadsim export`` and ``quadsim export-gains`` (quadsim.experiments.export): what leaves the simulator.

The ONNX graph of a shipped policy must act as SB3's ``predict(obs, deterministic=True)`` does, inside, at and beyond
the observation space's bounds, and carry the training layout in its metadata; the gains JSON must hold the gains the
closed loop flies with (PID, eq 27, PI observer, mixer) and the C header must compile to the same numbers.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from quadsim.agents.ddpg import PolicyLoadError, load_policy
from quadsim.agents.pid import AXES, DEFAULT_BANDWIDTH, default_limits, design_pid
from quadsim.experiments.export import (
    DEFAULT_OBSERVER_CHANNELS,
    controller_gains,
    export_policy,
    gains_main,
    main,
    read_metadata,
    write_gains,
)
from quadsim.faults import FaultSchedule, FaultSpec
from quadsim.physics.airframe import Airframe
from quadsim.physics.params import QuadParams
from quadsim.simulation import ClosedLoop, SimulationConfig, simulate

POLICIES = Path(__file__).resolve().parents[1] / "assets" / "policies"
SHIPPED = ("psi_ddpg", "psi_ddpg_noise", "psi_td3", "psi_sac", "rotors_ppo", "hover_cf2x_ppo")
TOLERANCE = 1e-5


def _onnxruntime():
    pytest.importorskip("onnx", reason="the export extra (pip install 'quadsim[export]') is not installed: no onnx")
    return pytest.importorskip(
        "onnxruntime", reason="the export extra (pip install 'quadsim[export]') is not installed: no onnxruntime"
    )


def _sb3_model(path: Path):
    """The policy as quadsim loads it for flying (SB3 DDPG/TD3/SAC), or SB3's PPO."""
    if "ppo" in path.name:
        from stable_baselines3 import PPO

        return PPO.load(path, device="cpu")
    return load_policy(path)


def _held_out(space, seed: int = 12345) -> np.ndarray:
    """Observations the export never saw: inside the Box, on its bounds and corners, and 2x, 10x, 1e4 beyond."""
    rng = np.random.default_rng(seed)
    low, high = space.low.astype(float), space.high.astype(float)
    inside = rng.uniform(low, high, size=(300, low.size))
    corners = np.where(rng.random((40, low.size)) < 0.5, low, high)
    beyond = np.concatenate([2 * corners, 10 * corners, np.sign(corners) * 1e4])
    return np.concatenate([inside, [low, high, np.zeros_like(low)], corners, beyond]).astype(np.float32)


def _run(onnx_path: Path, obs: np.ndarray) -> np.ndarray:
    ort = _onnxruntime()
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    return session.run(["action"], {"observation": obs})[0]


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> dict[str, Path]:
    """Every shipped policy exported once (without the export's own check: the tests below check it)."""
    _onnxruntime()
    folder = tmp_path_factory.mktemp("onnx")
    return {name: _export(name, folder) for name in SHIPPED}


def _export(name: str, folder: Path) -> Path:
    out = folder / f"{name}.onnx"
    export_policy(POLICIES / f"{name}.zip", out, check=False)
    return out


# ------------------------------------------------------------------------------------------------------ ONNX
@pytest.mark.parametrize("name", SHIPPED)
def test_onnx_acts_as_predict_inside_at_and_beyond_the_bounds(exported, name):
    model = _sb3_model(POLICIES / f"{name}.zip")
    obs = _held_out(model.observation_space)
    want, _ = model.predict(obs, deterministic=True)
    got = _run(exported[name], obs)
    assert got.shape == want.shape
    assert np.max(np.abs(got - want)) <= TOLERANCE
    one, _ = model.predict(obs[:1], deterministic=True)  # one observation: a batch of one
    assert np.max(np.abs(_run(exported[name], obs[:1]) - one)) <= TOLERANCE
    assert np.all(got >= model.action_space.low) and np.all(got <= model.action_space.high)


def test_axis_policy_metadata_carries_the_training_layout(exported):
    meta = read_metadata(exported["psi_ddpg_noise"])
    sidecar = json.loads((POLICIES / "psi_ddpg_noise.json").read_text())
    model = _sb3_model(POLICIES / "psi_ddpg_noise.zip")
    assert meta["format"] == "quadsim-policy-onnx/1"
    assert meta["algo"] == "ddpg"
    assert meta["env_id"] == "QuadFault-v0"
    assert meta["env_kwargs"]["axis"] == "psi"
    assert meta["env_kwargs"]["observation"] == sidecar["config"]["observation"] == "estimate"
    assert meta["agent_dt"] == sidecar["config"]["agent_dt"]
    assert meta["control_dt"] == 0.01
    assert meta["observation_names"] == ["y_psi", "e_psi", "integral_e_psi"]
    assert meta["observation_units"] == ["rad", "rad", "rad s"]
    assert meta["observation_space"]["low"] == model.observation_space.low.tolist()
    assert meta["observation_space"]["high"] == model.observation_space.high.tolist()
    assert meta["action_space"]["low"] == [-1.0] and meta["action_space"]["high"] == [1.0]
    scaling = meta["action_scaling"]
    assert scaling["mode"] == "axis" and scaling["axis"] == "psi"
    assert scaling["v_max"] == default_limits(QuadParams.preset("paper"))["psi"][1]
    assert meta["normalization"]["kind"] == "none"
    assert meta["versions"]["trained_with"] == sidecar["versions"]
    import stable_baselines3
    import torch

    assert meta["versions"]["stable_baselines3"] == stable_baselines3.__version__
    assert meta["versions"]["torch"] == torch.__version__
    assert meta["source"]["training_json"] == "psi_ddpg_noise.json"


def test_rotor_policy_metadata_names_every_entry_and_the_thrust_map(exported):
    meta = read_metadata(exported["rotors_ppo"])
    params = QuadParams.preset("paper")
    assert meta["algo"] == "ppo" and meta["env_id"] == "QuadFaultRotors-v0"
    names = meta["observation_names"]
    assert len(names) == len(meta["observation_units"]) == meta["observation_space"]["shape"][0] == 26
    assert names[:3] == ["position_x", "position_y", "position_z"]
    assert names[-4:] == ["fault_estimates_T", "fault_estimates_tau_phi", "fault_estimates_tau_theta",
                          "fault_estimates_tau_psi"]  # fmt: skip
    scaling = meta["action_scaling"]
    assert scaling["mode"] == "rotors"
    assert scaling["f_h"] == pytest.approx(params.hover_thrust / 4)
    assert scaling["f_max"] == pytest.approx(params.thrust_max)
    assert meta["agent_dt"] == 0.01
    assert "clipped" in meta["action_output"]


def test_export_checks_itself_against_predict(tmp_path):
    _onnxruntime()
    out = tmp_path / "td3.onnx"
    written = export_policy(POLICIES / "psi_td3.zip", out)
    assert written["check"]["max_abs_error"] <= TOLERANCE
    assert read_metadata(out)["check"] == written["check"]
    assert [p.name for p in tmp_path.iterdir()] == ["td3.onnx"]  # one self-contained file, no leftovers


def test_a_policy_without_training_json_exports_its_spaces_only(tmp_path):
    _onnxruntime()
    bare = tmp_path / "policy.zip"
    shutil.copyfile(POLICIES / "psi_sac.zip", bare)
    out = tmp_path / "policy.onnx"
    export_policy(bare, out, check=False)
    meta = read_metadata(out)
    assert meta["algo"] == "sac"  # from the zip's policy class
    assert meta["env_id"] is None and meta["observation_names"] is None and meta["action_scaling"] is None
    model = _sb3_model(POLICIES / "psi_sac.zip")
    obs = _held_out(model.observation_space, seed=7)
    assert np.max(np.abs(_run(out, obs) - model.predict(obs, deterministic=True)[0])) <= TOLERANCE


def test_vecnormalize_statistics_go_into_the_graph(tmp_path):
    _onnxruntime()
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from quadsim.envs.quad_fault import QuadFaultEnv

    vn = VecNormalize(DummyVecEnv([QuadFaultEnv]), norm_reward=False, clip_obs=5.0)
    vn.obs_rms.mean = np.array([0.3, -0.2, 4.0])
    vn.obs_rms.var = np.array([0.5, 2.0, 30.0])
    stats = tmp_path / "vecnormalize.pkl"
    vn.save(stats)
    out = tmp_path / "normalised.onnx"
    export_policy(POLICIES / "psi_td3.zip", out, vecnormalize=stats)
    model = _sb3_model(POLICIES / "psi_td3.zip")
    obs = _held_out(model.observation_space, seed=3)
    want, _ = model.predict(vn.normalize_obs(obs), deterministic=True)
    got = _run(out, obs)
    assert np.max(np.abs(got - want)) <= TOLERANCE
    assert np.max(np.abs(got - model.predict(obs, deterministic=True)[0])) > 1e-2  # the normalisation acts
    norm = read_metadata(out)["normalization"]
    assert norm["kind"] == "VecNormalize" and norm["in_graph"]
    assert norm["mean"] == [0.3, -0.2, 4.0] and norm["clip_obs"] == 5.0


def test_export_command_writes_the_file_and_refuses_bad_input(tmp_path, capsys):
    _onnxruntime()
    out = tmp_path / "sub" / "p.onnx"
    assert main([str(POLICIES / "psi_ddpg.zip"), "--onnx", str(out)]) == 0
    assert out.is_file() and "onnxruntime = predict" in capsys.readouterr().out
    with pytest.raises(PolicyLoadError, match="does not exist"):
        main([str(tmp_path / "missing.zip"), "--onnx", str(out)])
    broken = tmp_path / "broken.zip"
    broken.write_bytes((POLICIES / "psi_ddpg.zip").read_bytes()[:1000])
    with pytest.raises(PolicyLoadError, match=r"broken\.zip"):
        main([str(broken), "--onnx", str(tmp_path / "b.onnx")])
    assert not (tmp_path / "b.onnx").exists()
    with pytest.raises(ValueError, match="--vecnormalize"):
        main([str(POLICIES / "psi_ddpg.zip"), "--onnx", str(out), "--vecnormalize", str(broken)])


# ------------------------------------------------------------------------------------------------------ gains
def _round_trip(tmp_path: Path, **kwargs) -> dict:
    json_path, header = write_gains(controller_gains(**kwargs), tmp_path)
    assert header.is_file()
    return json.loads(json_path.read_text())


def _value(entry: dict) -> np.ndarray:
    return np.array(entry["value"], dtype=float)


@pytest.mark.parametrize(("preset", "control_dt"), [("paper", 0.01), ("luukkonen", 0.01), ("paper", 0.02)])
def test_gains_are_the_ones_the_loop_flies_with(tmp_path, preset, control_dt):
    gains = _round_trip(tmp_path, preset=preset, control_dt=control_dt)
    params = QuadParams.preset(preset)
    loop = ClosedLoop(SimulationConfig(params=params, control_dt=control_dt))
    pid = loop.controller.pid.gains
    for key in ("kp", "ki", "kd", "output_min", "output_max"):
        assert np.array_equal(_value(gains["pid"][key]), np.asarray(getattr(pid, key)).reshape(4)), key
    assert gains["pid"]["wrap_angle"] == [a == "psi" for a in AXES]
    fl = gains["feedback_linearization"]
    assert _value(fl["m"]) == params.m and _value(fl["g"]) == params.g
    assert np.array_equal(_value(fl["inertia"]), params.inertia)
    alloc = gains["allocation"]
    matrix = _value(alloc["matrix"])
    assert np.array_equal(matrix, np.asarray(loop.mixer.matrix).reshape(4, 4))
    assert np.allclose(matrix @ _value(alloc["hover_thrusts"]), [params.m * params.g, 0, 0, 0], rtol=0, atol=1e-12)
    assert np.allclose(_value(alloc["inverse"]) @ matrix, np.eye(4), atol=1e-12)
    assert np.all(_value(alloc["thrust_max"]) == params.thrust_max)
    assert _value(gains["control_dt"]) == control_dt
    assert gains["absent"] == {}


@pytest.mark.parametrize("method", ["place", "lqr"])
def test_observer_poles_are_inside_the_unit_circle_and_the_designs(tmp_path, method):
    observer = _round_trip(tmp_path, observer_method=method)["observer"]
    A_bar, C_bar, L_bar = (_value(observer[k]) for k in ("A_bar", "C_bar", "L_bar"))
    poles = np.linalg.eigvals(A_bar - L_bar @ C_bar)
    assert np.all(np.abs(poles) < 1)
    design = _value(observer["poles_real"]) + 1j * _value(observer["poles_imag"])
    assert np.allclose(np.sort_complex(poles), np.sort_complex(design), atol=1e-9)
    if method == "place":
        assert np.allclose(np.sort(poles.real), np.sort(_value(observer["requested_poles"])), atol=1e-9)
        assert np.allclose(poles.imag, 0, atol=1e-9)
    assert observer["fault_channels"] == list(DEFAULT_OBSERVER_CHANNELS)
    assert np.array_equal(_value(observer["Phi"]), A_bar - L_bar @ C_bar)
    A_d, E = _value(observer["A_d"]), _value(observer["E"])
    assert np.array_equal(A_bar[: len(A_d), : len(A_d)], A_d) and np.array_equal(A_bar[: len(A_d), len(A_d) :], E)


def test_exported_observer_replays_the_loops_fault_estimates(tmp_path):
    """The JSON's update (eq 33) run on a rollout's input and measurement gives the estimates the loop used."""
    observer = _round_trip(tmp_path)["observer"]
    faults = FaultSchedule(
        [FaultSpec(target="T", onset=0.5, beta=-1.0), FaultSpec(target="tau_psi", onset=1.0, beta=0.01)]
    )
    config = SimulationConfig(duration=2.0, faults=faults, observer_channels=DEFAULT_OBSERVER_CHANNELS)
    rollout = simulate(config)
    assert rollout.terminated is None and list(rollout.channels) == observer["fault_channels"]
    Phi, Gamma, L = (_value(observer[k]) for k in ("Phi", "Gamma", "L_bar"))
    u_trim, xi = _value(observer["u_trim"]), _value(observer["x0"])
    n_o = Phi.shape[0] - len(observer["fault_channels"])
    replay = []
    for u, y in zip(rollout.u, rollout.y_meas[:, :4], strict=True):
        replay.append(xi[n_o:])
        xi = Phi @ xi + Gamma @ (u - u_trim) + L @ y
    replay = np.array(replay)
    assert np.max(np.abs(replay - rollout.f_hat)) < 1e-9
    assert np.max(np.abs(rollout.f_hat[-1] - [-1.0, 0, 0, 0.01])) < 0.05  # the estimates do track the faults


def test_plus_airframes_export_as_their_presets(tmp_path):
    by_preset = controller_gains(preset="luukkonen")
    by_airframe = controller_gains(airframe="luukkonen")
    for section in ("pid", "feedback_linearization", "observer"):
        assert by_airframe[section] == by_preset[section]
    assert by_airframe["allocation"]["matches_airframe_effectiveness"] is True
    assert by_airframe["vehicle"]["plus_quad"] is True


@pytest.mark.parametrize("name", ["firefly", "crazyflie2x", "hummingbird"])
def test_other_airframes_export_what_is_defined_for_them(tmp_path, name):
    gains = _round_trip(tmp_path, airframe=name)
    frame = Airframe.preset(name)
    assert gains["vehicle"]["plus_quad"] is False and gains["vehicle"]["not_plus_because"]
    assert set(gains["absent"]) == {"observer", "pid.output_min", "pid.output_max"}
    assert "observer" not in gains and "output_max" not in gains["pid"]
    B, P = _value(gains["allocation"]["matrix"]), _value(gains["allocation"]["inverse"])
    assert np.array_equal(B, frame.effectiveness())
    assert np.allclose(B @ P, np.eye(4), atol=1e-9)
    assert np.allclose(P, np.linalg.pinv(frame.effectiveness()), atol=1e-12)
    assert np.allclose(B @ _value(gains["allocation"]["hover_thrusts"]), [frame.mass * frame.g, 0, 0, 0], atol=1e-9)
    assert np.array_equal(_value(gains["allocation"]["thrust_max"]), frame.thrust_max)
    inertia = np.diag(frame.inertia_matrix)
    damping = [frame.linear_drag[2] / frame.mass, *(frame.rotational_drag / inertia)]
    expected = np.array([design_pid(d, DEFAULT_BANDWIDTH[a], 0.01) for a, d in zip(AXES, damping, strict=True)])
    assert np.array_equal(np.column_stack([_value(gains["pid"][k]) for k in ("kp", "ki", "kd")]), expected)
    assert np.array_equal(_value(gains["feedback_linearization"]["inertia"]), inertia)


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on this machine")
@pytest.mark.parametrize("kwargs", [{"preset": "paper"}, {"airframe": "firefly"}])
def test_c_header_compiles_to_the_json_values(tmp_path, kwargs):
    gains = _round_trip(tmp_path, **kwargs)
    printed = ["QUADSIM_CONTROL_DT", "QUADSIM_PID_KP[3]", "QUADSIM_PID_KD[0]",
               "QUADSIM_FEEDBACK_LINEARIZATION_INERTIA[2]", "QUADSIM_ALLOCATION_MATRIX[3][1]",
               "QUADSIM_ALLOCATION_INVERSE[1][2]"]  # fmt: skip
    expected = [_value(gains["control_dt"]), _value(gains["pid"]["kp"])[3], _value(gains["pid"]["kd"])[0],
                _value(gains["feedback_linearization"]["inertia"])[2], _value(gains["allocation"]["matrix"])[3, 1],
                _value(gains["allocation"]["inverse"])[1, 2]]  # fmt: skip
    if "observer" in gains:
        printed.append("QUADSIM_OBSERVER_L_BAR[11][3]")
        expected.append(_value(gains["observer"]["L_bar"])[11, 3])
    body = "".join(f'    printf("%.17g\\n", {name});\n' for name in printed)
    source = tmp_path / "probe.c"
    source.write_text(f'#include <stdio.h>\n#include "quadsim_gains.h"\nint main(void) {{\n{body}    return 0;\n}}\n')
    binary = tmp_path / "probe"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-I", str(tmp_path), "-o",
                    str(binary), str(source)], check=True, capture_output=True)  # fmt: skip
    values = [float(line) for line in subprocess.run([str(binary)], check=True, capture_output=True,
                                                      text=True).stdout.split()]  # fmt: skip
    assert values == [float(v) for v in expected]


def test_gains_command_writes_json_and_header(tmp_path, capsys):
    assert gains_main(["--airframe", "firefly", "--out", str(tmp_path)]) == 0
    assert "absent: pid.output_min, pid.output_max, observer" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["quadsim_gains.h", "quadsim_gains.json"]
    gains = json.loads((tmp_path / "quadsim_gains.json").read_text())
    assert gains["vehicle"]["airframe"] == "firefly"
    header = (tmp_path / "quadsim_gains.h").read_text()
    assert "observer: absent" in header and "static const double QUADSIM_ALLOCATION_MATRIX[4][6]" in header


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"control_dt": 0.0}, "control_dt must be a finite number > 0"),
        ({"control_dt": float("nan")}, "control_dt must be a finite number > 0"),
        ({"control_dt": -0.01}, "control_dt must be a finite number > 0"),
        ({"preset": "nope"}, "preset must be one of"),
        ({"preset": "paper", "airframe": "paper"}, "not both"),
        ({"airframe": "nope"}, "airframe must be a preset"),
        ({"observer_method": "kalman"}, "observer_method must be 'place' or 'lqr'"),
        ({"observer_channels": ("T", "wobble")}, "observer_channels"),
        ({"observer_channels": ("rotor1",)}, "observer_channels must be actuator or sensor"),
        ({"observer_channels": ("psi",)}, "cannot be estimated"),
    ],
)
def test_bad_gains_input_names_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        controller_gains(**kwargs)


def test_an_airframe_policy_metadata_describes_its_vehicle(exported):
    """A policy trained with --airframe (its JSON says which): the metadata's action map is that vehicle's, the
    collective about its m g between its rotors' summed limits and its inertia."""
    meta = read_metadata(exported["hover_cf2x_ppo"])
    frame = Airframe.preset("crazyflie2x")
    scaling = meta["action_scaling"]
    assert scaling["mode"] == "thrust_rates" and scaling["vehicle"] == "airframe crazyflie2x"
    assert scaling["T_h"] == pytest.approx(frame.mass * frame.g)
    assert scaling["T_max"] == pytest.approx(float(frame.thrust_max.sum()))
    body = frame.rigid_body()
    assert scaling["inertia_J"] == pytest.approx([body.Ixx, body.Iyy, body.Izz])
