"""FT-INDI after a complete rotor loss (quadsim.agents.ft_indi): first its law at the relaxed-hover equilibrium and
its reduced-attitude loop on the rigid-body equations, then flights of the MuJoCo plant through the loop's rotor
level with rotor 1 off at 1 s: where the equilibrium exists, and on the Crazyflie where it does not."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from quadsim.agents.ft_indi import FTINDI, make, rotation_matrices
from quadsim.control.protocols import accepts, command_level
from quadsim.faults import FaultSchedule, FaultSpec
from quadsim.physics.airframe import Airframe
from quadsim.physics.relaxed_hover import MAX_SPIN, relaxed_hover, rigid_body_rates
from quadsim.simulation import SimulationConfig, simulate

DT = 0.002


@functools.cache
def _hover(name: str):
    return relaxed_hover(name, failed=(0,))


def _quat_aligning(n: np.ndarray) -> np.ndarray:
    """A quaternion (w, x, y, z) whose rotation takes the body vector n to world z (R n = e3)."""
    axis = np.cross(n, [0.0, 0.0, 1.0])
    s, c = np.linalg.norm(axis), n[2]
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    angle = np.arctan2(s, c)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis / s])


def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, v1, w2, v2 = a[0], a[1:], b[0], b[1:]
    return np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])


def _state(quat: np.ndarray, rates: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0, 0.0, 1.0], quat, np.zeros(3), rates])[None, :]


def test_it_is_a_rotor_level_controller_that_takes_the_state() -> None:
    controller = make(params=Airframe.preset("paper"), control_dt=DT, n=2)
    assert command_level(controller) == "rotors"
    assert accepts(controller, "state") and accepts(controller, "gyro")
    state = np.tile(_state(np.array([1.0, 0, 0, 0]), np.zeros(3)), (2, 1))
    f = controller.command(np.array([1.0, 0, 0, 0]), np.zeros((2, 4)), state=state)
    assert f.shape == (2, 4) and np.all(f[:, 0] == 0)  # onset 0: rotor 1 lost from the start


def _rigid_body_flight(airframe: Airframe, hover, tilt: float, *, periods: int = 1000, sub: int = 4):
    """The controller on the rigid body's attitude equations (rigid_body_rates and q' = q (0, w) / 2, RK4 within
    each period, the thrusts held), the translation held at the set-point: the angle (rad) between R n_bar and world
    z each period."""
    controller = FTINDI(airframe, DT, failed=(0,), hover=hover)
    n = hover.axis_array
    axis = np.cross(n, [0.0, 1.0, 0.0])
    axis /= np.linalg.norm(axis)  # a body axis normal to n_bar: a tilt of n_bar by ``tilt``
    offset = np.concatenate([[np.cos(tilt / 2)], np.sin(tilt / 2) * axis])
    q = _quat_multiply(_quat_aligning(n), offset)
    w = hover.spin_rate * n
    angles = []
    f = None

    def deriv(q, w):
        return 0.5 * _quat_multiply(q, np.concatenate([[0.0], w])), rigid_body_rates(airframe, w, f)

    for _ in range(periods):
        f = controller.command(np.array([1.0, 0, 0, 0]), None, state=_state(q, w))[0]
        h = DT / sub
        for _ in range(sub):
            k1 = deriv(q, w)
            k2 = deriv(q + h / 2 * k1[0], w + h / 2 * k1[1])
            k3 = deriv(q + h / 2 * k2[0], w + h / 2 * k2[1])
            k4 = deriv(q + h * k3[0], w + h * k3[1])
            q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            w = w + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            q = q / np.linalg.norm(q)
        angles.append(np.arccos(np.clip((rotation_matrices(q[None])[0] @ n)[2], -1, 1)))
    return np.array(angles), w


@pytest.mark.parametrize("name", ["hummingbird", "luukkonen", "paper"])
def test_the_reduced_attitude_returns_to_the_primary_axis_on_the_rigid_body(name) -> None:
    """n_bar tilted 0.1 rad off the vertical at the equilibrium spin: the law brings it back within 5 mrad in 2 s
    and the spin settles on the equilibrium's (the yaw the law does not command is the physics' balance)."""
    airframe = Airframe.preset(name).without_motor_lag()
    hover = relaxed_hover(airframe, failed=(0,))
    angles, w = _rigid_body_flight(airframe, hover, 0.1)
    assert angles[:50].max() > 0.09  # it started off
    assert angles[-100:].max() < 5e-3, angles[-100:].max()
    assert w @ hover.axis_array == pytest.approx(hover.spin_rate, rel=0.02)


def _loss_flight(name: str, *, allow_missing: bool = False, duration: float = 6.0, **config):
    faults = FaultSchedule((FaultSpec(target="rotor1", kind="rotor_off", onset=1.0),))
    config = SimulationConfig(
        airframe=name, duration=duration, control_dt=DT, physics_dt=0.001, faults=faults, **config
    )
    controller = FTINDI(name, DT, failed=(0,), onset=1.0, allow_missing=allow_missing)
    return simulate(config, np.array([1.0, 0.0, 0.0, 0.0]), controller=controller), controller.hover


@pytest.mark.parametrize(
    ("name", "band", "duration", "config"),
    [
        ("hummingbird", (0.7, 1.15), 6.0, {}),
        ("paper", (0.99, 1.01), 6.0, {}),
        ("firefly", (0.9, 1.2), 8.0, {"reallocate": "oracle"}),
    ],
)
def test_rotor_one_off_at_one_second_it_spins_and_holds_its_altitude(name, band, duration, config) -> None:
    """Rotor 1 off at 1 s (a rotor_off fault, known to the controller): the vehicle survives the rest of the run,
    its altitude within the band throughout and within 5 cm of the 1 m set-point over the last 2 s, within 0.5 m
    of its start horizontally, spinning at the equilibrium's rate about the equilibrium's axis. The Firefly's five
    live rotors still command yaw: its law holds the spin at omega_bar; the loop allocates its wrench without the
    lost rotor (``reallocate="oracle"``: otherwise the allocation gives rotor 1 thrust that the fault removes)."""
    rollout, hover = _loss_flight(name, duration=duration, **config)
    assert rollout.terminated is None
    z = rollout.position[:, 2]
    assert band[0] < z.min() and z.max() < band[1], (z.min(), z.max())
    late = rollout.t >= duration - 2.0
    assert np.abs(z[late] - 1.0).max() < 0.05
    assert np.abs(rollout.position[late, :2]).max() < 0.5
    spin = rollout.body_rates[late] @ hover.axis_array
    assert np.mean(spin) == pytest.approx(hover.spin_rate, rel=0.05)
    assert np.all(rollout.thrusts[rollout.t >= 1.0, 0] == 0)


def test_a_crazyflie_spins_past_its_gyro_range_with_the_opposite_rotor_at_full_thrust() -> None:
    """The Crazyflie 2.x has no relaxed hover within a 2000 deg/s spin (test_relaxed_hover): the controller refuses
    it; flown anyway (its best member), it survives in this plant (whose gyro has no range) at a spin beyond 2000
    deg/s with rotor 3 pinned at its f_max and the altitude above the set-point: what a real gyro could not
    measure."""
    with pytest.raises(ValueError, match="no relaxed hover"):
        FTINDI("crazyflie2x", DT, failed=(0,))
    rollout, hover = _loss_flight("crazyflie2x", allow_missing=True)
    assert not hover.exists
    late = rollout.t >= 4.0
    assert rollout.terminated is None
    assert np.linalg.norm(rollout.body_rates[late], axis=1).min() > MAX_SPIN
    f_max = Airframe.preset("crazyflie2x").thrust_max[2]
    assert np.all(rollout.thrusts[late, 2] == pytest.approx(f_max))
    assert rollout.position[late, 2].min() > 1.0


def test_bad_arguments_name_the_field() -> None:
    with pytest.raises(ValueError, match="onset"):
        FTINDI("paper", DT, onset=-1.0)
    with pytest.raises(ValueError, match="hover"):
        FTINDI("paper", DT, failed=(1,), hover=_hover("paper"))
    with pytest.raises(ValueError, match="max_tilt"):
        from quadsim.agents.ft_indi import FTINDIGains

        FTINDIGains(max_tilt=2.0)
