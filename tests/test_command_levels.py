"""Controllers at every command level (quadsim.control.protocols): virtual accelerations, collective thrust and
body rates, rotor thrusts, flown by the one loop; each level's command reaches the rotors as the envs' action modes
send it, and bad commands are refused by name."""

from __future__ import annotations

import numpy as np
import pytest
from hover_controllers import RatesHover, RotorHover

from quadsim.control.protocols import COMMAND_LEVELS, CommandController, accepts, command_level
from quadsim.control.rate_loop import RATE_GAIN, RateLoop
from quadsim.envs.action_modes import RATE_LIMIT, action_mode
from quadsim.faults import FaultSchedule, FaultSpec
from quadsim.physics.airframe import Airframe
from quadsim.physics.params import QuadParams
from quadsim.simulation import ClosedLoop, SimulationConfig, constant_reference, simulate

PAPER = QuadParams.preset("paper")


def test_levels_are_declared_and_checked():
    assert COMMAND_LEVELS == ("virtual_acceleration", "thrust_rates", "rotors")
    assert command_level(RotorHover(PAPER)) == "rotors" and isinstance(RotorHover(PAPER), CommandController)
    assert accepts(RotorHover(PAPER), "state") and not accepts(RotorHover(PAPER), "gyro")
    assert accepts(RatesHover(1.0), "gyro")

    class Unknown(RatesHover):
        command_level = "torques"

    with pytest.raises(ValueError, match="command_level must be one of"):
        ClosedLoop(SimulationConfig(duration=1.0), controller=Unknown(1.0))

    class NoCommand:
        command_level = "rotors"

        def reset(self, ids=None):
            pass

    with pytest.raises(ValueError, match=r"lacks reset.*command"):
        ClosedLoop(SimulationConfig(duration=1.0), controller=NoCommand())
    with pytest.raises(ValueError, match="name must be one of"):
        accepts(RatesHover(1.0), "wind")


def test_rotor_command_is_the_rotors_action_mode():
    """A rotor-level controller's thrusts reach the plant as the `rotors` action mode's command hook sends them:
    the same trajectory, bit for bit, on the plus quad and on the hexacopter."""
    for design, cfg in (
        (PAPER, SimulationConfig(duration=1.0, observer=False, ftc=False)),
        (Airframe.preset("firefly"), SimulationConfig(airframe="firefly", duration=1.0, observer=False, ftc=False)),
    ):
        ref = np.array([[1.2, 0.05, -0.03, 0.1]])
        ctrl = RotorHover(design)
        loop = ClosedLoop(cfg, controller=ctrl)
        mode = action_mode("rotors", cfg.design, "psi")
        hook_loop = ClosedLoop(cfg)
        for _ in range(50):
            a = loop.step(ref, keep=("thrusts",))["thrusts"]
            f = ctrl.seen[-1]  # the state it saw; recompute its command from the other loop's state
            assert f.shape == (1, 13)
            # the same thrusts through the env's rotors mode: a = hover_map^-1(f) is not needed, the wrench u = B f is
            # what both send: compare the applied thrusts of a loop stepped with command = B f
            y_c = hook_loop.controller_view()[:, :4]
            state = np.concatenate([hook_loop.plant.qpos[:, :7], hook_loop.plant.qvel[:, :6]], axis=1)
            thrusts = RotorHover(design).command(ref, y_c, state=state)
            u = mode.mixer.wrench(thrusts) if mode.airframe is None else mode.airframe.wrench(thrusts)
            b = hook_loop.step(ref, command={i: u[:, i] for i in range(4)}, keep=("thrusts",))["thrusts"]
            np.testing.assert_array_equal(a, b)


def test_thrust_rates_command_is_the_thrust_rates_action_mode():
    """[T, omega*] from a controller is tracked by the same rate loop as the `thrust_rates` action mode's action
    (a_0 mapping to T, a_1..3 * RATE_LIMIT to omega*): the same rotor thrusts, bit for bit."""
    cfg = SimulationConfig(duration=1.0, observer=False, ftc=False)
    mode = action_mode("thrust_rates", cfg.design, "psi")
    hover, low, high = mode.collective
    rng = np.random.default_rng(4)
    actions = rng.uniform(-0.3, 0.3, size=(40, 4))

    class Replay:
        command_level = "thrust_rates"

        def __init__(self):
            self.k = 0

        def reset(self, ids=None):
            pass

        def command(self, reference, y):
            a = actions[self.k]
            self.k += 1
            T = hover + a[0] * (high - hover) if a[0] >= 0 else hover + a[0] * (hover - low)
            return np.array([[T, *(a[1:] * RATE_LIMIT)]])

    loop, env_loop = ClosedLoop(cfg, controller=Replay()), ClosedLoop(cfg)
    for k in range(40):
        a = loop.step(np.array([1.0, 0, 0, 0]), keep=("thrusts",))["thrusts"]
        _, command = mode.hooks(actions[k : k + 1], env_loop.plant.qvel[:, 3:6])
        b = env_loop.step(np.array([1.0, 0, 0, 0]), command=command, keep=("thrusts",))["thrusts"]
        np.testing.assert_array_equal(a, b)
    assert RATE_GAIN == 20.0


