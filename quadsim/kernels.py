"""The compiled per-period arithmetic: Numba kernels over the (N, ...) arrays of the closed loop.

One vehicle (N = 1) and a batch run the same kernel; each kernel does, element by element, the same IEEE operations
in the same order as the NumPy sequence it replaces, so that every rollout stays bit-identical
(``tests/test_kernels.py`` checks each against that NumPy sequence, and the transcendentals, ``atan2`` and ``asin``,
against NumPy's ufuncs over many random inputs). What a kernel saves is NumPy's per-call overhead on arrays of a few
rows, not arithmetic.

The bottom layer of the package: it imports nothing of quadsim, so that the rotations, the control law, the
controllers and the loop all import it at module level.

Compiled with ``numba.njit(cache=True)``: the machine code is cached beside this file in ``__pycache__``, or, where
the package directory is not writable (a read-only install), in Numba's per-user cache directory
(``$NUMBA_CACHE_DIR`` when set, else ``~/.cache/numba`` style locations), which Numba picks by itself.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "attitude_output",
    "clip_rows",
    "control_chain",
    "count_saturated",
    "cross",
    "end_chain",
    "euler_from_quat",
    "fault_layer",
    "generalised_input",
    "gyroscopic_momentum",
    "matrix_product",
    "matrix_rows",
    "mix_saturate",
    "observer_update",
    "output_filter",
    "pid_update",
    "position_norms",
    "position_terms",
    "rate_torques",
    "row_norms",
    "saturate",
    "state_observation",
    "termination",
    "thrust_rates",
]


@numba.njit(cache=True)
def euler_from_quat(q: np.ndarray, out: np.ndarray) -> None:
    """ZYX Euler angles (phi, theta, psi) (rad) of unit quaternions ``q`` (N, 4) (w, x, y, z), written into ``out``
    (N, 3)::

        phi   = atan2(2 (w x + y z), 1 - 2 (x^2 + y^2))
        theta = asin(clip(2 (w y - z x), -1, 1))
        psi   = atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))

    (a NaN argument stays NaN through the clip, as with ``np.minimum`` / ``np.maximum``).
    """
    for i in range(q.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = _euler(q[i, 0], q[i, 1], q[i, 2], q[i, 3])


@numba.njit(cache=True)
def _euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """(phi, theta, psi) of one unit quaternion: the formulas of :func:`euler_from_quat`."""
    s = 2.0 * (w * y - z * x)
    if s < -1.0:
        s = -1.0
    elif s > 1.0:
        s = 1.0
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return phi, math.asin(s), math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@numba.njit(cache=True)
def _wrap(angle: float) -> float:
    """``angle`` (rad) wrapped to [-pi, pi): (angle + pi) mod 2 pi - pi, mod with the sign of the divisor (NumPy's
    and Python's ``%``)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def pid_update(
    reference, measurement, rate, has_rate, angle, kp, ki, kd, lo, hi, alpha, dt,
    integral, filtered_rate, last, started, out, saturated,
) -> None:  # fmt: skip
    """One period of :class:`~quadsim.agents.pid.PID` on M channels (flat (M,) arrays; state updated in place).

    Per channel, with wrap(.) to [-pi, pi) where ``angle``::

        e = wrap(r - y),   dy = wrap(y - y_last),   d = d + alpha (dy / dt - d)   (only once y_last exists)
        u = Kp e + Ki I - Kd d'    (d' = the given ``rate`` where ``has_rate`` and it is finite, else d)
        v = min(max(u, v_min), v_max),   saturated = v != u
        I = I + e dt   unless saturated and (e > 0) == (u > v) and e != 0   (conditional integration)

    Units: v in m/s^2 or rad/s^2, e in m or rad, dt in s, alpha = dt / (tau_d + dt) (1).
    """
    for i in range(measurement.shape[0]):
        y = measurement[i]
        dy = y - last[i]
        e = reference[i] - y
        if angle[i]:
            dy = _wrap(dy)
            e = _wrap(e)
        d = filtered_rate[i]
        if started[i]:
            d = d + alpha[i] * (dy / dt - d)
            filtered_rate[i] = d
        last[i] = y
        started[i] = True
        if has_rate and math.isfinite(rate[i]):
            d = rate[i]
        u = kp[i] * e + ki[i] * integral[i] - kd[i] * d
        v = u
        if v < lo[i]:
            v = lo[i]
        if v > hi[i]:
            v = hi[i]
        out[i] = v
        sat = v != u
        saturated[i] = sat
        if not (sat and ((e > 0) == (u > v)) and e != 0):
            integral[i] = integral[i] + e * dt


