"""Rotor layout and the mixer: eq (8) (rotor thrusts -> generalised input) and its exact inverse, eq (26).

Plus configuration (NOTES.md, "Geometry and signs"): rotor 1 on +x, rotor 2 on -y, rotor 3 on -x, rotor 4 on +y,
at arm length L from the centre of mass. Rotors 1 and 3 spin about +z (counter-clockwise seen from above), rotors
2 and 4 about -z, so the yaw reaction torque on the body is ``-spin_i * b w_i^2`` and

    T         = f1 + f2 + f3 + f4                      (6)
    tau_phi   = L (f4 - f2)                             (8)
    tau_theta = L (f3 - f1)                             (8)
    tau_psi   = (b/k) (-f1 + f2 - f3 + f4)              (8), sign of NOTES erratum 5b

with rotor thrust ``f_i = k w_i^2`` (N). Eq (26) is the inverse of this map, written in w_i^2 = f_i / k.
The gyroscopic term of eq (12) uses Omega_Gamma = w1 - w2 + w3 - w4 = sum(spin_i * w_i).

All functions accept arrays with any leading batch shape (..., 4). A mixer of N vehicles with their own parameters
(a :class:`~quadsim.physics.params.ParamsStack`) maps (N, 4) arrays with each vehicle's matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim import kernels
from quadsim.physics.params import ParamsStack, QuadParams

__all__ = ["ROTOR_DIRECTIONS", "ROTOR_SPIN", "MixResult", "Mixer", "Saturation"]

#: Unit vectors from the centre of mass to rotors 1-4, body frame (multiply by L).
ROTOR_DIRECTIONS = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: Spin direction of rotors 1-4 about body +z (+1 counter-clockwise seen from above).
ROTOR_SPIN = np.array([1.0, -1.0, 1.0, -1.0])


@dataclass(frozen=True)
class Saturation:
    """Which rotors the mixer clipped at their limits and by how much.

    ``excess = requested - applied`` (N): positive where a rotor was asked for more than ``thrust_max``,
    negative where it was asked for less than ``thrust_min``, zero elsewhere.
    """

    excess: np.ndarray

    @property
    def clipped(self) -> np.ndarray:
        """Boolean mask (..., 4) of the clipped rotors."""
        return self.excess != 0.0

    @property
    def any(self) -> bool:
        """True if any rotor was clipped."""
        return bool(np.any(self.clipped))

    def describe(self) -> str:
        """Human-readable report, e.g. ``rotor 2 above max by 0.310 N``; empty string when nothing clipped."""
        excess = np.atleast_2d(self.excess)
        parts = []
        for row in excess:
            for i, e in enumerate(row):
                if e > 0:
                    parts.append(f"rotor {i + 1} above max by {e:.3g} N")
                elif e < 0:
                    parts.append(f"rotor {i + 1} below min by {-e:.3g} N")
        return "; ".join(parts)


@dataclass(frozen=True)
class MixResult:
    """Output of :meth:`Mixer.mix`: applied rotor thrusts (N), what was requested, and the saturation report."""

    thrusts: np.ndarray
    requested: np.ndarray
    saturation: Saturation


class Mixer:
    """Maps the generalised input u = [T, tau_phi, tau_theta, tau_psi] to rotor thrusts and back.

    Parameters
    ----------
    params
        Vehicle parameters: uses L, k, b and the rotor thrust limits ``k omega_min^2 .. k omega_max^2``.
    """

    def __init__(self, params: QuadParams | ParamsStack) -> None:
        self.params = params
        stacked = isinstance(params, ParamsStack) and not params.uniform
        one = params.items[0] if isinstance(params, ParamsStack) and not stacked else params
        L, c = (np.asarray(one.L, dtype=float), np.asarray(one.yaw_per_thrust, dtype=float))
        zero, ones = np.zeros_like(L), np.ones_like(L)
        #: u = matrix @ f, eq (8); (4, 4), or (N, 4, 4) per vehicle.
        self.matrix = np.moveaxis(
            np.array(
                [
                    [ones, ones, ones, ones],
                    [zero, -L, zero, L],
                    [-L, zero, L, zero],
                    [-c * ROTOR_SPIN[0], -c * ROTOR_SPIN[1], -c * ROTOR_SPIN[2], -c * ROTOR_SPIN[3]],
                ]
            ),
            (0, 1),
            (-2, -1),
        )
        #: f = inverse @ u, eq (26) multiplied by k.
        self.inverse = np.moveaxis(
            np.array(
                [
                    [0.25 * ones, zero, -0.5 / L, -0.25 / c],
                    [0.25 * ones, -0.5 / L, zero, 0.25 / c],
                    [0.25 * ones, zero, 0.5 / L, -0.25 / c],
                    [0.25 * ones, 0.5 / L, zero, 0.25 / c],
                ]
            ),
            (0, 1),
            (-2, -1),
        )
        #: (public matrix, the same as the kernel takes it: (1 or N, 4, 4) C-contiguous) of the two matrices.
        self._contiguous = [
            (a, np.ascontiguousarray(a.reshape(-1, *a.shape[-2:]), dtype=float)) for a in (self.matrix, self.inverse)
        ]
        #: Rotor thrust limits (N): numbers, or (N, 1) per vehicle.
        if stacked:
            self.thrust_min, self.thrust_max = params.thrust_min[:, None], params.thrust_max[:, None]
        else:
            self.thrust_min, self.thrust_max = one.thrust_min, one.thrust_max

    def _apply(self, matrix: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``matrix`` times ``x`` row by row (:func:`quadsim.kernels.matrix_product`: compiled sums in index order,
        the same for every row whatever the batch size, so a vehicle's numbers do not depend on N)."""
        stacked = next((c for a, c in self._contiguous if a is matrix), None)
        return kernels.matrix_product(matrix, x, stacked)

    def wrench(self, thrusts: np.ndarray) -> np.ndarray:
        """Generalised input [T (N), tau_phi, tau_theta, tau_psi (N m)] from rotor thrusts (N), eq (8)."""
        return self._apply(self.matrix, thrusts)

    def thrusts(self, u: np.ndarray) -> np.ndarray:
        """Rotor thrusts (N) that produce u exactly, eq (26); no limits applied."""
        return self._apply(self.inverse, u)

    def mix(self, u: np.ndarray) -> MixResult:
        """Rotor thrusts for u, clipped to the rotor limits; the clipping is reported, never silent."""
        requested = self.thrusts(u)
        applied = np.minimum(np.maximum(requested, self.thrust_min), self.thrust_max)
        return MixResult(applied, requested, Saturation(requested - applied))

    def omega(self, thrusts: np.ndarray) -> np.ndarray:
        """Rotor speeds w_i = sqrt(f_i / k) (rad/s) of non-negative thrusts (N), eq (6)."""
        thrusts = np.asarray(thrusts, dtype=float)
        if np.any(thrusts < 0):
            raise ValueError(f"rotor thrusts must be >= 0 N to have a rotor speed, got {thrusts}")
        k = np.asarray(self.params.k, dtype=float)
        return np.sqrt(thrusts / (k[:, None] if k.ndim else k))

    def omega_gamma(self, thrusts: np.ndarray) -> np.ndarray:
        """Omega_Gamma = w1 - w2 + w3 - w4 (rad/s) of eq (12)-(13)."""
        return self.omega(thrusts) @ ROTOR_SPIN
