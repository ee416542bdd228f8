"""The MuJoCo model: the MJCF template of ``assets/`` filled from :class:`~quadsim.physics.params.QuadParams`.

The template (``quadsim/assets/quadcopter.xml``) holds names, structure and looks; this module writes every physical
value into it with :class:`mujoco.MjSpec`, so the dataclass stays the single source of truth.

What the compiled model contains
--------------------------------
* ``quad``: free body, mass m and inertia diag(Ixx, Iyy, Izz) (together with its flywheel, below).
* ``rotor1..4``: ``general`` actuators on the rotor sites, ctrl = rotor thrust f_i (N) in
  [k omega_min^2, k omega_max^2]; gear (0, 0, 1, 0, 0, -spin_i b/k): thrust along body z and the yaw reaction
  torque of eq (8) (NOTES erratum 5b). With ``motor_tau > 0`` the thrust follows its command through a first-order
  lag (``dyntype="filterexact"``).
* ``drag_x/y/z``: -A_i zeta_dot_i in the world frame (eq 24-25); ``drag_p/q/r``: -Ar omega in the body frame
  (NOTES erratum 2). Affine velocity-bias actuators (gain 0), actuator group 1.
* ``flywheel``: the rotor gyroscopic torque of eq (12), -I_r omega x e3 Omega_Gamma, computed by MuJoCo's own
  Newton-Euler recursion at every physics step. A hinge body about body z with inertia diag(I_r/2, I_r/2, I_r)
  carries the rotors' net angular momentum h = I_r Omega_Gamma e3. Its hinge is frictionless, so its absolute
  spin (and h) is conserved and it exerts no yaw torque; the body's own inertia is reduced by the flywheel's
  transverse part, diag(Ixx - I_r/2, Iyy - I_r/2, Izz), so the total is exactly the paper's. Then
  d/dt(I omega) + omega x (I omega + h) = tau, which is eq (11)-(12). :class:`~quadsim.physics.plant.QuadPlant` sets h
  whenever the rotor thrusts change (the paper's ideal motors, eq 7 with w_dot = 0); with ``motor_tau > 0`` the
  thrusts change within a control period and it resets h after every physics step (a Python loop: slower).
* ``imu`` site with ``gyro``, ``accelerometer``, ``orientation`` (framequat), ``position`` and ``velocimeter``.
* keyframe ``hover``: at rest 1 m above the floor with every rotor at m g / 4.

Integrator: RK4, at :data:`DEFAULT_PHYSICS_DT` (10 ms) by default: the MuJoCo-vs-reference comparison (3 s,
random commands near hover) stays within 1.2e-6 m there, and within 1e-10 m at 1 ms. The semi-implicit Euler
integrators are first order and drift by about ``a t dt / 2`` (over 1e-3 m within 3 s even at 1 ms).
"""

from __future__ import annotations

from importlib import resources

import mujoco
import numpy as np

from quadsim.physics.mixer import ROTOR_DIRECTIONS, ROTOR_SPIN
from quadsim.physics.params import QuadParams

__all__ = [
    "DEFAULT_PHYSICS_DT",
    "DRAG_ACTUATORS",
    "DRAG_GROUP",
    "FLYWHEEL_MASS",
    "HOVER_HEIGHT",
    "ROTOR_ACTUATORS",
    "build_model",
    "build_spec",
    "template_path",
]

ROTOR_ACTUATORS = ("rotor1", "rotor2", "rotor3", "rotor4")
DRAG_ACTUATORS = ("drag_x", "drag_y", "drag_z", "drag_p", "drag_q", "drag_r")
#: Actuator group of the drag actuators: ``model.opt.disableactuator |= 1 << DRAG_GROUP`` switches drag off.
DRAG_GROUP = 1
#: Mass of the gyroscopic flywheel (kg), taken from the body so that the total stays m.
FLYWHEEL_MASS = 1e-6
#: Height of the hover keyframe (m).
HOVER_HEIGHT = 1.0
#: Default physics step (s): RK4 at 10 ms, one step per control period, the cheapest setting whose worst error
#: against the paper's equations over the validation cases stays within 1e-5 m and 1e-5 rad over 3 s
#: (``quadsim validate --sweep-dt``; docs/explanation/model.md, "Choosing the physics step").
DEFAULT_PHYSICS_DT = 0.01