@numba.njit(cache=True)
def cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out`` (N, 3) = a x b of (N, 3) arrays: (a1 b2 - a2 b1, a2 b0 - a0 b2, a0 b1 - a1 b0), as ``np.cross``."""
    for i in range(a.shape[0]):
        a0, a1, a2 = a[i, 0], a[i, 1], a[i, 2]
        b0, b1, b2 = b[i, 0], b[i, 1], b[i, 2]
        out[i, 0] = a1 * b2 - a2 * b1
        out[i, 1] = a2 * b0 - a0 * b2
        out[i, 2] = a0 * b1 - a1 * b0


@numba.njit(cache=True)
def termination(qpos, qvel, start, fly_away3, limited, crash_height, non_finite, crash, flip, away) -> int:
    """The termination tests of the N vehicles (boolean (N,) outputs), and how many vehicles fail any of them.

    ::

        non_finite:  sum(qpos) + sum(qvel) is not finite (row sums in index order, as NumPy's row sums of an
                     (N, 7) and an (N, 6) array: an overflow gives the same verdict)
        crash:       z <= crash_height (m)
        flip:        x^2 + y^2 >= 1/2 of the quaternion (w, x, y, z) = qpos[3:7], i.e. body z . world z <= 0
        away:        |p_j - start_j| > fly_away3_j (m) for some axis j (only where ``limited``)
    """
    count = 0
    for i in range(qpos.shape[0]):
        sp = qpos[i, 0]
        for j in range(1, qpos.shape[1]):
            sp += qpos[i, j]
        sv = qvel[i, 0]
        for j in range(1, qvel.shape[1]):
            sv += qvel[i, j]
        nf = not math.isfinite(sp + sv)
        cr = qpos[i, 2] <= crash_height
        fl = qpos[i, 4] * qpos[i, 4] + qpos[i, 5] * qpos[i, 5] >= 0.5
        aw = False
        if limited:
            for j in range(3):
                if abs(qpos[i, j] - start[i, j]) > fly_away3[i, j]:
                    aw = True
        non_finite[i], crash[i], flip[i], away[i] = nf, cr, fl, aw
        if nf or cr or fl or aw:
            count += 1
    return count


@numba.njit(cache=True)
def observer_update(update, xi, u, u_trim, y_o, out) -> None:
    """One period of the PI observer's combined update (eq 33), row by row, into ``out`` (N, n + r)::

        xi_{k+1} = [Phi | Gamma | L_bar] [xi_k; u_k - u_trim; y_o,k]

    for ``update`` = [Phi | Gamma | L_bar] (n + r, n + r + p + q), estimates ``xi`` (N, n + r), physical inputs
    ``u`` (N, p; N, N m), their trim ``u_trim`` (p,) and observer outputs ``y_o`` (N, q; m, rad). Each sum runs over
    the columns in index order from the first, in IEEE double without fused multiply-adds: the same bits for every
    vehicle, any N, on every machine (NumPy's einsum adds in SIMD lanes whose width depends on the CPU). ``out``
    must not be ``xi``.
    """
    nx, nu = xi.shape[1], u.shape[1]
    for k in range(xi.shape[0]):
        for i in range(update.shape[0]):
            s = 0.0
            for j in range(nx):
                s += update[i, j] * xi[k, j]
            for j in range(nu):
                s += update[i, nx + j] * (u[k, j] - u_trim[j])
            for j in range(y_o.shape[1]):
                s += update[i, nx + nu + j] * y_o[k, j]
            out[k, i] = s


@numba.njit(cache=True)
def output_filter(keep, gain, z, y, out) -> None:
    """The observer's output filter, row by row, into ``out`` (N, q): z_{k+1} = (I - M) z_k + M y_k, for ``keep``
    = I - M and ``gain`` = M (q, q), the filtered outputs ``z`` and the measurements ``y`` (N, q; m, rad); each
    product summed in index order (as :func:`observer_update`), then the two added. ``out`` must not be ``z``."""
    for k in range(z.shape[0]):
        for i in range(keep.shape[0]):
            a = 0.0
            b = 0.0
            for j in range(keep.shape[1]):
                a += keep[i, j] * z[k, j]
            for j in range(gain.shape[1]):
                b += gain[i, j] * y[k, j]
            out[k, i] = a + b


@numba.njit(cache=True)
def gyroscopic_momentum(thrusts, spin, scale, rows, qvel, dof) -> None:
    """The flywheel's hinge rate of vehicles ``rows`` (the rotors' net angular momentum, about body z), in place in
    ``qvel`` (N, nv)::

        Omega_Gamma = (sum_i sqrt(f_i) spin_i) scale,   qvel[dof] = Omega_Gamma - r

    for rotor thrusts ``thrusts`` (len(rows), R; N, row k for vehicle rows[k]), ``spin`` (N, R) and ``scale`` (N,):
    a plus quad's rotor spins (+-1) and 1 / sqrt(k), or an airframe's spin_i / sqrt(kf_i) and 1. The sum in rotor
    order, as the one-vehicle plant's (sqrt f1 - sqrt f2 + sqrt f3 - sqrt f4) / sqrt(k); r = qvel[5] (rad/s).
    """
    for k in range(rows.shape[0]):
        i = rows[k]
        s = math.sqrt(thrusts[k, 0]) * spin[i, 0]
        for j in range(1, thrusts.shape[1]):
            s += math.sqrt(thrusts[k, j]) * spin[i, j]
        qvel[i, dof] = s * scale[i] - qvel[i, 5]


@numba.njit(cache=True)
def generalised_input(v, eta, m, g, inertia, min_tilt, out) -> None:
    """Eq (27) row by row into ``out`` (N, 4): u = [T (N), tau_phi, tau_theta, tau_psi (N m)]::

        T = m (g + v_z) / max(cos(phi) cos(theta), min_tilt),   tau = (Ixx, Iyy, Izz) v_eta

    for virtual accelerations ``v`` (N, 4; m/s^2, rad/s^2), attitudes ``eta`` (N, >= 2; rad), masses ``m`` (N,; kg),
    gravity ``g`` (N,; m/s^2) and inertias ``inertia`` (N, 3; kg m^2); NaN tilts stay NaN (as ``np.maximum``).
    """
    for i in range(v.shape[0]):
        tilt = math.cos(eta[i, 0]) * math.cos(eta[i, 1])
        if tilt < min_tilt:
            tilt = min_tilt
        out[i, 0] = m[i] * (g[i] + v[i, 0]) / tilt
        out[i, 1] = inertia[i, 0] * v[i, 1]
        out[i, 2] = inertia[i, 1] * v[i, 2]
        out[i, 3] = inertia[i, 2] * v[i, 3]


@numba.njit(cache=True)
def attitude_output(qpos, previous_psi, y) -> None:
    """The paper's outputs [z, phi, theta, psi] (m, rad) of each vehicle into ``y[:, 0:4]``, from ``qpos`` (N, >= 7:
    position, then the unit quaternion (w, x, y, z)), with a continuous yaw::

        psi = psi_prev + wrap(psi - psi_prev)   where psi_prev (``previous_psi``, N) is not NaN

    (``euler_from_quat`` wraps psi to (-pi, pi]; the observer and the yaw rate must not see the 2 pi jump when the
    vehicle turns past +-pi). The arithmetic of :func:`euler_from_quat` and of ``wrap_angle``.
    """
    for i in range(qpos.shape[0]):
        phi, theta, psi = _euler(qpos[i, 3], qpos[i, 4], qpos[i, 5], qpos[i, 6])
        y[i, 0], y[i, 1], y[i, 2] = qpos[i, 2], phi, theta
        prev = previous_psi[i]
        if not math.isnan(prev):
            psi = prev + _wrap(psi - prev)
        y[i, 3] = psi


@numba.njit(cache=True)
def matrix_rows(matrix, x, out) -> None:
    """``out`` (N, R) = matrix_k x_k row by row, for ``matrix`` (1 or N, R, C) (one matrix for every row, or one
    each) and ``x`` (N, C): each sum over the columns in index order from the first (the mixer's eq (8) and (26))."""
    one = matrix.shape[0] == 1
    for k in range(x.shape[0]):
        a = matrix[0] if one else matrix[k]
        for i in range(a.shape[0]):
            s = a[i, 0] * x[k, 0]
            for j in range(1, a.shape[1]):
                s += a[i, j] * x[k, j]
            out[k, i] = s


@numba.njit(cache=True)
def row_norms(x, out) -> None:
    """``out`` (N,) = the Euclidean norm of each row of ``x`` (N, C), sqrt((x_0^2 + x_1^2) + ...) in index order
    (``np.linalg.norm(x, axis=1)``'s sum of squares for rows of fewer than eight)."""
    for i in range(x.shape[0]):
        s = 0.0
        for j in range(x.shape[1]):
            s += x[i, j] * x[i, j]
        out[i] = math.sqrt(s)


@numba.njit(cache=True)
def thrust_rates(a, collective, rate_limit, gain, damping, inertia, omega, out) -> None:
    """The ``thrust_rates`` action mode's command, row by row into ``out`` (N, 4) = [T (N), tau (N m)], for clipped
    actions ``a`` (N, 4) in [-1, 1], ``collective`` = (hover, low, high) thrust (N) and the gyro ``omega`` (N, 3;
    rad/s)::

        T = hover + a_0 (high - hover)  (a_0 >= 0),   hover + a_0 (hover - low)  (a_0 < 0)
        v = K (a_1:4 r_max - omega) + d omega,   tau = J v + omega x (J omega)

    with the rate limits r_max = ``rate_limit`` (3,; rad/s), the gain K = ``gain`` (1/s), the channels' damping
    d = ``damping`` (3,; 1/s) and the diagonal inertia J = ``inertia`` (3,; kg m^2): the arithmetic of
    ``hover_map`` and of the NumPy rate loop it replaced.
    """
    hover, low, high = collective[0], collective[1], collective[2]
    for i in range(a.shape[0]):
        a0 = a[i, 0]
        out[i, 0] = hover + a0 * (high - hover) if a0 >= 0.0 else hover + a0 * (hover - low)
        _rate_row(a[i, 1] * rate_limit[0], a[i, 2] * rate_limit[1], a[i, 3] * rate_limit[2], omega, i, gain,
                  damping, inertia, out)  # fmt: skip


@numba.njit(cache=True)
def rate_torques(omega_star, omega, gain, damping, inertia, out) -> None:
    """The body-rate loop's torques, row by row into ``out`` (N, 4) columns 1..3 (N m), for the rate set-points
    ``omega_star`` (N, 3; rad/s) and the gyro ``omega`` (N, 3; rad/s)::

        v = K (omega* - omega) + d omega,   tau = J v + omega x (J omega)

    with the gain K = ``gain`` (1/s), each row's channel damping d = ``damping`` (N, 3; 1/s) and diagonal inertia
    J = ``inertia`` (N, 3; kg m^2): the arithmetic of :func:`thrust_rates`' rate loop
    (:class:`quadsim.control.rate_loop.RateLoop`)."""
    for i in range(omega.shape[0]):
        _rate_row(omega_star[i, 0], omega_star[i, 1], omega_star[i, 2], omega, i, gain, damping[i], inertia[i], out)


@numba.njit(cache=True)
def _rate_row(s0, s1, s2, omega, i, gain, damping, inertia, out) -> None:
    """Row i of the rate loop: ``out[i, 1:4]`` = J (K (s - omega_i) + d omega_i) + omega_i x (J omega_i) for the
    set-points (s0, s1, s2) (rad/s), the damping ``damping`` (3,) and the diagonal inertia ``inertia`` (3,)."""
    jx, jy, jz = inertia[0], inertia[1], inertia[2]
    w0, w1, w2 = omega[i, 0], omega[i, 1], omega[i, 2]
    v0 = gain * (s0 - w0) + damping[0] * w0
    v1 = gain * (s1 - w1) + damping[1] * w1
    v2 = gain * (s2 - w2) + damping[2] * w2
    h0, h1, h2 = w0 * jx, w1 * jy, w2 * jz
    out[i, 1] = jx * v0 + (w1 * h2 - w2 * h1)
    out[i, 2] = jy * v1 + (w2 * h0 - w0 * h2)
    out[i, 3] = jz * v2 + (w0 * h1 - w1 * h0)


@numba.njit(cache=True)
def saturate(x, lo, hi, out) -> int:
    """``out`` (N, R) = min(max(x, lo), hi) element by element for rotor thrusts ``x`` (N, R) and limits ``lo``,
    ``hi`` (N, R) (N); returns how many elements of ``out`` are NaN. NumPy's ``np.minimum(np.maximum(x, lo), hi)``
    bit for bit: a NaN stays NaN, and of two equal values (+0 and -0) the limit is taken."""
    nans = 0
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            v = x[i, j]
            if not (v > lo[i, j] or math.isnan(v)):
                v = lo[i, j]
            if not (v < hi[i, j] or math.isnan(v)):
                v = hi[i, j]
            out[i, j] = v
            if math.isnan(v):
                nans += 1
    return nans


def matrix_product(matrix: np.ndarray, x: np.ndarray, stacked: np.ndarray | None = None) -> np.ndarray:
    """``matrix`` (R, C) or (N, R, C) times ``x`` (C,) or (N, C), row by row by :func:`matrix_rows` (one vehicle's
    numbers the same alone or among N; ``stacked``: the matrix as matrix_rows takes it, (1 or N, R, C) C-contiguous,
    when the caller keeps one); other shapes broadcast by ``np.einsum("...ij,...j->...i")``."""
    x = np.asarray(x, dtype=float)
    rows = x.reshape(-1, x.shape[-1]) if x.ndim else x
    stack = matrix.shape[0] if matrix.ndim == 3 else 1
    if x.ndim not in (1, 2) or matrix.ndim not in (2, 3) or stack not in (1, len(rows)) or x.ndim < matrix.ndim - 1:
        return np.einsum("...ij,...j->...i", matrix, x)
    if stacked is None:
        stacked = np.ascontiguousarray(matrix.reshape(-1, *matrix.shape[-2:]), dtype=float)
    out = np.empty((len(rows), matrix.shape[-2]))
    matrix_rows(stacked, rows, out)
    return out.reshape(*x.shape[:-1], matrix.shape[-2])


@numba.njit(cache=True)
def state_observation(qpos, qvel, home, p_star, v_star, att_star, out) -> None:
    """The ``state`` observation's parts with the quaternion attitude (float64, before clipping), row by row into
    ``out`` (N, >= 22) columns 0..21, from the plant's qpos (N, >= 7) and qvel (N, >= 6), the start ``home`` (N, 3)
    and the targets p*, v*, [phi*, theta*, psi*] (N, 3 each; m, m/s, rad)::

        [p - home, v, q (w x y z), omega, p* - p, v* - v, wrap(att* - euler(q))]

    (``quadsim.envs.observation_modes.state_values``' arithmetic: the same subtractions, :func:`euler_from_quat`'s
    formulas and the wrap of ``quadsim.physics.rotations.wrap_angle``)."""
    for i in range(qpos.shape[0]):
        for j in range(3):
            out[i, j] = qpos[i, j] - home[i, j]
            out[i, 3 + j] = qvel[i, j]
            out[i, 10 + j] = qvel[i, 3 + j]
            out[i, 13 + j] = p_star[i, j] - qpos[i, j]
            out[i, 16 + j] = v_star[i, j] - qvel[i, j]
        for j in range(4):
            out[i, 6 + j] = qpos[i, 3 + j]
        phi, theta, psi = _euler(qpos[i, 3], qpos[i, 4], qpos[i, 5], qpos[i, 6])
        out[i, 19] = _wrap(att_star[i, 0] - phi)
        out[i, 20] = _wrap(att_star[i, 1] - theta)
        out[i, 21] = _wrap(att_star[i, 2] - psi)


@numba.njit(cache=True)
def clip_rows(x, bound, out, clipped) -> None:
    """``out`` (N, D) float32 = min(max(x, -bound), bound) of ``x`` (N, D) float64 with the symmetric ``bound`` (D,),
    and ``clipped`` (N,) = whether some |x| of the row exceeds its bound: ``np.clip(x, -bound,
    bound).astype(np.float32)`` and ``np.any(np.abs(x) > bound, axis=1)``, a NaN staying NaN and not counted."""
    for i in range(x.shape[0]):
        flag = False
        for j in range(x.shape[1]):
            v = x[i, j]
            b = bound[j]
            if abs(v) > b:
                flag = True
            if v < -b:
                v = -b
            elif v > b:
                v = b
            out[i, j] = np.float32(v)
        clipped[i] = flag


@numba.njit(cache=True)
def position_norms(qpos, qvel, p_star, v_star, out) -> None:
    """The norms the position tasks' reward reads, row by row into ``out`` (N, 3)::

        [|p* - p|, |v* - v|, |omega|]

    from the plant's qpos (N, >= 3) and qvel (N, >= 6) and the targets p*, v* (N, 3; m, m/s), with every
    non-finite component taken as +inf (``np.where(np.isfinite(x), x, np.inf)``) and the sums of squares in index
    order (:func:`row_norms`)."""
    for i in range(qpos.shape[0]):
        sp = 0.0
        sv = 0.0
        sw = 0.0
        for j in range(3):
            e = p_star[i, j] - qpos[i, j]
            if not math.isfinite(e):
                e = math.inf
            sp += e * e
            e = v_star[i, j] - qvel[i, j]
            if not math.isfinite(e):
                e = math.inf
            sv += e * e
            e = qvel[i, 3 + j]
            if not math.isfinite(e):
                e = math.inf
            sw += e * e
        out[i, 0] = math.sqrt(sp)
        out[i, 1] = math.sqrt(sv)
        out[i, 2] = math.sqrt(sw)


@numba.njit(cache=True)
def count_saturated(saturation, flying, counts) -> None:
    """``counts`` (N,) int64 += 1 where the vehicle was ``flying`` (N,) and its rotors' ``saturation`` (N, R) (N) has
    a non-zero entry and no NaN or inf: ``flying & np.any(s != 0, axis=1) & np.isfinite(s).all(axis=1)``."""
    for i in range(saturation.shape[0]):
        if not flying[i]:
            continue
        nonzero = False
        finite = True
        for j in range(saturation.shape[1]):
            v = saturation[i, j]
            if v != 0.0:
                nonzero = True
            if not math.isfinite(v):
                finite = False
        if nonzero and finite:
            counts[i] += 1


@numba.njit(cache=True)
def control_chain(
    reference, y, angle, kp, ki, kd, v_lo, v_hi, alpha, dt, integral, filtered_rate, last, started, v, saturated,
    override_mask, override, m, g, inertia, min_tilt, command_mask, command, u_cmd, ftc_u, ftc_f, f_hat, u, mix,
    inverse, requested, thrust_lo, thrust_hi, clipped,
) -> int:  # fmt: skip
    """The closed loop's control stages of one period for N plus quads under the default PID, in one call: the
    kernels each stage calls on its own, in the loop's order, on (N, 4) rows::

        v      = PID(reference, y)                           (pid_update; the PID's flat gains and state)
        v[:, j] = override[:, j]        where override_mask[j]  (an agent's virtual accelerations)
        u_cmd  = eq (27)(v, y[:, 1:3])                        (generalised_input)
        u_cmd[:, j] = command[:, j]     where command_mask[j]   (an agent's channels of u)
        u      = u_cmd;  u[:, ftc_u[k]] -= f_hat[:, ftc_f[k]]    (FTC input side, eq 35)
        requested = inverse u;  clipped = min(max(requested, lo), hi)   (eq 26 and the rotor limits; only if ``mix``)

    Returns the number of NaN thrusts (0 when not ``mix``: the caller applies the actuator faults first)."""
    pid_update(reference.reshape(-1), y.reshape(-1), _EMPTY, False, angle, kp, ki, kd, v_lo, v_hi, alpha, dt,
               integral, filtered_rate, last, started, v.reshape(-1), saturated.reshape(-1))  # fmt: skip
    n = v.shape[0]
    for j in range(4):
        if override_mask[j]:
            for i in range(n):
                v[i, j] = override[i, j]
    generalised_input(v, y[:, 1:], m, g, inertia, min_tilt, u_cmd)
    for j in range(4):
        if command_mask[j]:
            for i in range(n):
                u_cmd[i, j] = command[i, j]
    for i in range(n):
        for j in range(4):
            u[i, j] = u_cmd[i, j]
        for k in range(ftc_u.shape[0]):
            u[i, ftc_u[k]] -= f_hat[i, ftc_f[k]]
    if not mix:
        return 0
    matrix_rows(inverse, u, requested)
    return saturate(requested, thrust_lo, thrust_hi, clipped)


@numba.njit(cache=True)
def mix_saturate(inverse, u, thrust_lo, thrust_hi, requested, clipped) -> int:
    """requested = inverse u row by row (:func:`matrix_rows`, eq 26) and clipped = min(max(requested, lo), hi)
    (:func:`saturate`): the tail of :func:`control_chain`, for the periods whose actuator faults act between u and
    the mixer. Returns the number of NaN thrusts."""
    matrix_rows(inverse, u, requested)
    return saturate(requested, thrust_lo, thrust_hi, clipped)


@numba.njit(cache=True)
def fault_layer(
    flat, index, t, vehicle, rows, start, stop, onset, gain, bias, rate, value, period, duty, intermittent, stuck,
    drift, held, entry, tol,
) -> int:  # fmt: skip
    """One composition layer of the fault bank (:class:`quadsim.faults.bank.FaultBank`) on the flat signal ``flat``
    (N x width), for layers without noise or delay faults; returns how many of its faults acted. Per fault j (its
    signal entry ``index[j]``, its vehicle's time t = ``t[vehicle[j]]``, s)::

        active  = start <= t < stop  [and rows[vehicle]]  [and, intermittent: ((t - onset + tol) mod P) / P < duty]
        s_f     = gain s + bias  [+ rate (t - onset), drift]  [stuck: value, or the s held at its first active call]

    written where active: the arithmetic and order of the bank's NumPy layer. ``held`` (the bank's, by ``entry``)
    keeps a stuck fault's captured value; ``rows`` of length 0 means every vehicle."""
    acted = 0
    for j in range(index.shape[0]):
        te = t[vehicle[j]]
        active = te >= start[j] and te < stop[j]
        if rows.shape[0] and not rows[vehicle[j]]:
            active = False
        if intermittent[j] and active:
            phase = ((te - onset[j] + tol) % period[j]) / period[j]
            active = phase < duty[j]
        if not active:
            continue
        acted += 1
        cur = flat[index[j]]
        new = gain[j] * cur + bias[j]
        if drift[j]:
            new = new + rate[j] * (te - onset[j])
        if stuck[j]:
            if math.isnan(value[j]):
                e = entry[j]
                if math.isnan(held[e]):
                    held[e] = cur
                new = held[e]
            else:
                new = value[j]
        flat[index[j]] = new
    return acted


@numba.njit(cache=True)
def end_chain(
    observe, update, xi, u, u_trim, y_o, xi_out, no, f_hat, columns, k, qpos, qvel, start, fly_away3, limited,
    crash_height, non_finite, crash, flip, away,
) -> int:  # fmt: skip
    """The closed loop's end of a period for N vehicles that were all stepped, in one call: the kernels each stage
    calls on its own, in the loop's order::

        xi_{k+1} = [Phi | Gamma | L_bar] [xi_k; u_k - u_trim; y_o,k]     (observer_update; only if ``observe``)
        f_hat[:, columns[c]] = xi_{k+1}[:, no + c]                        (the fault estimates the next period uses)
        k += 1                                                            (each vehicle's period count)
        the termination tests                                             (termination; returns its count)
    """
    if observe:
        observer_update(update, xi, u, u_trim, y_o, xi_out)
        for i in range(xi_out.shape[0]):
            for c in range(columns.shape[0]):
                f_hat[i, columns[c]] = xi_out[i, no + c]
    for i in range(k.shape[0]):
        k[i] += 1
    return termination(qpos, qvel, start, fly_away3, limited, crash_height, non_finite, crash, flip, away)


@numba.njit(cache=True)
def position_terms(t, action, terms, reward) -> None:
    """The position tasks' reward terms and their sum, row by row, from ``t`` (N, 3) = tanh of the scaled norms
    (NumPy's tanh: ``quadsim.envs.tasks.reward_terms``) and the clipped actions ``action`` (N, dim < 8)::

        terms = [2, -t_0, -0.5 t_1, -0.2 t_2, -0.1 (a_0^2 + a_1^2 + ...) / dim]   (the sum in index order)
        reward = (((2 - t_0) - 0.5 t_1) - 0.2 t_2) + action term

    (the arithmetic and order of the NumPy terms and of ``sum(terms.values())``)."""
    dim = action.shape[1]
    for i in range(t.shape[0]):
        s = action[i, 0] * action[i, 0]
        for j in range(1, dim):
            s += action[i, j] * action[i, j]
        terms[i, 0] = 2.0
        terms[i, 1] = -t[i, 0]
        terms[i, 2] = -0.5 * t[i, 1]
        terms[i, 3] = -0.2 * t[i, 2]
        terms[i, 4] = -0.1 * (s / dim)
        reward[i] = (((terms[i, 0] + terms[i, 1]) + terms[i, 2]) + terms[i, 3]) + terms[i, 4]


_EMPTY = np.empty(0)
