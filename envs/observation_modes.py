"""What an agent observes: the ``observation=`` modes of the QuadFault envs (:class:`~quadsim.envs.axis_task.AxisTask`).

``"paper"`` (also accepted under its earlier name ``"measurement"``) and ``"estimate"``
    The paper's [y, e, integral of e] of one axis (the AxisTask module docstring); set-point tasks only.
``"state"``
    The true state and its errors to the task's target (world frame unless said), float32::

        position        p - p_start (3, m)
        velocity        v (3, m/s)
        attitude        quaternion (w, x, y, z) (4) or, attitude="matrix", the rows of R_{B->E} (9)
        body_rates      omega (3, rad/s, body frame)
        position_error  p* - p (3, m)
        velocity_error  v* - v (3, m/s)
        attitude_error  wrap([phi*, theta*, psi*] - [phi, theta, psi]) (3, rad)

``"sensors"``
    What an onboard estimator has, with the noise and sensor-fault models of the loop: the outputs the controllers
    see (``y_control``: the vehicle's ``sensors``, after FTC output compensation and the altitude filter; angles
    wrapped to [-pi, pi)), the gyro (3, rad/s; ideal), and the errors of those outputs to the target
    (r - y on [z, phi, theta, psi], and on the position fix x, y in its heading frame when it is flown).

Options appended in this order: ``observe_fault_estimates=True`` adds the observer's estimates of the four actuator
channel faults [T (N), tau_phi, tau_theta, tau_psi (N m)] (zeros without observer), ``observe_last_action=True``
the agent's last (clipped) action.

Every part has a symmetric bound (:data:`BOUNDS`); a value beyond it is clipped to it and
``info["observation_clipped"]`` says so (a fly-away ends the episode at 50 m, so positions stay inside).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from scipy.spatial.transform import Rotation

from quadsim import kernels
from quadsim.physics.rotations import euler_from_quat, quat_wxyz_to_xyzw, wrap_angle
from quadsim.simulation import FLY_AWAY

__all__ = [
    "ATTITUDES", "BOUNDS", "OBSERVATIONS", "ObservationLayout", "sensors_parts", "state_array", "state_observation",
    "state_parts",
]  # fmt: skip

OBSERVATIONS = ("paper", "measurement", "estimate", "state", "sensors")
ATTITUDES = ("quaternion", "matrix")
#: Symmetric bound of each part (its units).
BOUNDS = {
    "position": FLY_AWAY, "velocity": 100.0, "attitude": 1.0, "body_rates": 100.0, "position_error": 2 * FLY_AWAY,
    "velocity_error": 200.0, "attitude_error": float(np.pi), "gyro": 100.0, "output_error": 2 * FLY_AWAY,
    "fault_estimates": 1e3, "last_action": 1.0,
}  # fmt: skip
#: Bound of a measured output of the ``sensors`` mode: z and the position fix in m, angles in rad.
_OUTPUT_BOUND = {"z": FLY_AWAY, "x": FLY_AWAY, "y": FLY_AWAY, "z_baro": FLY_AWAY}
_ANGLES = ("phi", "theta", "psi", "psi_mag")


class ObservationLayout:
    """Named parts of a flat observation, each (name, size, bound per entry); its Box and the slice of each part."""

    def __init__(self, parts: list[tuple[str, int, np.ndarray | float]]) -> None:
        self.parts = [
            (name, size, np.broadcast_to(np.asarray(bound, dtype=float), (size,))) for name, size, bound in parts
        ]
        self.bound = np.concatenate([b for _, _, b in self.parts]).astype(np.float32)
        self.space = spaces.Box(-self.bound, self.bound, dtype=np.float32)
        self._bound = self.bound.astype(float)  # the float32 bounds, as the float64 the parts are clipped in
        self.slices, start = {}, 0
        for name, size, _ in self.parts:
            self.slices[name] = slice(start, start + size)
            start += size

    @property
    def names(self) -> list[str]:
        return [name for name, _, _ in self.parts]

    def assemble(self, values: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """(obs (N, D) float32, clipped (N,) bool) from one (N, size) array per part."""
        obs = np.concatenate([np.asarray(values[name], dtype=float).reshape(-1, size) for name, size, _ in self.parts],
                             axis=1)  # fmt: skip
        return self.clip(obs)

    def clip(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(obs (N, D) float32, clipped (N,) bool) of the assembled (N, D) float64 ``obs``: each entry clipped to its
        bound, and whether any entry of the row was beyond it (compiled: :func:`quadsim.kernels.clip_rows`)."""
        obs = np.ascontiguousarray(obs, dtype=float)
        out = np.empty(obs.shape, dtype=np.float32)
        clipped = np.empty(len(obs), dtype=bool)
        kernels.clip_rows(obs, self._bound, out, clipped)
        return out, clipped


