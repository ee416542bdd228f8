"""INDI attitude control (quadsim.agents.indi): its linearised loop's poles and their robustness to a loss of
effectiveness first, then flights of the MuJoCo plant through the loop's ``gyro`` keyword."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import cont2discrete

from quadsim.agents.indi import INDIAttitude, INDIDesign, axis_closed_loop, make
from quadsim.control.protocols import Controller, accepts_gyro
from quadsim.faults import FaultSchedule, FaultSpec
from quadsim.physics.params import QuadParams
from quadsim.simulation import SimulationConfig, simulate

PAPER = QuadParams.preset("paper")
DT = 0.01


def _radius(design: INDIDesign, axis: int, drag: float, effectiveness: float) -> float:
    matrix = axis_closed_loop(design, axis, damping_rate=drag, effectiveness=effectiveness)
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


@pytest.mark.parametrize(("axis", "inertia"), [(0, PAPER.Ixx), (1, PAPER.Iyy), (2, PAPER.Izz)])
def test_the_linearised_loop_is_stable_from_a_ninety_percent_loss_to_twice_the_effectiveness(axis, inertia) -> None:
    """Every pole inside the unit circle for effectiveness 0.1..2 with the paper's rotational drag (Ar / I): INDI's
    robustness to the actuators' effectiveness (Smeur et al. 2016), which the PID's model-based gains lack."""
    design = INDIDesign.for_vehicle(PAPER, DT)
    drag = PAPER.Ar / inertia
    radii = [_radius(design, axis, drag, eta) for eta in (0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0)]
    assert max(radii) < 0.99, radii
    assert _radius(design, axis, drag, 1.0) < 0.95  # healthy: the slowest mode settles to 1 % in under 1 s


def test_too_much_effectiveness_destabilises_it() -> None:
    """The analysis can fail: an actuator three times as effective as the law assumes makes the roll loop unstable
    (the increment overshoots), so the stable range above is a finding, not a property of the function."""
    design = INDIDesign.for_vehicle(PAPER, DT)
    assert _radius(design, 0, PAPER.Ar / PAPER.Ixx, 3.0) > 1.0


def test_the_increment_loop_removes_a_constant_disturbance_without_integrator() -> None:
    """The linearised roll loop with a constant disturbance acceleration: the angle returns to the reference (zero),
    for any effectiveness in the stable range: the measured acceleration, not a model or an integrator, cancels it."""
    design = INDIDesign.for_vehicle(PAPER, DT)
    drag = PAPER.Ar / PAPER.Ixx
    # a disturbance acceleration of 5 rad/s^2 held over each period enters [angle, w] through the zero-order hold
    hold = cont2discrete((np.array([[0.0, 1.0], [0.0, -drag]]), np.array([[0.0], [1.0]]), np.eye(2),
                          np.zeros((2, 1))), DT, method="zoh")[1][:, 0]  # fmt: skip
    b = np.zeros(7)
    b[:2] = 5.0 * hold
    for eta in (0.3, 1.0):
        matrix = axis_closed_loop(design, 0, damping_rate=drag, effectiveness=eta)
        steady = np.linalg.solve(np.eye(7) - matrix, b)  # x = A x + b
        assert abs(steady[0]) < 1e-12 and abs(steady[1]) < 1e-12  # no angle or rate error left
        assert steady[6] == pytest.approx(-5.0 / eta)  # the command that cancels it: measured, not modelled


def test_bad_design_values_name_the_field() -> None:
    with pytest.raises(ValueError, match="filter_frequency"):
        INDIDesign.for_vehicle(PAPER, DT, filter_frequency=-1.0)
    with pytest.raises(ValueError, match="filter_frequency"):
        INDIDesign.for_vehicle(PAPER, DT, filter_frequency=400.0)  # above Nyquist at 100 Hz
    with pytest.raises(ValueError, match="bandwidth keys"):
        INDIDesign.for_vehicle(PAPER, DT, bandwidth={"roll": 3.0})
    with pytest.raises(ValueError, match=r"design\.dt"):
        INDIAttitude(PAPER, 0.02, design=INDIDesign.for_vehicle(PAPER, DT))


def test_it_is_a_controller_that_takes_the_gyro() -> None:
    controller = make(params=PAPER, control_dt=DT, n=3)
    assert isinstance(controller, Controller) and accepts_gyro(controller)
    v = controller.virtual_acceleration(np.zeros(4), np.zeros((3, 4)), gyro=np.zeros((3, 3)))
    assert v.shape == (3, 4) and np.all(np.isfinite(v))


def _flight(controller_factory, *, faults=None, reference=(1.0, 0.1, -0.1, 0.3), duration=3.0):
    config = SimulationConfig(duration=duration, faults=faults)
    controller = controller_factory()
    return simulate(config, np.array(reference), controller=controller)


def test_it_flies_attitude_steps_on_the_mujoco_plant() -> None:
    """Steps of 0.1 rad in roll and pitch and 0.3 rad in yaw from hover, with the gyro from the loop: each angle
    within 0.005 rad of its set-point after 2 s, the altitude held by the paper's z PID."""
    rollout = _flight(lambda: INDIAttitude(PAPER, DT, n=1))
    late = rollout.t >= 2.0
    assert rollout.terminated is None
    np.testing.assert_allclose(rollout.euler[late], np.tile([0.1, -0.1, 0.3], (late.sum(), 1)), atol=5e-3)
    assert np.abs(rollout.position[late, 2] - 1.0).max() < 0.02


