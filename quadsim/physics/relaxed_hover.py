"""Relaxed hover after a complete rotor loss: the vehicle gives up yaw and spins about a tilted primary axis.

Mueller and D'Andrea ("Stability and control of a quadrocopter despite the complete loss of one, two, or three
propellers", ICRA 2014; "Relaxed hover solutions for multicopters", IJRR 2016) hover a multirotor that can no longer
hold a static hover (:mod:`quadsim.physics.controllability`: the hover wrench is on or outside the attainable set)
by letting it spin at a constant body rate ``omega_bar n`` about a primary axis ``n`` fixed in the body, with ``n``
pointing up in the world. Sun, Wang, Smeur, de Croon et al. (ICRA 2020; IEEE T-RO 2021) control it by incremental
nonlinear dynamic inversion (:mod:`quadsim.agents.ft_indi`).

The equilibrium solved here is that of the rigid body the plant flies (:mod:`quadsim.physics.airframe_model`), in
body axes, with every parameter from the :class:`~quadsim.physics.airframe.Airframe`::

    J omega_dot = tau(f) - omega x J omega - Ar omega - omega x (0, 0, h(f))       (rotational dynamics)
    n_dot       = -omega x n                                                       (a world-fixed vector in body axes)

with ``tau(f) = B[1:4] f`` (the effectiveness rows of the moments, yaw reaction torque ``-spin_i kappa_i f_i``,
kappa = km / kf), ``Ar`` the airframe's rotational drag and ``h = I_r sum_i spin_i sqrt(f_i / kf_i)`` the rotors'
angular momentum (the gyroscopic term). A relaxed hover is ``omega = omega_bar n`` constant, which makes ``n_dot = 0``,
with::

    tau(f) = omega_bar^2 n x J n + omega_bar Ar n + omega_bar n x (0, 0, h(f))         (3 moment equations, N m)
    (sum_i f_i) n_z = m g                                                              (the vertical force, N)

and ``|n| = 1``, the lost rotors' ``f_i = 0`` and the others within ``[f_min_i, f_max_i]``. The thrust ``T z_B``
then has the constant component ``T n_z`` along ``n`` (up, balancing gravity) and a component ``T sqrt(1 - n_z^2)``
that turns with the body at ``omega_bar``: the centre of mass circles with radius ``T sqrt(1 - n_z^2) /
(m omega_bar^2)`` (without linear drag), about a fixed point on average. With K live rotors the unknowns are
``omega_bar``, ``n`` (two degrees of freedom) and K thrusts against four equations: a family of K - 2 dimensions.
:func:`relaxed_hover` picks the member with the largest thrust margin ``t = min_i min(f_i - f_min_i, f_max_i - f_i)``
over the live rotors (``scipy.optimize.minimize``, SLSQP, several starts) and polishes it by Newton steps on the
equations (residual below 1e-12 m g). The equilibrium exists within the rotor limits iff the largest margin is
``>= 0``; a negative one says by how much (N) the best member leaves them.

Note on the yaw balance (z row): for a symmetric body (``I_xx = I_yy``) the inertial term has no z component, so
the rotors' yaw torque ``-sum_i spin_i kappa f_i`` must equal ``omega_bar Ar n_z`` (plus the small gyroscopic
part). With ``Ar = 0`` the remaining rotors must cancel their own yaw torque (a quad that lost rotor 1 needs
``f_3 = f_2 + f_4``, and lost two opposite rotors, both of the other spin, cannot at all); with a large ``Ar`` (the
paper's 0.2 N m s/rad against kappa = 0.038 m) the spin must be slow (``omega_bar n_z = kappa (f_2 + f_4 - f_3) /
Ar``, under 1 rad/s), so the rotor opposite the lost one almost stops and the hover is nearly static.

Stability and controllability (:attr:`RelaxedHover.eigenvalues`, :attr:`RelaxedHover.ctrb_rank`): the reduced
attitude state ``x = (a_1, a_2, delta omega)``, five states, with ``n = (n_bar + E a) / |n_bar + E a|`` (E an
orthonormal basis of the plane normal to ``n_bar``, body axes), linearised about the equilibrium (central
differences of the dynamics above); the inputs are the live rotors' thrust increments with the total thrust held
(what is left for the attitude once the altitude takes ``sum f``). ``controllable``: the rank of
``control.ctrb(A, B)`` is 5, or every uncontrollable mode is stable (PBH test; stabilisable).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from quadsim.physics.airframe import AIRFRAME_PRESETS, Airframe

__all__ = [
    "MAX_SPIN",
    "RelaxedHover",
    "natural_spin_sign",
    "orbit_radius",
    "relaxed_hover",
    "relaxed_hover_rows",
    "relaxed_hover_table",
    "rigid_body_rates",
]

#: Presets the table shows by default (the benchmark's airframes): the paper's plus quad, a Crazyflie, the Firefly.
TABLE_PRESETS = ("paper", "crazyflie2x", "firefly")
#: Newton polish stops at this residual, relative to m g (force) and m g L (moments).
POLISH_TOLERANCE = 1e-13
#: Default spin limit (rad/s): 2000 deg/s, the largest range of common MEMS gyros (the rate must stay measurable).
MAX_SPIN = float(np.deg2rad(2000.0))
#: A margin (N) above -this share of m g counts as within the limits (round-off of the polish).
MARGIN_TOLERANCE = 1e-9


@dataclass(frozen=True)
class RelaxedHover:
    """The relaxed-hover equilibrium of one airframe with rotors lost (module docstring), SI units.

    Attributes
    ----------
    airframe
        Airframe name.
    failed
        Lost rotors (0-based indices).
    exists
        Whether an equilibrium with every live thrust within ``[f_min, f_max]`` (``margin >= 0``), a spin rate
        within ``max_spin`` and an orbit within ``max_orbit`` exists.
    solved
        Whether the balance equations were solved at all (``residual`` small); False: no equilibrium even without
        rotor limits (e.g. the yaw torque of the remaining rotors cannot be balanced).
    spin_rate
        omega_bar (rad/s), signed: the body rate is ``omega_bar n``.
    axis
        n (body axes, unit, ``n_z > 0``).
    thrusts
        (N,) rotor thrusts (N), 0 for the lost rotors.
    margin
        The least distance (N) of a live thrust to its limits; negative: outside them by that much.
    residual
        Largest absolute residual of the force (N) and moment (N m) balance.
    tilt_deg
        Angle between n and body z (degrees).
    orbit_radius
        Radius (m) of the centre of mass' circle (:func:`orbit_radius`).
    eigenvalues
        Eigenvalues (1/s) of the reduced-attitude linearisation A (5 states, open loop).
    ctrb_rank
        Rank of the controllability matrix of (A, B) with the total thrust held.
    controllable
        ``ctrb_rank == 5``, or the uncontrollable modes are stable (stabilisable).
    """

    airframe: str
    failed: tuple[int, ...]
    exists: bool
    solved: bool
    spin_rate: float
    axis: tuple[float, float, float]
    thrusts: tuple[float, ...]
    margin: float
    residual: float
    tilt_deg: float
    orbit_radius: float
    eigenvalues: tuple[complex, ...]
    ctrb_rank: int
    controllable: bool

    @property
    def axis_array(self) -> np.ndarray:
        """n (3,) (body axes)."""
        return np.array(self.axis)

    @property
    def thrust_array(self) -> np.ndarray:
        """(N,) rotor thrusts (N)."""
        return np.array(self.thrusts)


def rigid_body_rates(
    airframe: Airframe, omega: np.ndarray, thrusts: np.ndarray, *, gyroscopic: bool = True
) -> np.ndarray:
    """omega_dot (..., 3) (rad/s^2) of the body rates ``omega`` (..., 3) (rad/s) at rotor thrusts (..., N) (N):
    ``J^-1 (tau(f) - omega x J omega - Ar omega - omega x (0, 0, h(f)))`` (module docstring)."""
    J = airframe.inertia_matrix
    omega = np.asarray(omega, dtype=float)
    f = np.asarray(thrusts, dtype=float)
    tau = f @ airframe.effectiveness()[1:4].T
    torque = tau - np.cross(omega, omega @ J.T) - airframe.rotational_drag * omega
    if gyroscopic and airframe.rotor_inertia > 0:
        h = airframe.net_rotor_momentum(np.maximum(f, 0.0))
        torque = torque - np.cross(omega, np.stack([np.zeros_like(h), np.zeros_like(h), h], axis=-1))
    return np.linalg.solve(J, torque[..., None])[..., 0] if torque.ndim > 1 else np.linalg.solve(J, torque)


def _scales(airframe: Airframe) -> tuple[float, float, float]:
    arm = float(np.max(np.linalg.norm(airframe.positions, axis=1)))
    moment = airframe.hover_thrust * arm  # N m
    rate = float(np.sqrt(moment / np.max(np.diag(airframe.inertia_matrix))))  # rad/s
    return arm, moment, rate


def _unpack(airframe: Airframe, live: np.ndarray, x: np.ndarray, rate: float) -> tuple[float, np.ndarray, np.ndarray]:
    """(omega_bar, n, f) from the scaled variables x = (omega / rate, n (3), speeds / omega_max (K), [t])."""
    k = live.size
    f = np.zeros(airframe.n_rotors)
    f[live] = airframe.kf_array[live] * (x[4 : 4 + k] * airframe.omega_max) ** 2
    return x[0] * rate, x[1:4], f


def _equations(airframe: Airframe, live: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The scaled balance residuals: force / (m g), moments / (m g L), |n|^2 - 1."""
    _, moment, rate = _scales(airframe)
    omega, n, f = _unpack(airframe, live, x, rate)
    w = omega * n
    torque = airframe.inertia_matrix @ rigid_body_rates(airframe, w, f)
    force = f.sum() * n[2] - airframe.hover_thrust
    return np.concatenate([[force / airframe.hover_thrust], torque / moment, [n @ n - 1.0]])


