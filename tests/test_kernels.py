"""The compiled per-period kernels (quadsim.kernels) give NumPy's bits: each kernel against the NumPy
sequence it replaces, over many random inputs (fixed seeds), edge values included; the transcendentals first."""

from __future__ import annotations

import math
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadsim import kernels
from quadsim.physics.rotations import wrap_angle

M = 200_000


def _same(a: np.ndarray, b: np.ndarray) -> None:
    """Bit-identical (NaNs where NaNs, signed zeros alike)."""
    assert a.shape == b.shape
    assert np.array_equal(np.ascontiguousarray(a).view(np.uint8), np.ascontiguousarray(b).view(np.uint8))


def _unit_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[: n // 10, 1:3] = 0.0  # pure yaw: phi and theta at atan2(0, 1), asin(0)
    q[n // 10 : n // 5, 0] = q[n // 10 : n // 5, 2] = np.sqrt(0.5)  # gimbal lock: asin at the clip, +-1
    q[n // 10 : n // 5, 1] = q[n // 10 : n // 5, 3] = 0.0
    return q


def test_transcendentals_match_numpy_bit_for_bit() -> None:
    """atan2 and asin in a kernel (libm through Numba) give the bits of np.arctan2 and np.arcsin."""
    rng = np.random.default_rng(0)
    y = np.concatenate([rng.normal(size=M), rng.uniform(-1, 1, M) * 1e-300, [0.0, -0.0, 1.0, -1.0, np.inf, np.nan]])
    q = np.zeros((y.size, 4))  # phi = atan2(2 (w x + y z), 1 - 2 (x^2 + y^2)) = atan2(y, -1) (general (y, x): below)
    out = np.empty((y.size, 3))
    q[:, 0], q[:, 1] = 0.5 * y, 1.0
    kernels.euler_from_quat(q, out)
    w, x, zero = q[:, 0], q[:, 1], q[:, 2]
    _same(out[:, 0], np.arctan2(2.0 * (w * x + zero * zero), 1.0 - 2.0 * (x * x + zero * zero)))
    s = np.clip(np.concatenate([rng.uniform(-1, 1, M), rng.uniform(-1, 1, M) * 1e-8, [0.0, -0.0, 1.0, -1.0]]), -1, 1)
    q = np.zeros((s.size, 4))
    q[:, 0], q[:, 2] = 1.0, 0.5 * s  # theta = asin(2 (w y - z x)) = asin(s)
    out = np.empty((s.size, 3))
    kernels.euler_from_quat(q, out)
    _same(out[:, 1], np.arcsin(s))


def test_euler_from_quat_is_numpy_formula() -> None:
    rng = np.random.default_rng(1)
    q = _unit_quats(rng, M)
    q[-1] = np.nan
    w, x, y, z = q.T
    expected = np.stack(
        [
            np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
            np.arcsin(np.minimum(np.maximum(2.0 * (w * y - z * x), -1.0), 1.0)),
            np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
        ],
        axis=1,
    )
    out = np.empty((M, 3))
    kernels.euler_from_quat(q, out)
    _same(out, expected)
    strided = np.zeros((M, 10))  # a view into a wider array, as the loop's measurement
    kernels.euler_from_quat(np.ascontiguousarray(q), strided[:, 4:7])
    _same(strided[:, 4:7], expected)


def test_wrap_is_numpy_remainder() -> None:
    """The PID's wrap (through a kernel run with every channel an angle) is wrap_angle's bits."""
    rng = np.random.default_rng(2)
    a = np.concatenate([rng.normal(scale=10, size=M), [math.pi, -math.pi, 0.0, -0.0, 3 * math.pi, 1e17, -1e-300]])
    n = a.size
    ones, zeros = np.ones(n), np.zeros(n)
    e = np.empty(n)
    started = np.zeros(n, dtype=bool)
    integral = np.zeros(n)
    # kp = 1, others 0, wide limits: out = e = wrap(r - y) with y = 0
    kernels.pid_update(a, zeros, zeros, False, np.ones(n, bool), ones, zeros, zeros, -np.inf * ones,
                       np.inf * ones, ones, 0.01, integral, np.zeros(n), np.zeros(n), started, e,
                       np.zeros(n, bool))  # fmt: skip
    _same(e, wrap_angle(a))


def _numpy_pid(r, y, rate, angle, kp, ki, kd, lo, hi, alpha, dt, integral, d, last, started):
    """The NumPy sequence of PID.update (elementwise)."""

    def wrap(v):
        return np.where(angle, wrap_angle(v), v)

    inc, err = wrap(y - last), wrap(r - y)
    filtered = d + alpha * (inc / dt - d)
    d = np.where(started, filtered, d)
    deriv = d if rate is None else np.where(np.isfinite(rate), rate, d)
    u = kp * err + ki * integral - kd * deriv
    out = np.minimum(np.maximum(u, lo), hi)
    sat = out != u
    hold = sat & ((err > 0) == (u > out)) & (err != 0)
    integral = np.where(hold, integral, integral + err * dt)
    return out, sat, integral, d, y.copy()


@pytest.mark.parametrize("with_rate", [False, True])
def test_pid_update_is_numpy_sequence(with_rate: bool) -> None:
    """Over many random channels and periods (some saturating, some not started, NaN rates): the same bits."""
    rng = np.random.default_rng(3)
    n, dt = 5000, 0.01
    angle = rng.random(n) < 0.5
    kp, ki, kd = rng.uniform(0, 50, n), rng.uniform(0, 20, n), rng.uniform(0, 10, n)
    hi = rng.uniform(0.5, 5, n)
    lo = -hi
    alpha = dt / (rng.uniform(0, 0.05, n) + dt)
    state = [np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n, bool)]  # integral, rate, last, started
    ref = [s.copy() for s in state]
    for k in range(20):
        r, y = rng.normal(scale=4, size=n), rng.normal(scale=4, size=n)
        r[rng.random(n) < 0.05] = y[rng.random(n) < 0.05] = 0.0
        rate = rng.normal(size=n) if with_rate else None
        if with_rate:
            rate[rng.random(n) < 0.3] = np.nan
        if k == 10:  # some channels reset: not started again
            for s in state + ref:
                s[: n // 3] = 0
        out, sat = np.empty(n), np.empty(n, bool)
        kernels.pid_update(r, y, rate if with_rate else np.empty(0), with_rate, angle, kp, ki, kd, lo, hi, alpha,
                           dt, *state, out, sat)  # fmt: skip
        eout, esat, ref[0], ref[1], ref[2] = _numpy_pid(r, y, rate, angle, kp, ki, kd, lo, hi, alpha, dt, *ref)
        ref[3][...] = True
        _same(out, eout)
        _same(sat, esat)
        for s, e in zip(state, ref, strict=True):
            _same(s, e)
    assert 0 < np.count_nonzero(sat) < n  # both branches of the conditional integration were taken


def test_cross_and_the_thrust_rates_command_are_numpy() -> None:
    """np.cross, and the thrust_rates mode's command: hover_map's two sides, the rate loop and
    tau = J v + omega x (J omega) as the NumPy sequence."""
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(2, M, 3)) * rng.uniform(1e-3, 1e3, size=(2, M, 1))
    inertia = np.array([0.0347563, 0.0458929, 0.0977])
    out = np.empty((M, 3))
    kernels.cross(a, b, out)
    _same(out, np.cross(a, b))
    actions = rng.uniform(-1, 1, size=(M, 4))
    actions[:100, 0] = 0.0
    collective, limit, gain, damping = (6.5, 0.5, 12.0), np.array([4.0, 4.0, 2.0]), 20.0, np.array([0.1, 0.2, 0.3])
    u = np.empty((M, 4))
    kernels.thrust_rates(actions, np.array(collective), limit, gain, damping, inertia, a, u)
    hover, low, high = collective
    a0 = actions[:, 0]
    _same(u[:, 0], np.where(a0 >= 0.0, hover + a0 * (high - hover), hover + a0 * (hover - low)))
    v_rates = gain * (actions[:, 1:] * limit - a) + damping * a
    tau = inertia * v_rates
    tau += np.cross(a, a * inertia)
    _same(u[:, 1:], tau)


def test_termination_is_numpy_tests() -> None:
    rng = np.random.default_rng(5)
    n = 20_000
    qpos, qvel = rng.normal(scale=3, size=(n, 7)), rng.normal(size=(n, 6))
    qpos[:, 3:7] /= np.linalg.norm(qpos[:, 3:7], axis=1, keepdims=True)
    qpos[rng.random(n) < 0.01, rng.integers(0, 7)] = np.nan
    qvel[rng.random(n) < 0.01, rng.integers(0, 6)] = np.inf
    qpos[:10, :3] = [1e308, 1e308, -1e308]  # a row sum that overflows in index order and not in others
    start = rng.normal(size=(n, 3))
    fly3 = np.repeat(rng.uniform(2, 8, n)[:, None], 3, axis=1)
    masks = [np.empty(n, bool) for _ in range(4)]
    count = kernels.termination(qpos, qvel, start, fly3, True, 0.05, *masks)
    with np.errstate(over="ignore"):
        non_finite = ~np.isfinite(qpos.sum(axis=1) + qvel.sum(axis=1))
    crash = qpos[:, 2] <= 0.05
    flip = np.square(qpos[:, 4:6]).sum(axis=1) >= 0.5
    away = (np.abs(qpos[:, 0:3] - start) > fly3).any(axis=1)
    for got, want in zip(masks, (non_finite, crash, flip, away), strict=True):
        _same(got, want)
    assert count == np.count_nonzero(non_finite | crash | flip | away)
    assert kernels.termination(qpos, qvel, start, fly3, False, 0.05, *masks) == np.count_nonzero(
        non_finite | crash | flip
    )
    assert not masks[3].any()


def _sequential_product(matrix: np.ndarray, x: np.ndarray) -> np.ndarray:
    """matrix @ x row by row, each sum in Python floats from the first column on (the order the kernels state)."""
    out = np.empty((x.shape[0], matrix.shape[0]))
    for k in range(x.shape[0]):
        for i in range(matrix.shape[0]):
            s = 0.0
            for j in range(matrix.shape[1]):
                s += float(matrix[i, j]) * float(x[k, j])
            out[k, i] = s
    return out


@pytest.mark.parametrize(("nx", "nu", "ny"), [(20, 4, 4), (28, 4, 8), (12, 1, 1)])
def test_observer_products_sum_in_index_order(nx: int, nu: int, ny: int) -> None:
    """The observer's update [Phi | Gamma | L] [xi; u - u_trim; y] and its output filter (I - M) z + M y are sums
    in index order (machine-independent bits), and within 1e-12 of NumPy's products."""
    rng = np.random.default_rng(6)
    n = 64
    update = rng.normal(size=(nx, nx + nu + ny)) * rng.uniform(1e-3, 1e2, size=(nx, 1))
    xi, u, y = (rng.normal(size=(n, k)) * 10.0 ** rng.uniform(-3, 2, size=(n, k)) for k in (nx, nu, ny))
    u_trim = rng.normal(size=nu)
    out = np.empty((n, nx))
    kernels.observer_update(update, xi, u, u_trim, y, out)
    stacked = np.hstack([xi, u - u_trim, y])
    _same(out, _sequential_product(update, stacked))
    np.testing.assert_allclose(
        out, stacked @ update.T, rtol=1e-12, atol=1e-12 * np.abs(stacked @ np.abs(update).T).max()
    )
    gain = rng.uniform(0, 1, size=(ny, ny))
    keep = np.eye(ny) - gain
    z = rng.normal(size=(n, ny))
    filtered = np.empty((n, ny))
    kernels.output_filter(keep, gain, z, y, filtered)
    _same(filtered, _sequential_product(keep, z) + _sequential_product(gain, y))
    np.testing.assert_allclose(filtered, z @ keep.T + y @ gain.T, rtol=1e-12, atol=1e-12)


def _run_read_only(directory: Path, argv: list[str], **kwargs) -> subprocess.CompletedProcess:
    """Run ``argv`` with ``directory`` read-only: by its mode, or, for root (whom modes do not stop), as a read-only
    bind mount in a private mount namespace (skips where neither is possible)."""
    if os.geteuid() != 0:
        directory.chmod(0o555)
        try:
            return subprocess.run(argv, capture_output=True, text=True, timeout=600, **kwargs)
        finally:
            directory.chmod(0o755)
    if shutil.which("unshare") is None:
        pytest.skip("running as root without unshare: no way to make a directory read-only")
    d = shlex.quote(str(directory))
    script = f"mount --bind {d} {d} && mount -o remount,bind,ro {d} || exit 97; exec {shlex.join(argv)}"
    run = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=600, **kwargs)
    if run.returncode == 97 or "unshare failed" in run.stderr:
        pytest.skip(f"running as root and no read-only bind mount here: {run.stderr.strip()}")
    return run


def test_kernels_load_from_a_read_only_install(tmp_path: Path) -> None:
    """The kernels' module in a read-only directory (as in a read-only install) imports, compiles and runs: Numba,
    unable to write its cache beside the module, caches in the user's cache directory instead (cold, then warm)."""
    site, home = tmp_path / "site", tmp_path / "home"
    site.mkdir()
    shutil.copy(kernels.__file__, site / "kernels.py")
    code = (
        "import sys, numpy as np; sys.path.insert(0, sys.argv[1]); import kernels as k; "
        "o = np.empty((1, 3)); k.euler_from_quat(np.array([[1.0, 0, 0, 0]]), o); print(o.tolist())"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env |= {"HOME": str(home), "XDG_CACHE_HOME": str(home / ".cache"), "PYTHONDONTWRITEBYTECODE": "1"}
    for _ in range(2):  # cold cache, then warm
        run = _run_read_only(site, [sys.executable, "-c", code, str(site)], env=env, cwd=tmp_path)
        assert run.returncode == 0, run.stderr
        assert run.stdout.strip() == "[[0.0, 0.0, 0.0]]"
    assert sorted(site.iterdir()) == [site / "kernels.py"]  # nothing written beside the module
    assert list(home.rglob("kernels.euler_from_quat*.nbi"))  # the cache index in the user's cache directory


def test_attitude_output_is_the_loops_numpy_sequence() -> None:
    """[z, phi, theta, psi] with the continuous yaw: euler_from_quat, then psi_prev + wrap(psi - psi_prev) where
    psi_prev is not NaN, bit for bit (quaternions past +-pi of yaw, gimbal lock, NaN rows)."""
    rng = np.random.default_rng(7)
    n = 50_000
    qpos = np.empty((n, 8))
    qpos[:, :3] = rng.normal(size=(n, 3))
    qpos[:, 3:7] = _unit_quats(rng, n)
    qpos[:, 7] = rng.normal(size=n)  # a flywheel's hinge angle after the quaternion
    qpos[rng.random(n) < 0.01, 4] = np.nan
    prev = rng.uniform(-10, 10, n)
    prev[rng.random(n) < 0.2] = np.nan
    y = np.full((n, 4), -1.0)
    kernels.attitude_output(qpos, prev, y)
    want = np.empty((n, 4))
    want[:, 0] = qpos[:, 2]
    kernels.euler_from_quat(qpos[:, 3:7], want[:, 1:4])
    psi = want[:, 3]
    np.copyto(psi, prev + wrap_angle(psi - prev), where=~np.isnan(prev))
    _same(y, want)


def test_generalised_input_and_gyroscopic_momentum_are_numpy() -> None:
    """Eq (27) over the rows (with the tilt clamp and NaN tilts) as NumPy's, and the flywheel rate as the sum in
    rotor order that the one-vehicle plant computes (NumPy's einsum of it within 1e-14 of the sum of |terms|)."""
    rng = np.random.default_rng(8)
    n = 20_000
    v = rng.normal(scale=5, size=(n, 4))
    eta = rng.uniform(-1.6, 1.6, size=(n, 3))
    eta[rng.random(n) < 0.01, 0] = np.nan
    m, g, inertia = rng.uniform(0.02, 3, n), np.full(n, 9.81), rng.uniform(1e-5, 0.1, size=(n, 3))
    u = np.empty((n, 4))
    kernels.generalised_input(v, eta, m, g, inertia, 0.1, u)
    cos = np.cos(eta[:, 0:2])
    tilt = np.maximum(cos[:, 0] * cos[:, 1], np.array(0.1))
    _same(u[:, 0], m * (g + v[:, 0]) / tilt)
    _same(u[:, 1:], inertia * v[:, 1:])
    f = rng.uniform(0, 8, size=(n, 4))
    spin, scale = np.tile([1.0, -1.0, 1.0, -1.0], (n, 1)), rng.uniform(100, 2000, n)
    qvel = rng.normal(size=(n, 7))
    rows = np.arange(0, n, 2)
    before = qvel.copy()
    kernels.gyroscopic_momentum(f[rows], spin, scale, rows, qvel, 6)
    r = np.sqrt(f[rows])
    plant = (((r[:, 0] - r[:, 1]) + r[:, 2]) - r[:, 3]) * scale[rows] - before[rows, 5]
    _same(qvel[rows, 6], plant)
    einsum = np.einsum("ni,ni->n", r, spin[rows]) * scale[rows] - before[rows, 5]
    assert np.all(np.abs(qvel[rows, 6] - einsum) <= 1e-14 * r.sum(axis=1) * scale[rows])  # a reordered sum's error
    _same(np.delete(qvel, rows, axis=0), np.delete(before, rows, axis=0))  # the other rows untouched
    _same(qvel[:, :6], before[:, :6])


def test_matrix_rows_sum_in_index_order_for_one_matrix_or_one_each() -> None:
    rng = np.random.default_rng(9)
    n = 500
    x = rng.normal(size=(n, 4)) * 10.0 ** rng.uniform(-2, 2, size=(n, 4))
    for matrix in (rng.normal(size=(1, 6, 4)), rng.normal(size=(n, 6, 4))):
        out = np.empty((n, 6))
        kernels.matrix_rows(matrix, x, out)
        want = np.vstack([_sequential_product(matrix[k % len(matrix)], x[k : k + 1]) for k in range(n)])
        _same(out, want)
        scale = np.einsum("...ij,...j->...i", np.abs(matrix), np.abs(x))
        assert np.all(np.abs(out - np.einsum("...ij,...j->...i", matrix, x)) <= 1e-15 * scale)


def test_saturate_is_numpys_clip_and_counts_the_nans() -> None:
    """min(max(f, lo), hi) as np.minimum(np.maximum(...)): NaNs kept, signed zeros as NumPy picks them (limits of
    0 N and -0 N), the NaNs of the result counted."""
    rng = np.random.default_rng(10)
    for n, r in ((1, 4), (3, 6), (20_000, 4)):
        f = rng.normal(size=(n, r))
        f[rng.random(f.shape) < 0.05] = np.nan
        f[rng.random(f.shape) < 0.1] = -0.0
        f[rng.random(f.shape) < 0.1] = 0.0
        lo = np.zeros((n, r))
        lo[rng.random(lo.shape) < 0.3] = -0.0
        hi = np.full((n, r), 0.5)
        hi[rng.random(hi.shape) < 0.2] = 0.0
        hi[rng.random(hi.shape) < 0.2] = -0.0
        out = np.empty((n, r))
        nans = kernels.saturate(f, lo, hi, out)
        want = np.minimum(np.maximum(f, lo), hi)
        _same(out, want)
        assert nans == np.count_nonzero(np.isnan(want))
    assert nans > 0  # the large case had NaNs to count


def test_rate_torques_are_the_thrust_rates_rate_loop() -> None:
    """The rate loop of a thrust_rates controller (per-row damping and inertia) is the thrust_rates mode's."""
    rng = np.random.default_rng(11)
    n = 5000
    omega, star = rng.normal(size=(2, n, 3)) * 3.0
    inertia = rng.uniform(1e-3, 0.1, size=(n, 3))
    damping = rng.uniform(0.0, 50.0, size=(n, 3))
    out = np.empty((n, 4))
    kernels.rate_torques(star, omega, 20.0, damping, inertia, out)
    tau = inertia * (20.0 * (star - omega) + damping * omega)
    tau += np.cross(omega, omega * inertia)
    _same(out[:, 1:], tau)


def test_env_step_kernels_are_the_numpy_sequences() -> None:
    """The env's per-step kernels against the NumPy they replaced: the state observation (state_values), the clip
    and its flags (ObservationLayout.assemble), the reward's norms with non-finite components as inf, the count of
    saturated periods."""
    from quadsim.envs.observation_modes import state_values

    rng = np.random.default_rng(12)
    n = 20_000
    qpos = np.hstack([rng.normal(size=(n, 3)) * 30, _unit_quats(rng, n)])
    qvel = rng.normal(size=(n, 6)) * 50
    qpos[:50, 0] = np.nan
    qvel[50:100, 4] = np.inf
    home, p_star, v_star = rng.normal(size=(3, n, 3))
    att_star = rng.uniform(-4, 4, size=(n, 3))
    obs = np.empty((n, 25))
    kernels.state_observation(qpos, qvel, home, p_star, v_star, att_star, obs)
    parts = state_values(qpos, qvel, home, (p_star, v_star, att_star), "quaternion")
    _same(obs[:, :22], np.concatenate(list(parts.values()), axis=1))

    bound = np.abs(rng.normal(size=25)) * 40 + 1.0
    obs[:10] = bound  # at the bound exactly: kept, not flagged
    obs[10:20] = -bound
    obs[20:30] = np.nextafter(bound, np.inf)
    out, clipped = np.empty(obs.shape, dtype=np.float32), np.empty(n, dtype=bool)
    kernels.clip_rows(obs, bound, out, clipped)
    _same(out, np.clip(obs, -bound, bound).astype(np.float32))
    _same(clipped, np.any(np.abs(obs) > bound, axis=1))

    norms = np.empty((n, 3))
    kernels.position_norms(qpos, qvel, p_star, v_star, norms)
    finite = [np.where(np.isfinite(x), x, np.inf) for x in (p_star - qpos[:, :3], v_star - qvel[:, :3], qvel[:, 3:6])]
    _same(norms, np.column_stack([np.linalg.norm(x, axis=1) for x in finite]))

    sat = rng.choice([0.0, 0.0, 0.3, -1.0, np.nan, np.inf], size=(n, 6))
    flying = rng.uniform(size=n) < 0.8
    counts = np.zeros(n, dtype=np.int64)
    kernels.count_saturated(sat, flying, counts)
    kernels.count_saturated(sat, flying, counts)
    _same(counts, 2 * (flying & np.any(sat != 0, axis=1) & np.isfinite(sat).all(axis=1)).astype(np.int64))


def test_fault_layer_is_the_banks_numpy_layer() -> None:
    """One fault layer (bias/gain, drift, stuck at a value or at the captured signal, intermittent windows, ends,
    a row mask) against the NumPy sequence of FaultBank's layer."""
    rng = np.random.default_rng(13)
    n, width, tol = 3000, 4, 1e-9
    vehicle = np.arange(n, dtype=np.int64)
    index = vehicle * width + rng.integers(0, width, n)
    t = rng.uniform(0, 5, n)
    onset = rng.uniform(0, 4, n)
    start, stop = onset - tol, np.where(rng.uniform(size=n) < 0.5, np.inf, onset + rng.uniform(0, 2, n)) - tol
    kind = rng.integers(0, 4, n)  # 0 bias/gain, 1 drift, 2 stuck, 3 intermittent
    gain = np.where(kind == 0, rng.uniform(0.5, 1.5, n), np.where(kind == 2, 0.0, 1.0))
    gain[kind == 3] = 0.8
    bias = np.where((kind == 0) | (kind == 3), rng.normal(size=n), 0.0)
    rate, period, duty = rng.normal(size=n), rng.uniform(0.1, 1, n), rng.uniform(0.1, 0.9, n)
    value = np.where(rng.uniform(size=n) < 0.5, np.nan, rng.normal(size=n))
    intermittent, stuck, drift = kind == 3, kind == 2, kind == 1
    rows = rng.uniform(size=n) < 0.9
    held = np.where(rng.uniform(size=n) < 0.3, rng.normal(size=n), np.nan)
    signal = rng.normal(size=(n, width))
    flat = signal.copy().reshape(-1)
    held_k = held.copy()
    kernels.fault_layer(flat, index, t, vehicle, rows, start, stop, onset, gain, bias, rate, value, period, duty,
                        intermittent, stuck, drift, held_k, vehicle, tol)  # fmt: skip
    # the bank's NumPy layer
    ref = signal.copy().reshape(-1)
    te = t[vehicle]
    active = (te >= start) & (te < stop) & rows[vehicle]
    phase = ((te - onset + tol) % period) / period
    active &= ~intermittent | (phase < duty)
    cur = ref[index]
    new = gain * cur + bias
    new = np.where(drift, new + rate * (te - onset), new)
    held_n = held.copy()
    capture = active & stuck & np.isnan(value) & np.isnan(held_n)
    held_n[capture] = cur[capture]
    new = np.where(stuck, np.where(np.isnan(value), held_n, value), new)
    ref[index] = np.where(active, new, cur)
    _same(flat, ref)
    _same(held_k, held_n)


@pytest.mark.parametrize("dim", [1, 4, 6])
def test_position_terms_are_the_numpy_terms_and_their_sum(dim: int) -> None:
    """The position tasks' terms and reward against the NumPy terms and ``sum(terms.values())``."""
    rng = np.random.default_rng(14 + dim)
    n = 20_000
    t = np.tanh(rng.exponential(size=(n, 3)))
    action = rng.uniform(-1, 1, size=(n, dim))
    terms, reward = np.empty((n, 5)), np.empty(n)
    kernels.position_terms(t, action, terms, reward)
    ref = {"alive": np.full(n, 2.0), "position": -t[:, 0], "velocity": -0.5 * t[:, 1], "rates": -0.2 * t[:, 2],
           "action": -0.1 * np.mean(action**2, axis=1)}  # fmt: skip
    _same(terms, np.column_stack(list(ref.values())))
    _same(reward, sum(ref.values()))
