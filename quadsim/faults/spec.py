"""What a fault is: its target channel, its kind and its parameters (:class:`FaultSpec`), validated.

The formulas of each kind are in :mod:`quadsim.faults` (module docstring) and implemented once, in
:class:`quadsim.faults.bank.FaultBank`; :class:`quadsim.faults.FaultSchedule` groups specs into one vehicle's
scenario. Everything here is re-exported by :mod:`quadsim.faults`.
"""

from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass

import numpy as np

__all__ = ["MAX_ALPHA", "MAX_MAGNITUDE", "Channel", "ChannelGroup", "FaultKind", "FaultSpec", "rotor_channels"]

_TIME_TOL = 1e-9
#: Bounds of the fault parameters in channel units: a bias, stuck value or noise of 1e6 N or rad (a drift of 1e6 per
#: second) is far past any vehicle, and keeps alpha u + beta, the drifted value and the observer's estimates finite
#: in float64 (an alpha of 1e308 turns a 4.6 N thrust into inf).
MAX_MAGNITUDE = 1e6
MAX_ALPHA = 1e3


class ChannelGroup(enum.Enum):
    """Where a fault acts: on u before the mixer, on y, or on the rotor thrusts after the mixer."""

    ACTUATOR = "actuator"
    SENSOR = "sensor"
    ROTOR = "rotor"


class Channel(enum.Enum):
    """A fault target; ``group`` and ``index`` locate it in u = [T, tau_phi, tau_theta, tau_psi],
    y = [z, phi, theta, psi, x, y, z_baro, psi_mag] or the rotor thrusts [f1, ..., fN].

    The sensors after the paper's four are the optional ones of the full model
    (:mod:`quadsim.physics.linear_model`): a horizontal position fix and a second altitude (barometer) and heading
    (magnetometer) source, each with its own fault channel.

    Rotors: the paper's quad has ``rotor1..rotor4`` (the members below). An airframe of N rotors
    (:class:`~quadsim.physics.airframe.Airframe`) has ``rotor1..rotorN``: ``Channel("rotor5")``,
    ``Channel.parse("rotor6")`` and :func:`rotor_channels` make the channels past the fourth on first use (one object
    per name, so ``is`` compares them); they are not listed when the class is iterated, which keeps the paper's
    sixteen channels. A fault on a rotor the vehicle does not have is refused by
    :class:`~quadsim.simulation.SimulationConfig`, naming the vehicle's rotors."""

    T = "T"
    TAU_PHI = "tau_phi"
    TAU_THETA = "tau_theta"
    TAU_PSI = "tau_psi"
    Z = "z"
    PHI = "phi"
    THETA = "theta"
    PSI = "psi"
    X = "x"
    Y = "y"
    Z_BARO = "z_baro"
    PSI_MAG = "psi_mag"
    ROTOR1 = "rotor1"
    ROTOR2 = "rotor2"
    ROTOR3 = "rotor3"
    ROTOR4 = "rotor4"

    @classmethod
    def _missing_(cls, value: object) -> Channel | None:
        """``rotor5``, ``rotor6``, ...: the rotor channels of an airframe with more than four rotors (class
        docstring), made once per name."""
        match = re.fullmatch(r"rotor([1-9][0-9]*)", value) if isinstance(value, str) else None
        if match is None or int(match.group(1)) > MAX_ROTORS:
            return None
        member = object.__new__(cls)
        member._name_ = value.upper()
        member._value_ = value
        member = cls._value2member_map_.setdefault(value, member)
        _CHANNEL_LOCATION.setdefault(member, (ChannelGroup.ROTOR, int(match.group(1)) - 1))
        _CHANNEL_AT.setdefault((ChannelGroup.ROTOR, int(match.group(1)) - 1), member)
        return member

    @property
    def group(self) -> ChannelGroup:
        """The signal this channel belongs to."""
        return _CHANNEL_LOCATION[self][0]

    @property
    def index(self) -> int:
        """Index of the channel within its signal (0-3; 0-7 for the sensors; 0 to N-1 for the rotors)."""
        return _CHANNEL_LOCATION[self][1]

    @classmethod
    def parse(cls, value: Channel | str, *, field_name: str = "target") -> Channel:
        """A channel from itself or its name (``"tau_phi"``); unknown names raise ValueError naming the field."""
        if isinstance(value, Channel):
            return value
        try:
            return cls(value)
        except ValueError:
            allowed = [c.value for c in cls]
            raise ValueError(
                f"FaultSpec.{field_name}: unknown channel {value!r}; allowed: {allowed} (and rotor5..rotor"
                f"{MAX_ROTORS} on airframes with more rotors)"
            ) from None

    @classmethod
    def of(cls, group: ChannelGroup, index: int) -> Channel:
        """The channel at ``index`` of ``group``."""
        if group is ChannelGroup.ROTOR and (group, index) not in _CHANNEL_AT and 0 <= index < MAX_ROTORS:
            return cls(f"rotor{index + 1}")
        return _CHANNEL_AT[(group, index)]