def _raw_residual(airframe: Airframe, omega: float, n: np.ndarray, f: np.ndarray) -> float:
    torque = airframe.inertia_matrix @ rigid_body_rates(airframe, omega * n, f)
    return float(max(abs(f.sum() * n[2] - airframe.hover_thrust), np.abs(torque).max()))


def _margins(airframe: Airframe, live: np.ndarray, f: np.ndarray) -> np.ndarray:
    return np.concatenate([f[live] - airframe.thrust_min[live], airframe.thrust_max[live] - f[live]])


def _jacobian(fun, x: np.ndarray, step: float = 1e-7) -> np.ndarray:
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = step * max(1.0, abs(x[i]))
        cols.append((fun(x + d) - fun(x - d)) / (2 * d[i]))
    return np.column_stack(cols)


def _polish(airframe: Airframe, live: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Newton steps of least norm (``pinv`` of the Jacobian) on the balance equations from ``x`` (no margin
    variable): converges to a nearby exact member of the equilibrium family."""
    fun = lambda z: _equations(airframe, live, z)  # noqa: E731
    for _ in range(50):
        r = fun(x)
        if np.abs(r).max() < POLISH_TOLERANCE:
            break
        x = x - np.linalg.pinv(_jacobian(fun, x)) @ r
    return x


def orbit_radius(airframe: Airframe, spin_rate: float, axis: np.ndarray, total_thrust: float) -> float:
    """Radius (m) of the centre of mass' circle in a relaxed hover: the thrust's component ``T sqrt(1 - n_z^2)``
    normal to n turns at omega_bar, ``m x'' = F e^{i omega t} - A x'`` gives ``F / (omega sqrt(m^2 omega^2 + A^2))``
    with A the smaller horizontal linear drag (kg/s); infinite at omega = 0 with a tilt."""
    force = total_thrust * np.sqrt(max(1.0 - float(axis[2]) ** 2, 0.0))
    drag = min(airframe.linear_drag[:2])
    denominator = abs(spin_rate) * np.sqrt((airframe.mass * spin_rate) ** 2 + drag**2)
    return float(force / denominator) if denominator > 0 else (0.0 if force == 0 else float("inf"))


def natural_spin_sign(airframe: Airframe, failed: Sequence[int]) -> int:
    """+1 or -1: the sign of the yaw torque (about body z) that the live rotors make at the healthy hover thrusts
    once ``failed`` stop, the way the body starts to spin after the loss (+1 where it is zero)."""
    f = airframe.hover_thrusts().copy()
    f[list(failed)] = 0.0
    return -1 if float(airframe.effectiveness()[3] @ f) < 0 else 1


def _solve(
    airframe: Airframe, live: np.ndarray, *, max_spin: float, max_orbit: float, spin_sign: int
) -> tuple[np.ndarray, float, bool]:
    """The largest-margin member (scaled variables without t), its margin (N) and whether it keeps the spin and
    orbit limits, over several starts."""
    k = live.size
    _, _, rate = _scales(airframe)
    hover_speed = float(np.sqrt(airframe.hover_thrust / k / np.mean(airframe.kf_array[live]))) / airframe.omega_max
    scale = float(np.max(airframe.thrust_max[live]))  # the margin variable t in units of the largest thrust
    mg, m = airframe.hover_thrust, airframe.mass
    drag = min(airframe.linear_drag[:2])

    def margin_constraints(z: np.ndarray) -> np.ndarray:
        _, _, f = _unpack(airframe, live, z, rate)
        return _margins(airframe, live, f) / scale - z[-1]

    def orbit_constraint(z: np.ndarray) -> np.ndarray:
        omega, n, f = _unpack(airframe, live, z, rate)
        lhs = max_orbit**2 * omega**2 * ((m * omega) ** 2 + drag**2)
        return np.array([(lhs - f.sum() ** 2 * (1.0 - n[2] ** 2)) / mg**2])

    best: tuple[np.ndarray, float, bool] | None = None
    limit = max_spin / rate
    tilt_dirs = [np.zeros(2), *(0.3 * np.array([np.cos(a), np.sin(a)]) for a in np.deg2rad([0, 90, 180, 270]))]
    low, high = (-limit, limit) if spin_sign == 0 else ((0.0, limit) if spin_sign > 0 else (-limit, 0.0))
    spins = [v for v in (0.8 * limit, -0.8 * limit, 0.1, -0.1) if low <= v <= high]
    for spin in spins:
        for tilt in tilt_dirs:
            n0 = np.array([tilt[0], tilt[1], 1.0])
            n0 /= np.linalg.norm(n0)
            x0 = np.concatenate([[spin], n0, np.full(k, hover_speed), [0.0]])
            bounds = [(low, high)] + [(-1.0, 1.0)] * 2 + [(0.0, 1.0)] + [(0.0, None)] * k + [(None, None)]
            result = minimize(
                lambda z: -z[-1],
                x0,
                jac=lambda z: np.concatenate([np.zeros(z.size - 1), [-1.0]]),
                method="SLSQP",
                bounds=bounds,
                constraints=[
                    {"type": "eq", "fun": lambda z: _equations(airframe, live, z[:-1])},
                    {"type": "ineq", "fun": margin_constraints},
                    {"type": "ineq", "fun": orbit_constraint},
                ],
                options={"maxiter": 300, "ftol": 1e-12},
            )
            x = _polish(airframe, live, result.x[:-1])
            if np.abs(_equations(airframe, live, x)).max() > 1e-9 or x[3] <= 0:
                continue
            omega, n, f = _unpack(airframe, live, x, rate)
            margin = float(_margins(airframe, live, f).min())
            radius = orbit_radius(airframe, omega, n / np.linalg.norm(n), float(f.sum()))
            keeps = bool(abs(omega) <= max_spin * (1 + 1e-6) and radius <= max_orbit * (1 + 1e-6))
            if best is None or (keeps, margin) > (best[2], best[1] + 1e-12 * scale):
                best = (x, margin, keeps)
    if best is None:
        return np.full(4 + k, np.nan), -np.inf, False
    return best


def _linearisation(
    airframe: Airframe, live: np.ndarray, omega: float, n: np.ndarray, f: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(A (5, 5), B (5, K - 1)) of the reduced attitude (a, delta omega) about the equilibrium, inputs the live
    thrust increments with their sum held (a basis of sum(delta f) = 0)."""
    E = np.linalg.svd(n[None, :])[2][1:].T  # (3, 2): orthonormal, normal to n
    k = live.size

    def dynamics(z: np.ndarray) -> np.ndarray:
        a, w, df = z[:2], z[2:5], z[5:]
        nn = n + E @ a
        nn = nn / np.linalg.norm(nn)
        thrusts = f.copy()
        thrusts[live] += df
        n_dot = -np.cross(w, nn)
        # d/dt of a = E^T (n / |n|) projection, to first order E^T n_dot
        return np.concatenate([E.T @ n_dot, rigid_body_rates(airframe, w, thrusts)])

    z0 = np.concatenate([np.zeros(2), omega * n, np.zeros(k)])
    step = 1e-6 * np.concatenate([np.ones(2), np.full(3, max(abs(omega), 1.0)), np.full(k, airframe.hover_thrust)])
    cols = []
    for i in range(z0.size):
        d = np.zeros_like(z0)
        d[i] = step[i]
        cols.append((dynamics(z0 + d) - dynamics(z0 - d)) / (2 * step[i]))
    jac = np.column_stack(cols)
    A, B_all = jac[:, :5], jac[:, 5:]
    held = np.linalg.svd(np.ones((1, k)))[2][1:].T  # (K, K - 1): sum of increments zero
    return A, B_all @ held


def relaxed_hover(
    airframe: Airframe | str,
    *,
    failed: Sequence[int] = (0,),
    max_spin: float = MAX_SPIN,
    max_orbit: float | None = None,
    spin_sign: int | None = None,
) -> RelaxedHover:
    """The relaxed-hover equilibrium of ``airframe`` with rotors ``failed`` (0-based) lost (module docstring).

    Parameters
    ----------
    airframe
        An :class:`~quadsim.physics.airframe.Airframe` or a preset name.
    failed
        Lost rotor indices, each in ``0..N-1``; at least one rotor and at least two live ones.
    max_spin
        Largest |omega_bar| (rad/s), > 0: default :data:`MAX_SPIN`, a MEMS gyro's 2000 deg/s range.
    max_orbit
        Largest radius (m) of the centre of mass' circle (:func:`orbit_radius`), > 0; default the airframe's arm
        length (the largest rotor distance from the centre of mass).
    spin_sign
        +1 or -1: the sign of omega_bar (about n, n_z > 0); 0: either; None (default): :func:`natural_spin_sign`,
        the way the loss starts the body spinning (with ``Ar = 0`` and ``I_xx = I_yy`` both signs balance).

    Returns
    -------
    RelaxedHover
        The largest-margin equilibrium, whether it exists within the rotor limits and its linearisation.
    """
    import control

    if isinstance(airframe, str):
        airframe = Airframe.preset(airframe)
    n_rotors = airframe.n_rotors
    lost = tuple(sorted({int(i) for i in failed}))
    if not lost or any(not 0 <= i < n_rotors for i in lost) or n_rotors - len(lost) < 2:
        raise ValueError(
            f"relaxed_hover: failed must name 1..{n_rotors - 2} distinct rotors in 0..{n_rotors - 1}, got {failed!r}"
        )
    arm, _, rate = _scales(airframe)
    max_orbit = arm if max_orbit is None else max_orbit
    for name, value in (("max_spin", max_spin), ("max_orbit", max_orbit)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"relaxed_hover: {name} must be a finite number > 0, got {value!r}")
    if spin_sign is None:
        spin_sign = natural_spin_sign(airframe, lost)
    if spin_sign not in (-1, 0, 1):
        raise ValueError(f"relaxed_hover: spin_sign must be -1, 0, +1 or None (natural), got {spin_sign!r}")
    live = np.array([i for i in range(n_rotors) if i not in lost])
    x, margin, keeps = _solve(
        airframe, live, max_spin=float(max_spin), max_orbit=float(max_orbit), spin_sign=int(spin_sign)
    )
    solved = bool(np.all(np.isfinite(x)))
    if not solved:
        nan3 = (float("nan"),) * 3
        return RelaxedHover(
            airframe=airframe.name, failed=lost, exists=False, solved=False, spin_rate=float("nan"), axis=nan3,
            thrusts=(float("nan"),) * n_rotors, margin=float("-inf"), residual=float("inf"), tilt_deg=float("nan"),
            orbit_radius=float("nan"), eigenvalues=(), ctrb_rank=0, controllable=False,
        )  # fmt: skip
    omega, n, f = _unpack(airframe, live, x, rate)
    n = n / np.linalg.norm(n)
    A, B = _linearisation(airframe, live, omega, n, f)
    eig = np.linalg.eigvals(A)
    C = control.ctrb(A, B)
    rank = int(np.linalg.matrix_rank(C, tol=1e-9 * np.abs(C).max()))
    stabilisable = all(
        np.linalg.matrix_rank(np.hstack([A - lam * np.eye(5), B]), tol=1e-9 * max(np.abs(A).max(), 1.0)) == 5
        for lam in eig
        if lam.real >= 0
    )
    return RelaxedHover(
        airframe=airframe.name,
        failed=lost,
        exists=bool(keeps and margin >= -MARGIN_TOLERANCE * airframe.hover_thrust),
        solved=True,
        spin_rate=float(omega),
        axis=tuple(float(v) for v in n),
        thrusts=tuple(float(v) for v in f),
        margin=float(margin),
        residual=_raw_residual(airframe, omega, n, f),
        tilt_deg=float(np.degrees(np.arccos(np.clip(n[2], -1.0, 1.0)))),
        orbit_radius=orbit_radius(airframe, omega, n, float(f.sum())),
        eigenvalues=tuple(complex(v) for v in eig),
        ctrb_rank=rank,
        controllable=bool(rank == 5 or stabilisable),
    )


def relaxed_hover_rows(names: Sequence[str] | None = None, *, failed: Sequence[int] = (0,)) -> list[RelaxedHover]:
    """:func:`relaxed_hover` of each preset in ``names`` (default :data:`TABLE_PRESETS`; every preset is in
    :data:`~quadsim.physics.airframe.AIRFRAME_PRESETS`) with rotors ``failed`` lost."""
    names = TABLE_PRESETS if names is None else names
    unknown = sorted(set(names) - set(AIRFRAME_PRESETS))
    if unknown:
        raise ValueError(f"relaxed_hover_rows: unknown preset(s) {unknown}; allowed: {sorted(AIRFRAME_PRESETS)}")
    return [relaxed_hover(name, failed=failed) for name in names]


def relaxed_hover_table(names: Sequence[str] | None = None, *, failed: Sequence[int] = (0,)) -> str:
    """A text table of :func:`relaxed_hover_rows`: per airframe, whether the relaxed hover exists, its spin rate,
    tilt, thrusts, margin and the reduced attitude's open-loop poles and controllability."""
    header = (
        f"{'airframe':<20} {'lost':<5} {'exists':<6} {'spin rad/s':>10} {'tilt deg':>8} {'margin N':>9} "
        f"{'max Re(eig) 1/s':>15} {'ctrb':>4}  thrusts N"
    )
    lines = [header, "-" * len(header)]
    for row in relaxed_hover_rows(names, failed=failed):
        lost = ",".join(str(i + 1) for i in row.failed)
        if not row.solved:
            lines.append(f"{row.airframe:<20} {lost:<5} {'no':<6} {'(no solution of the balance equations)':>40}")
            continue
        re = max(v.real for v in row.eigenvalues)
        thrusts = " ".join(f"{v:.4g}" for v in row.thrusts)
        lines.append(
            f"{row.airframe:<20} {lost:<5} {'yes' if row.exists else 'no':<6} {row.spin_rate:>10.3f} "
            f"{row.tilt_deg:>8.2f} {row.margin:>9.4g} {re:>15.4g} {row.ctrb_rank:>4}  {thrusts}"
        )
    lines.append("")
    lines.append(
        "Relaxed hover (Mueller and D'Andrea 2014/2016): constant spin omega_bar about the primary axis n (body), "
        "n up; the largest-margin member; rotors numbered from 1; margin: least distance of a live thrust to its "
        "limits (negative: outside); eig: the reduced attitude (n, omega) linearised, open loop; ctrb: rank of 5 "
        "with the total thrust held."
    )
    return "\n".join(lines)
