"""Structural interfaces (:class:`typing.Protocol`) of the plug-ins the simulation loop wires together.

Only what the loop calls is specified; any object with these methods fits (no inheritance needed).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller", "Estimator"]


@runtime_checkable
class Estimator(Protocol):
    """A state and fault estimator updated once per control period (e.g. the PI observer, eq 33).

    The loop calls ``reset`` at the start of a run and ``update(u, y)`` once per control period with the input
    u_k actually commanded in that period (N, N m) and the measurement y_k (m, rad). ``update`` returns the
    estimates (x_hat, f_hat) for the next period, k + 1; ``f_hat`` has length 0 for a plain state observer.
    """

    def reset(self, *, x0: np.ndarray | None = None) -> None:
        """Restart from the state estimate ``x0`` (default: the operating point) and zero fault estimates."""
        ...

    def update(self, u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One estimator step with (u_k, y_k); returns (x_hat_{k+1}, f_hat_{k+1})."""
        ...


@runtime_checkable
class Controller(Protocol):
    """A controller of the four channels [z, phi, theta, psi], called once per control period.

    It returns virtual accelerations v (m/s^2 for z, rad/s^2 for the angles); the loop turns them into
    u = [T, tau] with eq (27) (:func:`quadsim.control.feedback_linearization.generalised_input`), so a PID, a learned
    policy on one axis, or a mix of them all plug in the same way (:class:`quadsim.simulation.ClosedLoop`).
    """

    def reset(self, ids: np.ndarray | None = None) -> None:
        """Clear internal state (integrators, filters, held actions) at the start of a run: of every vehicle
        (``ids`` None; the loop then calls ``reset()`` with no argument), or of the vehicles ``ids``."""
        ...

    def virtual_acceleration(self, reference: np.ndarray, y: np.ndarray) -> np.ndarray:
        """v (N, 4) for the set-points ``reference`` and the measurements ``y`` (N, 4) the controllers see (m, rad),
        one row per vehicle of the loop."""
        ...