#: The most rotors a rotor channel may name (``rotor1..rotor64``).
MAX_ROTORS = 64


def rotor_channels(n: int) -> tuple[Channel, ...]:
    """The rotor channels ``rotor1..rotorN`` of a vehicle with ``n`` rotors (1 <= n <= :data:`MAX_ROTORS`)."""
    if not (isinstance(n, int) and 1 <= n <= MAX_ROTORS):
        raise ValueError(f"rotor_channels: n must be an integer in [1, {MAX_ROTORS}] (rotors), got {n!r}")
    return tuple(Channel(f"rotor{i + 1}") for i in range(n))


_CHANNEL_LOCATION = {
    c: (g, i)
    for g, names in (
        (ChannelGroup.ACTUATOR, ("T", "tau_phi", "tau_theta", "tau_psi")),
        (ChannelGroup.SENSOR, ("z", "phi", "theta", "psi", "x", "y", "z_baro", "psi_mag")),
        (ChannelGroup.ROTOR, ("rotor1", "rotor2", "rotor3", "rotor4")),
    )
    for i, c in enumerate(Channel(n) for n in names)
}
_CHANNEL_AT = {loc: c for c, loc in _CHANNEL_LOCATION.items()}


class FaultKind(enum.Enum):
    """The fault models (see the module docstring for the formulas)."""

    BIAS_GAIN = "bias_gain"
    STUCK = "stuck"
    DRIFT = "drift"
    NOISE = "noise"
    INTERMITTENT = "intermittent"
    LOSS_OF_EFFECTIVENESS = "loss_of_effectiveness"
    ROTOR_OFF = "rotor_off"
    DELAY = "delay"


_ROTOR_KINDS = {FaultKind.LOSS_OF_EFFECTIVENESS, FaultKind.ROTOR_OFF}


