"""The MuJoCo model of any :class:`~quadsim.physics.airframe.Airframe`: N rotors, the same physics as the quad's.

:func:`build_airframe_spec` fills the MJCF template of :mod:`quadsim.physics.model` (``assets/quadcopter.xml``: world,
lights, cameras, materials, body ``quad`` with its free joint ``root``, the ``flywheel``, the ``imu`` sensors and the
``hover`` keyframe) for an airframe, replacing the template's four rotors by the airframe's N:

* ``quad``: mass m (less the flywheel's 1e-6 kg), inertia tensor I less the flywheel's transverse I_r/2
  (``fullinertia`` when I has products of inertia), so that the vehicle's total is exactly the airframe's.
* ``rotor1..rotorN``: a site at r_i and a ``general`` actuator on it, ctrl = rotor thrust f_i (N) in
  [kf_i omega_min^2, kf_i omega_max^2], gear (0, 0, 1, 0, 0, -spin_i km_i / kf_i): thrust along body z and the
  yaw reaction torque, i.e. column i of :meth:`~quadsim.physics.airframe.Airframe.effectiveness`. Motor lag
  (``motor_lag``): a first-order lag of the thrust, ``dyntype="filterexact"``, when the airframe's tau_up and
  tau_down agree; MuJoCo's filter has one time constant, so asymmetric motors need an explicit choice.
* ``flywheel``: the gyroscopic torque -omega x h e3 of eq (12) for N rotors, h = I_r sum_i spin_i w_i
  (:meth:`~quadsim.physics.airframe.Airframe.net_rotor_momentum`): a frictionless hinge body about body z with
  inertia diag(I_r/2, I_r/2, I_r) whose absolute spin is set to Omega_Gamma = sum_i spin_i w_i whenever the thrusts
  change (:func:`set_rotor_thrusts`), exactly as :class:`~quadsim.physics.plant.QuadPlant` does for the quad.
* ``drag_x/y/z`` (-A zeta_dot, world frame) and ``drag_p/q/r`` (-Ar omega, body frame): affine velocity-bias
  actuators on the free joint, actuator group 1, after the rotor actuators.
* visuals per rotor: an arm ``arm{i}`` from the centre to the hub and a disc ``prop{i}`` of the propeller radius,
  coloured by spin (``prop_ccw`` / ``prop_cw``).

For the ``paper`` preset the compiled model has the dynamics of :func:`quadsim.physics.model.build_model` for
``QuadParams.preset("paper")`` (same bodies, inertias, gears, limits, drag; ``tests/test_airframe.py`` flies both).
``quadsim model --airframe NAME --out FILE`` writes the filled MJCF (:func:`write_airframe_model`).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from quadsim.physics.airframe import Airframe
from quadsim.physics.model import (
    _INTEGRATORS,
    DEFAULT_PHYSICS_DT,
    DRAG_ACTUATORS,
    DRAG_GROUP,
    FLYWHEEL_MASS,
    HOVER_HEIGHT,
    template_path,
)

__all__ = [
    "MOTOR_LAGS",
    "acting_thrusts",
    "build_airframe_model",
    "build_airframe_spec",
    "rotor_actuator_names",
    "set_rotor_thrusts",
    "sync_rotor_momentum",
    "write_airframe_model",
]

#: Choices of ``motor_lag``: ``exact`` (the airframe's time constant, which must be the same up and down), ``up`` /
#: ``down`` (one of the two for both directions), ``none`` (ideal motors, paper eq 7).
MOTOR_LAGS = ("exact", "up", "down", "none")
#: The template's own four rotors, removed before the airframe's are added.
_TEMPLATE_ROTORS = 4
#: Arm length (m) down to which the template's hull box keeps its size; shorter arms shrink it in proportion.
_HULL_REFERENCE_ARM = 0.15


def rotor_actuator_names(n: int) -> tuple[str, ...]:
    """``("rotor1", ..., "rotorN")``: the rotor sites and actuators, first in the actuator list."""
    return tuple(f"rotor{i + 1}" for i in range(n))


def _motor_tau(airframe: Airframe, motor_lag: str) -> float:
    if motor_lag not in MOTOR_LAGS:
        raise ValueError(f"motor_lag must be one of {list(MOTOR_LAGS)}, got {motor_lag!r}")
    if motor_lag == "none":
        return 0.0
    if motor_lag == "up":
        return airframe.tau_up
    if motor_lag == "down":
        return airframe.tau_down
    if airframe.tau_up != airframe.tau_down:
        raise ValueError(
            f"Airframe {airframe.name!r}: tau_up = {airframe.tau_up:g} s != tau_down = {airframe.tau_down:g} s, and "
            "MuJoCo's filter actuator has one time constant: pass motor_lag='up', 'down' or 'none' (ideal motors)"
        )
    return airframe.tau_up


def build_airframe_spec(
    airframe: Airframe | str,
    *,
    timestep: float = DEFAULT_PHYSICS_DT,
    integrator: str = "RK4",
    drag: bool = True,
    gyroscopic: bool = True,
    motor_lag: str = "exact",
) -> mujoco.MjSpec:
    """The MJCF template filled for ``airframe`` (an :class:`Airframe` or a preset name), as an editable MjSpec.

    Parameters
    ----------
    airframe
        The vehicle; a string is :meth:`Airframe.preset`.
    timestep
        Physics step (s), > 0.
    integrator
        One of ``RK4`` (default), ``Euler``, ``implicit``, ``implicitfast``.
    drag, gyroscopic
        ``False`` removes the drag actuators / the flywheel.
    motor_lag
        One of :data:`MOTOR_LAGS`: which first-order thrust lag the rotor actuators get (module docstring).
    """
    if isinstance(airframe, str):
        airframe = Airframe.preset(airframe)
    if not (np.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep must be a finite number > 0 s, got {timestep!r}")
    if integrator not in _INTEGRATORS:
        raise ValueError(f"integrator must be one of {sorted(_INTEGRATORS)}, got {integrator!r}")
    motor_tau = _motor_tau(airframe, motor_lag)
    n = airframe.n_rotors
    spec = mujoco.MjSpec.from_file(template_path())
    spec.modelname = f"airframe_{airframe.name}"
    spec.option.timestep = timestep
    spec.option.integrator = _INTEGRATORS[integrator]
    spec.option.gravity = [0.0, 0.0, -airframe.g]

    # Mass and inertia; the flywheel's transverse inertia completes the body's (quadsim.physics.model).
    with_flywheel = gyroscopic and airframe.rotor_inertia > 0
    ir = airframe.rotor_inertia if with_flywheel else 0.0
    inertia = airframe.inertia_matrix - np.diag([ir / 2, ir / 2, 0.0])
    quad = spec.body("quad")
    quad.mass = airframe.mass - (FLYWHEEL_MASS if with_flywheel else 0.0)
    if airframe.is_diagonal:
        quad.inertia = np.diag(inertia).tolist()
    else:  # the template's diagonal inertia cleared: MuJoCo takes one of the two
        quad.inertia = [0.0, 0.0, 0.0]
        quad.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    if with_flywheel:
        flywheel = spec.body("flywheel")
        flywheel.mass = FLYWHEEL_MASS
        flywheel.inertia = [ir / 2, ir / 2, ir]
    else:
        spec.delete(spec.body("flywheel"))

    # Replace the template's rotors (actuators first: they refer to the sites), arms and discs.
    for name in (*rotor_actuator_names(_TEMPLATE_ROTORS), *DRAG_ACTUATORS):
        spec.delete(spec.actuator(name))
    site_size = spec.site("rotor1").size.copy()
    for i in range(_TEMPLATE_ROTORS):
        spec.delete(spec.site(f"rotor{i + 1}"))
        spec.delete(spec.geom(f"prop{i + 1}"))
    for name in ("arm_x", "arm_y"):
        spec.delete(spec.geom(name))
    arms = np.linalg.norm(airframe.positions[:, :2], axis=1)
    scale = min(1.0, float(arms.min()) / _HULL_REFERENCE_ARM)
    hull = spec.geom("hull")
    hull.size = [0.05 * scale, 0.05 * scale, 0.02 * scale]
    visual = spec.find_default("visual")
    frame_material = "frame"
    for i, (pos, spin) in enumerate(zip(airframe.positions, airframe.rotor_spins, strict=True)):
        quad.add_geom(
            default=visual, name=f"arm{i + 1}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[min(0.008, 0.2 * float(arms[i])), 0.0, 0.0], fromto=[0.0, 0.0, 0.0, *pos], material=frame_material,
        )  # fmt: skip
        quad.add_geom(
            default=visual, name=f"prop{i + 1}", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[airframe.prop_radius, 0.004, 0.0], pos=pos + np.array([0.0, 0.0, 0.01]),
            material="prop_ccw" if spin > 0 else "prop_cw",
        )  # fmt: skip
        quad.add_site(name=f"rotor{i + 1}", pos=pos, size=site_size)

    thrust_min, thrust_max, yaw = airframe.thrust_min, airframe.thrust_max, airframe.yaw_per_thrust
    for i, name in enumerate(rotor_actuator_names(n)):
        act = spec.add_actuator(
            name=name, trntype=mujoco.mjtTrn.mjTRN_SITE, target=name, group=0,
            gear=[0.0, 0.0, 1.0, 0.0, 0.0, -airframe.rotor_spins[i] * yaw[i]],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=[thrust_min[i], thrust_max[i]],
        )  # fmt: skip
        if motor_tau > 0:
            act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
            act.dynprm = [motor_tau] + [0.0] * 9
    if drag:
        coefficients = (*airframe.linear_drag, *(airframe.rotational_drag,) * 3)
        for k, (name, c) in enumerate(zip(DRAG_ACTUATORS, coefficients, strict=True)):
            spec.add_actuator(
                name=name, trntype=mujoco.mjtTrn.mjTRN_JOINT, target="root", group=DRAG_GROUP,
                gear=np.eye(6)[k].tolist(), gainprm=[0.0] * 10, biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                biasprm=[0.0, 0.0, -c] + [0.0] * 7,
            )  # fmt: skip

    hover = airframe.hover_thrusts()
    key = spec.key("hover")
    key.qpos = [0.0, 0.0, HOVER_HEIGHT, 1.0, 0.0, 0.0, 0.0] + ([0.0] if with_flywheel else [])
    key.qvel = [0.0] * (6 + int(with_flywheel))
    key.ctrl = hover.tolist() + [0.0] * (len(DRAG_ACTUATORS) if drag else 0)
    if motor_tau > 0:
        key.act = hover.tolist()
    return spec


def build_airframe_model(airframe: Airframe | str, **kwargs) -> mujoco.MjModel:
    """Compiled :class:`mujoco.MjModel` of :func:`build_airframe_spec` (same keyword arguments)."""
    return build_airframe_spec(airframe, **kwargs).compile()


def set_rotor_thrusts(model: mujoco.MjModel, data: mujoco.MjData, airframe: Airframe, thrusts: np.ndarray) -> None:
    """Command the N rotor thrusts (N) of a model of :func:`build_airframe_spec` and give its flywheel the rotors'
    net angular momentum at these thrusts (:func:`sync_rotor_momentum`).

    Thrusts outside the actuators' control range, or not finite, raise ValueError (MuJoCo would clip them
    silently). With a motor lag, call :func:`sync_rotor_momentum` after every physics step as well (the lagged
    thrusts change within a control period): that is what :class:`~quadsim.physics.plant.QuadPlant` does (its
    ``apply_thrusts`` also sets the momentum of the commands, the lagged thrusts after each step).
    """
    n = airframe.n_rotors
    thrusts = np.asarray(thrusts, dtype=float)
    lo, hi = model.actuator_ctrlrange[:n, 0], model.actuator_ctrlrange[:n, 1]
    if thrusts.shape != (n,) or not np.all((thrusts >= lo) & (thrusts <= hi)):
        raise ValueError(f"thrusts must be {n} finite numbers within the rotor limits [{lo}, {hi}] N, got {thrusts}")
    data.ctrl[:n] = thrusts
    sync_rotor_momentum(model, data, airframe, thrusts)


def acting_thrusts(model: mujoco.MjModel, data: mujoco.MjData, airframe: Airframe) -> np.ndarray:
    """(N,) rotor thrusts acting now (N): the commands, or the lagged thrusts (the actuators' ``act``)."""
    n = airframe.n_rotors
    adr = model.actuator_actadr[:n]
    if np.all(adr < 0):
        return data.ctrl[:n].copy()
    return np.where(adr >= 0, data.act[np.maximum(adr, 0)], data.ctrl[:n])


def sync_rotor_momentum(
    model: mujoco.MjModel, data: mujoco.MjData, airframe: Airframe, thrusts: np.ndarray | None = None
) -> None:
    """Set the flywheel's hinge rate to Omega_Gamma - r, Omega_Gamma = sum_i spin_i sqrt(f_i / kf_i) (rad/s) of
    ``thrusts`` (default: the acting thrusts, :func:`acting_thrusts`), so that it carries h = I_r Omega_Gamma about
    body z (no-op without a flywheel)."""
    try:
        dof = int(model.joint("flywheel").dofadr[0])
    except KeyError:
        return
    root = int(model.joint("root").dofadr[0])
    if thrusts is None:
        thrusts = acting_thrusts(model, data, airframe)
    thrusts = np.maximum(thrusts, 0.0)
    data.qvel[dof] = float(airframe.net_rotor_speed(thrusts)) - data.qvel[root + 5]


def write_airframe_model(airframe: Airframe | str, path: str | Path, **kwargs) -> Path:
    """Write the filled MJCF of :func:`build_airframe_spec` to ``path`` (open it with ``python -m mujoco.viewer``)."""
    spec = build_airframe_spec(airframe, **kwargs)
    spec.compile()
    path = Path(path)
    path.write_text(spec.to_xml())
    return path
