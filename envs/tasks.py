"""What an episode asks of the vehicle: the ``task=`` kinds of the QuadFault envs
(:class:`~quadsim.envs.axis_task.AxisTask`).

``"setpoint"`` -- the paper's task (QuadFault-v0)
    A random set-point on one axis (``setpoint_range``), the others at hover; reward ``"paper"`` or ``"dense"``
    (the AxisTask module docstring). Success: |e| < ``tolerance`` at the episode's end.
``"hover"``
    Fly to and hold a target p* drawn per episode uniformly in the box of half-width ``target_range`` (m) about the
    start (x, y; z within half of it), heading psi* = 0. Success: |p - p*| < ``success_band`` (m) at the end.
``"trajectory"``
    Follow p*(t) with velocity v*(t): ``trajectory="figure8"`` (x = A sin(w t), y = (A / 2) sin(2 w t) about the
    start, A = ``target_range`` and w = 2 pi / ``period``) or ``"random"`` (per axis a sum of three sinusoids of
    random amplitude, frequency in [0.5, 1.5] w and phase, seeded per episode, starting at the start and bounded
    by ``target_range``; z by half of it). Success: mean |p - p*| over the episode < ``success_band``.
``"fault_recovery"``
    A fault drawn per episode from ``faults`` (a distribution; by default
    :class:`~quadsim.faults.sampling.RotorFaultDistribution` for whole-vehicle action modes, and the actuator
    :class:`~quadsim.faults.sampling.FaultDistribution` of the dm_control suite's task for ``action="axis"``).
    With ``action="axis"`` it is the set-point task under that fault (success: |e| < ``success_band`` at the
    end); otherwise hold the start (p* = start, psi* = 0; success: still flying and |p - p*| < ``success_band``
    at the end).

Reward of the position tasks (hover, trajectory, fault_recovery off the axis mode), per agent step, each term in
``info["reward_terms"]``::

    alive     2
    position  -tanh(|p* - p| / 0.5 m)
    velocity  -0.5 tanh(|v* - v| / 1 m/s)
    rates     -0.2 tanh(|omega| / 2 rad/s)
    action    -0.1 mean(a^2)          (a = 0 hovers in every whole-vehicle mode)

always positive (between 0.2 and 2) while flying, so that ending an episode early never pays; an episode ends on
a crash, flip, fly-away or non-finite state, as in the set-point task.
"""

from __future__ import annotations

import numpy as np

from quadsim import kernels

__all__ = [
    "POSITION_TASKS", "TASKS", "TRAJECTORIES", "TaskTargets", "position_reward", "position_target",
    "reward_and_terms", "row_norms",
]  # fmt: skip

TASKS = ("setpoint", "hover", "trajectory", "fault_recovery")
#: The tasks whose target is a position (fault_recovery only off the axis mode).
POSITION_TASKS = ("hover", "trajectory", "fault_recovery")
TRAJECTORIES = ("figure8", "random")


