r"""Fault isolation from the PI observer's estimates: which channel or rotor a flight's estimate blames, and when.

The observer estimates additive faults on its channels (:attr:`Rollout.channels <quadsim.simulation.Rollout>`):
actuator channels of u = [T (N), tau_phi, tau_theta, tau_psi (N m)] and sensor channels of y (m, rad). A rotor
fault is no channel of its own: rotor i's loss of effectiveness e_i (thrust f_i -> (1 - e_i) f_i, N) shows in the
actuator channels as

.. math:: f_a = B\,(\mathrm{diag}(1 - e) - I)\,f = -e_i f_i\,b_i,

b_i the i-th column of the airframe's effectiveness matrix B (:meth:`Airframe.effectiveness
<quadsim.physics.airframe.Airframe.effectiveness>`, the mixer's matrix for the plus quad): a rotor fault moves the
actuator estimate along b_i, a channel fault along that channel's axis. The isolator compares these directions.

Candidates c (:func:`candidates`): every estimated channel j, direction the unit vector e_j; and, given B, every
rotor i, direction b_i restricted to the estimated actuator channels (zero on the sensor channels), where that is
not 0 and not parallel to an earlier candidate's (one actuator channel estimated: the rotors are not told apart).
Every quantity is made dimensionless by the channel's detection threshold J_th,j (the campaign's ``[metrics]
detection``): g_k = f_hat_k / J_th (per channel), d_c = D^-1 dir_c / ||D^-1 dir_c||, D = diag(J_th).

Per control period k, over the trailing window of W periods (``window``, s, as the detection statistic of
:func:`~quadsim.simulation.metrics.detection_delay`):

.. math::

    J_j(k) = \frac{1}{W} \sum_{k - W < l \le k} |g_{l,j}|, \qquad
    E_c(k) = \sum_{k - W < l \le k} (d_c^\top g_l)^2,

an alarm where any J_j(k) > 1 (the detection test, each channel against its own threshold), and the period's blame
is the candidate that explains the most of the window's estimate energy, c*(k) = argmax_c E_c(k) (the least-squares
fit g_l ~ a_l d_c with a free coefficient a_l per period: its residual is sum ||g_l||^2 - E_c; a free coefficient,
so a zero-mean fault, noise on a channel, is isolated like a bias); no blame without an alarm, and none before the
first full window.

The flight is isolated to c at t_k (:func:`isolate`), the first period from the onset t0 at which c has been the
blame of H = round(hold / dt) consecutive periods t0 <= t_{k-H+1} .. t_k (``hold``, s; :data:`ISOLATION_HOLD`).
The isolation delay is t_k - t0 (s; the hold is in it: the earliest an online isolator could act on the blame), the
isolation correct where c is the fault's target. A fault the observer cannot estimate (a sensor fault with an
observer of the actuator channels alone, most sensor faults on the paper's 8-state model) shows in the estimated
channels and is isolated to one of them, or to a rotor: incorrect. A false isolation is one in [0, t0), while no
fault acts (a healthy flight: its whole flight, t0 = 0).

A rotor's loss is estimated with the thrusts of the hold's periods (:attr:`Rollout.thrusts`, what the rotors gave,
N): the fault coefficient a_l = b_i^T f_hat_a,l / ||b_i||^2 is the thrust the rotor lost, a_l = f_il - r_il (N),
so the allocation asked r_il = f_il - a_l of it, and the loss is the least-squares e_i of the lost thrust against
the requested one, e_i = -sum_l a_l r_il / sum_l r_il^2 (1: a rotor off; negative: a rotor stuck above its
command; estimated from the hold's periods, the estimate's transient in it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ACTUATOR_CHANNELS", "DEFAULT_THRESHOLDS", "ISOLATION_HOLD", "Isolation", "OnlineIsolator", "blame", "candidates",
    "isolate",
]  # fmt: skip

#: Time (s) a blame must be held, period after period under an alarm, to isolate a flight: 0.3 s, about the time
#: the paper observer's estimate takes to settle on a step fault (a rotor's loss: 0.3 s), 1.5 detection windows.
#: On 275 flights of quadsim-ftc-v1.1-quick's cases (pid+ftc with seeds 0, 1 and 2, ddpg and sac with FTC with
#: seed 0) holds of 0.1 to 0.5 s isolate the same 130 flights correctly, none falsely; 0.3 s leaves 3 wrong
#: isolations of actuator or rotor faults (0.1 s: 4, 0.5 s: 1).
ISOLATION_HOLD = 0.3
#: The actuator channels, in the rows of the effectiveness matrix B: [T, tau_phi, tau_theta, tau_psi].
ACTUATOR_CHANNELS = ("T", "tau_phi", "tau_theta", "tau_psi")
#: Detection thresholds (channel units: N, N m, m, rad) of an isolator that is given none, and the campaigns' default
#: ``[metrics] detection`` (:data:`quadsim.campaigns.spec.DEFAULT_DETECTION`), on the trailing 0.2-s mean of |f_hat|.
#: Above what a healthy flight of the benchmark (default attitude noise, Dryden W20 = 3 m/s) shows, with a margin of
#: about 2: at most 0.24 N on T (the turbulence's vertical drag, which the observer rightly sees as a thrust
#: disturbance), 0.015 / 0.015 / 0.046 N m on tau_phi / tau_theta / tau_psi (sensor noise through the observer: psi's
#: is the largest, 0.008 rad), over the 12 healthy flights of quadsim-ftc-v1 with an observer (3 seeds x 4
#: controllers).
DEFAULT_THRESHOLDS = {
    "T": 0.4, "tau_phi": 0.03, "tau_theta": 0.03, "tau_psi": 0.1, "z": 0.05, "phi": 0.02, "theta": 0.02,
    "psi": 0.02,
}  # fmt: skip
_PARALLEL = 1.0 - 1e-9  # |cos| of two candidate directions above which they are the same line


@dataclass(frozen=True)
class Isolation:
    """What the estimate of one flight blames (:func:`isolate`).

    ``target``: the channel (``"T"``, ``"phi"``, ...) or rotor (``"rotor1"``, ...) isolated from the onset, ""
    for none; ``time`` (s) when, ``delay`` = time - onset (s), NaN for none; ``correct``: ``target`` is the fault's
    target (None for a healthy flight); ``false_target`` the first isolation before the onset ("" for none; a
    healthy flight: its first isolation), ``false_time`` (s) its time; ``magnitude``: for a rotor, its estimated
    loss of effectiveness e_i (1: off; NaN without thrusts), for a channel the mean estimate over the hold (channel
    units), NaN for none.
    """

    target: str
    time: float
    delay: float
    correct: bool | None
    false_target: str
    false_time: float
    magnitude: float

    @property
    def false_isolation(self) -> bool:
        """Whether the flight was isolated while no fault acted (before the onset; a healthy flight: at all)."""
        return self.false_target != ""


def _thresholds(channels: Sequence[str], thresholds: Mapping[str, float]) -> np.ndarray:
    missing = [c for c in channels if c not in thresholds]
    if missing:
        raise ValueError(f"thresholds: no threshold for channels {missing}; given for {sorted(thresholds)}")
    values = np.array([thresholds[c] for c in channels], dtype=float)
    if not np.all(np.isfinite(values) & (values > 0)):
        given = dict(zip(channels, values.tolist(), strict=True))
        raise ValueError(f"thresholds: must be finite numbers > 0 (channel units), got {given}")
    return values


def candidates(
    channels: Sequence[str], thresholds: Mapping[str, float], effectiveness: np.ndarray | None = None
) -> tuple[tuple[str, ...], np.ndarray]:
    """The candidates' names and unit directions (C, r) in the threshold-scaled channel space (module docstring).

    Parameters
    ----------
    channels
        The r estimated channels, f_hat's columns (``Rollout.channels``).
    thresholds
        The detection threshold J_th of every channel (channel units: N, N m, m, rad), > 0.
    effectiveness
        The 4 x R effectiveness matrix B ([T, tau_phi, tau_theta, tau_psi] = B f, N and N m per N), or None: the
        channels alone.
    """
    channels = tuple(channels)
    scale = _thresholds(channels, thresholds)
    names = list(channels)
    directions = [np.eye(len(channels))[j] for j in range(len(channels))]
    if effectiveness is not None:
        B = np.asarray(effectiveness, dtype=float)
        if B.ndim != 2 or B.shape[0] != 4 or not np.all(np.isfinite(B)):
            raise ValueError(f"effectiveness: must be a finite 4 x R matrix (the airframe's B), got shape {B.shape}")
        rows = [ACTUATOR_CHANNELS.index(c) if c in ACTUATOR_CHANNELS else -1 for c in channels]
        for i in range(B.shape[1]):
            d = np.array([B[row, i] if row >= 0 else 0.0 for row in rows])
            names.append(f"rotor{i + 1}")
            directions.append(d)
    units, kept = [], []
    for name, d in zip(names, directions, strict=True):
        g = d / scale
        norm = np.linalg.norm(g)
        if norm == 0:
            continue
        g = g / norm
        if any(abs(g @ u) > _PARALLEL for u in units):  # the same line as an earlier candidate: not told apart
            continue
        units.append(g)
        kept.append(name)
    return tuple(kept), np.array(units).reshape(len(units), len(channels))


def _trailing_sum(x: np.ndarray, width: int) -> np.ndarray:
    """Sums of the trailing ``width`` rows of x (K, n), 0 before the first full window."""
    total = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x]), axis=0)
    out = np.zeros_like(x)
    out[width - 1 :] = total[width:] - total[:-width]
    return out


def blame(
    f_hat: np.ndarray,
    channels: Sequence[str],
    thresholds: Mapping[str, float],
    *,
    dt: float,
    window: float,
    effectiveness: np.ndarray | None = None,
) -> tuple[tuple[str, ...], np.ndarray]:
    """The candidates' names and each period's blame (K,): the index of c*(k) in the names, -1 for none.

    ``f_hat`` (K, r) the estimates (channel units), ``dt`` (s) the control period, ``window`` (s) the trailing
    window of the alarm and the fit (W = max(1, round(window / dt)) periods); the rest as :func:`candidates`.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: must be a control period > 0 s, got {dt!r}")
    if not (math.isfinite(window) and window >= 0):
        raise ValueError(f"window: must be a time >= 0 s, got {window!r}")
    f_hat = np.asarray(f_hat, dtype=float)
    names, units = candidates(channels, thresholds, effectiveness)
    if f_hat.ndim != 2 or f_hat.shape[1] != len(tuple(channels)):
        raise ValueError(f"f_hat: must be (K, {len(tuple(channels))}) for channels {list(channels)}, got {f_hat.shape}")
    K = f_hat.shape[0]
    if K == 0 or not names:
        return names, np.full(K, -1, dtype=int)
    g = np.nan_to_num(f_hat / _thresholds(channels, thresholds), nan=0.0)
    width = min(max(1, round(window / dt)), K)
    alarm = np.any(_trailing_sum(np.abs(g), width) / width > 1.0, axis=1)
    energy = _trailing_sum((g @ units.T) ** 2, width)
    return names, np.where(alarm, np.argmax(energy, axis=1), -1)