def state_parts(attitude: str) -> list[tuple[str, int, float]]:
    """The parts of the ``state`` observation (module docstring)."""
    return [
        ("position", 3, BOUNDS["position"]), ("velocity", 3, BOUNDS["velocity"]),
        ("attitude", 4 if attitude == "quaternion" else 9, BOUNDS["attitude"]), ("body_rates", 3, BOUNDS["body_rates"]),
        ("position_error", 3, BOUNDS["position_error"]), ("velocity_error", 3, BOUNDS["velocity_error"]),
        ("attitude_error", 3, BOUNDS["attitude_error"]),
    ]  # fmt: skip


def sensors_parts(sensors: tuple[str, ...]) -> list[tuple[str, int, np.ndarray]]:
    """The parts of the ``sensors`` observation for a vehicle measuring ``sensors`` (module docstring)."""
    outputs = np.array([_OUTPUT_BOUND.get(s, np.pi) for s in sensors])
    errors = outputs[:6] * 2 if "x" in sensors else outputs[:4] * 2
    return [("outputs", len(sensors), outputs), ("gyro", 3, BOUNDS["gyro"]), ("output_error", len(errors), errors)]


def state_values(
    qpos: np.ndarray, qvel: np.ndarray, home: np.ndarray, targets: tuple[np.ndarray, np.ndarray, np.ndarray],
    attitude: str,
) -> dict[str, np.ndarray]:  # fmt: skip
    """The parts of ``state`` from the plant's (N, 7) qpos and (N, 6) qvel, the (N, 3) start and the targets
    (p*, v*, [phi*, theta*, psi*])."""
    p_star, v_star, att_star = targets
    quat = qpos[:, 3:7]
    if attitude == "quaternion":
        att = quat
    else:
        att = Rotation.from_quat(quat_wxyz_to_xyzw(quat)).as_matrix().reshape(len(quat), 9)
    return {
        "position": qpos[:, 0:3] - home, "velocity": qvel[:, 0:3], "attitude": att, "body_rates": qvel[:, 3:6],
        "position_error": p_star - qpos[:, 0:3], "velocity_error": v_star - qvel[:, 0:3],
        "attitude_error": wrap_angle(att_star - euler_from_quat(quat)),
    }  # fmt: skip


def state_observation(
    layout: ObservationLayout, attitude: str, qpos: np.ndarray, qvel: np.ndarray, home: np.ndarray,
    targets: tuple[np.ndarray, np.ndarray, np.ndarray], fault_estimates: np.ndarray | None = None,
    last_action: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The ``state`` observation of ``layout`` (N, D) float32 and its (N,) clipped flags: the state parts
    (:func:`state_parts` with ``attitude``) from the plant's qpos (N, >= 7) and qvel (N, >= 6), the start ``home``
    and the ``targets`` (p*, v*, [phi*, theta*, psi*]), then the optional parts the layout has (the observer's
    fault estimates (N, 4), the last action), clipped to their bounds. The envs' observation and the campaigns'
    policies' (:mod:`quadsim.campaigns.policy_controller`): one function for both. The quaternion attitude is
    compiled into one array and one clip (:func:`state_array`, :meth:`ObservationLayout.clip`)."""
    slices = layout.slices
    if attitude == "quaternion":
        obs = np.empty((len(qpos), len(layout.bound)))
        state_array(qpos, qvel, home, targets, obs)
        if "fault_estimates" in slices:
            obs[:, slices["fault_estimates"]] = fault_estimates[:, :4]
        if "last_action" in slices:
            obs[:, slices["last_action"]] = last_action
        return layout.clip(obs)
    values = state_values(qpos[:, :7], qvel[:, :6], home, targets, attitude)
    if "fault_estimates" in slices:
        values["fault_estimates"] = fault_estimates[:, :4]
    if "last_action" in slices:
        values["last_action"] = last_action
    return layout.assemble(values)


def state_array(
    qpos: np.ndarray, qvel: np.ndarray, home: np.ndarray, targets: tuple[np.ndarray, np.ndarray, np.ndarray],
    out: np.ndarray,
) -> None:  # fmt: skip
    """:func:`state_values` with the quaternion attitude, written into the first 22 columns of ``out`` (N, D) in the
    order of :func:`state_parts` (compiled: :func:`quadsim.kernels.state_observation`, the same arithmetic)."""
    p_star, v_star, att_star = (np.ascontiguousarray(x, dtype=float) for x in targets)
    kernels.state_observation(qpos, qvel, home, p_star, v_star, att_star, out)


def sensors_values(
    y_control: np.ndarray, columns: np.ndarray, sensors: tuple[str, ...], gyro: np.ndarray, reference: np.ndarray,
    position_target: np.ndarray | None,
) -> dict[str, np.ndarray]:  # fmt: skip
    """The parts of ``sensors`` from the controllers' view (N, width) (its ``columns`` being the vehicle's
    ``sensors``), the gyro, the (N, 4) reference and, with a position fix, the target's (x, y) in its frame."""
    y = y_control[:, columns].copy()
    angles = np.array([s in _ANGLES for s in sensors])
    y[:, angles] = wrap_angle(y[:, angles])
    error = reference - y_control[:, :4]
    error[:, 1:] = wrap_angle(error[:, 1:])
    if position_target is not None:
        error = np.hstack([error, position_target - y_control[:, 4:6]])
    return {"outputs": y, "gyro": gyro, "output_error": error}