class TaskTargets:
    """The per-episode targets of N vehicles: p*(t), v*(t) (world, m, m/s) and psi* (rad).

    Parameters
    ----------
    task
        One of :data:`TASKS` (a position task here: hover, trajectory or fault_recovery).
    home
        (N, 3) start positions (m).
    target_range, period, trajectory
        The task's keywords (module docstring).
    """

    def __init__(self, task: str, home: np.ndarray, *, target_range: float, period: float, trajectory: str) -> None:
        self.task = task
        self.home = np.asarray(home, dtype=float)
        n = len(self.home)
        self.target_range = float(target_range)
        self.w = 2 * np.pi / float(period)
        self.trajectory = trajectory
        self.offset = np.zeros((n, 3))  # hover: p* - home
        self.amplitude = np.zeros((n, 3, 3))  # random trajectory: (vehicle, axis, component)
        self.frequency = np.ones((n, 3, 3))
        self.phase = np.zeros((n, 3, 3))
        self.scale = np.array([1.0, 1.0, 0.5]) * self.target_range  # the bound of each axis (m)

    def reset(self, i: int, rng: np.random.Generator) -> None:
        """Draw env i's targets for a new episode from its generator."""
        if self.task == "hover":
            self.offset[i] = rng.uniform(-1.0, 1.0, size=3) * self.scale
        elif self.task == "trajectory" and self.trajectory == "random":
            weights = rng.uniform(0.2, 1.0, size=(3, 3))
            self.amplitude[i] = weights / weights.sum(axis=1, keepdims=True) * self.scale[:, None] / 2
            self.frequency[i] = rng.uniform(0.5, 1.5, size=(3, 3)) * self.w
            self.phase[i] = rng.uniform(0.0, 2 * np.pi, size=(3, 3))

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p*, v*, psi*) at the (N,) times ``t`` (s): (N, 3) m, (N, 3) m/s, (N,) rad."""
        n = len(self.home)
        if self.task != "trajectory":
            return self.home + self.offset, np.zeros((n, 3)), np.zeros(n)
        t = np.asarray(t, dtype=float)
        if self.trajectory == "figure8":
            a, w = self.target_range, self.w
            rel = np.stack([a * np.sin(w * t), 0.5 * a * np.sin(2 * w * t), np.zeros(n)], axis=1)
            vel = np.stack([a * w * np.cos(w * t), a * w * np.cos(2 * w * t), np.zeros(n)], axis=1)
        else:  # sum of sinusoids, each shifted to start at 0: bounded by the sum of its amplitudes (scale / 2 x 2)
            arg = self.frequency * t[:, None, None] + self.phase
            rel = (self.amplitude * (np.sin(arg) - np.sin(self.phase))).sum(axis=2)
            vel = (self.amplitude * self.frequency * np.cos(arg)).sum(axis=2)
        return self.home + rel, vel, np.zeros(n)


def position_target(targets: TaskTargets, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p*, v*, [phi*, theta*, psi*]) of a position task at the (N,) times ``t`` (s): ``targets``' point and
    velocity (m, m/s) and a level attitude at its heading (rad), (N, 3) each."""
    p_star, v_star, psi_star = targets.at(t)
    attitude = np.zeros((len(p_star), 3))
    attitude[:, 2] = psi_star
    return p_star, v_star, attitude


def row_norms(x: np.ndarray) -> np.ndarray:
    """The Euclidean norm of each row of ``x`` (N, 3): ``np.linalg.norm(x, axis=1)``'s bits, compiled
    (:func:`quadsim.kernels.row_norms`)."""
    x = np.asarray(x, dtype=float)
    out = np.empty(len(x))
    kernels.row_norms(x, out)
    return out


def position_reward(
    position_error: np.ndarray, velocity_error: np.ndarray, body_rates: np.ndarray, action: np.ndarray
) -> dict[str, np.ndarray]:
    """The terms of the position tasks' reward (module docstring), (N,) each, from (N, 3) errors (m, m/s), body
    rates (rad/s) and (N, dim) clipped actions."""
    norms = np.column_stack([row_norms(position_error), row_norms(velocity_error), row_norms(body_rates)])
    return reward_and_terms(norms, action)[1]


def reward_and_terms(norms: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(reward (N,), terms) of the position tasks from the (N, 3) norms [|p* - p| (m), |v* - v| (m/s), |omega|
    (rad/s)] and the (N, dim) clipped actions::

        alive 2,   position -tanh(|p* - p| / 0.5),   velocity -0.5 tanh |v* - v|,   rates -0.2 tanh(|omega| / 2),
        action -0.1 mean(a^2),   reward = their sum in that order

    one ``np.tanh`` over the three columns (NumPy's tanh of an element does not depend on the array around it), the
    rest compiled (:func:`quadsim.kernels.position_terms`) for actions of fewer than eight entries (NumPy's row sums
    add those in index order)."""
    n = len(norms)
    t = np.tanh(norms / _REWARD_SCALES)
    action = np.asarray(action, dtype=float)
    if action.ndim == 2 and 0 < action.shape[1] < 8:
        terms, reward = np.empty((n, 5)), np.empty(n)
        kernels.position_terms(t, np.ascontiguousarray(action), terms, reward)
        return reward, dict(zip(_TERMS, terms.T, strict=True))
    out = {
        "alive": np.full(n, 2.0), "position": -t[:, 0], "velocity": -0.5 * t[:, 1], "rates": -0.2 * t[:, 2],
        "action": -0.1 * (np.add.reduce(action**2, axis=1) / action.shape[1]),  # np.mean's sum and division
    }  # fmt: skip
    return sum(out.values()), out


_TERMS = ("alive", "position", "velocity", "rates", "action")
#: The norms' scales inside tanh (m, m/s, rad/s): x / 1.0 is x, bit for bit.
_REWARD_SCALES = np.array([0.5, 1.0, 2.0])
