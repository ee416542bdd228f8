"""Structural interfaces (:class:`typing.Protocol`) of the plug-ins the simulation loop wires together.

Only what the loop calls is specified; any object with these methods fits (no inheritance needed).
"""

from __future__ import annotations

import inspect
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = [
    "COMMAND_LEVELS",
    "OPTIONAL_INPUTS",
    "CommandController",
    "Controller",
    "Estimator",
    "accepts",
    "accepts_gyro",
    "accepts_rates",
    "command_level",
]

#: What a controller commands (:func:`command_level`): virtual accelerations through eq (27) (:class:`Controller`),
#: collective thrust and body rates through the loop's rate loop, or the rotor thrusts (:class:`CommandController`).
COMMAND_LEVELS = ("virtual_acceleration", "thrust_rates", "rotors")
#: The optional keywords a controller's command method may take, each filled by the loop when it does (:func:`accepts`).
OPTIONAL_INPUTS = ("rates", "gyro", "state", "fault_estimates")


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


@runtime_checkable
class CommandController(Protocol):
    """A controller that commands below the virtual accelerations, at the level it declares (``command_level``).

    ``command_level = "thrust_rates"``: ``command`` returns (N, 4) [T (N), p*, q*, r* (rad/s, body frame)], the
    collective thrust and the body-rate set-points, which the loop's rate loop tracks every control period
    (:class:`quadsim.control.rate_loop.RateLoop`: tau = J (K (omega* - omega) + D omega) + omega x J omega, the law of
    the envs' ``thrust_rates`` action mode).

    ``command_level = "rotors"``: ``command`` returns (N, R) rotor thrusts (N); the loop turns them into the wrench
    u = B f (the mixer's eq 8 on the plus quad, the airframe's effectiveness matrix otherwise) and from there flies
    them as every other command: FTC input compensation, actuator faults, allocation back to the rotors within their
    limits, rotor faults (the envs' ``rotors`` action mode).

    ``reference`` and ``y`` are those of :class:`Controller` (set-points and measured [z, phi, theta, psi], (N, 4)).
    Optional keyword parameters, filled where the method has a parameter of that name (:func:`accepts`): ``rates``
    and ``gyro`` as for :class:`Controller`, ``state`` the true state (N, 13) at the start of the period [position
    (3, m, world), quaternion (4, w x y z, body to world), velocity (3, m/s, world), body rates (3, rad/s)] and
    ``fault_estimates`` the observer's estimates of the actuator channels [T (N), tau_phi, tau_theta, tau_psi (N m)]
    (N, 4; zeros where no observer runs).
    """

    command_level: str

    def reset(self, ids: np.ndarray | None = None) -> None:
        """As :meth:`Controller.reset`."""
        ...

    def command(self, reference: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The command of its level for every vehicle: (N, 4) for ``thrust_rates``, (N, R) for ``rotors``."""
        ...


def command_level(controller: object) -> str:
    """What ``controller`` commands: its ``command_level`` attribute (default ``"virtual_acceleration"``: a
    :class:`Controller`); ValueError for a level not in :data:`COMMAND_LEVELS` or a controller that lacks the
    method of its level (``virtual_acceleration``, or ``command`` for the others)."""
    level = getattr(controller, "command_level", "virtual_acceleration")
    if not isinstance(level, str) or level not in COMMAND_LEVELS:
        raise ValueError(
            f"{type(controller).__name__}.command_level must be one of {list(COMMAND_LEVELS)}, got {level!r}"
        )
    method = "virtual_acceleration" if level == "virtual_acceleration" else "command"
    if not callable(getattr(controller, method, None)) or not callable(getattr(controller, "reset", None)):
        raise ValueError(
            f"{type(controller).__name__} declares command_level {level!r} but lacks reset(ids=None) and {method}"
            f"(reference, y): the {'Controller' if method == 'virtual_acceleration' else 'CommandController'} "
            "protocol (quadsim.control.protocols)"
        )
    return level


def accepts(controller: object, name: str) -> bool:
    """Whether the command method of ``controller``'s level (``virtual_acceleration`` or ``command``) takes the
    optional keyword ``name`` (one of :data:`OPTIONAL_INPUTS`; a parameter of that name, keyword-passable); False
    where its signature cannot be read."""
    if name not in OPTIONAL_INPUTS:
        raise ValueError(f"accepts: name must be one of {list(OPTIONAL_INPUTS)}, got {name!r}")
    level = getattr(controller, "command_level", "virtual_acceleration")
    return _accepts(controller, name, "virtual_acceleration" if level == "virtual_acceleration" else "command")


def accepts_rates(controller: object) -> bool:
    """Whether ``controller.virtual_acceleration`` takes the optional ``rates`` keyword of :class:`Controller`
    (a parameter of that name, keyword-passable); False where its signature cannot be read."""
    return _accepts(controller, "rates")


def accepts_gyro(controller: object) -> bool:
    """Whether ``controller.virtual_acceleration`` takes the optional ``gyro`` keyword of :class:`Controller`
    (a parameter of that name, keyword-passable); False where its signature cannot be read."""
    return _accepts(controller, "gyro")


def _accepts(controller: object, name: str, method: str = "virtual_acceleration") -> bool:
    try:
        parameters = inspect.signature(getattr(controller, method)).parameters
    except (AttributeError, TypeError, ValueError):
        return False
    parameter = parameters.get(name)
    return parameter is not None and parameter.kind in (parameter.POSITIONAL_OR_KEYWORD, parameter.KEYWORD_ONLY)