def test_rate_loop_tracks_a_rate_step():
    """On the model omega_dot = K (omega* - omega): the rate loop's torques make J omega_dot - omega x J omega + D
    term exactly K (omega* - omega) for a diagonal body (a first-order response of time constant 1/K)."""
    loop = RateLoop([PAPER])
    omega = np.array([[0.3, -0.2, 0.5], [0.0, 0.0, 0.0]])
    star = np.array([[1.0, 0.5, -0.4], [0.2, 0.0, 0.0]])
    tau = loop.torques(star, omega)
    J = np.array(PAPER.inertia)
    d = np.array([PAPER.Ar / PAPER.Ixx, PAPER.Ar / PAPER.Iyy, PAPER.Ar / PAPER.Izz])
    omega_dot = (tau - np.cross(omega, J * omega)) / J - d * omega  # the model's rigid body with drag Ar
    np.testing.assert_allclose(omega_dot, RATE_GAIN * (star - omega), rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match=r"omega_star and omega must be"):
        loop.torques(star[:, :2], omega)


@pytest.mark.parametrize("level", ["rotors", "thrust_rates"])
def test_command_controllers_hover(level):
    """Each level's hover controller holds the reference for 4 s on the MuJoCo plant (the level's command reaches
    the rotors with the right signs and units)."""
    ctrl = RotorHover(PAPER) if level == "rotors" else RatesHover(PAPER.m)
    roll = simulate(SimulationConfig(duration=4.0, observer=False, ftc=False), constant_reference(1.3, 0.0, 0.0, 0.2),
                    controller=ctrl)  # fmt: skip
    assert roll.terminated is None
    late = roll.t > 3.0
    assert np.abs(roll.y_true[late, 0] - 1.3).max() < 0.03
    assert np.abs(roll.y_true[late, 3] - 0.2).max() < 0.03
    assert np.abs(roll.y_true[late, 1:3]).max() < 0.01


def test_bad_commands_are_refused_by_name():
    class Wrong(RatesHover):
        def command(self, reference, y, *, gyro=None, state=None):
            return np.zeros((1, 3))

    with pytest.raises(ValueError, match=r"command_level 'thrust_rates'\) must return \(1, 4\).*got shape \(1, 3\)"):
        simulate(SimulationConfig(duration=0.1), controller=Wrong(1.0))
    loop = ClosedLoop(SimulationConfig(duration=0.1), controller=RatesHover(PAPER.m))
    with pytest.raises(ValueError, match="override sets virtual accelerations"):
        loop.step(np.array([1.0, 0, 0, 0]), override={3: 0.0})


def test_a_nan_command_stops_only_its_vehicle():
    """A rotor command that goes NaN on one vehicle stops that vehicle ("non-finite state"); the other flies on."""

    class HalfBroken(RotorHover):
        def command(self, reference, y, *, state):
            f = super().command(reference, y, state=state)
            f[1] = np.nan
            return f

    cfgs = [SimulationConfig(duration=0.5, observer=False, ftc=False, seed=s) for s in (0, 1)]
    loop = ClosedLoop(cfgs, controller=HalfBroken(PAPER))
    for _ in range(10):
        loop.step(np.array([1.0, 0, 0, 0]), keep=())
    assert loop.terminated[0] is None and loop.terminated[1] == "non-finite state"


def test_fault_estimates_reach_a_controller_that_asks():
    """The observer's actuator estimates arrive as `fault_estimates` (N, 4): after a thrust loss they are the
    loop's own f_hat."""
    got = []

    class Watch(RotorHover):
        def command(self, reference, y, *, state, fault_estimates):
            got.append(fault_estimates)
            return super().command(reference, y, state=state)

    faults = FaultSchedule((FaultSpec(target="T", kind="bias_gain", onset=0.5, beta=-1.0),))
    loop = ClosedLoop(SimulationConfig(duration=2.0, faults=faults, observer_channels=("T",)), controller=Watch(PAPER))
    before = []
    for _ in range(150):
        before.append(loop.f_hat[:, :4].copy())
        loop.step(np.array([1.0, 0, 0, 0]), keep=())
    for seen, f_hat in zip(got, before, strict=True):
        np.testing.assert_array_equal(seen, f_hat)
    assert abs(got[-1][0, 0]) > 0.3  # the 1-N loss is being estimated
