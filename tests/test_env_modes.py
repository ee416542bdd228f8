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


#: The table of registered ids (docs/reference/envs.md, "Beyond one axis"), written out: action mode and size,
#: observation and size, task, default faults, observer / FTC, agent step (s) and episode (s, and so agent steps).
README_IDS = {
    "QuadFault-v0": {
        "action": "axis", "action_shape": (1,), "axis": "psi", "observation": "measurement", "obs_shape": (3,),
        "task": "setpoint", "faults": None, "observer": True, "ftc": True, "agent_dt": 0.1, "episode_s": 100.0,
    },
    "QuadFaultHover-v0": {
        "action": "thrust_rates", "action_shape": (4,), "observation": "state", "obs_shape": (22,), "task": "hover",
        "target_range": 0.5, "faults": None, "observer": True, "ftc": True, "agent_dt": 0.02, "episode_s": 5.0,
    },
    "QuadFaultRotors-v0": {
        "action": "rotors", "action_shape": (4,), "observation": "state", "obs_shape": (26,), "fault_estimates": True,
        "task": "fault_recovery", "faults": "one rotor, 0-40 %, 1-3 s", "observer": True, "ftc": False,
        "agent_dt": 0.01, "episode_s": 5.0,
    },
    "QuadFaultTrack-v0": {
        "action": "thrust_rates", "action_shape": (4,), "observation": "state", "obs_shape": (22,),
        "task": "trajectory", "trajectory": "figure8", "target_range": 0.5, "period": 20.0, "faults": None,
        "observer": True, "ftc": True, "agent_dt": 0.02, "episode_s": 20.0,
    },
}  # fmt: skip


def test_every_registered_id_is_in_the_readme_table():
    assert set(ENV_IDS) == set(README_IDS)
    assert all(env_id in gym.registry for env_id in README_IDS)


@pytest.mark.parametrize("env_id", sorted(README_IDS))
def test_registered_ids_have_the_readme_defaults(env_id):
    """What ``gym.make(id)`` builds, against the docs' table (not against ENV_IDS, which registers them)."""
    want = README_IDS[env_id]
    env = gym.make(f"quadsim:{env_id}").unwrapped
    task, config = env.task, env.loop.configs[0]
    assert env.action_space.shape == want["action_shape"] and task.action_mode.name == want["action"]
    assert env.observation_space.shape == want["obs_shape"] and task.observation == want["observation"]
    assert ("fault_estimates" in task.layout.names) == want.get("fault_estimates", False)
    assert task.task_name == want["task"]
    assert (config.observer, config.ftc) == (want["observer"], want["ftc"])
    assert env.agent_dt == want["agent_dt"]
    assert env.episode_steps == round(want["episode_s"] / want["agent_dt"])
    if "axis" in want:
        assert env.axis == want["axis"]
    for key in ("target_range", "trajectory"):
        if key in want:
            assert getattr(task.targets, key) == want[key]
    if "period" in want:
        assert 2 * np.pi / task.targets.w == pytest.approx(want["period"])
    if want["faults"] is None:
        assert task.fault_source is None
    else:  # one rotor losing 0-40 % of its effectiveness at 1-3 s
        assert task.fault_source == RotorFaultDistribution(
            rotors=("rotor1", "rotor2", "rotor3", "rotor4"), probability=1.0, max_faults=1, effectiveness=(0.6, 1.0),
            onset=(1.0, 3.0),
        )  # fmt: skip


#: Rotor faults drawn per episode that act inside the short episodes below (0.15 to 1.5 s), and their healthy twin:
#: the same draws (the same generator calls) at effectiveness 1, so that everything else about the flight is equal.
EARLY_ROTOR_FAULT = RotorFaultDistribution(effectiveness=(0.6, 0.8), onset=(0.0, 0.05))
HEALTHY_TWIN = RotorFaultDistribution(effectiveness=(1.0, 1.0), onset=(0.0, 0.05))


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_vector_env_k_equals_the_single_env(env_id):
    """Env k of the id's native vector env flies as a single env reset with seed s + k (random actions, through
    episode ends), with a rotor fault drawn per episode that acts inside every episode: the single env's flight
    differs from its healthy twin's (the same draws at effectiveness 1), so the fault is part of what is compared."""
    n, k, steps = 3, 2, 40
    kwargs = {"episode_steps": 15, "faults": EARLY_ROTOR_FAULT}
    venv = gym.make_vec(f"quadsim:{env_id}", num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode="SameStep", **kwargs)  # fmt: skip
    single = gym.make(f"quadsim:{env_id}", **kwargs).unwrapped
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, size=(steps, n, *venv.single_action_space.shape)).astype(np.float32)
    obs_v, _ = venv.reset(seed=10)
    obs_s, _ = single.reset(seed=10 + k)
    np.testing.assert_array_equal(obs_v[k], obs_s)
    twin = gym.make(f"quadsim:{env_id}", **kwargs | {"faults": HEALTHY_TWIN}).unwrapped
    twin.reset(seed=10 + k)
    twin_flying, fault_changed_the_flight = True, False
    for t in range(steps):
        obs_v, rew_v, term_v, trunc_v, info_v = venv.step(actions[t])
        obs_s, rew_s, term_s, trunc_s, _info_s = single.step(actions[t, k])
        assert (rew_v[k], term_v[k], trunc_v[k]) == (rew_s, term_s, trunc_s)
        if twin_flying:  # the first episode, flown again without the fault
            obs_h, _, term_h, trunc_h, _ = twin.step(actions[t, k])
            fault_changed_the_flight |= not np.array_equal(obs_s, obs_h)
            twin_flying = not (term_h or trunc_h or term_s or trunc_s)
        if term_s or trunc_s:
            np.testing.assert_array_equal(info_v["final_obs"][k], obs_s)
            (fault,) = single.loop.schedules[0].faults
            assert fault.onset < 15 * single.agent_dt and fault.effectiveness <= 0.8  # acted within the episode
            obs_s, _ = single.reset()
        np.testing.assert_array_equal(obs_v[k], obs_s)
    assert fault_changed_the_flight, "the rotor fault did not change the flight within the compared window"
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