def test_a_rotor_that_loses_forty_percent_is_flown_through() -> None:
    """Rotor 1 at 60 % effectiveness from 1 s: the vehicle keeps its attitude within 0.03 rad of the set-points
    from 2.5 s on (the angular acceleration it lacks is measured and added), and does not terminate."""
    faults = FaultSchedule((FaultSpec(target="rotor1", kind="loss_of_effectiveness", onset=1.0, effectiveness=0.6),))
    rollout = _flight(lambda: INDIAttitude(PAPER, DT, n=1), faults=faults, reference=(1.0, 0.0, 0.0, 0.0), duration=4.0)
    assert rollout.terminated is None
    late = rollout.t >= 2.5
    assert np.abs(rollout.euler[late]).max() < 0.03


def test_without_the_gyro_it_differentiates_the_angles() -> None:
    """Called without ``gyro`` (a loop or caller that has none), the rates come from the angles' differences: the
    same hover holds (one vehicle's (4,) arrays)."""
    controller = INDIAttitude(PAPER, DT)
    y = np.array([1.0, 0.02, 0.0, 0.0])
    first = controller.virtual_acceleration(np.array([1.0, 0.0, 0.0, 0.0]), y)
    assert first.shape == (4,) and first[1] < 0  # rolls back towards the set-point
    controller.reset()
    again = controller.virtual_acceleration(np.array([1.0, 0.0, 0.0, 0.0]), y)
    np.testing.assert_array_equal(first, again)


def test_the_analysed_loop_is_the_controllers_law() -> None:
    """INDIAttitude on the linear roll plant (w' = eta v - d w, zero-order hold) gives, period by period, the
    trajectory of axis_closed_loop's matrix: the poles checked above are the controller's."""
    design = INDIDesign.for_vehicle(PAPER, DT)
    drag, eta = PAPER.Ar / PAPER.Ixx, 0.6
    plant = cont2discrete((np.array([[0.0, 1.0], [0.0, -drag]]), np.array([[0.0], [eta]]), np.eye(2),
                           np.zeros((2, 1))), DT, method="zoh")  # fmt: skip
    pa, pb = plant[0], plant[1][:, 0]
    controller = INDIAttitude(PAPER, DT, n=1)
    matrix = axis_closed_loop(design, 0, damping_rate=drag, effectiveness=eta)
    state = np.zeros(7)
    state[0] = 0.05  # rad off the set-point 0, at rest
    x = state[:2].copy()
    for _ in range(200):
        v = controller.virtual_acceleration(np.array([1.0, 0.0, 0.0, 0.0]), np.array([[1.0, x[0], 0.0, 0.0]]),
                                            gyro=np.array([[x[1], 0.0, 0.0]]))  # fmt: skip
        x = pa @ x + pb * v[0, 1]
        state = matrix @ state
        np.testing.assert_allclose(x, state[:2], rtol=1e-9, atol=1e-12)
    assert abs(x[0]) < 1e-3  # and it converged


@pytest.mark.parametrize(("name", "physics_dt"), [("crazyflie2x", None), ("firefly", 0.005)])
def test_it_flies_the_airframes_through_their_allocation(name, physics_dt) -> None:
    """The same law on a Crazyflie 2.x (X frame) and the Firefly hexacopter with its motor lag: the gains from the
    airframe's rigid body and rotor authority, the steps held within 5 mrad after 2 s."""
    from quadsim.physics.airframe import Airframe

    config = SimulationConfig(airframe=name, duration=3.0, **({} if physics_dt is None else {"physics_dt": physics_dt}))
    controller = INDIAttitude(Airframe.load(name), config.control_dt, n=1)
    rollout = simulate(config, np.array([1.0, 0.1, -0.1, 0.3]), controller=controller)
    assert rollout.terminated is None
    late = rollout.t >= 2.0
    assert np.abs(rollout.euler[late] - [0.1, -0.1, 0.3]).max() < 5e-3
