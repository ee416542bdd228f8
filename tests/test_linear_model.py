"""The linearised sub-model: analytic structure, ZOH discretisation, and agreement with MuJoCo."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from quadsim.physics.linear_model import (
    FULL_STATE_NAMES,
    DiscreteLinearModel,
    continuous_matrices,
    discretize,
    full_continuous_matrices,
    linear_model,
    mujoco_linear_model,
    mujoco_linearisation,
)
from quadsim.physics.params import QuadParams

# Tolerance of the MuJoCo comparison, relative to the largest entry of the analytic matrix. The linearisation is
# exact at hover (the 8 states decouple, gravity terms are second order), so the only error is the centred
# finite difference: truncation O(eps^2) is ~0 for these near-linear terms, and round-off is about
# machine_eps * |x| / (eps * h) = 2.2e-16 / (1e-6 * 1e-3) ~ 2e-7 in the continuous entries (they are recovered
# from one 1 ms step). 1e-6 sits above that bound and far below any modelling error (a wrong sign, a missing
# Ir/2 of the flywheel or a wrong mixer arm would show as >= 1e-3 relative).
MUJOCO_RTOL = 1e-6

PRESETS = [QuadParams.preset("paper"), QuadParams.preset("luukkonen"), QuadParams.preset("paper", m=0.6, Ar=0.05)]


@pytest.mark.parametrize("params", PRESETS, ids=["paper", "luukkonen", "modified"])
def test_analytic_structure_uses_params_and_damping_sign(params: QuadParams) -> None:
    A, B, C = continuous_matrices(params)
    np.testing.assert_array_equal(A[:4, 4:], np.eye(4))
    np.testing.assert_array_equal(A[:4, :4], np.zeros((4, 4)))
    inertia = np.array([params.m, params.Ixx, params.Iyy, params.Izz])
    drag = np.array([params.Az, params.Ar, params.Ar, params.Ar])
    # Erratum 1: drag opposes motion.
    np.testing.assert_allclose(np.diag(A[4:, 4:]), -drag / inertia)
    assert np.all(np.diag(A[4:, 4:]) <= 0)
    np.testing.assert_allclose(B[4:], np.diag(1.0 / inertia))
    np.testing.assert_array_equal(C, np.hstack([np.eye(4), np.zeros((4, 4))]))


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.05])
def test_zoh_matches_block_exponential(dt: float) -> None:
    A, B, C = continuous_matrices(QuadParams.preset("paper"))
    model = discretize(A, B, C, dt=dt)
    big = np.zeros((12, 12))
    big[:8, :8], big[:8, 8:] = A, B
    phi = expm(big * dt)
    np.testing.assert_allclose(model.A, phi[:8, :8], atol=1e-12)
    np.testing.assert_allclose(model.B, phi[:8, 8:], atol=1e-12)
    ev_d = np.sort(np.linalg.eigvals(model.A).real)
    ev_c = np.sort(np.exp(np.linalg.eigvals(A).real * dt))
    np.testing.assert_allclose(ev_d, ev_c, atol=1e-12)


def test_linear_model_defaults() -> None:
    p = QuadParams.preset("paper")
    model = linear_model(p)
    assert model.dt == 0.01
    assert (model.n, model.m, model.p) == (8, 4, 4)
    np.testing.assert_allclose(model.u_trim, [p.m * p.g, 0, 0, 0])
    with pytest.raises(ValueError, match="dt"):
        linear_model(p, dt=0.0)
    with pytest.raises(ValueError, match="u_trim"):
        DiscreteLinearModel(A=model.A, B=model.B, C=model.C, dt=0.01, u_trim=np.zeros(3))


@pytest.mark.parametrize("params", PRESETS, ids=["paper", "luukkonen", "modified"])
def test_mujoco_linearisation_agrees_with_analytic(params: QuadParams) -> None:
    A_mj, B_mj, C_mj = mujoco_linearisation(params)
    A, B, C = continuous_matrices(params)
    assert np.max(np.abs(A_mj - A)) <= MUJOCO_RTOL * np.max(np.abs(A))
    assert np.max(np.abs(B_mj - B)) <= MUJOCO_RTOL * np.max(np.abs(B))
    np.testing.assert_array_equal(C_mj, C)
    # and therefore the discrete models at the control period agree too
    d_mj, d_an = mujoco_linear_model(params), linear_model(params)
    assert np.max(np.abs(d_mj.A - d_an.A)) <= MUJOCO_RTOL
    assert np.max(np.abs(d_mj.B - d_an.B)) <= MUJOCO_RTOL * np.max(np.abs(d_an.B))


@pytest.mark.parametrize("psi0", [0.0, 0.5, 1.5])
@pytest.mark.parametrize("params", PRESETS[:2], ids=["paper", "luukkonen"])
def test_full_model_agrees_with_mujoco_at_any_heading(params: QuadParams, psi0: float) -> None:
    """The 12-state model in the heading frame is MuJoCo's, linearised at the heading psi0 and rotated."""
    A_mj, B_mj, C_mj = mujoco_linearisation(params, model="full", psi0=psi0)
    A, B, C = full_continuous_matrices(params, psi0=psi0)
    assert np.max(np.abs(A_mj - A)) <= MUJOCO_RTOL * np.max(np.abs(A))
    assert np.max(np.abs(B_mj - B)) <= MUJOCO_RTOL * np.max(np.abs(B))
    np.testing.assert_array_equal(C_mj, C)
    # a tilt accelerates the vehicle sideways: u_h_dot = g theta, v_h_dot = -g phi
    assert A[6, 4] == pytest.approx(params.g) and A[7, 3] == pytest.approx(-params.g)


def test_full_model_with_unequal_drag_depends_on_the_heading() -> None:
    p = QuadParams.preset("paper", Ay=0.6)
    A_mj, _, _ = mujoco_linearisation(p, model="full", psi0=0.7)
    A, _, _ = full_continuous_matrices(p, psi0=0.7)
    assert np.max(np.abs(A_mj - A)) <= MUJOCO_RTOL * np.max(np.abs(A))
    assert abs(A[6, 7]) > 1e-3  # the rotated drag couples u_h and v_h


def test_full_model_contains_the_paper_model_and_names_its_sensors() -> None:
    p = QuadParams.preset("paper")
    full = linear_model(p, model="full", outputs=("z", "phi", "theta", "psi", "x", "y", "z_baro", "psi_mag"))
    paper = linear_model(p)
    keep = [FULL_STATE_NAMES.index(n) for n in ("z", "phi", "theta", "psi", "w", "p", "q", "r")]
    np.testing.assert_allclose(full.A[np.ix_(keep, keep)], paper.A, atol=1e-15)
    np.testing.assert_allclose(full.B[keep], paper.B, atol=1e-15)
    assert (full.n, full.m, full.p) == (12, 4, 8)
    np.testing.assert_array_equal(full.C[6], full.C[0])  # the barometer measures z again
    with pytest.raises(ValueError, match="unknown or repeated sensors"):
        linear_model(p, model="full", outputs=("z", "gps"))
    with pytest.raises(ValueError, match="model"):
        linear_model(p, model="twelve")