@pytest.mark.parametrize(
    ("observation", "part"),
    [
        ("sensors", "outputs"),
        ("paper", "axis"),
    ],
)  # fmt: skip
def test_observation_clipped_reports_a_value_past_its_bound(observation, part):
    """A z sensor biased by 60 m from 0.05 s on puts the measured height past its 50-m bound: the observation holds
    the bound, stays in its space, and ``info["observation_clipped"]`` is set from then on, not before."""
    bias = FaultSchedule((FaultSpec(target="z", kind="bias_gain", onset=0.05, beta=60.0),))
    if observation == "sensors":
        env = QuadFaultEnv(action="virtual_accel", task="hover", observation="sensors", agent_dt=0.02, faults=bias,
                           observer=False, ftc=False)  # fmt: skip
        a = np.zeros(4, dtype=np.float32)
    else:
        env = QuadFaultEnv(axis="z", agent_dt=0.02, faults=bias, observer=False, ftc=False)
        a = np.zeros(1, dtype=np.float32)
    env.reset(seed=0)
    flags = []
    for _ in range(5):
        obs, _, terminated, _, info = env.step(a)
        assert env.observation_space.contains(obs) and not terminated
        flags.append(info["observation_clipped"])
    assert obs[env.task.layout.slices[part]][0] == 50.0  # the measured z, 61 m, held at its bound
    assert flags == [False, False, True, True, True]  # steps end at 0.02, 0.04 s (before the onset), 0.06 s, ...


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
    """fault_recovery off the axis mode draws one rotor fault per episode (docs/reference/envs.md: one rotor losing
    0-40 % of its effectiveness at 1-3 s): over 60 seeds every draw is one loss of effectiveness of one rotor in those
    ranges, the draws fill them (each rotor, losses near 0 and 40 %, onsets near 1 and 3 s), and they are seeded: the
    same seed draws the same fault, an unseeded reset the next one of the stream."""
    env = QuadFaultEnv(action="rotors", task="fault_recovery", observation="state", agent_dt=0.01, episode_steps=20)

    def draw(seed=None):
        env.reset(seed=seed)
        (spec,) = env.loop.schedules[0].faults
        return spec

    draws = [draw(seed) for seed in range(60)]
    for spec in draws:
        assert spec.kind.value == "loss_of_effectiveness" and spec.end is None
        assert 0.6 <= spec.effectiveness <= 1.0 and 1.0 <= spec.onset <= 3.0
    assert {spec.target.value for spec in draws} == {"rotor1", "rotor2", "rotor3", "rotor4"}
    effectiveness = [spec.effectiveness for spec in draws]
    onsets = [spec.onset for spec in draws]
    assert min(effectiveness) < 0.65 and max(effectiveness) > 0.95
    assert min(onsets) < 1.2 and max(onsets) > 2.8
    assert len(set(effectiveness)) == len(draws)  # a draw per episode, not one per env
    assert draw(7) == draws[7] and draw(3) == draws[3]  # seeded
    draw(7)
    second, third = draw(), draw()
    assert second != draws[7] and third != second  # each reset draws anew
    draw(7)
    assert draw() == second  # the unseeded resets continue the seeded stream
    with pytest.raises(ValueError, match="effectiveness"):
        RotorFaultDistribution(effectiveness=(0.5, 1.5))
    with pytest.raises(ValueError, match="rotors"):
        RotorFaultDistribution(rotors=("rotor5",))


@pytest.mark.parametrize("action", WHOLE)
@pytest.mark.parametrize(("channel", "beta"), [("T", -0.5), ("tau_phi", 0.002)])
def test_ftc_compensates_actuator_faults_in_whole_vehicle_modes(action, channel, beta):
    """The action modes' table: FTC's input side acts in every whole-vehicle mode. Holding a = 0 (hover, no feedback
    from the agent) under a bias on the thrust (-0.5 N) or the roll torque (2 mN m) from 0.5 s: with FTC the
    observer's estimate is subtracted from u and the vehicle stays within 0.2 m of its start; without, the thrust bias
    drops it to the floor and the torque bias rolls it away (at least 5 times farther). The observer estimates the
    fault in both."""
    fault = FaultSchedule((FaultSpec(target=channel, kind="bias_gain", onset=0.5, beta=beta),))
    drift, terminations = {}, {}
    for ftc in (True, False):
        env = QuadFaultEnv(action=action, task="hover", observation="state", agent_dt=0.02, episode_steps=150,
                           target_range=1e-6, faults=fault, ftc=ftc)  # fmt: skip
        env.reset(seed=0)
        start = env.loop.plant.position[0].copy()
        worst = 0.0
        for _ in range(150):
            _obs, _, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
            worst = max(worst, float(np.linalg.norm(env.loop.plant.position[0] - start)))
            if terminated or truncated:
                break
        drift[ftc], terminations[ftc] = worst, info["termination"]
        assert info["f_hat"][channel] == pytest.approx(beta, rel=1e-3)  # the observer acts with or without FTC
    assert terminations[True] is None and drift[True] < 0.2
    assert drift[False] > 5 * drift[True]
    if channel == "T":
        assert terminations[False].startswith("crash")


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
