"""The inner body-rate loop of a collective-thrust-and-body-rates command, for N vehicles.

A command [T, omega*] (N; rad/s, body frame) becomes the generalised input u = [T, tau] with the torques::

    tau = J (K (omega* - omega) + D omega) + omega x (J omega)

J the inertia tensor (kg m^2), K = :data:`RATE_GAIN` (1/s), D = Ar / I the channels' linear damping of the model
(:func:`quadsim.control.feedback_linearization.channel_damping`; 1/s) and omega the gyro (rad/s), so that on the
model omega_dot = K (omega* - omega): a first-order rate response of time constant 1/K, the same for every vehicle.
One law for the envs' ``thrust_rates`` action mode (:mod:`quadsim.envs.action_modes`) and for the loop's controllers
of ``command_level = "thrust_rates"`` (:class:`quadsim.control.protocols.CommandController`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from quadsim import kernels
from quadsim.control.feedback_linearization import channel_damping, coupled_torques
from quadsim.physics.params import QuadParams, RigidBodyParams

__all__ = ["RATE_GAIN", "RateLoop"]

#: Bandwidth K of the inner rate loop (1/s); K dt = 0.2 at the 10-ms control period.
RATE_GAIN = 20.0


class RateLoop:
    """The rate loop of the module docstring for the rigid bodies ``bodies`` (one per vehicle row; one body serves
    any number of rows).

    A body with products of inertia (``has_products``) gets the full tensor (:func:`coupled_torques`), the others the
    diagonal one, compiled (:func:`quadsim.kernels.rate_torques`).
    """

    def __init__(self, bodies: Sequence[QuadParams | RigidBodyParams], *, gain: float = RATE_GAIN) -> None:
        bodies = list(bodies)
        if not bodies:
            raise ValueError("RateLoop: bodies must hold one rigid body per vehicle, got none")
        if not (np.isfinite(gain) and gain > 0):
            raise ValueError(f"RateLoop: gain must be a finite number > 0 (1/s), got {gain!r}")
        self.gain = float(gain)
        self.n = len(bodies)
        #: (N, 3) diagonal inertia (kg m^2) and channel damping Ar / I (1/s) of each row.
        self.inertia = np.array([np.asarray(b.inertia, dtype=float) for b in bodies])
        self.damping = np.array([channel_damping(b)[1:] for b in bodies])
        #: Rows whose inertia tensor has products of inertia, and their (M, 3, 3) tensors.
        self.coupled = np.array([bool(getattr(b, "has_products", False)) for b in bodies])
        self._any_coupled = bool(self.coupled.any())
        self._tensors = np.array([b.inertia_matrix for b, c in zip(bodies, self.coupled, strict=True) if c])
        self._tensors = self._tensors.reshape(-1, 3, 3)
        self._repeated: dict[int, tuple] = {}

    def torques(self, omega_star: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """tau (N, 3; N m) for the rate set-points ``omega_star`` and the gyro ``omega`` (N, 3; rad/s)."""
        omega_star = np.ascontiguousarray(omega_star, dtype=float)
        omega = np.ascontiguousarray(omega, dtype=float)
        n = len(omega) if omega.ndim == 2 else -1
        if omega_star.shape != (n, 3) or omega.shape != (n, 3) or (self.n != 1 and n != self.n):
            rows = "N" if self.n == 1 else self.n
            raise ValueError(
                f"RateLoop.torques: omega_star and omega must be ({rows}, 3) (rad/s), got {omega_star.shape} and "
                f"{omega.shape}"
            )
        inertia, damping, coupled, tensors = self._rows(n)
        out = np.empty((n, 4))
        kernels.rate_torques(omega_star, omega, self.gain, damping, inertia, out)
        tau = out[:, 1:]
        if self._any_coupled:
            v = self.gain * (omega_star[coupled] - omega[coupled]) + damping[coupled] * omega[coupled]
            tau[coupled] = coupled_torques(v, tensors, omega[coupled])
        return tau

    def _rows(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(inertia, damping, coupled, tensors) for n rows: the bodies' own, or one body's repeated n times."""
        if self.n == n:
            return self.inertia, self.damping, self.coupled, self._tensors
        cached = self._repeated.get(n)
        if cached is None:
            cached = (np.repeat(self.inertia, n, axis=0), np.repeat(self.damping, n, axis=0),
                      np.repeat(self.coupled, n), np.repeat(self._tensors, n, axis=0))  # fmt: skip
            self._repeated[n] = cached
        return cached