def _finite(name: str, value: float, *, lo: float = -math.inf, lo_open: bool = False, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"FaultSpec.{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"FaultSpec.{name} must be finite, got {value!r}")
    if value < lo or (lo_open and value == lo) or value > hi:
        lo_s = "(" if lo_open else "["
        raise ValueError(f"FaultSpec.{name} must lie in {lo_s}{lo:g}, {hi:g}], got {value!r}")
    return value


@dataclass(frozen=True, kw_only=True)
class FaultSpec:
    """One fault: what, where and when.

    Parameters
    ----------
    target
        :class:`Channel` or its name (``"T"``, ``"tau_phi"``, ``"z"``, ``"rotor3"``...).
    kind
        :class:`FaultKind` or its name; default ``bias_gain``.
    onset
        Start time (s), >= 0.
    end
        End time (s), > onset, or None (the fault stays).
    alpha
        Multiplicative part (``bias_gain``, ``intermittent``), in [0, :data:`MAX_ALPHA`] (alpha = 1: no gain change).
    beta
        Additive part (units of the channel: N, N m, m or rad), |beta| <= :data:`MAX_MAGNITUDE`.
    value
        ``stuck`` value (channel units, |value| <= :data:`MAX_MAGNITUDE`), or None to hold the nominal value
        seen at onset.
    rate
        ``drift`` rate (channel units per second), |rate| <= :data:`MAX_MAGNITUDE`.
    sigma
        ``noise`` standard deviation (channel units), in [0, :data:`MAX_MAGNITUDE`].
    period, duty
        ``intermittent`` period (s, > 0) and the active fraction of each period, in (0, 1].
    effectiveness
        ``loss_of_effectiveness`` factor in [0, 1] (1 = healthy rotor).
    delay
        ``delay`` latency (s), finite and >= 0: the channel carries its own value of ``delay`` seconds earlier.
    """

    target: Channel | str
    kind: FaultKind | str = FaultKind.BIAS_GAIN
    onset: float = 0.0
    end: float | None = None
    alpha: float = 1.0
    beta: float = 0.0
    value: float | None = None
    rate: float = 0.0
    sigma: float = 0.0
    period: float = 1.0
    duty: float = 0.5
    effectiveness: float = 1.0
    delay: float = 0.0

    def __post_init__(self) -> None:
        target = Channel.parse(self.target)
        object.__setattr__(self, "target", target)
        if isinstance(self.kind, FaultKind):
            kind = self.kind
        else:
            try:
                kind = FaultKind(self.kind)
            except ValueError:
                allowed = [k.value for k in FaultKind]
                raise ValueError(f"FaultSpec.kind: unknown fault kind {self.kind!r}; allowed: {allowed}") from None
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "onset", _finite("onset", self.onset, lo=0.0))
        if self.end is not None:
            end = _finite("end", self.end)
            if end <= self.onset:
                raise ValueError(f"FaultSpec.end must be > onset = {self.onset:g} s (or None), got {end!r}")
            object.__setattr__(self, "end", end)
        big = MAX_MAGNITUDE
        object.__setattr__(self, "alpha", _finite("alpha", self.alpha, lo=0.0, hi=MAX_ALPHA))
        object.__setattr__(self, "beta", _finite("beta", self.beta, lo=-big, hi=big))
        if self.value is not None:
            object.__setattr__(self, "value", _finite("value", self.value, lo=-big, hi=big))
        object.__setattr__(self, "rate", _finite("rate", self.rate, lo=-big, hi=big))
        object.__setattr__(self, "sigma", _finite("sigma", self.sigma, lo=0.0, hi=big))
        object.__setattr__(self, "period", _finite("period", self.period, lo=0.0, lo_open=True))
        object.__setattr__(self, "duty", _finite("duty", self.duty, lo=0.0, lo_open=True, hi=1.0))
        object.__setattr__(self, "effectiveness", _finite("effectiveness", self.effectiveness, lo=0.0, hi=1.0))
        object.__setattr__(self, "delay", _finite("delay", self.delay, lo=0.0, hi=60.0))
        is_rotor = target.group is ChannelGroup.ROTOR
        if kind in _ROTOR_KINDS and not is_rotor:
            raise ValueError(
                f"FaultSpec.kind {kind.value!r} needs a rotor target (rotor1..rotorN), got target {target.value!r}"
            )
        if is_rotor and kind not in _ROTOR_KINDS | {FaultKind.STUCK, FaultKind.DELAY}:
            allowed = sorted(k.value for k in _ROTOR_KINDS | {FaultKind.STUCK, FaultKind.DELAY})
            raise ValueError(
                f"FaultSpec.kind for rotor target {target.value!r} must be one of {allowed}, got {kind.value!r}"
            )

    def is_active(self, t: float) -> bool:
        """Whether the fault acts at time t (s): ``onset <= t < end``, and inside the duty window if intermittent."""
        if t < self.onset - _TIME_TOL:
            return False
        if self.end is not None and t >= self.end - _TIME_TOL:
            return False
        if self.kind is FaultKind.INTERMITTENT:
            phase = ((t - self.onset + _TIME_TOL) % self.period) / self.period
            return phase < self.duty
        return True

    def overlaps(self, other: FaultSpec) -> bool:
        """Whether the active intervals [onset, end) of the two faults intersect."""
        a_end = math.inf if self.end is None else self.end
        b_end = math.inf if other.end is None else other.end
        return self.onset < b_end and other.onset < a_end
