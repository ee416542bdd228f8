"""The relaxed-hover equilibrium after a complete rotor loss (quadsim.physics.relaxed_hover): the balance it solves,
checked against the airframe's own parameters here, where the yaw drag allows it and where it does not, and the
controllability of the reduced attitude about it."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from quadsim.physics.airframe import Airframe
from quadsim.physics.relaxed_hover import MAX_SPIN, relaxed_hover, relaxed_hover_table


@functools.cache
def _hover(name: str, failed: tuple[int, ...] = (0,), **kwargs) -> object:
    return relaxed_hover(name, failed=failed, **kwargs)


def _balance(airframe: Airframe, spin: float, n: np.ndarray, f: np.ndarray) -> np.ndarray:
    """[vertical force, moments] residuals (N, N m), written out from the Airframe's fields (not the module's)."""
    w = spin * n
    J = airframe.inertia_matrix
    tau = np.zeros(3)
    for r, s, kf, km, fi in zip(airframe.positions, airframe.spins, airframe.kf, airframe.km, f, strict=True):
        tau += np.cross(r, [0.0, 0.0, fi]) + np.array([0.0, 0.0, -s * km / kf * fi])
    speeds = np.sqrt(f / np.array(airframe.kf))
    h = airframe.rotor_inertia * float(airframe.spins @ speeds)
    moment = tau - np.cross(w, J @ w) - airframe.rotational_drag * w - np.cross(w, [0.0, 0.0, h])
    return np.concatenate([[f.sum() * n[2] - airframe.mass * airframe.g], moment])


@pytest.mark.parametrize(
    ("name", "failed"),
    [("paper", (0,)), ("hummingbird", (0,)), ("firefly", (0,)), ("crazyflie2x", (0,)), ("paper", (0, 2))],
)
def test_the_equilibrium_balances_force_and_moment(name, failed) -> None:
    """The spin omega_bar n with the thrusts found balances gravity along n and every moment (residual < 1e-9,
    recomputed here from the airframe's rotor positions, spins, kf, km, inertia, Ar and I_r), n is a unit vector
    pointing up, the lost rotors are off."""
    airframe = Airframe.preset(name)
    hover = _hover(name, failed)
    assert hover.solved
    n, f = hover.axis_array, hover.thrust_array
    assert abs(np.linalg.norm(n) - 1) < 1e-12 and n[2] > 0
    assert np.all(f[list(failed)] == 0)
    residual = _balance(airframe, hover.spin_rate, n, f)
    assert np.abs(residual).max() < 1e-9, residual
    assert hover.residual < 1e-9


@pytest.mark.parametrize("name", ["paper", "hummingbird", "firefly"])
def test_where_it_exists_its_thrusts_are_within_the_limits_and_it_is_controllable(name) -> None:
    """The paper's quad (Ar = 0.2 N m s/rad), the Hummingbird and the Firefly hexacopter hold a relaxed hover
    after losing rotor 1: every live thrust within [f_min, f_max] by the margin, the spin within the gyro's range,
    and the reduced attitude (n, omega) linearised about it controllable by the live rotors with the total thrust
    held (rank 5)."""
    airframe = Airframe.preset(name)
    hover = _hover(name)
    assert hover.exists and hover.margin > 0
    live = [i for i in range(airframe.n_rotors) if i not in hover.failed]
    f = hover.thrust_array[live]
    assert np.all(f - airframe.thrust_min[live] >= hover.margin - 1e-12)
    assert np.all(airframe.thrust_max[live] - f >= hover.margin - 1e-12)
    assert abs(hover.spin_rate) <= MAX_SPIN * (1 + 1e-9)
    assert hover.ctrb_rank == 5 and hover.controllable


def test_the_papers_yaw_drag_makes_a_slow_spin_with_the_opposite_rotor_nearly_stopped() -> None:
    """Ar = 0.2 N m s/rad against kappa = km/kf = 0.038 m: the yaw balance kappa (f2 - f3 + f4) = Ar omega n_z
    allows under 1 rad/s, so the rotor opposite the lost one almost stops (the static hover of ACAI = 0, spinning
    slowly); and with both opposite rotors lost the spin is exactly omega n_z = kappa m g / Ar."""
    airframe = Airframe.preset("paper")
    kappa = airframe.yaw_per_thrust[0]
    one = _hover("paper")
    assert 0 < one.spin_rate < 1.0 and one.thrust_array[2] < 0.02
    two = _hover("paper", (0, 2))
    assert two.exists
    expected = kappa * airframe.mass * airframe.g / airframe.rotational_drag
    assert two.spin_rate * two.axis[2] == pytest.approx(expected, rel=1e-9)


def test_without_yaw_drag_the_live_rotors_cancel_their_own_yaw_torque() -> None:
    """Ar = 0 and I_xx = I_yy (the Hummingbird): no moment balances yaw but the rotors', so the rotor opposite the
    lost one carries what its neighbours do, f3 = f2 + f4; and two opposite rotors lost (both of one spin) cannot
    balance it at all: no equilibrium, even without rotor limits."""
    hover = _hover("hummingbird")
    f = hover.thrust_array
    assert f[2] == pytest.approx(f[1] + f[3], rel=1e-6)
    assert not _hover("hummingbird", (0, 2)).solved
    assert not _hover("hummingbird", (0, 2)).exists


def test_a_crazyflie_needs_a_spin_beyond_its_gyro() -> None:
    """The Crazyflie 2.x (Ar = 0, thrust/weight 2.25): with f3 = f2 + f4 the opposite rotor carries half the weight
    over n_z, and the tilt that the inertial torque needs to balance its moment pushes it past f_max at any spin
    within 2000 deg/s (margin < 0): no relaxed hover within its limits; a spin of up to 50 rad/s allows one."""
    within = _hover("crazyflie2x")
    assert within.solved and not within.exists and within.margin < 0
    faster = _hover("crazyflie2x", max_spin=50.0)
    assert faster.exists and faster.margin > 0 and abs(faster.spin_rate) > MAX_SPIN


def test_bad_arguments_name_the_field() -> None:
    with pytest.raises(ValueError, match="failed"):
        relaxed_hover("paper", failed=(4,))
    with pytest.raises(ValueError, match="failed"):
        relaxed_hover("paper", failed=(0, 1, 2))
    with pytest.raises(ValueError, match="max_spin"):
        relaxed_hover("paper", max_spin=0.0)
    with pytest.raises(ValueError, match="spin_sign"):
        relaxed_hover("paper", spin_sign=2)


def test_the_table_says_which_airframes_hold_it() -> None:
    table = relaxed_hover_table(["paper", "crazyflie2x"])
    rows = {line.split()[0]: line.split() for line in table.splitlines()[2:4]}
    assert rows["paper"][2] == "yes" and rows["crazyflie2x"][2] == "no"
