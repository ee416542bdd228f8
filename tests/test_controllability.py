"""The available control authority index (Du, Quan, Yang and Cai 2015): hand cases, the published results, and
the facet method against the convex hull of the attainable set's vertices."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.physics.airframe import AIRFRAME_PRESETS, Airframe
from quadsim.physics.allocation import Allocator
from quadsim.physics.controllability import acai, acai_hull, acai_table, airframes_table, analyse, attainable_set

PRESETS = sorted(AIRFRAME_PRESETS)
QUADS = [n for n in PRESETS if Airframe.preset(n).n_rotors == 4]


# ---------------------------------------------------------------------- hand cases
@pytest.mark.parametrize(
    ("point", "expected"),
    [((0.5, 0.5), 0.5), ((0.2, 0.7), 0.2), ((0.5, 0.0), 0.0), ((1.0, 1.0), 0.0), ((2.0, 0.5), -1.0)],
)
def test_unit_square(point, expected):
    """Omega = [0, 1]^2 (B = I): the distance to the nearest edge, 0 on it, minus the overshoot outside."""
    assert acai(np.eye(2), np.zeros(2), np.ones(2), np.array(point)) == pytest.approx(expected, abs=1e-15)


def test_healthy_plus_quad_is_the_parallelotope_formula():
    """B square: Omega's facets are f_i = bound; rho = min_i min(f_i, f_max - f_i) / ||row i of B^-1||."""
    a = Airframe.preset("paper")
    B_inv = np.linalg.inv(a.effectiveness())
    f = B_inv @ a.hover_wrench
    expected = np.min(np.minimum(f - a.thrust_min, a.thrust_max - f) / np.linalg.norm(B_inv, axis=1))
    assert analyse(a).acai == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("name", QUADS)
@pytest.mark.parametrize("lost", range(4))
def test_quad_without_yaw_after_a_loss_hovers_on_the_boundary(name, lost):
    """Giving up yaw, the three remaining rotors hold [m g, 0, 0] only with the one opposite the lost rotor stopped:
    the hover point is on the boundary of the 3-D attainable set (rho = 0 exactly), not inside it."""
    a = Airframe.preset(name)
    result = analyse(a, failed=[lost], yaw=False)
    assert result.acai == 0.0 and not result.controllable
    B, lower, upper, G = attainable_set(a, failed=[lost], yaw=False)
    assert abs(acai(B, lower, upper, G)) <= 1e-12 * a.hover_thrust
    thrusts = Allocator(a, failed=[lost], axes=(0, 1, 2)).allocate(a.hover_wrench).thrusts
    opposite = int(np.argmin(np.linalg.norm(a.positions + a.positions[lost], axis=1)))
    assert thrusts[opposite] == pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------------- published results
@pytest.mark.parametrize("name", PRESETS)
def test_every_healthy_airframe_is_controllable(name):
    for yaw in (True, False):
        result = analyse(name, yaw=yaw)
        assert result.controllable and result.acai > 0 and result.rank == (4 if yaw else 3)


@pytest.mark.parametrize("name", QUADS)
def test_every_quad_loses_full_control_after_any_rotor_loss(name):
    for lost in range(4):
        result = analyse(name, failed=[lost])
        assert result.acai < 0 and not result.controllable and result.rank == 3


def test_pnpnpn_hexacopter_is_not_controllable_after_any_rotor_loss():
    """Du et al. 2015: the standard hexacopter keeps rho = 0 (it hovers, with no margin) after any single loss."""
    for lost in range(6):
        result = analyse("firefly", failed=[lost])
        assert result.acai == 0.0 and not result.controllable and result.rank == 4


def test_ppnnpn_hexacopter_stays_controllable_after_some_rotor_losses():
    """Schneider et al. 2012 / Du et al. 2015: P P N N P N keeps full control after losing rotor 1, 2, 3 or 4
    (rho > 0), not after losing 5 or 6."""
    rho = [analyse("firefly_ppnnpn", failed=[lost]).acai for lost in range(6)]
    assert all(r > 0 for r in rho[:4]) and all(r < 0 for r in rho[4:])
    assert rho[0] == pytest.approx(rho[3], rel=1e-9) and rho[1] == pytest.approx(rho[2], rel=1e-9)


def test_hexacopters_without_yaw_survive_any_loss():
    for name in ("firefly", "firefly_ppnnpn"):
        assert all(analyse(name, failed=[lost], yaw=False).controllable for lost in range(6))


def test_degradation_lowers_the_index_and_zero_efficiency_is_a_loss():
    a = Airframe.preset("firefly_ppnnpn")
    eta = np.ones(6)
    values = []
    for e in (1.0, 0.8, 0.5, 0.2):
        eta[0] = e
        values.append(analyse(a, efficiency=eta).acai)
    assert values == sorted(values, reverse=True) and values[0] > values[-1]
    eta[0] = 0.0
    assert analyse(a, efficiency=eta).acai == pytest.approx(analyse(a, failed=[0]).acai, rel=1e-12)


# ---------------------------------------------------------------------- facets against the hull
@pytest.mark.parametrize("name", PRESETS)
def test_facet_method_agrees_with_the_convex_hull(name):
    a = Airframe.preset(name)
    checked = 0
    for failed in [(), *((i,) for i in range(a.n_rotors))]:
        for yaw in (True, False):
            B, lower, upper, G = attainable_set(a, failed=failed, yaw=yaw)
            if np.linalg.matrix_rank(B[:, upper > lower]) < B.shape[0]:
                continue  # flat set: no hull (the facet method's own case, tested above)
            assert acai(B, lower, upper, G) == pytest.approx(acai_hull(B, lower, upper, G), abs=1e-12)
            checked += 1
    assert checked >= a.n_rotors + 1


def test_facet_method_agrees_with_the_hull_on_random_sets():
    """Random generators, bounds and points, inside and outside, in 3-D and 4-D."""
    rng = np.random.default_rng(0)
    signs = set()
    for d, n in ((3, 5), (4, 5), (4, 7), (3, 8)):
        for _ in range(5):
            B = rng.normal(size=(d, n))
            lower = rng.uniform(0.0, 0.5, n)
            upper = lower + rng.uniform(0.1, 1.0, n)
            point = B @ rng.uniform(lower - 0.3, upper + 0.3)
            rho = acai(B, lower, upper, point)
            signs.add(np.sign(rho))
            assert rho == pytest.approx(acai_hull(B, lower, upper, point), abs=1e-12)
    assert signs >= {-1.0, 1.0}


def test_the_table_lists_every_case():
    rows = acai_table()
    assert len(rows) == sum(Airframe.preset(n).n_rotors + 1 for n in PRESETS)
    text = airframes_table()
    for name in PRESETS:
        assert name in text
    assert "ACAI no yaw" in text and len(text.splitlines()) == len(rows) + 4


def test_bad_arguments():
    with pytest.raises(ValueError, match=r"failed rotor indices must be in 0..3"):
        analyse("paper", failed=[4])
    with pytest.raises(ValueError, match=r"efficiency must be 4 numbers in \[0, 1\]"):
        analyse("paper", efficiency=[1.0, 1.0, 1.5, 1.0])
    B, lower, upper, G = attainable_set(Airframe.preset("paper"), failed=[0])
    with pytest.raises(ValueError, match="not full-dimensional"):
        acai_hull(B, lower, upper, G)
