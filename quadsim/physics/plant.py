"""The MuJoCo plant: model + data, rotor commands in, rigid-body state out.

:class:`QuadPlant` is the only place that knows MuJoCo's state layout (free joint: world-frame linear velocity,
body-frame angular velocity, quaternion scalar first) and the flywheel that carries the gyroscopic term
(:mod:`quadsim.physics.model`). Everything it returns is in the paper's frames: position zeta (m, world), Euler angles
eta (rad, ZYX), world velocity zeta_dot (m/s) and body rates (p, q, r) (rad/s).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from quadsim.physics.mixer import Mixer
from quadsim.physics.model import DEFAULT_PHYSICS_DT, DRAG_GROUP, ROTOR_ACTUATORS, build_model
from quadsim.physics.params import QuadParams
from quadsim.physics.rotations import euler_from_quat, quat_from_euler

__all__ = ["QuadPlant"]


class QuadPlant:
    """A quadcopter simulated by MuJoCo.

    Parameters
    ----------
    params
        Vehicle parameters (default: ``paper`` preset).
    physics_dt
        Physics step (s).
    **model_kwargs
        Passed to :func:`quadsim.physics.model.build_model` (``integrator``, ``drag``, ``gyroscopic``).
    """

    def __init__(
        self, params: QuadParams | None = None, *, physics_dt: float = DEFAULT_PHYSICS_DT, **model_kwargs
    ) -> None:
        self.params = params or QuadParams.preset("paper")
        self.model = build_model(self.params, timestep=physics_dt, **model_kwargs)
        self.data = mujoco.MjData(self.model)
        self.mixer = Mixer(self.params)
        m = self.model
        if [m.actuator(n).id for n in ROTOR_ACTUATORS] != [0, 1, 2, 3]:
            raise ValueError(f"the MJCF must list the actuators {ROTOR_ACTUATORS} first, in that order")
        root = m.joint("root")
        if root.id != 0 or root.qposadr[0] != 0:
            raise ValueError("the MJCF must have the free joint 'root' first (the loop reads qpos[0:7] as its state)")
        self._qpos = int(root.qposadr[0])
        self._body = m.body("quad").id
        self._qvel = int(root.dofadr[0])
        try:
            self._flywheel_dof: int | None = int(m.joint("flywheel").dofadr[0])
        except KeyError:
            self._flywheel_dof = None
        self._lagged = self.params.motor_tau > 0
        self._inv_sqrt_k = 1.0 / math.sqrt(self.params.k)
        self._thrust_min, self._thrust_max = self.mixer.thrust_min, self.mixer.thrust_max
        self.reset()

    # ------------------------------------------------------------------ state
    @property
    def physics_dt(self) -> float:
        """Physics step (s)."""
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.data.time)

    @property
    def position(self) -> np.ndarray:
        """zeta = (x, y, z) (m), world frame."""
        return self.data.qpos[self._qpos : self._qpos + 3].copy()

    @property
    def quat(self) -> np.ndarray:
        """Attitude quaternion (w, x, y, z), body to world."""
        return self.data.qpos[self._qpos + 3 : self._qpos + 7].copy()

    @property
    def euler(self) -> np.ndarray:
        """eta = (phi, theta, psi) (rad), ZYX."""
        return euler_from_quat(self.quat)

    @property
    def velocity(self) -> np.ndarray:
        """zeta_dot (m/s), world frame."""
        return self.data.qvel[self._qvel : self._qvel + 3].copy()

    @property
    def body_rates(self) -> np.ndarray:
        """(p, q, r) (rad/s), body frame."""
        return self.data.qvel[self._qvel + 3 : self._qvel + 6].copy()

    @property
    def thrusts(self) -> np.ndarray:
        """Rotor thrusts acting now (N): the commands, or the lagged thrusts when ``motor_tau > 0``."""
        if self._lagged:
            return self.data.act[:4].copy()
        return self.data.ctrl[:4].copy()

    @property
    def drag_enabled(self) -> bool:
        """Whether the drag actuators act (they can be switched off with :meth:`set_drag`)."""
        return not (self.model.opt.disableactuator >> DRAG_GROUP) & 1

    def set_drag(self, enabled: bool) -> None:
        """Switch the drag actuator group on or off."""
        if enabled:
            self.model.opt.disableactuator &= ~(1 << DRAG_GROUP)
        else:
            self.model.opt.disableactuator |= 1 << DRAG_GROUP

    def reset(self, keyframe: str = "hover") -> None:
        """Reset to a keyframe of the model (default: ``hover``)."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, self.model.key(keyframe).id)
        self.data.xfrc_applied[:] = 0.0
        self._sync_gyroscopic()
        mujoco.mj_forward(self.model, self.data)

    def set_state(
        self,
        *,
        position: np.ndarray,
        euler: np.ndarray,
        velocity: np.ndarray = (0.0, 0.0, 0.0),
        body_rates: np.ndarray = (0.0, 0.0, 0.0),
    ) -> None:
        """Set the rigid-body state in the paper's variables (m, rad, m/s world, rad/s body)."""
        values = {"position": position, "euler": euler, "velocity": velocity, "body_rates": body_rates}
        for name, value in values.items():
            value = np.asarray(value, dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
        d = self.data
        d.qpos[self._qpos : self._qpos + 3] = position
        d.qpos[self._qpos + 3 : self._qpos + 7] = quat_from_euler(euler)
        d.qvel[self._qvel : self._qvel + 3] = velocity
        d.qvel[self._qvel + 3 : self._qvel + 6] = body_rates
        self._sync_gyroscopic()
        mujoco.mj_forward(self.model, d)

    # ------------------------------------------------------------------ commands
    def apply_thrusts(self, thrusts: np.ndarray) -> None:
        """Command the four rotor thrusts (N), already within the rotor limits (use :class:`Mixer` to get there).

        Out-of-range or non-finite commands raise: MuJoCo would otherwise clip them silently.
        """
        values = np.asarray(thrusts, dtype=float).tolist()  # four Python floats: cheaper than NumPy for 4 values
        lo, hi = self._thrust_min, self._thrust_max
        # The chained comparison also rejects NaN (every comparison with NaN is False).
        if len(values) != 4 or not all(lo <= v <= hi for v in values):
            raise ValueError(
                f"thrusts must be 4 finite numbers in [{lo:g}, {hi:g}] N (saturate with Mixer.mix), got {thrusts!r}"
            )
        self.data.ctrl[:4] = values
        self._sync_gyroscopic(values)

    def set_external_force(self, force: np.ndarray) -> None:
        """World-frame force (N) on the centre of mass, held until changed (e.g. the wind force A w)."""
        self.data.xfrc_applied[self._body, :3] = force

    def _sync_gyroscopic(self, thrusts: list[float] | None = None) -> None:
        """Give the flywheel the rotors' net angular momentum h = I_r Omega_Gamma (about body z).

        The flywheel's absolute spin rate is r + its hinge rate; it must equal Omega_Gamma = sum(spin_i w_i),
        w_i = sqrt(f_i / k), from ``thrusts`` (default: the thrusts acting now).
        """
        if self._flywheel_dof is None:
            return
        f1, f2, f3, f4 = self.thrusts.tolist() if thrusts is None else thrusts
        # Spin signs of mixer.ROTOR_SPIN, written out: plain floats are several times faster than NumPy here
        # (tests/test_model.py checks the result against Mixer.omega_gamma).
        omega_gamma = (math.sqrt(f1) - math.sqrt(f2) + math.sqrt(f3) - math.sqrt(f4)) * self._inv_sqrt_k
        qvel = self.data.qvel
        qvel[self._flywheel_dof] = omega_gamma - qvel[self._qvel + 5]

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps with the current commands (one C call, no Python per step)."""
        if self._lagged:
            # The lagged thrusts change within the period: refresh the gyroscopic momentum each step.
            for _ in range(nstep):
                mujoco.mj_step(self.model, self.data)
                self._sync_gyroscopic()
        else:
            mujoco.mj_step(self.model, self.data, nstep=nstep)