_INTEGRATORS = {
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


def template_path() -> str:
    """Path of the MJCF template shipped in the package (``quadsim/assets/quadcopter.xml``)."""
    return str(resources.files("quadsim.assets").joinpath("quadcopter.xml"))


def build_spec(
    params: QuadParams | None = None,
    *,
    timestep: float = DEFAULT_PHYSICS_DT,
    integrator: str = "RK4",
    drag: bool = True,
    gyroscopic: bool = True,
) -> mujoco.MjSpec:
    """The template filled from ``params`` (default: the ``paper`` preset), as an editable :class:`mujoco.MjSpec`.

    Parameters
    ----------
    timestep
        Physics step (s), > 0.
    integrator
        One of ``RK4`` (default), ``Euler``, ``implicit``, ``implicitfast``.
    drag, gyroscopic
        ``False`` removes the drag actuators / the flywheel: the "bare" model of the physics benchmark.
    """
    params = params or QuadParams.preset("paper")
    if not (np.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep must be a finite number > 0 s, got {timestep!r}")
    if integrator not in _INTEGRATORS:
        raise ValueError(f"integrator must be one of {sorted(_INTEGRATORS)}, got {integrator!r}")
    spec = mujoco.MjSpec.from_file(template_path())
    spec.option.timestep = timestep
    spec.option.integrator = _INTEGRATORS[integrator]
    spec.option.gravity = [0.0, 0.0, -params.g]

    with_flywheel = gyroscopic and params.Ir > 0
    quad = spec.body("quad")
    if with_flywheel:
        quad.mass = params.m - FLYWHEEL_MASS
        quad.inertia = [params.Ixx - params.Ir / 2, params.Iyy - params.Ir / 2, params.Izz]
        flywheel = spec.body("flywheel")
        flywheel.mass = FLYWHEEL_MASS
        flywheel.inertia = [params.Ir / 2, params.Ir / 2, params.Ir]
    else:
        quad.mass = params.m
        quad.inertia = list(params.inertia)
        spec.delete(spec.body("flywheel"))

    L = params.L
    spec.geom("arm_x").fromto = [-L, 0.0, 0.0, L, 0.0, 0.0]
    spec.geom("arm_y").fromto = [0.0, -L, 0.0, 0.0, L, 0.0]
    for i, name in enumerate(ROTOR_ACTUATORS):
        pos = L * ROTOR_DIRECTIONS[i]
        spec.site(name).pos = pos
        spec.geom(f"prop{i + 1}").pos = pos + np.array([0.0, 0.0, 0.01])
        act = spec.actuator(name)
        act.gear = [0.0, 0.0, 1.0, 0.0, 0.0, -ROTOR_SPIN[i] * params.yaw_per_thrust]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [params.thrust_min, params.thrust_max]
        if params.motor_tau > 0:
            act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
            act.dynprm = [params.motor_tau] + [0.0] * 9
    if drag:
        coefficients = (*params.translational_drag, params.Ar, params.Ar, params.Ar)
        for name, c in zip(DRAG_ACTUATORS, coefficients, strict=True):
            spec.actuator(name).biasprm = [0.0, 0.0, -c] + [0.0] * 7
    else:
        for name in DRAG_ACTUATORS:
            spec.delete(spec.actuator(name))

    key = spec.key("hover")
    qpos = [0.0, 0.0, HOVER_HEIGHT, 1.0, 0.0, 0.0, 0.0] + ([0.0] if with_flywheel else [])
    key.qpos = qpos
    key.qvel = [0.0] * (6 + int(with_flywheel))
    key.ctrl = [params.hover_thrust / 4] * 4 + [0.0] * (len(DRAG_ACTUATORS) if drag else 0)
    if params.motor_tau > 0:
        key.act = [params.hover_thrust / 4] * 4
    return spec


def build_model(params: QuadParams | None = None, **kwargs) -> mujoco.MjModel:
    """Compiled :class:`mujoco.MjModel` of :func:`build_spec` (same keyword arguments)."""
    return build_spec(params, **kwargs).compile()