def _first_hold(b: np.ndarray, start: int, stop: int, periods: int) -> int | None:
    """The first period k in [start, stop) whose blame b[k] >= 0 has held for ``periods`` periods in [start, k]."""
    run = 0
    for k in range(start, stop):
        if b[k] < 0:
            run = 0
        elif k > start and b[k] == b[k - 1]:
            run += 1
        else:
            run = 1
        if run >= periods:
            return k
    return None


def isolate(
    rollout,
    *,
    onset: float,
    target: str,
    thresholds: Mapping[str, float],
    window: float,
    hold: float = ISOLATION_HOLD,
    effectiveness: np.ndarray | None = None,
) -> Isolation:
    """The isolation of one flight (module docstring): what its estimate blames from ``onset`` (s), and before it.

    ``rollout`` a :class:`~quadsim.simulation.Rollout` (or anything with its ``t``, ``f_hat``, ``channels``;
    ``thrusts`` for a rotor's loss); ``target`` the fault's target (a channel or ``rotorN``; "" for a healthy
    flight, whose every isolation is a false one: its ``false_target`` is its ``target``); ``hold`` (s) the time a
    blame must be held (at least one period); ``thresholds``, ``window`` and ``effectiveness`` as :func:`blame`.
    """
    if not (math.isfinite(hold) and hold >= 0):
        raise ValueError(f"hold: must be a time >= 0 s, got {hold!r}")
    if not math.isfinite(onset) or onset < 0:
        raise ValueError(f"onset: must be a time >= 0 s, got {onset!r}")
    t = np.asarray(rollout.t, dtype=float)
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    channels = tuple(rollout.channels)
    names, b = blame(rollout.f_hat, channels, thresholds, dt=dt, window=window, effectiveness=effectiveness)
    periods = max(1, round(hold / dt))
    start = int(np.searchsorted(t, onset - 1e-9 * dt))  # the first period at or after the onset
    after = _first_hold(b, start, t.size, periods)
    before = _first_hold(b, 0, start, periods) if target else after  # a healthy flight: no fault at any time
    false_target = names[b[before]] if before is not None else ""
    false_time = float(t[before]) if before is not None else math.nan
    if after is None:
        return Isolation(
            target="", time=math.nan, delay=math.nan, correct=(False if target else None),
            false_target=false_target, false_time=false_time, magnitude=math.nan,
        )  # fmt: skip
    name = names[b[after]]
    stretch = slice(after - periods + 1, after + 1)
    return Isolation(
        target=name, time=float(t[after]), delay=float(t[after] - onset), correct=(name == target if target else None),
        false_target=false_target, false_time=false_time,
        magnitude=_magnitude(rollout, name, channels, stretch, effectiveness),
    )  # fmt: skip


