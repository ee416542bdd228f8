"""The fault-augmented system of paper §III-IV, eqs (28)-(33), with the sensor-fault filter of NOTES erratum 4.

Plant with faults (28): x_{k+1} = A x_k + B u_k + F_a f_a, y_k = C x_k + F_s f_s, where F_a holds the chosen
columns of B (actuator faults act on u before the mixer) and F_s the chosen columns of I_p.

Actuator faults only (32): the observer's system is (A, B, E = F_a, C) itself.

With sensor faults (29)-(30), a filter z_{k+1} = (I - M) z_k + M y_k (erratum 4; the printed z_{k+1} = M(y_k - z_k)
has a DC gain of M/(I+M), not 1) turns the sensor fault into an input of the augmented state x_a = [x, z]::

    A_a = [[A, 0], [M C, I - M]],  B_a = [[B], [0]],  E_a = [[F_a, 0], [0, M F_s]],  C_a = [0, I_p]

and the filter state z is what the observer measures. Either way the fault-extended pair of (31) / §IV is::

    A_bar = [[A_o, E_o], [0, I_r]],  C_bar = [C_o, 0]

The checks of §III-IV are run on construction: r <= p, rank [[A_o - I, E_o], [C_o, 0]] = n_o + r, and observability
of (A_bar, C_bar); a failure raises :class:`FaultObservabilityError` naming the fault channels that break it.

Sensor faults on the paper's sub-model
--------------------------------------
Every output of the 8-state sub-model (z, phi, theta, psi) is the integral of a velocity state, so A has the
eigenvalue 1 on each output axis and a constant sensor bias is indistinguishable from a constant offset of the state
(x = -F_s f_s with zero velocities is an equilibrium that gives the same measurement). The rank condition therefore
fails for *any* sensor channel, with or without the filter (29), and the sensor faults of the paper's scenario 3
cannot be estimated on this model. The checks say so; sensor faults become estimable on plants without that
invariant zero at z = 1 (e.g. with additional measurements of the integrated states), which the tests show on a
stabilised plant.

On the full 12-state model (:mod:`quadsim.physics.linear_model`) with the horizontal position measured, a real
tilt accelerates the vehicle sideways (u_h_dot = g theta, v_h_dot = -g phi) and a biased angle sensor does not, so
biases on phi and theta pass the checks; a bias on z or psi still fails while one source measures it, and passes
with a second, independent one (z_baro, psi_mag), a bias on one of the two (their difference).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import control
import numpy as np

from quadsim.faults import Channel, ChannelGroup
from quadsim.physics.linear_model import DiscreteLinearModel

__all__ = ["AugmentedSystem", "FaultObservabilityError", "augment", "check_fault_estimability"]


class FaultObservabilityError(ValueError):
    """A set of fault channels cannot be estimated (rank or observability condition of §IV fails)."""

    def __init__(self, message: str, channels: Sequence[Channel]) -> None:
        super().__init__(message)
        self.channels = tuple(channels)


def _channels(values: Sequence[Channel | str], group: ChannelGroup, field_name: str) -> tuple[Channel, ...]:
    out = []
    for v in values:
        c = Channel.parse(v, field_name=field_name)
        if c.group is not group:
            raise ValueError(f"{field_name}: {c.value!r} is a {c.group.value} channel, expected a {group.value} one")
        if c in out:
            raise ValueError(f"{field_name}: channel {c.value!r} listed twice")
        out.append(c)
    return tuple(sorted(out, key=lambda c: c.index))


@dataclass(frozen=True, kw_only=True)
class AugmentedSystem:
    """The observer's model for a chosen set of fault channels (build it with :func:`augment`).

    Attributes
    ----------
    plant
        The discrete plant (A, B, C, dt) of eq (28).
    actuator_channels, sensor_channels
        Fault channels; f = [f_a (actuator_channels order), f_s (sensor_channels order)], r = len(f).
    M
        Filter gain of eq (29) (p x p), or None when there are no sensor faults (system (32)).
    A_o, B_o, E_o, C_o
        The observer's system: (A, B, F_a, C) or (A_a, B_a, E_a, C_a) of eq (30).
    A_bar, C_bar
        Fault-extended pair of (31) / §IV.
    """

    plant: DiscreteLinearModel
    actuator_channels: tuple[Channel, ...]
    sensor_channels: tuple[Channel, ...]
    M: np.ndarray | None
    A_o: np.ndarray
    B_o: np.ndarray
    E_o: np.ndarray
    C_o: np.ndarray
    A_bar: np.ndarray = field(init=False)
    C_bar: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n, r = self.A_o.shape[0], self.E_o.shape[1]
        A_bar = np.block([[self.A_o, self.E_o], [np.zeros((r, n)), np.eye(r)]])
        C_bar = np.hstack([self.C_o, np.zeros((self.C_o.shape[0], r))])
        object.__setattr__(self, "A_bar", A_bar)
        object.__setattr__(self, "C_bar", C_bar)

    @property
    def channels(self) -> tuple[Channel, ...]:
        """All fault channels in the order of f."""
        return self.actuator_channels + self.sensor_channels

    @property
    def n(self) -> int:
        """Order of the observer's system (n, or n + p with the filter)."""
        return self.A_o.shape[0]

    @property
    def r(self) -> int:
        """Number of fault channels."""
        return self.E_o.shape[1]

    @property
    def has_filter(self) -> bool:
        """True when the sensor-fault filter (29) is part of the model."""
        return self.M is not None


