"""The QuadFault envs fly any airframe: ``airframe=`` (a preset name, an Airframe, a TOML path, a dict), the rotors
action with one entry per rotor, rotor faults drawn over the airframe's rotors, the vector env seeded as the single."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import quadsim  # noqa: F401  registers the envs
from quadsim.envs.quad_fault import QuadFaultEnv
from quadsim.faults import FaultSchedule
from quadsim.faults.sampling import RotorFaultDistribution
from quadsim.physics.airframe import AIRFRAME_PRESETS, Airframe
from quadsim.physics.params import QuadParams

NO_FAULTS = FaultSchedule(())


@pytest.mark.parametrize(
    ("env_id", "airframe"),
    [(env_id, name) for name in AIRFRAME_PRESETS for env_id in ("QuadFault-v0", "QuadFaultRotors-v0")]
    + [("QuadFaultHover-v0", "crazyflie2x")],
)
def test_every_preset_passes_both_checkers(env_id, airframe):
    """Every airframe preset through Gymnasium's and SB3's env checkers, on the paper's task and on the rotor-level
    action (one entry per rotor)."""
    env = gym.make(f"quadsim:{env_id}", airframe=airframe, episode_steps=20)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)
    assert env.unwrapped.task.airframe == Airframe.preset(airframe)
    if env_id == "QuadFaultRotors-v0":
        assert env.action_space.shape == (Airframe.preset(airframe).n_rotors,)


def test_crazyflie_yaw_task_scales_the_action_by_its_own_authority():
    """The yaw action's v_max is the airframe's (27 g, X layout), not the paper quad's."""
    paper = QuadFaultEnv()
    crazyflie = QuadFaultEnv(airframe="crazyflie2x")
    assert crazyflie.action_scale != paper.action_scale and crazyflie.action_scale > 0


def test_firefly_rotors_action_has_six_entries_and_zero_hovers():
    """QuadFaultRotors-v0 on the hexacopter: a (6,) action; a = 0 holds the start (1 s, no fault) to 1e-9 m with
    nothing saturated (measured 2e-15 m)."""
    env = gym.make("quadsim:QuadFaultRotors-v0", airframe="firefly", faults=NO_FAULTS)
    assert env.action_space.shape == (6,)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    start = env.unwrapped.loop.plant.qpos[0, :3].copy()
    for _ in range(100):
        obs, _, terminated, _, info = env.step(np.zeros(6, dtype=np.float32))
        assert not terminated and info["saturated_periods"] == 0
    assert np.abs(env.unwrapped.loop.plant.qpos[0, :3] - start).max() < 1e-9
    assert info["t"] == pytest.approx(1.0)


def test_firefly_rotor_thrust_up_climbs():
    """All six rotors above hover thrust (a = 0.2) lift the hexacopter."""
    env = QuadFaultEnv(action="rotors", task="hover", observation="state", agent_dt=0.01, airframe="firefly")
    env.reset(seed=0)
    z0 = env.loop.plant.qpos[0, 2]
    for _ in range(50):
        env.step(np.full(6, 0.2, dtype=np.float32))
    assert env.loop.plant.qpos[0, 2] > z0 + 0.05


def test_last_action_observation_follows_the_rotors():
    env = QuadFaultEnv(action="rotors", task="hover", observation="state", observe_last_action=True,
                       airframe="firefly")  # fmt: skip
    plain = QuadFaultEnv(action="rotors", task="hover", observation="state", observe_last_action=True)
    assert env.observation_space.shape[0] == plain.observation_space.shape[0] + 2


def test_rotor_faults_are_drawn_over_the_airframes_rotors():
    """fault_recovery's default distribution on the hexacopter draws rotor1..rotor6, each in turn."""
    env = gym.make("quadsim:QuadFaultRotors-v0", airframe="firefly")
    assert env.unwrapped.task.fault_source == RotorFaultDistribution.for_rotors(6)
    rng = np.random.default_rng(0)
    hexa = RotorFaultDistribution.for_rotors(6)
    drawn = {spec.target.value for _ in range(200) for spec in hexa.sample(rng).faults}
    assert drawn == {f"rotor{i}" for i in range(1, 7)}
    env.reset(seed=3)
    for _ in range(5):
        env.step(env.action_space.sample())


