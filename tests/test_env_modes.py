"""Action modes, observation modes, tasks and the registered ids of the QuadFault envs (issue: learning beyond one
axis): each mode's physics against its formula, each observation part against the plant, each task's targets,
reward and success, the ids through both env checkers and their vector envs env for env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import quadsim  # noqa: F401  (registers the ids)
from quadsim.envs import ENV_IDS
from quadsim.envs.action_modes import RATE_GAIN, RATE_LIMIT, hover_map
from quadsim.envs.quad_fault import QuadFaultEnv
from quadsim.envs.sb3_vec_env import QuadFaultVecEnv
from quadsim.envs.tasks import TaskTargets
from quadsim.faults import FaultSchedule, FaultSpec, RotorFaultDistribution
from quadsim.physics.params import QuadParams

P = QuadParams.preset("paper")
WHOLE = ("virtual_accel", "thrust_rates", "rotors")


def _run(env, action, steps):
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
        if terminated or truncated:
            break
    return obs, reward, terminated, truncated, info


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_registered_ids_pass_both_checkers(env_id):
    env = gym.make(f"quadsim:{env_id}")
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)
    for key, value in ENV_IDS[env_id].items():  # the id's defaults reach the task
        task = env.unwrapped.task
        seen = {"action": task.action_mode.name, "task": task.task_name, "observation": task.observation}
        if key in seen and not (key == "observation" and value == "paper"):
            assert seen[key] == value


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_vector_env_k_equals_the_single_env(env_id):
    """Env k of the id's native vector env flies as a single env reset with seed s + k (random actions, through
    episode ends)."""
    n, k, steps = 3, 2, 40
    kwargs = {"episode_steps": 15}
    venv = gym.make_vec(f"quadsim:{env_id}", num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode="SameStep", **kwargs)  # fmt: skip
    single = gym.make(f"quadsim:{env_id}", **kwargs).unwrapped
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, size=(steps, n, *venv.single_action_space.shape)).astype(np.float32)
    obs_v, _ = venv.reset(seed=10)
    obs_s, _ = single.reset(seed=10 + k)
    np.testing.assert_array_equal(obs_v[k], obs_s)
    for t in range(steps):
        obs_v, rew_v, term_v, trunc_v, info_v = venv.step(actions[t])
        obs_s, rew_s, term_s, trunc_s, _info_s = single.step(actions[t, k])
        assert (rew_v[k], term_v[k], trunc_v[k]) == (rew_s, term_s, trunc_s)
        if term_s or trunc_s:
            np.testing.assert_array_equal(info_v["final_obs"][k], obs_s)
            obs_s, _ = single.reset()
        np.testing.assert_array_equal(obs_v[k], obs_s)
    venv.close()


@pytest.mark.parametrize("action", WHOLE)
def test_zero_action_hovers(action):
    """a = 0 is hover in every whole-vehicle mode: no fault, no wind, the vehicle stays at its start."""
    env = QuadFaultEnv(action=action, task="hover", observation="state", agent_dt=0.01, episode_steps=200,
                       target_range=1e-6)  # fmt: skip
    env.reset(seed=0)
    start = env.loop.plant.position.copy()
    _obs, _, terminated, truncated, info = _run(env, np.zeros(4), 200)
    assert truncated and not terminated and info["is_success"]
    np.testing.assert_allclose(env.loop.plant.position, start, atol=1e-9)
    np.testing.assert_allclose(env.loop.plant.body_rates, 0.0, atol=1e-9)


def test_rotor_mode_commands_the_rotor_thrusts():
    """action="rotors": the plant's rotor thrusts are the mapped action (through eq 8 and its inverse), and a rotor
    loss of effectiveness scales its rotor."""
    env = QuadFaultEnv(action="rotors", task="hover", observation="state", agent_dt=0.01, ftc=False)
    env.reset(seed=0)
    a = np.array([0.2, -0.1, 0.05, 0.3])
    env.step(a.astype(np.float32))
    want = hover_map(a.astype(np.float32).astype(float), P.hover_thrust / 4, P.thrust_min, P.thrust_max)
    np.testing.assert_allclose(env.loop.plant.thrusts[0], want, rtol=1e-12, atol=1e-12)
    assert hover_map(np.array([1.0]), 1.0, 0.0, 3.0)[0] == 3.0 and hover_map(np.array([-1.0]), 1.0, 0.0, 3.0)[0] == 0

    lossy = FaultSchedule((FaultSpec(target="rotor2", kind="loss_of_effectiveness", effectiveness=0.7),))
    env = QuadFaultEnv(action="rotors", task="hover", observation="state", agent_dt=0.01, ftc=False, faults=lossy)
    env.reset(seed=0)
    env.step(a.astype(np.float32))
    np.testing.assert_allclose(env.loop.plant.thrusts[0], want * [1, 0.7, 1, 1], rtol=1e-12, atol=1e-12)


def test_thrust_rates_tracks_a_body_rate_set_point():
    """action="thrust_rates": the inner loop makes omega_dot = K (omega* - omega): a first-order response of time
    constant 1/K to a roll-rate step, on the MuJoCo plant (rotor drag and gyroscopic terms as modelled)."""
    env = QuadFaultEnv(action="thrust_rates", task="hover", observation="state", agent_dt=0.01, observer=False,
                       ftc=False)  # fmt: skip
    env.reset(seed=0)
    a = np.array([0.0, 0.25, 0.0, 0.0], dtype=np.float32)  # 1 rad/s of roll rate
    target = 0.25 * RATE_LIMIT[0]
    rates = []
    for _ in range(30):
        env.step(a)
        rates.append(env.loop.plant.body_rates[0, 0])
    tau = 1.0 / RATE_GAIN
    t = 0.01 * np.arange(1, 31)
    first_order = target * (1 - np.exp(-t / tau))
    assert abs(rates[-1] - target) < 0.02 * target
    assert np.max(np.abs(np.array(rates) - first_order)) < 0.1 * target
    assert np.all(np.abs(env.loop.plant.body_rates[0, 1:]) < 0.02)


def test_state_observation_is_the_plant_state():
    env = QuadFaultEnv(action="thrust_rates", task="trajectory", observation="state", agent_dt=0.02,
                       observe_fault_estimates=True, observe_last_action=True)  # fmt: skip
    env.reset(seed=1)
    a = np.array([0.1, 0.05, -0.05, 0.02], dtype=np.float32)
    obs, *_ = _run(env, a, 5)
    task, plant = env.task, env.loop.plant
    part = {name: obs[cols] for name, cols in task.layout.slices.items()}
    np.testing.assert_allclose(part["position"], plant.position[0] - plant.home[0], atol=1e-6)
    np.testing.assert_allclose(part["velocity"], plant.velocity[0], atol=1e-6)
    np.testing.assert_allclose(part["attitude"], plant.quat[0], atol=1e-6)
    np.testing.assert_allclose(part["body_rates"], plant.body_rates[0], atol=1e-6)
    p_star, v_star, _ = task.targets.at(env.loop.t)
    np.testing.assert_allclose(part["position_error"], p_star[0] - plant.position[0], atol=1e-6)
    np.testing.assert_allclose(part["velocity_error"], v_star[0] - plant.velocity[0], atol=1e-6)
    np.testing.assert_allclose(part["fault_estimates"], env.loop.f_hat[0, :4], atol=1e-5)
    np.testing.assert_array_equal(part["last_action"], a)
    matrix = QuadFaultEnv(action="rotors", task="hover", observation="state", attitude="matrix")
    obs, _ = matrix.reset(seed=0)
    rows = obs[matrix.task.layout.slices["attitude"]].reshape(3, 3)
    np.testing.assert_allclose(rows @ rows.T, np.eye(3), atol=1e-6)


def test_sensors_observation_is_what_the_controllers_see():
    noise = (0.02, 0.002, 0.002, 0.004)
    env = QuadFaultEnv(action="virtual_accel", task="hover", observation="sensors", sensor_noise_std=noise,
                       sensors=("z", "phi", "theta", "psi", "x", "y"))  # fmt: skip
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.zeros(4, dtype=np.float32))
    y_c = env.loop.controller_view()[0]
    cols = env.task.layout.slices
    np.testing.assert_allclose(obs[cols["outputs"]], y_c[:6], atol=1e-6)
    np.testing.assert_allclose(obs[cols["gyro"]], env.loop.plant.body_rates[0], atol=1e-6)
    assert obs[cols["output_error"]].shape == (6,)


def test_trajectory_targets():
    home = np.array([[0.0, 0.0, 1.0], [1.0, 2.0, 1.0]])
    fig8 = TaskTargets("trajectory", home, target_range=0.5, period=20.0, trajectory="figure8")
    t = np.array([5.0, 5.0])
    p, _v, _psi = fig8.at(t)
    np.testing.assert_allclose(p[0], [0.5, 0.0, 1.0], atol=1e-12)  # a quarter period: x at its amplitude
    np.testing.assert_allclose(p[1] - p[0], [1.0, 2.0, 0.0])
    rand = TaskTargets("trajectory", home, target_range=0.5, period=20.0, trajectory="random")
    rand.reset(0, np.random.default_rng(4))
    rand.reset(1, np.random.default_rng(4))
    times = np.linspace(0, 60, 3001)
    path = np.array([rand.at(np.array([s, s]))[0] for s in times])
    np.testing.assert_allclose(path[:, 0] - home[0], path[:, 1] - home[1], atol=1e-12)  # same seed, same path
    np.testing.assert_allclose(path[0, 0], home[0])  # starts at the start
    assert np.all(np.abs(path[:, 0] - home[0]) <= np.array([0.5, 0.5, 0.25]) + 1e-12)
    for traj in (fig8, rand):  # v* is the derivative of p*
        h = 1e-6
        for s in (0.3, 7.0):
            dp = (traj.at(np.array([s + h, s + h]))[0] - traj.at(np.array([s - h, s - h]))[0]) / (2 * h)
            np.testing.assert_allclose(traj.at(np.array([s, s]))[1], dp, atol=1e-6)


def test_position_reward_terms_and_success():
    env = QuadFaultEnv(action="thrust_rates", task="hover", observation="state", agent_dt=0.02, episode_steps=50)
    env.reset(seed=2)
    target = env.task.targets.at(env.loop.t)[0][0]
    _obs, reward, _, truncated, info = _run(env, np.zeros(4), 50)
    assert truncated and reward == pytest.approx(sum(info["reward_terms"].values()))
    assert set(info["reward_terms"]) == {"alive", "position", "velocity", "rates", "action"}
    assert 0.2 <= reward <= 2.0
    distance = np.linalg.norm(target - env.loop.plant.position[0])
    assert info["error"] == pytest.approx(distance) and distance > env.task.success_band
    assert not info["is_success"]  # hovering at the start is not at a target 0.5 m away


def test_fault_recovery_draws_rotor_faults_per_episode():
    env = QuadFaultEnv(action="rotors", task="fault_recovery", observation="state", agent_dt=0.01, episode_steps=20)
    names = set()
    for seed in range(4):
        env.reset(seed=seed)
        schedule = env.loop.schedules[0]
        (spec,) = schedule.faults
        assert spec.target.value.startswith("rotor") and 0.6 <= spec.effectiveness <= 1.0
        assert 1.0 <= spec.onset <= 3.0
        names.add(spec.target.value)
    assert len(names) > 1
    with pytest.raises(ValueError, match="effectiveness"):
        RotorFaultDistribution(effectiveness=(0.5, 1.5))
    with pytest.raises(ValueError, match="rotors"):
        RotorFaultDistribution(rotors=("rotor5",))


def test_svec_env_reports_success():
    venv = QuadFaultVecEnv(2, **ENV_IDS["QuadFaultHover-v0"] | {"episode_steps": 3, "target_range": 1e-6})
    venv.seed(0)
    venv.reset()
    for _ in range(3):
        _, _, done, infos = venv.step(np.zeros((2, 4), dtype=np.float32))
    assert done.all() and all(info["is_success"] for info in infos)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"action": "axis", "task": "hover"}, "task 'hover' needs an action"),
        ({"action": "rotors", "task": "hover"}, "observation 'measurement'"),
        ({"action": "rotors", "task": "hover", "observation": "state", "reward": "paper"}, "reward must be one of"),
        ({"action": "rotors", "observation": "estimate"}, "estimate"),
        ({"action": "jets"}, "action must be one of"),
        ({"task": "loop"}, "task must be one of"),
        ({"observation": "pixels"}, "observation must be one of"),
        ({"action": "rotors", "task": "hover", "observation": "state", "attitude": "euler"}, "attitude"),
        ({"action": "rotors", "task": "trajectory", "observation": "state", "trajectory": "spiral"}, "trajectory"),
        ({"target_range": 0.0}, "target_range"),
        ({"period": -1.0}, "period"),
        ({"success_band": float("nan")}, "success_band"),
        ({"observe_last_action": 1}, "observe_last_action"),
    ],
)
def test_bad_mode_keywords_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        QuadFaultEnv(**kwargs)
    with pytest.raises(TypeError, match="unexpected keyword"):
        QuadFaultEnv(actions="rotors")


def test_action_shape_errors_name_the_shape():
    env = QuadFaultEnv(action="rotors", task="hover", observation="state")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        env.step(np.zeros(1, dtype=np.float32))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0, 0, np.nan, 0], dtype=np.float32))