def _magnitude(rollout, name: str, channels: tuple[str, ...], stretch: slice, effectiveness) -> float:
    """The blamed fault's size over the hold: a channel's mean estimate, a rotor's least-squares loss e_i."""
    f = np.asarray(rollout.f_hat, dtype=float)[stretch]
    if name in channels:
        return float(np.mean(f[:, channels.index(name)]))
    i = int(name[len("rotor") :]) - 1
    thrusts = np.asarray(getattr(rollout, "thrusts", np.zeros((0, 0))), dtype=float)
    if thrusts.ndim != 2 or thrusts.shape[0] == 0 or i >= thrusts.shape[1]:
        return math.nan
    rows = [ACTUATOR_CHANNELS.index(c) if c in ACTUATOR_CHANNELS else -1 for c in channels]
    b = np.array([effectiveness[row, i] if row >= 0 else 0.0 for row in rows])
    lost = (f @ b) / float(b @ b)  # a_l (N)
    requested = thrusts[stretch, i] - lost
    denominator = float(requested @ requested)
    return -float(lost @ requested) / denominator if denominator > 0 else math.nan


class OnlineIsolator:
    """The isolation of :func:`isolate`, period by period as the estimates come: what a vehicle that reconfigures on
    it (``SimulationConfig.reallocate = "isolated"``) knows at each control period.

    Each :meth:`update` takes one period's estimates f_hat (r,) of ``channels``; the period's blame is
    :func:`blame`'s over the trailing ``window`` (the same alarm and least-squares fit, each window's sums taken
    over its W rows: equal to :func:`blame`'s cumulative sums up to their rounding). A candidate blamed for ``hold``
    seconds in a row is held (:attr:`held`, while it stays blamed; "" otherwise), and the first one held is
    isolated, until :meth:`reset` (:attr:`isolated`, as :func:`isolate` reports it; "" for none). No onset is known
    online: an isolation before a fault is a false one.
    """

    def __init__(
        self,
        channels: Sequence[str],
        thresholds: Mapping[str, float] | None = None,
        *,
        dt: float,
        window: float = 0.2,
        hold: float = ISOLATION_HOLD,
        effectiveness: np.ndarray | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a control period > 0 s, got {dt!r}")
        if not (math.isfinite(window) and window >= 0):
            raise ValueError(f"window: must be a time >= 0 s, got {window!r}")
        if not (math.isfinite(hold) and hold >= 0):
            raise ValueError(f"hold: must be a time >= 0 s, got {hold!r}")
        thresholds = DEFAULT_THRESHOLDS if thresholds is None else thresholds
        self.channels = tuple(channels)
        self.names, self._units = candidates(self.channels, thresholds, effectiveness)
        self._scale = _thresholds(self.channels, thresholds)
        self._width = max(1, round(window / dt))
        self._periods = max(1, round(hold / dt))
        self.reset()

    def reset(self) -> None:
        """Forget the estimates and any isolation (a new flight)."""
        self._g = np.zeros((self._width, len(self.channels)))
        self._k = 0  # periods seen
        self._run = 0
        self._last = -1
        #: The first candidate held ("" for none yet): a channel name or ``rotorN``.
        self.isolated = ""
        #: The candidate held this period ("" for none).
        self.held = ""

    def update(self, f_hat: np.ndarray) -> str:
        """Take one period's estimates f_hat (r,) (channel units); returns :attr:`held`."""
        if not self.names:
            return ""
        g = np.nan_to_num(np.asarray(f_hat, dtype=float) / self._scale, nan=0.0)
        self._g[self._k % self._width] = g
        self._k += 1
        b = -1
        if self._k >= self._width:  # a full window: the alarm, then the blame
            window = self._g
            if np.any(np.abs(window).sum(axis=0) / self._width > 1.0):
                b = int(np.argmax(((window @ self._units.T) ** 2).sum(axis=0)))
        if b < 0:
            self._run = 0
        elif b == self._last:
            self._run += 1
        else:
            self._run = 1
        self._last = b
        self.held = self.names[b] if self._run >= self._periods else ""
        self.isolated = self.isolated or self.held
        return self.held
