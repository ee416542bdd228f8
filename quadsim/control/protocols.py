"""Structural interfaces (:class:`typing.Protocol`) of the plug-ins the simulation loop wires together.

Only what the loop calls is specified; any object with these methods fits (no inheritance needed).
"""

from __future__ import annotations

import inspect
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller", "Estimator", "accepts_gyro", "accepts_rates"]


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

    Optional: a ``virtual_acceleration`` with a keyword parameter named ``rates`` also receives the loop's estimated
    rates (N, 4) of [z, phi, theta, psi] (m/s, rad/s), NaN where the loop has none; today the altitude filter's
    climb rate on z where the altitude is noisy and ``SimulationConfig.altitude_rate`` is set, NaN elsewhere
    (:func:`accepts_rates` detects it; controllers without the parameter are called as before). Likewise a keyword
    parameter named ``gyro`` receives the IMU's body rates (N, 3) (p, q, r; rad/s) of the period (:func:`accepts_gyro`;
    e.g. :class:`quadsim.agents.indi.INDIAttitude`, which differentiates them).
    """

    def reset(self, ids: np.ndarray | None = None) -> None:
        """Clear internal state (integrators, filters, held actions) at the start of a run: of every vehicle
        (``ids`` None; the loop then calls ``reset()`` with no argument), or of the vehicles ``ids``."""
        ...

    def virtual_acceleration(self, reference: np.ndarray, y: np.ndarray) -> np.ndarray:
        """v (N, 4) for the set-points ``reference`` and the measurements ``y`` (N, 4) the controllers see (m, rad),
        one row per vehicle of the loop."""
        ...


def accepts_rates(controller: object) -> bool:
    """Whether ``controller.virtual_acceleration`` takes the optional ``rates`` keyword of :class:`Controller`
    (a parameter of that name, keyword-passable); False where its signature cannot be read."""
    return _accepts(controller, "rates")


def accepts_gyro(controller: object) -> bool:
    """Whether ``controller.virtual_acceleration`` takes the optional ``gyro`` keyword of :class:`Controller`
    (a parameter of that name, keyword-passable); False where its signature cannot be read."""
    return _accepts(controller, "gyro")


def _accepts(controller: object, name: str) -> bool:
    try:
        parameters = inspect.signature(controller.virtual_acceleration).parameters
    except (AttributeError, TypeError, ValueError):
        return False
    parameter = parameters.get(name)
    return parameter is not None and parameter.kind in (parameter.POSITIONAL_OR_KEYWORD, parameter.KEYWORD_ONLY)
