"""The linearised attitude/altitude sub-model of paper §II-C and §VI, analytic and from MuJoCo.

State, output and input (deviations from hover, paper §II-C):

    x = [z, phi, theta, psi, w, p, q, r]      (m, rad, rad, rad, m/s, rad/s, rad/s, rad/s)
    y = [z, phi, theta, psi]                  (m, rad)
    u = [T - m g, tau_phi, tau_theta, tau_psi] (N, N m)

Analytic continuous model (§VI, with the damping sign of NOTES erratum 1: drag opposes motion)::

    A = [[0_4, I_4], [0_4, -diag(Psi * Psi_A)]],  B = [[0_4], [diag(Psi)]],  C = [I_4, 0_4]
    Psi = [1/m, 1/Ixx, 1/Iyy, 1/Izz],  Psi_A = [Az, Ar, Ar, Ar]

At hover the Euler rates equal the body rates (W_eta = I, eq 14), the vertical thrust component is T (eq 10), and
the gyroscopic term of eq (13) vanishes to first order (q Omega_Gamma with q = 0 and Omega_Gamma = 0), so the eight
states decouple exactly from x, y, their velocities and the flywheel.

The same matrices are obtained numerically from the MuJoCo model by :func:`mujoco_linearisation`
(``mjd_transitionFD`` at the ``hover`` keyframe); the test compares them.

The full 12-state model (``model="full"``) adds the horizontal translation, in the *heading-aligned* horizontal
frame (x_h along the body's heading psi0, y_h to its left, both level):

    x = [x_h, y_h, z, phi, theta, psi, u_h, v_h, w, p, q, r]
    d(x_h, y_h)/dt = (u_h, v_h),   d(u_h, v_h)/dt = (g theta, -g phi) - R(psi0)^T diag(Ax, Ay) R(psi0) (u_h, v_h) / m

At hover with heading psi0 the world accelerations are x_ddot = g (theta cos psi0 + phi sin psi0), y_ddot =
g (theta sin psi0 - phi cos psi0) (eq 10 to first order); rotated by R(psi0)^T they are (g theta, -g phi) for every
psi0, so the matrices do not depend on the heading (for Ax = Ay the drag does not either). The loop measures the
horizontal position in this frame by rotating the world position by the heading set-point, which keeps the model
valid on flights at any psi0 (tested at psi0 = 0, 0.5 and 1.5 rad against MuJoCo linearised at that heading).

Outputs are named sensors (:data:`SENSORS`): ``z, phi, theta, psi`` (the paper's), ``x, y`` (a position fix in
the heading frame), and a second, independent source of altitude and heading, ``z_baro`` (barometer) and
``psi_mag`` (magnetometer), each the same state measured again.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.signal import cont2discrete

from quadsim.physics.mixer import Mixer
from quadsim.physics.params import QuadParams

__all__ = [
    "FULL_OUTPUTS",
    "FULL_STATE_NAMES",
    "INPUT_NAMES",
    "MODELS",
    "OUTPUT_NAMES",
    "SENSORS",
    "STATE_NAMES",
    "DiscreteLinearModel",
    "continuous_matrices",
    "discretize",
    "full_continuous_matrices",
    "linear_model",
    "mujoco_linear_model",
    "mujoco_linearisation",
]

STATE_NAMES = ("z", "phi", "theta", "psi", "w", "p", "q", "r")
OUTPUT_NAMES = ("z", "phi", "theta", "psi")
INPUT_NAMES = ("T", "tau_phi", "tau_theta", "tau_psi")
FULL_STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
#: The sensors a model can measure: name -> the state it measures (z_baro and psi_mag: a second source).
SENSORS = {"z": "z", "phi": "phi", "theta": "theta", "psi": "psi", "x": "x", "y": "y", "z_baro": "z", "psi_mag": "psi"}
#: The outputs of the full model by default: the paper's four and the position fix.
FULL_OUTPUTS = ("z", "phi", "theta", "psi", "x", "y")
#: The linear models: the paper's 8-state attitude/altitude sub-model and the 12-state one.
MODELS = ("paper", "full")

#: Default control / observer period (s).
DEFAULT_DT = 0.01


@dataclass(frozen=True, kw_only=True)
class DiscreteLinearModel:
    """A discrete LTI model x_{k+1} = A x_k + B u_k, y_k = C x_k (eq 28 without faults).

    Attributes
    ----------
    A, B, C
        State (n x n), input (n x m) and output (p x n) matrices.
    dt
        Sampling period (s).
    u_trim
        Input at the operating point (here [m g, 0, 0, 0], N and N m): the physical input is ``u_trim + u``.
    outputs
        The sensor each row of y is (:data:`SENSORS`); default the paper's four for p = 4.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt: float
    u_trim: np.ndarray
    outputs: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        A, B, C = (np.asarray(a, dtype=float) for a in (self.A, self.B, self.C))
        n = A.shape[0]
        if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n:
            raise ValueError(f"inconsistent shapes A {A.shape}, B {B.shape}, C {C.shape}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"DiscreteLinearModel.dt must be > 0 s, got {self.dt!r}")
        u_trim = np.asarray(self.u_trim, dtype=float)
        outputs = self.outputs
        if outputs is None:  # the paper's sensors for four rows, else generic names
            outputs = OUTPUT_NAMES if C.shape[0] == 4 else tuple(f"y{i}" for i in range(C.shape[0]))
        if len(outputs) != C.shape[0]:
            raise ValueError(f"DiscreteLinearModel.outputs names {len(outputs)} sensors for {C.shape[0]} rows of C")
        object.__setattr__(self, "outputs", tuple(outputs))
        if u_trim.shape != (B.shape[1],):
            raise ValueError(f"DiscreteLinearModel.u_trim must have shape ({B.shape[1]},), got {u_trim.shape}")
        for name, value in (("A", A), ("B", B), ("C", C), ("u_trim", u_trim)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def n(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def p(self) -> int:
        """Number of outputs."""
        return self.C.shape[0]


def continuous_matrices(params: QuadParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Analytic continuous (A, B, C) of the 8-state sub-model (§VI, NOTES erratum 1).

    Parameters
    ----------
    params
        Vehicle parameters (uses m, Ixx, Iyy, Izz, Az, Ar): a :class:`~quadsim.physics.params.QuadParams`, or the
        :class:`~quadsim.physics.params.RigidBodyParams` of any airframe (the input u = [T - m g, tau] acts on the
        rigid body alone: nothing of the rotors enters). With products of inertia the angular rows are
        ``B = J^-1`` and ``A = -Ar J^-1`` (J the inertia tensor).

    Returns
    -------
    A, B, C
        (8 x 8) in 1/s, (8 x 4) in 1/kg and 1/(kg m^2), (4 x 8) dimensionless.
    """
    psi = np.array([1.0 / params.m, 1.0 / params.Ixx, 1.0 / params.Iyy, 1.0 / params.Izz])
    psi_a = np.array([params.Az, params.Ar, params.Ar, params.Ar])
    A = np.zeros((8, 8))
    A[:4, 4:] = np.eye(4)
    A[4:, 4:] = -np.diag(psi * psi_a)  # erratum 1: -diag(Psi_i Psi_A_i), drag opposes motion
    B = np.zeros((8, 4))
    B[4:, :] = np.diag(psi)
    if getattr(params, "has_products", False):  # J omega_dot = tau - Ar omega with a full tensor J
        j_inv = np.linalg.inv(params.inertia_matrix)
        B[5:, 1:] = j_inv
        A[5:, 5:] = -params.Ar * j_inv
    C = np.hstack([np.eye(4), np.zeros((4, 4))])
    return A, B, C


def full_continuous_matrices(
    params: QuadParams, outputs: tuple[str, ...] = FULL_OUTPUTS, *, psi0: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Analytic continuous (A, B, C) of the 12-state model in the heading-aligned frame (module docstring).

    Parameters
    ----------
    params
        Vehicle parameters (m, inertia, Ax, Ay, Az, Ar, g).
    outputs
        The measured sensors, names of :data:`SENSORS`, in the order of y.
    psi0
        Heading of the linearisation (rad): enters only through the drag when Ax != Ay.

    Returns
    -------
    A, B, C
        (12 x 12) in 1/s and m/s^2 per rad, (12 x 4), (len(outputs) x 12), states :data:`FULL_STATE_NAMES`.
    """
    a8, b8, _ = continuous_matrices(params)
    pos = [FULL_STATE_NAMES.index(n) for n in STATE_NAMES]  # the 8 states of the sub-model among the 12
    A = np.zeros((12, 12))
    A[np.ix_(pos, pos)] = a8
    A[0:2, 6:8] = np.eye(2)
    A[6, 4] = params.g  # u_h_dot = g theta
    A[7, 3] = -params.g  # v_h_dot = -g phi
    c, s = np.cos(psi0), np.sin(psi0)
    rot = np.array([[c, -s], [s, c]])
    A[6:8, 6:8] = -rot.T @ np.diag([params.Ax, params.Ay]) @ rot / params.m
    B = np.zeros((12, 4))
    B[pos, :] = b8
    return A, B, _output_matrix(outputs)


def _output_matrix(outputs: tuple[str, ...]) -> np.ndarray:
    unknown = [o for o in outputs if o not in SENSORS]
    if unknown or len(set(outputs)) != len(outputs) or not outputs:
        raise ValueError(f"outputs: unknown or repeated sensors {list(outputs)}; allowed: {list(SENSORS)}")
    C = np.zeros((len(outputs), 12))
    for i, name in enumerate(outputs):
        C[i, FULL_STATE_NAMES.index(SENSORS[name])] = 1.0
    return C


def discretize(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    *,
    dt: float,
    u_trim: np.ndarray | None = None,
    outputs: tuple[str, ...] = OUTPUT_NAMES,
) -> DiscreteLinearModel:
    """Zero-order-hold discretisation (scipy ``cont2discrete``, method ``zoh``) at period ``dt`` (s)."""
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    B = np.asarray(B, dtype=float)
    Ad, Bd, Cd, _, _ = cont2discrete((A, B, C, np.zeros((C.shape[0], B.shape[1]))), dt, method="zoh")
    trim = np.zeros(B.shape[1]) if u_trim is None else u_trim
    return DiscreteLinearModel(A=Ad, B=Bd, C=Cd, dt=float(dt), u_trim=trim, outputs=tuple(outputs))


def linear_model(
    params: QuadParams | None = None,
    *,
    dt: float = DEFAULT_DT,
    model: str = "paper",
    outputs: tuple[str, ...] | None = None,
) -> DiscreteLinearModel:
    """The analytic model discretised by ZOH at the control period ``dt`` (s), trim u* = [m g, 0, 0, 0].

    ``model``: ``"paper"``, the 8-state sub-model with y = [z, phi, theta, psi], or ``"full"``, the 12-state one
    with the sensors ``outputs`` (default :data:`FULL_OUTPUTS`).
    """
    params = params or QuadParams.preset("paper")
    if model == "paper":
        if outputs is not None and tuple(outputs) != OUTPUT_NAMES:
            raise ValueError(f"outputs: the paper's model measures {list(OUTPUT_NAMES)}; use model='full'")
        outputs = OUTPUT_NAMES
        A, B, C = continuous_matrices(params)
    elif model == "full":
        outputs = tuple(outputs or FULL_OUTPUTS)
        A, B, C = full_continuous_matrices(params, outputs)
    else:
        raise ValueError(f"model: must be one of {list(MODELS)}, got {model!r}")
    trim = np.array([params.hover_thrust, 0.0, 0.0, 0.0])
    return discretize(A, B, C, dt=dt, u_trim=trim, outputs=outputs)


def mujoco_linearisation(
    params: QuadParams | None = None,
    *,
    physics_dt: float = 0.001,
    eps: float = 1e-6,
    model: str = "paper",
    outputs: tuple[str, ...] | None = None,
    psi0: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous (A, B, C) of the sub-model from MuJoCo's ``mjd_transitionFD`` at the ``hover`` keyframe.

    ``mjd_transitionFD`` does not support the RK4 integrator of :class:`~quadsim.physics.plant.QuadPlant`, so the
    linearisation runs on the same compiled model switched to MuJoCo's semi-implicit ``Euler`` integrator (no joint
    damping, so nothing is treated implicitly). For one semi-implicit Euler step ``v+ = v + h a(q, v, f)``,
    ``q+ = q (+) h K v+`` the velocity rows of the discrete Jacobians give the continuous ones *exactly* (up to the
    finite-difference error): ``da/dq = A_d[v, q] / h``, ``da/dv = (A_d[v, v] - I) / h``, ``da/df = B_d[v] / h``, and
    the kinematic map is ``K = A_d[q, v] A_d[v, v]^{-1} / h``. Centred differences with step ``eps``.

    MuJoCo's tangent space is ``[dpos (3, world), drot (3, body), flywheel angle, dvel (3, world), d(p, q, r),
    flywheel rate]``. At hover (identity attitude) the rotation tangent equals (dphi, dtheta, dpsi) to first order
    and the world vertical velocity equals w, so the reduction keeps [2, 3, 4, 5] of q and v. The rotor-thrust input
    matrix (per newton of each rotor) is mapped to u through the mixer, ``B_u = B_f @ Mixer.inverse`` (eq 26).

    The full model (``model="full"``) keeps all six translation and rotation coordinates, at the hover keyframe
    turned to the heading ``psi0``; the world position and velocity are rotated into the heading frame
    (x_h = R(psi0)^T x_world), and the body rotation tangent at zero roll and pitch is (dphi, dtheta, dpsi).

    Parameters
    ----------
    params
        Vehicle parameters (default: ``paper`` preset), or an :class:`~quadsim.physics.airframe.Airframe` (its
        MJCF without motor lag; the rotor thrusts mapped to u through the right inverse of its effectiveness matrix,
        ``B_u = B_f B^+``, which holds for any right inverse since the thrusts act only through the wrench B f).
    physics_dt
        Physics step h (s) of the model that is differentiated.
    eps
        Finite-difference step.
    model, outputs
        ``"paper"`` (8 states) or ``"full"`` (12 states, measuring ``outputs``), as in :func:`linear_model`.
    psi0
        Heading of the operating point (rad), full model only.

    Returns
    -------
    A, B, C
        Continuous matrices with the layout of :func:`continuous_matrices` or :func:`full_continuous_matrices`.
    """
    from quadsim.physics.airframe import Airframe  # local imports: the plants pull in the MJCF builders
    from quadsim.physics.airframe_model import build_airframe_model
    from quadsim.physics.plant import QuadPlant

    if model not in MODELS:
        raise ValueError(f"model: must be one of {list(MODELS)}, got {model!r}")
    full = model == "full"
    params = params or QuadParams.preset("paper")
    if isinstance(params, Airframe):  # N rotors: thrusts -> u through the right inverse B^+ (B B^+ = I)
        model = build_airframe_model(params, timestep=physics_dt, motor_lag="none")
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
        mujoco.mj_forward(model, data)
        n_rotors, inverse = params.n_rotors, np.linalg.pinv(params.effectiveness())
    else:
        plant = QuadPlant(params, physics_dt=physics_dt)
        model, data = plant.model, plant.data
        n_rotors, inverse = 4, Mixer(params).inverse
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    root_q = int(model.joint("root").qposadr[0])
    if full and psi0 != 0.0:
        data.qpos[root_q + 3 : root_q + 7] = [np.cos(psi0 / 2), 0.0, 0.0, np.sin(psi0 / 2)]
        mujoco.mj_forward(model, data)
    nv, nu, na = model.nv, model.nu, model.na
    nx = 2 * nv + na
    Ad = np.zeros((nx, nx))
    Bd = np.zeros((nx, nu))
    mujoco.mjd_transitionFD(model, data, eps, True, Ad, Bd, None, None)
    h = float(model.opt.timestep)
    q, v = slice(0, nv), slice(nv, 2 * nv)
    a_q = Ad[v, q] / h
    a_v = (Ad[v, v] - np.eye(nv)) / h
    a_f = Bd[v, :] / h
    kin = Ad[q, v] @ np.linalg.inv(Ad[v, v]) / h
    root = int(model.joint("root").dofadr[0])
    keep = [root + i for i in range(6)] if full else [root + 2, root + 3, root + 4, root + 5]
    rotor_ids = [model.actuator(f"rotor{i}").id for i in range(1, n_rotors + 1)]
    k = len(keep)
    A = np.zeros((2 * k, 2 * k))
    A[:k, k:] = kin[np.ix_(keep, keep)]
    A[k:, :k] = a_q[np.ix_(keep, keep)]
    A[k:, k:] = a_v[np.ix_(keep, keep)]
    B = np.zeros((2 * k, 4))
    B[k:, :] = a_f[np.ix_(keep, rotor_ids)] @ inverse
    if not full:
        return A, B, np.hstack([np.eye(4), np.zeros((4, 4))])
    c, s = np.cos(psi0), np.sin(psi0)
    T = np.eye(12)  # world -> heading frame on the horizontal position and velocity
    T[0:2, 0:2] = T[6:8, 6:8] = np.array([[c, s], [-s, c]])
    return T @ A @ T.T, T @ B, _output_matrix(tuple(outputs or FULL_OUTPUTS))


def mujoco_linear_model(
    params: QuadParams | None = None,
    *,
    dt: float = DEFAULT_DT,
    eps: float = 1e-6,
    model: str = "paper",
    outputs: tuple[str, ...] | None = None,
    psi0: float = 0.0,
) -> DiscreteLinearModel:
    """:func:`mujoco_linearisation` discretised by ZOH at ``dt`` (s), trim u* = [m g, 0, 0, 0]."""
    params = params or QuadParams.preset("paper")
    A, B, C = mujoco_linearisation(params, eps=eps, model=model, outputs=outputs, psi0=psi0)
    names = OUTPUT_NAMES if model == "paper" else tuple(outputs or FULL_OUTPUTS)
    return discretize(A, B, C, dt=dt, u_trim=np.array([params.hover_thrust, 0.0, 0.0, 0.0]), outputs=names)