def test_rotor_fault_distribution_checks_its_rotors():
    """rotors lie within the vehicle's rotor1..rotorN (n_rotors, 4 by default)."""
    assert RotorFaultDistribution().rotors == ("rotor1", "rotor2", "rotor3", "rotor4")
    assert RotorFaultDistribution(n_rotors=6, rotors=("rotor6",)).rotors == ("rotor6",)
    for bad in (("rotor0",), ("rotor7",), ("rotor01",), ("rotor1", "rotor1"), (5,), ()):
        with pytest.raises(ValueError, match=r"RotorFaultDistribution.rotors .*rotor1..rotor6"):
            RotorFaultDistribution(n_rotors=6, rotors=bad)
    for bad in (0, 65, 4.0, True):
        with pytest.raises(ValueError, match=r"RotorFaultDistribution\.n_rotors"):
            RotorFaultDistribution(n_rotors=bad)


def test_vector_env_k_is_the_single_env_seeded_s_plus_k_on_an_airframe():
    """Env k of a batch of 3, seeded s, flies as the single env seeded s + k, bit for bit: the same fault draw,
    start and flight (the allocation's product is row by row, whatever the batch size)."""
    kwargs = {"airframe": "firefly", "episode_steps": 5}
    n, seed, k = 3, 21, 2
    vec = gym.make_vec("quadsim:QuadFaultRotors-v0", num_envs=n, vectorization_mode="vector_entry_point",
                       autoreset_mode="SameStep", **kwargs)  # fmt: skip
    single = gym.make("quadsim:QuadFaultRotors-v0", **kwargs)
    obs_v, _ = vec.reset(seed=seed)
    obs_s, _ = single.reset(seed=seed + k)
    np.testing.assert_array_equal(obs_v[k], obs_s)
    assert single.unwrapped.loop.schedules[0] == vec.task.loop.schedules[k]
    assert len({vec.task.fault_names[i] for i in range(n)}) == 1  # every env drew a rotor fault
    actions = np.random.default_rng(1).uniform(-0.3, 0.3, (4, n, 6)).astype(np.float32)
    for a in actions:
        obs_v, rew_v, term_v, _, _ = vec.step(a)
        obs_s, rew_s, term_s, _, _ = single.step(a[k])
        np.testing.assert_array_equal(obs_v[k], obs_s)
        assert rew_v[k] == rew_s and term_v[k] == term_s
    vec.close()


@pytest.mark.parametrize("spec", ["paper", {"preset": "paper"}])
def test_the_paper_airframe_is_the_default_env(spec):
    """airframe="paper" flies the default env's episode exactly (the plus quad's arithmetic)."""
    kwargs = {"action": "rotors", "task": "fault_recovery", "observation": "state", "agent_dt": 0.01}
    default, ours = QuadFaultEnv(**kwargs), QuadFaultEnv(airframe=spec, **kwargs)
    np.testing.assert_array_equal(default.reset(seed=4)[0], ours.reset(seed=4)[0])
    rng = np.random.default_rng(2)
    for _ in range(150):
        a = rng.uniform(-0.2, 0.2, 4).astype(np.float32)
        np.testing.assert_array_equal(default.step(a)[0], ours.step(a)[0])


def test_airframe_errors_name_the_keyword():
    with pytest.raises(ValueError, match="QuadFaultEnv: airframe"):
        QuadFaultEnv(airframe="no-such-frame")
    with pytest.raises(ValueError, match="QuadFaultEnv: give params"):
        QuadFaultEnv(airframe="firefly", params=QuadParams.preset("paper"))
