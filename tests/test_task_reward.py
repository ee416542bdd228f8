"""The rewards of the QuadFault tasks against their formulas, computed here from the state the env reports, and the
promise both make: ending an episode early (a crash, flip or fly-away) never raises its return.

Position tasks (``quadsim.envs.tasks``): 2 - tanh(|p* - p| / 0.5) - 0.5 tanh(|v* - v|) - 0.2 tanh(|omega| / 2)
- 0.1 mean(a^2). Set-point task (``quadsim.envs.axis_task``): ``paper`` 10 inside the band, else 1; ``dense``
-min(|e|, e_max) - 0.01 a^2, and on the step that ends the episode early -(N - k)(e_max + 0.01).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsim.envs.axis_task import OBSERVATION_BOUND
from quadsim.envs.quad_fault import QuadFaultEnv
from quadsim.envs.tasks import position_reward
from quadsim.faults import RotorFaultDistribution

TERMS = ("alive", "position", "velocity", "rates", "action")


def formula(position_error, velocity_error, body_rates, action) -> dict[str, float]:
    """The position tasks' reward terms (docs/reference/envs.md, "Beyond one axis"), written out independently of
    quadsim."""
    return {
        "alive": 2.0,
        "position": -math.tanh(float(np.linalg.norm(position_error)) / 0.5),
        "velocity": -0.5 * math.tanh(float(np.linalg.norm(velocity_error)) / 1.0),
        "rates": -0.2 * math.tanh(float(np.linalg.norm(body_rates)) / 2.0),
        "action": -0.1 * float(np.mean(np.square(action))),
    }


# ---------------------------------------------------------------------- position tasks
def test_position_reward_of_hand_computed_states():
    """|p* - p| = 0.5 m, |v* - v| = 1 m/s, |omega| = 2 rad/s: every tanh is tanh(1) = 0.76159; a = (1, 1, 0, 0)
    costs 0.1 x 0.5. At rest on the target: 2. Far off, fast, spinning, full actions: the floor of 0.2."""
    t1 = math.tanh(1.0)
    cases = [
        # position error (m), velocity error (m/s), body rates (rad/s), action -> expected terms
        (([0.3, 0.4, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 2.0], [1.0, 1.0, 0.0, 0.0]),
         {"alive": 2.0, "position": -t1, "velocity": -0.5 * t1, "rates": -0.2 * t1, "action": -0.05}),
        (([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]),
         {"alive": 2.0, "position": 0.0, "velocity": 0.0, "rates": 0.0, "action": 0.0}),
        (([0.0, -0.25, 0.0], [-0.6, 0.0, 0.8], [1.0, 0.0, 0.0], [0.5, -0.5, 0.5, -0.5]),
         {"alive": 2.0, "position": -math.tanh(0.5), "velocity": -0.5 * t1, "rates": -0.2 * math.tanh(0.5),
          "action": -0.025}),
        (([100.0, 0.0, 0.0], [0.0, 60.0, 0.0], [0.0, 0.0, 300.0], [1.0, -1.0, 1.0, -1.0]),
         {"alive": 2.0, "position": -1.0, "velocity": -0.5, "rates": -0.2, "action": -0.1}),
    ]  # fmt: skip
    for (p_err, v_err, rates, action), expected in cases:
        terms = position_reward(np.array([p_err]), np.array([v_err]), np.array([rates]), np.array([action]))
        assert set(terms) == set(TERMS)
        for name in TERMS:
            assert terms[name].shape == (1,)
            assert terms[name][0] == pytest.approx(expected[name], abs=1e-12), name
    assert 2.0 - 1.7 * t1 - 0.05 == pytest.approx(0.6553, abs=1e-4)  # case 1's reward
    total = sum(position_reward(*(np.array([c]) for c in cases[-1][0])).values())
    assert total[0] == pytest.approx(0.2, abs=1e-12)


@pytest.mark.parametrize(
    ("action", "task", "kwargs"),
    [
        ("thrust_rates", "hover", {"target_range": 0.6}),
        ("thrust_rates", "trajectory", {"target_range": 0.5, "period": 4.0}),  # v* != 0: v* - v, not v
        ("rotors", "fault_recovery", {"faults": RotorFaultDistribution(onset=(0.1, 0.2))}),
        ("virtual_accel", "hover", {"target_range": 0.6}),
    ],
)
def test_position_reward_is_the_formula_on_the_reported_state(action, task, kwargs):
    """Every step's reward and terms equal the formula on the errors and body rates of the ``state`` observation
    the step returns (p* - p, v* - v, omega: float32, so to 1e-6) and the step's clipped action, over a flight
    that visits errors and rates of the size the scales divide by."""
    env = QuadFaultEnv(action=action, task=task, observation="state", agent_dt=0.02, episode_steps=60, **kwargs)
    env.reset(seed=4)
    cols = env.task.layout.slices
    seen = {"position": [], "velocity": [], "rates": []}
    for k in range(60):
        if action == "rotors":  # each rotor's thrust about hover
            a = 0.2 * np.array([np.sin(k / 4), np.sin(k / 3), -np.cos(k / 5), 7.5 * (k == 30)], dtype=np.float32)
        else:
            a = np.array([0.3 * np.sin(k / 4), 0.5 * np.sin(k / 3), -0.5 * np.cos(k / 5), 1.5], dtype=np.float32)
        obs, reward, terminated, _truncated, info = env.step(a)
        p_err, v_err, rates = obs[cols["position_error"]], obs[cols["velocity_error"]], obs[cols["body_rates"]]
        want = formula(p_err, v_err, rates, np.clip(a, -1.0, 1.0))  # 1.5 is clipped to 1 before it is costed
        assert set(info["reward_terms"]) == set(TERMS)
        for name in TERMS:
            assert info["reward_terms"][name] == pytest.approx(want[name], abs=2e-6), (k, name)
        assert reward == pytest.approx(sum(want.values()), abs=1e-5)
        if task == "trajectory":
            _p_star, v_star, _ = env.task.targets.at(env.loop.t)
            np.testing.assert_allclose(v_err, v_star[0] - env.loop.plant.velocity[0], atol=1e-5)
        seen["position"].append(np.linalg.norm(p_err))
        seen["velocity"].append(np.linalg.norm(v_err))
        seen["rates"].append(np.linalg.norm(rates))
        assert not terminated
    # The flight exercised each term away from 0 and from its saturation (a scale off by 10 would show).
    assert 0.05 < max(seen["position"]) < 2.0
    assert max(seen["velocity"]) > 0.2
    assert max(seen["rates"]) > 0.5


@pytest.mark.parametrize("action", ["thrust_rates", "rotors", "virtual_accel"])
def test_a_crash_never_pays_on_the_position_tasks(action):
    """One policy family, a = (c, 0, 0, 0) held (c the collective thrust, or rotor 1's): c = -1 falls to the floor
    within a second, c = 0 hovers the whole episode 3 to 5 m from its target (the worst position term). The crash
    scores less, and every flying step's reward lies in [0.2, 2]."""
    returns = {}
    for c in (0.0, -1.0):
        env = QuadFaultEnv(action=action, task="hover", observation="state", agent_dt=0.02, episode_steps=150,
                           target_range=8.0)  # fmt: skip
        env.reset(seed=1)
        a = np.array([c, 0.0, 0.0, 0.0], dtype=np.float32)
        if action == "rotors":
            a = np.array([c, c, c, c], dtype=np.float32)
        total, steps = 0.0, 0
        for _ in range(150):
            _obs, reward, terminated, truncated, info = env.step(a)
            total, steps = total + reward, steps + 1
            if terminated or truncated:
                break
            assert 0.2 <= reward <= 2.0
        returns[c] = total
        if c == 0.0:
            assert truncated and not terminated and info["error"] > 1.0
        else:
            assert terminated and info["termination"].startswith("crash") and steps < 60
    assert returns[-1.0] < returns[0.0], returns


# ---------------------------------------------------------------------- the set-point task (QuadFault-v0)
def _episode(axis: str, setpoint: float, c: float, *, reward: str, steps: int = 50):
    """One episode of QuadFault-v0 on ``axis`` holding the action c: (return, old-dense return, length, infos)."""
    env = QuadFaultEnv(axis=axis, reward=reward, episode_steps=steps)
    env.reset(seed=0, options={"setpoint": setpoint})
    total, infos = 0.0, []
    for _ in range(steps):
        _obs, r, terminated, truncated, info = env.step(np.array([c], dtype=np.float32))
        total += r
        infos.append((r, terminated, info))
        if terminated or truncated:
            break
    return total, infos


@pytest.mark.parametrize(("axis", "setpoint", "crash_action", "reason"),
                         [("z", 2.0, -1.0, "crash"), ("phi", 1.0, 1.0, "flip")])  # fmt: skip
def test_ending_early_never_pays_under_the_dense_reward(axis, setpoint, crash_action, reason):
    """a = 0 flies the whole episode 1 m (or rad) off its set-point (the agent's axis has no PID); a = crash_action
    ends it early. The flying-step terms alone (-|e| - 0.01 a^2, the dense reward before the termination term)
    would have paid the early end; with the termination term the early end scores less, by at least the worst
    the remaining steps could have cost."""
    n = 50
    fly, fly_infos = _episode(axis, setpoint, 0.0, reward="dense", steps=n)
    end, end_infos = _episode(axis, setpoint, crash_action, reward="dense", steps=n)
    assert len(fly_infos) == n and not fly_infos[-1][1]
    k = len(end_infos)
    _r_last, terminated, info = end_infos[-1]
    assert terminated and info["termination"].startswith(reason) and k < n
    flying_terms = sum(i["reward_terms"]["tracking"] + i["reward_terms"]["action"] for _, _, i in end_infos)
    assert flying_terms > fly  # the case the termination term is for
    assert end < fly
    e_max = OBSERVATION_BOUND[axis]
    assert info["reward_terms"]["termination"] == pytest.approx(-(n - k) * (e_max + 0.01), rel=1e-12)
    assert end <= flying_terms - (n - k) * (e_max + 0.01) + 1e-9


def test_dense_reward_terms_by_hand():
    """Flying steps: tracking -|e| (|e| below its bound), action -0.01 a^2 of the clipped action, termination 0;
    the reward is their sum. The step of a crash: termination -(N - k)(e_max + 0.01), e_max = 50 m on z."""
    env = QuadFaultEnv(axis="z", reward="dense", episode_steps=40)
    env.reset(seed=0, options={"setpoint": 1.7})
    for k, a in enumerate([0.5, -2.0, 0.3, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0], start=1):
        _obs, reward, terminated, _truncated, info = env.step(np.array([a], dtype=np.float32))
        clipped = float(np.clip(a, -1.0, 1.0))
        terms = info["reward_terms"]
        assert set(terms) == {"tracking", "action", "termination"}
        assert terms["tracking"] == -abs(info["error"]) and abs(info["error"]) < 50.0
        assert terms["action"] == pytest.approx(-0.01 * clipped**2, rel=1e-6)
        assert reward == pytest.approx(sum(terms.values()), rel=1e-12)
        if terminated:
            assert info["termination"].startswith("crash")
            assert terms["termination"] == pytest.approx(-(40 - k) * 50.01, rel=1e-12)
            break
        assert terms["termination"] == 0.0
    assert terminated


def test_dense_tracking_cost_saturates_at_the_observation_bound():
    """A set-point 59 m above the vehicle (|e| beyond the 50-m bound the observation clips e to) costs 50 a step; a
    state turned non-finite ends the episode with the termination term (the error of the last flown period)."""
    env = QuadFaultEnv(axis="z", reward="dense", episode_steps=10)
    env.reset(seed=0, options={"setpoint": 60.0})
    obs, _, terminated, _, info = env.step(np.array([0.0], dtype=np.float32))
    assert not terminated and info["error"] > 58.0
    assert info["reward_terms"]["tracking"] == -50.0 and obs[1] == pytest.approx(50.0)
    env.reset(seed=0, options={"setpoint": 1.5})
    env.loop.plant.qvel[0, 5] = np.nan  # the state turns non-finite within the step
    _, reward, terminated, _, info = env.step(np.array([0.0], dtype=np.float32))
    assert terminated and info["termination"] == "non-finite state"
    expected = {"tracking": -abs(info["error"]), "action": 0.0, "termination": -9 * 50.01}
    assert info["reward_terms"] == pytest.approx(expected) and reward == pytest.approx(sum(expected.values()))


def test_the_paper_reward_is_ten_in_the_band_else_one_and_a_crash_pays_less():
    """The paper's reward has one term and no termination term: 10 where |e| < tolerance, 1 elsewhere, on every step
    including the crash; so a crash after k steps scores at most 10 k, less than flying on at 10 a step."""
    fly, fly_infos = _episode("z", 1.0, 0.0, reward="paper", steps=50)
    end, end_infos = _episode("z", 1.0, -1.0, reward="paper", steps=50)
    for r, _terminated, info in fly_infos + end_infos:
        assert set(info["reward_terms"]) == {"tracking"}
        assert r == (10.0 if abs(info["error"]) < 0.01 else 1.0)
    assert fly_infos[0][0] == 10.0  # hovering at its 1-m set-point
    assert end_infos[-1][1] and end < fly


# ---------------------------------------------------------------------- the targets of the position tasks
def _targets(task: str, trajectory: str = "figure8", *, n: int = 1, target_range: float = 0.5, period: float = 20.0):
    from quadsim.envs.tasks import TaskTargets

    home = np.tile([0.3, -0.2, 1.0], (n, 1))
    return TaskTargets(task, home, target_range=target_range, period=period, trajectory=trajectory)


def test_hover_targets_fill_their_box_about_the_start():
    """hover: p* uniform in the box of half-width target_range about the start (z: half of it), v* = 0, psi* = 0;
    fault_recovery holds the start itself."""
    targets, rng = _targets("hover", n=4000, target_range=0.5), np.random.default_rng(0)
    for i in range(4000):
        targets.reset(i, rng)
    p, v, psi = targets.at(np.zeros(4000))
    rel = p - targets.home
    half = np.array([0.5, 0.5, 0.25])
    assert (np.abs(rel) <= half).all() and (np.abs(rel).max(axis=0) > 0.99 * half).all()
    np.testing.assert_allclose(rel.mean(axis=0), 0.0, atol=0.02)
    np.testing.assert_allclose(np.abs(rel).mean(axis=0), half / 2, rtol=0.05)  # uniform: E|x| = half / 2
    assert not v.any() and not psi.any()
    hold = _targets("fault_recovery", n=3)
    for i in range(3):
        hold.reset(i, rng)
    p, v, psi = hold.at(np.full(3, 2.0))
    assert (p == hold.home).all() and not v.any() and not psi.any()


def test_the_figure_eight_is_its_formula():
    """figure8: x = A sin(w t), y = (A / 2) sin(2 w t) about the start, w = 2 pi / period, v* its derivative."""
    a, period = 0.5, 20.0
    targets = _targets("trajectory", "figure8", n=5, target_range=a, period=period)
    for i in range(5):
        targets.reset(i, np.random.default_rng(i))
    t = np.array([0.0, 1.3, 5.0, 9.7, 17.2])
    w = 2 * np.pi / period
    p, v, psi = targets.at(t)
    expected = np.stack([a * np.sin(w * t), 0.5 * a * np.sin(2 * w * t), np.zeros(5)], axis=1)
    np.testing.assert_allclose(p - targets.home, expected, atol=1e-15)
    np.testing.assert_allclose(v, np.stack([a * w * np.cos(w * t), a * w * np.cos(2 * w * t), np.zeros(5)], axis=1))
    assert not psi.any()


def test_a_random_trajectory_starts_at_home_stays_in_its_box_and_v_is_its_derivative():
    """random: per axis a sum of sinusoids starting at the start, bounded by target_range (z by half of it), v* the
    time derivative of p*, and a new path for each episode's generator (not the figure eight)."""
    a = 0.5
    targets = _targets("trajectory", "random", n=2, target_range=a)
    targets.reset(0, np.random.default_rng(1))
    targets.reset(1, np.random.default_rng(2))
    t = np.linspace(0.0, 60.0, 6001)
    rel = np.stack([targets.at(np.full(2, s))[0] - targets.home for s in t])  # (T, 2, 3)
    np.testing.assert_allclose(rel[0], 0.0, atol=1e-15)
    assert (np.abs(rel) <= np.array([a, a, a / 2]) + 1e-12).all()
    assert (np.abs(rel).max(axis=0) > 0.2 * np.array([a, a, a / 2])).all()  # every axis moves
    assert np.abs(rel[:, 0] - rel[:, 1]).max() > 0.05  # two generators, two paths
    figure8 = _targets("trajectory", "figure8", n=1, target_range=a)
    assert np.abs(rel[:, 0] - np.stack([figure8.at(np.array([s]))[0][0] - figure8.home[0] for s in t])).max() > 0.05
    h = 1e-6
    for s in (0.7, 12.1, 33.3):
        p_plus, p_minus = targets.at(np.full(2, s + h))[0], targets.at(np.full(2, s - h))[0]
        np.testing.assert_allclose(targets.at(np.full(2, s))[1], (p_plus - p_minus) / (2 * h), atol=1e-7)


def test_a_random_trajectory_moves_at_half_to_one_and_a_half_times_the_base_frequency():
    """random: the sinusoids' frequencies are drawn in [0.5, 1.5] w (w = 2 pi / period): the path's spectrum (its
    mean removed) lies in that band."""
    period = 20.0
    targets = _targets("trajectory", "random", n=1, period=period)
    targets.reset(0, np.random.default_rng(3))
    dt, t = 0.05, np.arange(0.0, 4000.0, 0.05)
    rel = np.stack([targets.at(np.array([s]))[0][0] for s in t]) - targets.home[0]  # (T, 3)
    power = np.abs(np.fft.rfft(rel - rel.mean(axis=0), axis=0)) ** 2
    omega = 2 * np.pi * np.fft.rfftfreq(len(t), dt)
    w = 2 * np.pi / period
    band = (omega >= 0.45 * w) & (omega <= 1.55 * w)
    assert (power[band].sum(axis=0) / power.sum(axis=0) > 0.95).all()


def test_random_trajectories_spread_their_frequencies_over_the_band():
    """The frequencies are drawn, not fixed: over 12 episodes the strongest frequency of the x path spreads over
    more than half of [0.5, 1.5] w."""
    period, n = 20.0, 12
    targets = _targets("trajectory", "random", n=n, period=period)
    for i in range(n):
        targets.reset(i, np.random.default_rng(100 + i))
    dt, t = 0.05, np.arange(0.0, 2000.0, 0.05)
    x = np.stack([targets.at(np.full(n, s))[0][:, 0] for s in t])  # (T, n)
    power = np.abs(np.fft.rfft(x - x.mean(axis=0), axis=0)) ** 2
    peak = 2 * np.pi * np.fft.rfftfreq(len(t), dt)[power.argmax(axis=0)]
    w = 2 * np.pi / period
    assert peak.max() - peak.min() > 0.5 * w