def _conditions(A_o: np.ndarray, E_o: np.ndarray, C_o: np.ndarray, tol: float) -> tuple[bool, bool, int, int]:
    n, r, p = A_o.shape[0], E_o.shape[1], C_o.shape[0]
    rosen = np.block([[A_o - np.eye(n), E_o], [C_o, np.zeros((p, r))]])
    rank = int(np.linalg.matrix_rank(rosen, tol=tol * max(1.0, np.abs(rosen).max())))
    A_bar = np.block([[A_o, E_o], [np.zeros((r, n)), np.eye(r)]])
    C_bar = np.hstack([C_o, np.zeros((p, r))])
    obs = control.obsv(A_bar, C_bar)
    # Scale rows: the observability matrix mixes powers of A_bar.
    obs = obs / np.maximum(np.linalg.norm(obs, axis=1, keepdims=True), 1e-300)
    obs_rank = int(np.linalg.matrix_rank(obs, tol=tol))
    return rank == n + r, obs_rank == n + r, rank, obs_rank


def _build(
    plant: DiscreteLinearModel, act: tuple[Channel, ...], sen: tuple[Channel, ...], M: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    A, B, C = plant.A, plant.B, plant.C
    n, p = plant.n, plant.p
    F_a = B[:, [c.index for c in act]]
    if M is None:
        return A, B, F_a, C
    F_s = np.eye(p)[:, [plant.outputs.index(c.value) for c in sen]]
    r1, r2 = len(act), len(sen)
    A_a = np.block([[A, np.zeros((n, p))], [M @ C, np.eye(p) - M]])
    B_a = np.vstack([B, np.zeros((p, B.shape[1]))])
    E_a = np.block([[F_a, np.zeros((n, r2))], [np.zeros((p, r1)), M @ F_s]])
    C_a = np.hstack([np.zeros((p, n)), np.eye(p)])
    return A_a, B_a, E_a, C_a


def augment(
    plant: DiscreteLinearModel,
    *,
    actuator_channels: Sequence[Channel | str] = (),
    sensor_channels: Sequence[Channel | str] = (),
    filter_gain: float | np.ndarray = 0.5,
    use_filter: bool | None = None,
    tol: float = 1e-9,
) -> AugmentedSystem:
    """Build and check the observer's model for the chosen fault channels (eqs 29-32).

    Parameters
    ----------
    plant
        Discrete plant (28).
    actuator_channels, sensor_channels
        Channels (``"T"``, ``"tau_phi"``, ... / ``"z"``, ``"phi"``, ...) that carry faults.
    filter_gain
        M of (29): a scalar (M = m I) or a (p x p) matrix; eig(I - M) must lie inside the unit circle
        (scalar: 0 < m < 2).
    use_filter
        Use the augmented form (30) (default: exactly when there are sensor faults). With actuator faults only the
        paper's (32)-(33) is used; ``True`` forces the filter anyway.
    tol
        Relative rank tolerance.

    Raises
    ------
    FaultObservabilityError
        r > p, or the rank / observability condition fails; the message and ``.channels`` name the culprits.
    """
    act = _channels(actuator_channels, ChannelGroup.ACTUATOR, "actuator_channels")
    sen = _channels(sensor_channels, ChannelGroup.SENSOR, "sensor_channels")
    missing = [c.value for c in sen if c.value not in plant.outputs]
    if missing:
        raise ValueError(f"sensor_channels: {missing} are not outputs of the model (it measures {list(plant.outputs)})")
    p = plant.p
    with_filter = bool(sen) if use_filter is None else bool(use_filter)
    if sen and not with_filter:
        raise ValueError("use_filter=False is impossible with sensor faults: they enter through the filter (29)")
    M = None
    if with_filter:
        M = np.asarray(filter_gain, dtype=float)
        M = M * np.eye(p) if M.ndim == 0 else M
        if M.shape != (p, p) or not np.all(np.isfinite(M)):
            raise ValueError(f"filter_gain must be a scalar or a finite ({p}, {p}) matrix, got shape {M.shape}")
        rho = float(np.max(np.abs(np.linalg.eigvals(np.eye(p) - M))))
        if rho >= 1.0:
            raise ValueError(
                f"filter_gain: eig(I - M) must lie inside the unit circle (scalar: 0 < M < 2), got {rho:.3g}"
            )
    channels = act + sen
    r = len(channels)
    if r > p:
        names = [c.value for c in channels]
        raise FaultObservabilityError(f"r = {r} fault channels {names} exceed p = {p} outputs (need r <= p)", channels)
    A_o, B_o, E_o, C_o = _build(plant, act, sen, M)
    rank_ok, obs_ok, rank, obs_rank = _conditions(A_o, E_o, C_o, tol)
    if not (rank_ok and obs_ok):
        culprits = _culprits(plant, act, sen, M, tol)
        names = [c.value for c in culprits]
        n_o = A_o.shape[0]
        what = (
            f"rank [[A - I, E], [C, 0]] = {rank} < n + r = {n_o + r}"
            if not rank_ok
            else f"the augmented pair (A_bar, C_bar) is not observable (rank {obs_rank} < {n_o + r})"
        )
        raise FaultObservabilityError(
            f"fault channels {names} cannot be estimated together: {what}. Remove one of them "
            f"(an actuator and a sensor fault on the same axis, or a fault without effect on y, are not estimable)"
            + _hint(plant, culprits),
            culprits,
        )
    return AugmentedSystem(
        plant=plant, actuator_channels=act, sensor_channels=sen, M=M, A_o=A_o, B_o=B_o, E_o=E_o, C_o=C_o
    )


def _hint(plant: DiscreteLinearModel, culprits: Sequence[Channel]) -> str:
    """Why a sensor channel fails, where the model says so: a bias on the only source of an integrated output."""
    sensors = [c.value for c in culprits if c.group is ChannelGroup.SENSOR]
    if not sensors:
        return ""
    if "x" not in plant.outputs:
        return (
            f". On this model (outputs {list(plant.outputs)}) a constant bias on a measured angle or height looks like "
            "a real offset; with a horizontal position fix (the full model, sensors x and y) biases on phi and "
            "theta are estimable"
        )
    second = {"z": "z_baro", "z_baro": "z", "psi": "psi_mag", "psi_mag": "psi"}
    lonely = [s for s in sensors if s in second and second[s] not in plant.outputs]
    if lonely:
        return (
            f". A constant bias on {lonely}, the only source of its state, looks like a real offset: a second, "
            f"independent source ({[second[s] for s in lonely]}) makes it estimable (a bias on both at once is not)"
        )
    return ""


def _ok(plant, act, sen, M, tol) -> bool:
    if not act and not sen:
        return True
    A_o, _, E_o, C_o = _build(plant, act, sen, M)
    rank_ok, obs_ok, _, _ = _conditions(A_o, E_o, C_o, tol)
    return rank_ok and obs_ok


def _culprits(plant, act, sen, M, tol) -> tuple[Channel, ...]:
    """A small set of channels that breaks the conditions: those whose removal restores them, else a greedy
    minimal failing prefix (the channel that makes the set fail, with the channels it conflicts with)."""
    channels = act + sen

    def ok(chs: Sequence[Channel]) -> bool:
        a = tuple(c for c in chs if c.group is ChannelGroup.ACTUATOR)
        s = tuple(c for c in chs if c.group is ChannelGroup.SENSOR)
        return _ok(plant, a, s, M, tol)

    # a channel that fails alone
    alone = [c for c in channels if not ok([c])]
    if alone:
        return tuple(alone)
    restoring = [c for c in channels if ok([c2 for c2 in channels if c2 is not c])]
    if restoring:
        # the culprits: channels whose removal restores estimability, i.e. the conflicting group
        return tuple(restoring)
    kept: list[Channel] = []
    for c in channels:
        if not ok([*kept, c]):
            # minimal conflict set containing c: drop kept channels that are not needed for the failure
            conflict = [c]
            for k in kept:
                if ok([*[x for x in kept if x is not k], c]):
                    conflict.insert(0, k)
            return tuple(conflict)
        kept.append(c)
    return channels


def check_fault_estimability(
    plant: DiscreteLinearModel,
    *,
    actuator_channels: Sequence[Channel | str] = (),
    sensor_channels: Sequence[Channel | str] = (),
    filter_gain: float | np.ndarray = 0.5,
) -> None:
    """Raise :class:`FaultObservabilityError` if the chosen fault channels are not estimable (else None)."""
    augment(plant, actuator_channels=actuator_channels, sensor_channels=sensor_channels, filter_gain=filter_gain)
