"""Random fault schedules, one per episode, from a seeded distribution (for training and fault campaigns).

:class:`FaultDistribution` draws ``bias_gain`` actuator faults s_f = alpha s + beta: with probability
``probability`` an episode has between 1 and ``max_faults`` faulty channels, each with alpha uniform in
``alpha``, beta uniform in +-``beta_fraction`` of the paper's bias on that channel (beta = [2 N, 0.3, 0.15,
0.1 N m], §VI) and an onset uniform in ``onset`` (s).

:class:`RotorFaultDistribution` draws rotor losses of effectiveness (f_i -> e f_i after the mixer): with
probability ``probability`` an episode has between 1 and ``max_faults`` rotors losing effectiveness, each with e
uniform in ``effectiveness`` and an onset uniform in ``onset`` (s). It draws over the ``n_rotors`` rotors
rotor1..rotorN of the vehicle (4 by default, the quad's; an airframe of R rotors: ``n_rotors=R`` or
``RotorFaultDistribution.for_rotors(R)``), or over the subset ``rotors`` of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quadsim.faults.schedule import FaultSchedule
from quadsim.faults.spec import MAX_ROTORS, Channel, ChannelGroup, FaultSpec, rotor_channels

__all__ = ["MAX_BETA_FRACTION", "PAPER_BETA", "ROTORS", "FaultDistribution", "RotorFaultDistribution"]

#: The paper's actuator biases (N, N m), scenarios 1 and 2.
PAPER_BETA = {"T": 2.0, "tau_phi": 0.3, "tau_theta": 0.15, "tau_psi": 0.1}
#: Largest ``beta_fraction``: 1000 times the paper's biases (2000 N on T) is far past any vehicle's limits; a bound
#: keeps every draw a finite FaultSpec.
MAX_BETA_FRACTION = 1000.0
#: The rotor channels.
ROTORS = ("rotor1", "rotor2", "rotor3", "rotor4")
_FD, _RFD = "FaultDistribution", "RotorFaultDistribution"  # the names the errors give


def _real(owner: str, name: str, value: object, lo: float, hi: float) -> float:
    """``value`` as a float in [lo, hi]; anything else raises ValueError naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{owner}.{name} must be a number in [{lo:g}, {hi:g}], got {value!r}")
    if not (np.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{owner}.{name} must lie in [{lo:g}, {hi:g}], got {value!r}")
    return float(value) + 0.0  # -0.0 -> 0.0: uniform(-0.0, 0.0) is an error


def _pair(owner: str, name: str, value: object, rule: str) -> tuple[float, float]:
    """``value`` as a finite (low, high) pair; the caller checks ``rule``."""
    ok = isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 2
    if ok:
        ok = all(not isinstance(v, bool) and isinstance(v, int | float | np.integer | np.floating) for v in value)
    if not ok or not all(np.isfinite(v) for v in value):
        raise ValueError(f"{owner}.{name} must be two finite numbers (low, high) with {rule}, got {value!r}")
    return float(value[0]), float(value[1])


def _max_faults(owner: str, value: object, n: int) -> int:
    """``max_faults`` as an integer in [1, n] (n channels to draw from)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{owner}.max_faults must be an integer in [1, {n}], got {value!r}")
    if not 1 <= value <= n:
        raise ValueError(f"{owner}.max_faults must lie in [1, {n}], got {value!r}")
    return int(value)


def _onset(owner: str, value: object) -> tuple[float, float]:
    """``onset`` as (low, high) with 0 <= low <= high (s)."""
    t0, t1 = _pair(owner, "onset", value, "0 <= low <= high (s)")
    if not (0.0 <= t0 <= t1):
        raise ValueError(f"{owner}.onset must satisfy 0 <= low <= high (s), got {value}")
    return t0, t1


@dataclass(frozen=True, kw_only=True)
class FaultDistribution:
    """Random actuator faults per episode; ``sample(rng)`` returns a :class:`~quadsim.faults.FaultSchedule`."""

    channels: tuple[str, ...] = ("T", "tau_phi", "tau_theta", "tau_psi")
    probability: float = 0.5
    max_faults: int = 2
    alpha: tuple[float, float] = (0.5, 1.0)
    beta_fraction: float = 1.0
    onset: tuple[float, float] = (10.0, 80.0)

    def __post_init__(self) -> None:
        if isinstance(self.channels, str) or not isinstance(self.channels, Sequence):
            raise ValueError(
                f"FaultDistribution.channels must be a sequence of actuator channels {list(PAPER_BETA)}, "
                f"got {self.channels!r}"
            )
        try:
            parsed = tuple(Channel.parse(c, field_name="channels") for c in self.channels)
        except ValueError as exc:
            raise ValueError(f"FaultDistribution.{str(exc).removeprefix('FaultSpec.')}") from None
        if not parsed or any(c.group is not ChannelGroup.ACTUATOR for c in parsed):
            raise ValueError(
                f"FaultDistribution.channels must be actuator channels {list(PAPER_BETA)}, got {self.channels}"
            )
        if len(set(parsed)) != len(parsed):
            raise ValueError(f"FaultDistribution.channels must not repeat a channel, got {self.channels}")
        object.__setattr__(self, "channels", tuple(c.value for c in parsed))
        object.__setattr__(self, "probability", _real(_FD, "probability", self.probability, 0.0, 1.0))
        object.__setattr__(self, "max_faults", _max_faults(_FD, self.max_faults, len(parsed)))
        lo, hi = _pair(_FD, "alpha", self.alpha, "0 < low <= high < 2")
        if not (0.0 < lo <= hi < 2.0):
            raise ValueError(f"FaultDistribution.alpha must satisfy 0 < low <= high < 2, got {self.alpha}")
        object.__setattr__(self, "alpha", (lo, hi))
        beta = _real(_FD, "beta_fraction", self.beta_fraction, 0.0, MAX_BETA_FRACTION)
        object.__setattr__(self, "beta_fraction", beta)
        object.__setattr__(self, "onset", _onset(_FD, self.onset))

    def sample(self, rng: np.random.Generator) -> FaultSchedule:
        """One schedule drawn with ``rng`` (possibly empty)."""
        if rng.random() >= self.probability:
            return FaultSchedule((), name="random")
        count = int(rng.integers(1, self.max_faults + 1))
        chosen = rng.choice(len(self.channels), size=count, replace=False)
        faults = []
        for i in sorted(chosen):
            channel = self.channels[i]
            bound = self.beta_fraction * PAPER_BETA[channel]
            faults.append(
                FaultSpec(
                    target=channel,
                    onset=float(rng.uniform(*self.onset)),
                    alpha=float(rng.uniform(*self.alpha)),
                    beta=float(rng.uniform(-bound, bound)),
                )
            )
        return FaultSchedule(faults, seed=int(rng.integers(2**31)), name="random")


@dataclass(frozen=True, kw_only=True)
class RotorFaultDistribution:
    """Random rotor losses of effectiveness per episode (module docstring); ``sample(rng)`` returns a
    :class:`~quadsim.faults.FaultSchedule`."""

    rotors: tuple[str, ...] | None = None
    n_rotors: int = 4
    probability: float = 1.0
    max_faults: int = 1
    effectiveness: tuple[float, float] = (0.6, 1.0)
    onset: tuple[float, float] = (1.0, 3.0)

    def __post_init__(self) -> None:
        n = self.n_rotors
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= MAX_ROTORS:
            raise ValueError(f"RotorFaultDistribution.n_rotors must be an integer in [1, {MAX_ROTORS}], got {n!r}")
        object.__setattr__(self, "n_rotors", int(n))
        names = tuple(c.value for c in rotor_channels(int(n)))
        rotors = names if self.rotors is None else self.rotors
        allowed = f"rotor1..rotor{n} (n_rotors = {n})"
        if isinstance(rotors, str) or not isinstance(rotors, Sequence) or not rotors:
            raise ValueError(f"RotorFaultDistribution.rotors must be a non-empty sequence of {allowed}, got {rotors!r}")
        if any(r not in names for r in rotors) or len(set(rotors)) != len(rotors):
            raise ValueError(f"RotorFaultDistribution.rotors must be distinct names of {allowed}, got {rotors!r}")
        object.__setattr__(self, "rotors", tuple(rotors))
        object.__setattr__(self, "probability", _real(_RFD, "probability", self.probability, 0.0, 1.0))
        object.__setattr__(self, "max_faults", _max_faults(_RFD, self.max_faults, len(rotors)))
        lo, hi = _pair(_RFD, "effectiveness", self.effectiveness, "0 <= low <= high <= 1")
        if not (0.0 <= lo <= hi <= 1.0):
            raise ValueError(
                f"RotorFaultDistribution.effectiveness must satisfy 0 <= low <= high <= 1, got {self.effectiveness}"
            )
        object.__setattr__(self, "effectiveness", (lo, hi))
        object.__setattr__(self, "onset", _onset(_RFD, self.onset))

    @classmethod
    def for_rotors(cls, n: int, **fields) -> RotorFaultDistribution:
        """The distribution over the ``n`` rotors rotor1..rotorN of an airframe (1 <= n <= MAX_ROTORS), with
        ``fields`` (rotors, probability, max_faults, effectiveness, onset) as given or their defaults."""
        return cls(n_rotors=n, **fields)

    def sample(self, rng: np.random.Generator) -> FaultSchedule:
        """One schedule drawn with ``rng`` (possibly empty)."""
        if rng.random() >= self.probability:
            return FaultSchedule((), name="random-rotor")
        count = int(rng.integers(1, self.max_faults + 1))
        chosen = rng.choice(len(self.rotors), size=count, replace=False)
        faults = [
            FaultSpec(
                target=self.rotors[i],
                kind="loss_of_effectiveness",
                onset=float(rng.uniform(*self.onset)),
                effectiveness=float(rng.uniform(*self.effectiveness)),
            )
            for i in sorted(chosen)
        ]
        return FaultSchedule(faults, seed=int(rng.integers(2**31)), name="random-rotor")
