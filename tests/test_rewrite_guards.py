"""Behaviours a rewrite of the loop or the env can break and nothing else checks (issue 13, item 6).

Fault timing inside the loop, a reused env replaying an episode exactly, the sensor noise really being there, and
the paths no other test takes: fly-away and non-finite terminations in the env, the dense reward, the integral's
clipping, FaultDistribution's probability and fault count, rotor faults (stuck included) through ``simulate``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from quadsim.envs.quad_fault import QuadFaultEnv
from quadsim.faults import FaultSchedule, FaultSpec
from quadsim.faults.sampling import PAPER_BETA, FaultDistribution
from quadsim.physics.mixer import Mixer
from quadsim.physics.params import QuadParams
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD
from quadsim.simulation.scenario import parse_scenario

from hypothesis_profiles import examples

DT = 0.01
TOL = 1e-9  # FaultSpec's time tolerance
PAPER = QuadParams.preset("paper")
MIXER = Mixer(PAPER)


def expected_periods(onset: float, end: float | None, periods: int) -> np.ndarray:
    """Indices k of the periods t_k = k dt a fault [onset, end) acts in: the first at or after the onset, the last
    before the end."""
    t = np.arange(periods) * DT
    active = t >= onset - TOL
    if end is not None:
        active &= t < end - TOL
    return np.flatnonzero(active)


# ---------------------------------------------------------------------- fault timing inside the loop
def rotor_fault_signal(rollout) -> np.ndarray:
    """(K, 4) what the rotor faults changed: the thrusts sent to MuJoCo minus the mixer's thrusts for the applied u
    (clipped at the rotor limits), zero where no rotor fault acts."""
    return rollout.thrusts - MIXER.mix(rollout.u_applied).thrusts


#: Per channel group: a fault, the rollout signals it needs and the (K,) signal that is non-zero exactly while it acts.
def timing_cases(onset: float, end: float | None):
    loe = FaultSpec(target="rotor3", kind="loss_of_effectiveness", onset=onset, end=end, effectiveness=0.9)
    stuck = FaultSpec(target="rotor1", kind="stuck", onset=onset, end=end, value=1.0)
    rotor = ("thrusts", "u_applied")
    return {
        "actuator": (FaultSpec(target="tau_theta", onset=onset, end=end, beta=0.01), ("f_actuator",),
                     lambda r: r.f_actuator[:, 2]),
        "sensor": (FaultSpec(target="phi", onset=onset, end=end, beta=0.002), ("f_sensor",),
                   lambda r: r.f_sensor[:, 1]),
        "rotor": (loe, rotor, lambda r: rotor_fault_signal(r)[:, 2]),
        "rotor stuck": (stuck, rotor, lambda r: rotor_fault_signal(r)[:, 0]),
    }  # fmt: skip


@settings(max_examples=examples(8))
@given(
    onset_periods=st.integers(1, 60),
    offset=st.sampled_from([0.0, 0.3, 0.999]),  # on a period boundary, inside a period, just before the next
    length=st.one_of(st.none(), st.floats(0.013, 0.5)),
)
@example(onset_periods=29, offset=0.0, length=0.07)  # 29 * 0.01 = 0.29000000000000004: a boundary in float
@example(onset_periods=1, offset=0.999, length=0.01)  # a fault shorter than a period, not on a boundary
def test_first_and_last_faulty_period_in_the_loop(onset_periods: int, offset: float, length: float | None) -> None:
    """For actuator, sensor and rotor channels (rotor stuck included), the signal the fault changes is non-zero in
    exactly the periods t_k with onset <= t_k < end: the first at or after the onset, the last before the end."""
    onset = (onset_periods + offset) * DT
    end = None if length is None else onset + length
    periods = 100
    for group, (spec, record, signal) in timing_cases(onset, end).items():
        # no observer: the fault's signal must not be blurred by a compensation
        config = SimulationConfig(duration=periods * DT, faults=FaultSchedule([spec]), observer=False, ftc=False)
        rollout = simulate(config, record=("t", *record))
        faulty = np.flatnonzero(np.abs(signal(rollout)) > 1e-12)
        np.testing.assert_array_equal(faulty, expected_periods(onset, end, periods), err_msg=group)


@pytest.mark.parametrize("shift", [0.0, 0.25, -0.3])
def test_scenario_fault_list_with_time_shift(shift: float) -> None:
    """A scenario's [faults] list is shifted by time_shift: the first faulty period is the first at or after
    onset + shift, the last the last before end + shift, for each fault of the list."""
    data = {
        "timing": {"duration": 1.2},
        "observer": {"enabled": False},
        "ftc": {"enabled": False},
        "faults": {
            "time_shift": shift,
            "list": [
                {"target": "T", "onset": 0.405, "end": 0.755, "beta": 0.1},
                {"target": "psi", "onset": 0.6, "beta": 0.01},
            ],
        },
    }
    scenario = parse_scenario(data)
    rollout = simulate(scenario.config, scenario.reference(), record=("f_actuator", "f_sensor"))
    periods = len(rollout.f_actuator)
    np.testing.assert_array_equal(
        np.flatnonzero(rollout.f_actuator[:, 0] != 0), expected_periods(0.405 + shift, 0.755 + shift, periods)
    )
    np.testing.assert_array_equal(
        np.flatnonzero(rollout.f_sensor[:, 3] != 0), expected_periods(0.6 + shift, None, periods)
    )


def test_rotor_off_and_stuck_through_simulate() -> None:
    """Rotor faults in a whole simulate() run: rotor 2 off and rotor 4 stuck at the thrust limit from 0.3 s; the
    thrusts sent to MuJoCo are 0 and thrust_max on those rotors from that period on, and the vehicle is lost."""
    faults = FaultSchedule(
        [FaultSpec(target="rotor2", kind="rotor_off", onset=0.3),
         FaultSpec(target="rotor4", kind="stuck", onset=0.3, value=PAPER.thrust_max)]
    )  # fmt: skip
    rollout = simulate(SimulationConfig(duration=5.0, faults=faults, fly_away=50.0))
    k = round(0.3 / DT)
    assert np.all(rollout.thrusts[:k, [1, 3]] > 0.5) and np.all(rollout.thrusts[:k, [1, 3]] < PAPER.thrust_max)
    np.testing.assert_array_equal(rollout.thrusts[k:, 1], 0.0)
    np.testing.assert_array_equal(rollout.thrusts[k:, 3], PAPER.thrust_max)
    assert rollout.terminated is not None  # one rotor off, the opposite one at full thrust: it flips or crashes


# ---------------------------------------------------------------------- a reused env
def episode(env: QuadFaultEnv, seed: int, steps: int = 25) -> np.ndarray:
    """Observations, rewards and fault signals of one episode with fixed actions."""
    obs, _ = env.reset(seed=seed)
    rows = [np.r_[obs, 0.0, np.zeros(8)]]
    actions = np.sin(np.arange(steps) * 0.7).astype(np.float32)
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(np.array([a]))
        rows.append(np.r_[obs, reward, info["f_actuator"], list(info["f_hat"].values())])
        if terminated or truncated:
            break
    return np.array(rows)


ENV_KWARGS = {
    "faults": FaultDistribution(probability=1.0, onset=(0.3, 1.5)),
    "sensor_noise_std": DEFAULT_SENSOR_NOISE_STD,
    "wind": {"kind": "dryden", "wind_speed_6m": 3.0, "altitude": 1.0},
}


def test_reused_env_replays_an_episode_exactly() -> None:
    """Episode A, then B, then A again on one instance equals A on a fresh instance: faults (a distribution),
    sensor noise and Dryden wind all restart from the seed."""
    env = QuadFaultEnv(**ENV_KWARGS)
    a1 = episode(env, 11)
    b = episode(env, 12)
    a2 = episode(env, 11)
    fresh = episode(QuadFaultEnv(**ENV_KWARGS), 11)
    np.testing.assert_array_equal(a1, fresh)
    np.testing.assert_array_equal(a2, fresh)
    assert a1.shape != b.shape or not np.array_equal(a1, b)
    assert np.any(a1[:, 4:8] != 0)  # the faults really acted in the episode


# ---------------------------------------------------------------------- sensor noise is there
def test_sensor_noise_is_there_at_its_level_and_differs_by_seed() -> None:
    """With the default sensor noise y_meas - y_true has the configured standard deviation per channel (within
    5 standard errors of a sample std, 1/sqrt(2 n)); another seed draws other noise, the same seed the same."""
    config = SimulationConfig(duration=10.0, sensor_noise_std=DEFAULT_SENSOR_NOISE_STD, seed=1)
    a = simulate(config, record=("y_true", "y_meas"))
    noise = a.y_meas - a.y_true
    n = len(noise)
    np.testing.assert_allclose(noise.std(axis=0), DEFAULT_SENSOR_NOISE_STD, rtol=5 / math.sqrt(2 * n))
    assert np.all(np.abs(noise.mean(axis=0)) <= 5 * np.array(DEFAULT_SENSOR_NOISE_STD) / math.sqrt(n))
    b = simulate(SimulationConfig(duration=10.0, sensor_noise_std=DEFAULT_SENSOR_NOISE_STD, seed=2),
                 record=("y_true", "y_meas"))  # fmt: skip
    assert np.all(np.abs((b.y_meas - b.y_true) - noise) > 0)  # every sample differs
    same = simulate(config, record=("y_true", "y_meas"))
    np.testing.assert_array_equal(same.y_meas, a.y_meas)


# ---------------------------------------------------------------------- the env's untested paths
def test_fly_away_terminates_the_episode_with_finite_output() -> None:
    """Full climb on z (action +1 held) reaches the fly-away distance (50 m): terminated with the reason, a
    finite observation inside its space and a finite reward."""
    env = QuadFaultEnv(axis="z", episode_steps=2000)
    env.reset(seed=0, options={"setpoint": 1.0})
    for _ in range(2000):
        obs, reward, terminated, truncated, info = env.step(np.array([1.0], dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated and info["termination"].startswith("fly-away")
    assert env.observation_space.contains(obs) and math.isfinite(reward)
    assert info["t"] < 2000 * 0.1
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0], dtype=np.float32))


def test_non_finite_state_terminates_with_finite_output() -> None:
    """A state gone non-finite (a NaN written into the plant's yaw rate) ends the episode as "non-finite state";
    nothing non-finite leaves the env: the observation is the last flown period's, inside its space."""
    env = QuadFaultEnv(episode_steps=10)
    env.reset(seed=0)
    env.step(np.array([0.2], dtype=np.float32))
    env.loop.plant.qvel[0, 5] = np.nan
    obs, reward, terminated, truncated, info = env.step(np.array([0.2], dtype=np.float32))
    assert terminated and not truncated
    assert info["termination"] == "non-finite state"
    assert env.observation_space.contains(obs) and math.isfinite(reward)
    assert info["error"] is None or math.isfinite(info["error"])
    assert all(np.all(np.isfinite(info[k])) for k in ("f_actuator", "f_sensor"))
    assert all(math.isfinite(v) for v in info["f_hat"].values())


def test_dense_reward_is_minus_abs_error_minus_action_cost() -> None:
    env = QuadFaultEnv(reward="dense", episode_steps=5)
    env.reset(seed=0, options={"setpoint": 0.4})
    for a in (0.5, -1.0, 2.0):  # 2.0 is clipped to 1 before it is costed
        _, reward, _, _, info = env.step(np.array([a], dtype=np.float32))
        clipped = float(np.clip(a, -1, 1))
        assert info["reward_terms"] == pytest.approx(
            {"tracking": -abs(info["error"]), "action": -0.01 * clipped**2, "termination": 0.0}
        )
        assert reward == pytest.approx(-abs(info["error"]) - 0.01 * clipped**2)
        assert info["action_clipped"] == (a != clipped)


def test_integral_is_clipped_at_its_limit_and_reported() -> None:
    """A set-point the agent never reaches (action 0 on psi: PID is off on the agent's axis) integrates e until the
    limit: the observed integral stops at integral_limit and info says so only from then on."""
    limit = 0.25  # e = 1 rad for 0.1 s per step: 0.1, 0.2, then clipped
    env = QuadFaultEnv(integral_limit=limit, episode_steps=50)
    env.reset(seed=0, options={"setpoint": 1.0})
    integrals, clipped = [], []
    for _ in range(10):
        obs, _, _, _, info = env.step(np.array([0.0], dtype=np.float32))
        integrals.append(obs[2])
        clipped.append(info["integral_clipped"])
    integrals = np.array(integrals)
    first = clipped.index(True)
    assert first >= 1 and not any(clipped[:first]) and all(clipped[first:])
    np.testing.assert_allclose(integrals[first:], limit, rtol=1e-6)
    assert np.all(integrals[:first] < limit)
    assert env.observation_space.contains(obs)


# ---------------------------------------------------------------------- FaultDistribution
def test_fault_distribution_probability_and_fault_count() -> None:
    """probability < 1: the share of faulty episodes is the probability (within 5 binomial standard errors); a
    faulty episode has 1..max_faults faults, each count drawn, on distinct allowed channels, with alpha, beta and
    onset in their ranges."""
    dist = FaultDistribution(channels=("T", "tau_psi", "tau_phi"), probability=0.3, max_faults=2,
                             alpha=(0.6, 0.9), beta_fraction=0.5, onset=(2.0, 3.0))  # fmt: skip
    rng = np.random.default_rng(0)
    draws = [dist.sample(rng) for _ in range(2000)]
    faulty = [s for s in draws if s.faults]
    share = len(faulty) / len(draws)
    assert abs(share - 0.3) <= 5 * math.sqrt(0.3 * 0.7 / len(draws)), share
    counts = {len(s.faults) for s in faulty}
    assert counts == {1, 2}
    for s in faulty:
        targets = [f.target.value for f in s.faults]
        assert len(set(targets)) == len(targets) and set(targets) <= {"T", "tau_psi", "tau_phi"}
        for f in s.faults:
            assert 0.6 <= f.alpha <= 0.9 and 2.0 <= f.onset <= 3.0
            assert abs(f.beta) <= 0.5 * PAPER_BETA[f.target.value]
    assert all(not s.faults for s in draws if s not in faulty)
    never = FaultDistribution(probability=0.0)
    assert not any(never.sample(rng).faults for _ in range(50))
