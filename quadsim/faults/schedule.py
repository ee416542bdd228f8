"""Fault models and fault schedules: the fault-injection hooks of the simulator (paper §III, §VI, NOTES 9-10).

A fault is a frozen, validated :class:`FaultSpec`: a target :class:`Channel`, a :class:`FaultKind`, an onset time
and an optional end time. A :class:`FaultSchedule` holds several and, at any time t, maps a nominal signal s to the
faulty signal s_f and the true additive fault f = s_f - s (the ground truth estimates are judged against, §III).

Channels (NOTES erratum 9):

* actuator channels ``T, tau_phi, tau_theta, tau_psi`` act on the generalised input u (N, N m) *before* the mixer
  (F_a = columns of B in eq 28). The signal is the physical one (total thrust T, not its deviation from m g): a
  loss of effectiveness alpha scales the thrust the vehicle actually produces.
* sensor channels ``z, phi, theta, psi`` act on the measured output y (m, rad), F_s = columns of I_p.
* rotor channels ``rotor1..rotor4`` (``rotor1..rotorN`` on an N-rotor airframe) act on the rotor thrusts (N) *after*
  the mixer (the allocation).

Kinds (``s`` nominal signal, ``t0`` onset):

``bias_gain``       s_f = alpha s + beta (the paper's model; alpha = 1 is a pure bias)
``stuck``           s_f = value, or the nominal value at the first call at/after onset when ``value`` is None
``drift``           s_f = s + rate (t - t0) (a ramp, units of s per second)
``noise``           s_f = s + sigma n, n ~ N(0, 1) from a seeded :class:`numpy.random.Generator`
``intermittent``    bias_gain during the first ``duty`` fraction of every ``period`` after onset, nominal otherwise
``loss_of_effectiveness``  (rotor only) s_f = effectiveness s, effectiveness in [0, 1]
``rotor_off``       (rotor only) s_f = 0
``delay``           s_f(t) = s(t - delay): the channel's own value ``delay`` seconds earlier (a latency), on every
                    group; the bank keeps the channel's history from ``onset - delay`` on (from t = 0 if that is
                    earlier, holding the first value)

Several faults on one channel compose in list order (each acts on the output of the previous one). Two faults of
the same kind on the same channel with overlapping active intervals are ambiguous and rejected. A fault is active
for ``onset <= t < end`` (with a tolerance of 1e-9 s so that t = k dt hits the onset exactly).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from quadsim.faults.bank import FaultBank
from quadsim.faults.spec import Channel, ChannelGroup, FaultKind, FaultSpec

__all__ = [
    "Channel",
    "ChannelGroup",
    "FaultKind",
    "FaultSchedule",
    "FaultSpec",
    "available_presets",
    "paper_1",
    "paper_2",
    "paper_3",
    "preset",
]


@dataclass
class FaultSchedule:
    """A set of faults; maps nominal signals to faulty ones and returns the true additive fault.

    Parameters
    ----------
    faults
        The fault specs. Same-kind faults on one channel must not overlap in time (ValueError naming both).
    seed
        Seed of the noise generators (one :class:`numpy.random.Generator` per fault, spawned from it).
    name
        Label (the preset name for the paper scenarios).

    Notes
    -----
    ``stuck`` faults without a value and ``noise`` faults are stateful: call :meth:`reset` at the start of every
    run (it re-seeds the generators and forgets held values).
    """

    faults: Sequence[FaultSpec] = ()
    seed: int | None = 0
    name: str = "custom"
    _bank: FaultBank | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        faults = tuple(self.faults)
        for i, f in enumerate(faults):
            if not isinstance(f, FaultSpec):
                raise ValueError(f"FaultSchedule.faults[{i}] must be a FaultSpec, got {type(f).__name__}")
        for i, a in enumerate(faults):
            for j in range(i + 1, len(faults)):
                b = faults[j]
                if a.target is b.target and a.kind is b.kind and a.overlaps(b):
                    raise ValueError(
                        f"FaultSchedule.faults[{i}] and faults[{j}]: two {a.kind.value!r} faults on channel "
                        f"{a.target.value!r} overlap in time (ambiguous); give them disjoint [onset, end) intervals"
                    )
        self.faults = faults
        self._bank = None  # the one implementation of the fault models (FaultBank), made on first use

    def reset(self, seed: int | None = None) -> None:
        """Forget held ``stuck`` values and re-seed the noise generators (``seed`` None keeps the schedule's)."""
        if seed is not None:
            self.seed = seed
        if self._bank is not None:
            self._bank.reset(seeds=[self.seed])

    # ------------------------------------------------------------------ queries
    def channels(self, group: ChannelGroup | str) -> tuple[Channel, ...]:
        """The distinct channels of ``group`` that carry a fault, in signal order (e.g. for the observer design)."""
        group = ChannelGroup(group)
        idx = sorted({f.target.index for f in self.faults if f.target.group is group})
        return tuple(Channel.of(group, i) for i in idx)

    @property
    def onsets(self) -> tuple[float, ...]:
        """Sorted distinct onset times (s)."""
        return tuple(sorted({f.onset for f in self.faults}))

    def active(self, t: float) -> tuple[FaultSpec, ...]:
        """The faults acting at time t (s)."""
        return tuple(f for f in self.faults if f.is_active(t))

    # ------------------------------------------------------------------ injection
    def apply(self, t: float, group: ChannelGroup | str, signal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The faulty signal s_f and the true additive fault f = s_f - s of one signal at time t (s).

        Parameters
        ----------
        t
            Time (s).
        group
            Which signal ``signal`` is (actuator u, sensor y or rotor thrusts).
        signal
            Nominal signal, shape (4,); the rotor thrusts of an N-rotor airframe (N,).

        Returns
        -------
        s_f, f
            Faulty signal and additive fault, both of the signal's shape.
        """
        group = ChannelGroup(group)
        s = np.asarray(signal, dtype=float)
        if group is ChannelGroup.ROTOR:
            needed = max([4] + [f.target.index + 1 for f in self.faults if f.target.group is group])
            if s.ndim != 1 or s.shape[0] < needed:
                raise ValueError(f"rotor signal must have shape (N,), N >= {needed} rotors, got {s.shape}")
        elif s.shape != (4,):
            raise ValueError(f"{group.value} signal must have shape (4,), got {s.shape}")
        if self._bank is None:
            self._bank = FaultBank([self])
        out, f = self._bank.apply(group, t, s[None])
        return out[0], f[0]

    def apply_actuator(self, t: float, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """u_f and f_a for u = [T, tau_phi, tau_theta, tau_psi] (N, N m), before the mixer."""
        return self.apply(t, ChannelGroup.ACTUATOR, u)

    def apply_sensor(self, t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """y_f and f_s for y = [z, phi, theta, psi] (m, rad)."""
        return self.apply(t, ChannelGroup.SENSOR, y)

    def apply_rotor(self, t: float, thrusts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Faulty rotor thrusts and their deviation (N), after the mixer."""
        return self.apply(t, ChannelGroup.ROTOR, thrusts)


# ---------------------------------------------------------------------- the paper's scenarios (§VI, NOTES 10)
_ACT = (Channel.T, Channel.TAU_PHI, Channel.TAU_THETA, Channel.TAU_PSI)
_BETA_12 = (2.0, 0.3, 0.15, 0.1)


def paper_1(*, time_shift: float = 0.0) -> FaultSchedule:
    """Scenario 1 (§VI): all four actuator channels fault at t = 50 s with alpha = 0.5, beta = [2, 0.3, 0.15, 0.1].

    Interpretation: u_f = 0.5 u + beta on the physical input (total thrust T in N, torques in N m), so the thrust
    fault right after onset is f_T = -0.5 m g + 2 ~ -0.295 N. ``time_shift`` (s) moves every onset (e.g. -45 s
    to make short test runs); the paper's timing is ``time_shift = 0``.
    """
    faults = [
        FaultSpec(target=c, onset=50.0 + time_shift, alpha=0.5, beta=b) for c, b in zip(_ACT, _BETA_12, strict=True)
    ]
    return FaultSchedule(faults, name="paper-1")


def paper_2(*, time_shift: float = 0.0) -> FaultSchedule:
    """Scenario 2 (§VI): the four actuator channels fault at t = [50, 60, 70, 80] s (T, tau_phi, tau_theta,
    tau_psi in that order), alpha = 0.75, beta = [2, 0.3, 0.15, 0.1].

    Interpretation: the onset list is read in the channel order of u; the model is the same as :func:`paper_1`.
    """
    onsets = (50.0, 60.0, 70.0, 80.0)
    faults = [
        FaultSpec(target=c, onset=t + time_shift, alpha=0.75, beta=b)
        for c, t, b in zip(_ACT, onsets, _BETA_12, strict=True)
    ]
    return FaultSchedule(faults, name="paper-2")


def paper_3(*, time_shift: float = 0.0) -> FaultSchedule:
    """Scenario 3 (§VI): f = [f_a, f_a, f_s, f_s] with alpha = 1 and beta = [5, 0.3, 0.15, 0.01].

    Interpretation (NOTES item 10; the paper only says "2 f_a in 50 s, 2 f_s in [60 s, 70 s]"): the k-th entry of
    f is a fault on the k-th channel of its signal's vector, i.e. actuator faults on T (+5 N) and tau_phi
    (+0.3 N m) at 50 s, sensor faults on theta (+0.15 rad) at 60 s and psi (+0.01 rad) at 70 s. Pure biases.
    This choice puts every fault on a different axis, which the observer's rank condition requires (an actuator
    and a sensor fault on one axis are not jointly estimable from that axis' single output). Even so, on the
    8-state sub-model the two sensor faults fail the rank condition (every output is an integrated state; see
    :mod:`quadsim.control.augmented`): only the actuator part of this scenario can be estimated and compensated.
    """
    faults = [
        FaultSpec(target=Channel.T, onset=50.0 + time_shift, alpha=1.0, beta=5.0),
        FaultSpec(target=Channel.TAU_PHI, onset=50.0 + time_shift, alpha=1.0, beta=0.3),
        FaultSpec(target=Channel.THETA, onset=60.0 + time_shift, alpha=1.0, beta=0.15),
        FaultSpec(target=Channel.PSI, onset=70.0 + time_shift, alpha=1.0, beta=0.01),
    ]
    return FaultSchedule(faults, name="paper-3")


_PRESETS: dict[str, Callable[..., FaultSchedule]] = {"paper-1": paper_1, "paper-2": paper_2, "paper-3": paper_3}


def available_presets() -> tuple[str, ...]:
    """Names accepted by :func:`preset`."""
    return tuple(_PRESETS)


def preset(name: str, *, time_shift: float = 0.0) -> FaultSchedule:
    """A named fault scenario (``paper-1``, ``paper-2``, ``paper-3``), onsets shifted by ``time_shift`` (s)."""
    if name not in _PRESETS:
        raise ValueError(f"unknown fault preset {name!r}; allowed: {list(_PRESETS)}")
    return _PRESETS[name](time_shift=time_shift)
