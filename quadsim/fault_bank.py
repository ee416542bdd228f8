"""The faults of N vehicles as arrays: fault injection with no Python loop over vehicles or faults.

A :class:`FaultBank` holds every :class:`~quadsim.faults.FaultSpec` of N :class:`~quadsim.faults.FaultSchedule`
(one per vehicle) as columns (vehicle, signal, channel, kind, onset, end and the kind's parameters) and applies
them to (N, 4) signals at per-vehicle times. It is the one implementation of the fault models of
:mod:`quadsim.faults` (a FaultSchedule applies itself through a bank of one vehicle):

``bias_gain``, ``intermittent`` (in its duty window)   s_f = alpha s + beta
``stuck``                                             s_f = value, or s at the first active call
``drift``                                             s_f = s + rate (t - t0)
``noise``                                             s_f = s + sigma n, n ~ N(0, 1) from the fault's own stream
``loss_of_effectiveness``                             s_f = effectiveness s
``rotor_off``                                         s_f = 0

Several faults on one channel of one vehicle compose in list order: the bank applies them layer by layer (layer l
= the l-th fault on that channel), each layer vectorised over every vehicle.

Random streams: fault j of a schedule with seed s draws its noise from ``SeedSequence(s).spawn(n_faults)[j]``,
one normal per active call, whatever else is in the bank.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from quadsim.fault_spec import ChannelGroup, FaultKind

if TYPE_CHECKING:  # annotations only: quadsim.faults builds its schedules on this module
    from quadsim.faults import FaultSchedule

__all__ = ["FaultBank"]

_TIME_TOL = 1e-9
_KIND = {kind: code for code, kind in enumerate(FaultKind)}
_GROUP = {group: code for code, group in enumerate(ChannelGroup)}
_NOISE_BLOCK = 256


class _Col(enum.IntEnum):
    """Columns of the float table of fault parameters."""

    ONSET = 0
    END = 1
    ALPHA = 2
    BETA = 3
    VALUE = 4
    RATE = 5
    SIGMA = 6
    PERIOD = 7
    DUTY = 8
    EFFECTIVENESS = 9


class FaultBank:
    """The fault schedules of N vehicles, applied together (module docstring).

    Parameters
    ----------
    schedules
        One :class:`~quadsim.faults.FaultSchedule` per vehicle (an empty one for a healthy vehicle).
    """

    def __init__(self, schedules: Sequence[FaultSchedule]) -> None:
        self.schedules = list(schedules)
        self.n = len(self.schedules)
        self._build()
        self.reset()

    # ------------------------------------------------------------------ layout
    def _build(self) -> None:
        rows, owner, local = [], [], []
        for v, schedule in enumerate(self.schedules):
            for j, spec in enumerate(schedule.faults):
                value = math.nan if spec.value is None else spec.value
                end = math.inf if spec.end is None else spec.end
                rows.append(
                    (spec.onset, end, spec.alpha, spec.beta, value, spec.rate, spec.sigma, spec.period, spec.duty,
                     spec.effectiveness)
                )  # fmt: skip
                owner.append((v, _GROUP[spec.target.group], spec.target.index, _KIND[spec.kind]))
                local.append(j)
        self._params = np.array(rows, dtype=float).reshape(len(rows), len(_Col))
        meta = np.array(owner, dtype=int).reshape(len(owner), 4)
        self._vehicle, self._group, self._channel, self._kind = meta.T
        self._local = np.array(local, dtype=int)
        # layer of each fault: its rank among the faults on the same (vehicle, group, channel), in list order
        layer = np.zeros(len(rows), dtype=int)
        seen: dict[tuple[int, int, int], int] = {}
        for e, (v, g, c, _) in enumerate(owner):
            layer[e] = seen.get((v, g, c), 0)
            seen[(v, g, c)] = layer[e] + 1
        self._layers = {
            g: [np.nonzero((self._group == g) & (layer == lv))[0] for lv in range(int(layer.max(initial=-1)) + 1)]
            for g in _GROUP.values()
        }
        self._layers = {g: [idx for idx in layers if idx.size] for g, layers in self._layers.items()}
        first = np.full((len(_GROUP), self.n), math.inf)
        for e in range(len(rows)):
            g, v = self._group[e], self._vehicle[e]
            first[g, v] = min(first[g, v], self._params[e, _Col.ONSET])
        self._first_onset = first
        self._noise = np.nonzero(self._kind == _KIND[FaultKind.NOISE])[0]
        self._held = np.full(len(rows), math.nan)
        self._generators: list[np.random.Generator | None] = [None] * len(rows)
        self._noise_buffer = np.zeros((len(rows), _NOISE_BLOCK))
        self._noise_pos = np.full(len(rows), _NOISE_BLOCK)

    def set_schedule(self, vehicle: int, schedule: FaultSchedule, seed: int | None = None) -> None:
        """Replace ``vehicle``'s faults (its fault state restarts from ``seed``, default the schedule's, as after
        :meth:`reset`); the other vehicles keep theirs."""
        old_vehicle, old_held = self._vehicle, self._held
        old_generators, old_buffer, old_pos = self._generators, self._noise_buffer, self._noise_pos
        self.schedules[vehicle] = schedule
        self._build()
        kept_old = np.nonzero(old_vehicle != vehicle)[0]
        kept_new = np.nonzero(self._vehicle != vehicle)[0]  # the same faults, in the same order
        self._held[kept_new] = old_held[kept_old]
        self._noise_buffer[kept_new] = old_buffer[kept_old]
        self._noise_pos[kept_new] = old_pos[kept_old]
        for new, old in zip(kept_new.tolist(), kept_old.tolist(), strict=True):
            self._generators[new] = old_generators[old]
        self.reset([vehicle], None if seed is None else [seed])

    def reset(self, ids: Sequence[int] | np.ndarray | None = None, seeds: Sequence[int | None] | None = None) -> None:
        """Restart the fault state of vehicles ``ids`` (default: all): forget held ``stuck`` values, restart the
        noise streams from ``seeds`` (one per vehicle; default: each schedule's own seed)."""
        vehicles = list(range(self.n)) if ids is None else np.asarray(ids, dtype=int).tolist()
        seeds = [self.schedules[v].seed for v in vehicles] if seeds is None else list(seeds)
        for v, seed in zip(vehicles, seeds, strict=True):
            entries = np.nonzero(self._vehicle == v)[0]
            self._held[entries] = math.nan
            children = np.random.SeedSequence(seed).spawn(len(entries))
            for e in entries.tolist():
                if self._kind[e] == _KIND[FaultKind.NOISE]:
                    self._generators[e] = np.random.default_rng(children[self._local[e]])
                    self._noise_pos[e] = _NOISE_BLOCK

    # ------------------------------------------------------------------ injection
    def channels(self, group: ChannelGroup) -> np.ndarray:
        """(N, 4) bool: which channels of ``group`` carry a fault, per vehicle."""
        out = np.zeros((self.n, 4), dtype=bool)
        sel = self._group == _GROUP[group]
        out[self._vehicle[sel], self._channel[sel]] = True
        return out

    def apply(
        self, group: ChannelGroup, t: np.ndarray | float, signal: np.ndarray, rows: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The faulty signals s_f and the true additive faults f = s_f - s, both (N, 4).

        Parameters
        ----------
        group
            Which signal ``signal`` is: actuator u (N, N m), sensor y (m, rad) or rotor thrusts (N).
        t
            Time of each vehicle (s): (N,) or one number for all.
        signal
            Nominal signals, (N, 4).
        rows
            (N,) bool: apply the faults of these vehicles only (the others pass through, and their fault state,
            held values and noise streams, does not move). Default: every vehicle.
        """
        g = _GROUP[group]
        s = np.asarray(signal, dtype=float)
        t = np.broadcast_to(np.asarray(t, dtype=float), (self.n,))
        layers = self._layers[g]
        if not layers or np.all(t < self._first_onset[g] - _TIME_TOL):  # no fault on this signal yet (or ever)
            return s.copy(), np.zeros_like(s)
        out = s.copy()
        P = self._params
        for idx in layers:
            v, c, kind = self._vehicle[idx], self._channel[idx], self._kind[idx]
            te = t[v]
            onset = P[idx, _Col.ONSET]
            active = (te >= onset - _TIME_TOL) & (te < P[idx, _Col.END] - _TIME_TOL)
            if rows is not None:
                active &= rows[v]
            intermittent = kind == _KIND[FaultKind.INTERMITTENT]
            if intermittent.any():
                phase = ((te - onset + _TIME_TOL) % P[idx, _Col.PERIOD]) / P[idx, _Col.PERIOD]
                active &= ~intermittent | (phase < P[idx, _Col.DUTY])
            if not active.any():
                continue
            cur = out[v, c]
            value = P[idx, _Col.VALUE]
            stuck = kind == _KIND[FaultKind.STUCK]
            capture = active & stuck & np.isnan(value) & np.isnan(self._held[idx])
            if capture.any():
                self._held[idx[capture]] = cur[capture]
            noise = np.zeros(len(idx))
            draw = active & (kind == _KIND[FaultKind.NOISE])
            if draw.any():
                noise[draw] = self._draw_noise(idx[draw])
            new = np.select(
                [
                    (kind == _KIND[FaultKind.BIAS_GAIN]) | intermittent,
                    stuck,
                    kind == _KIND[FaultKind.DRIFT],
                    kind == _KIND[FaultKind.NOISE],
                    kind == _KIND[FaultKind.LOSS_OF_EFFECTIVENESS],
                ],
                [
                    P[idx, _Col.ALPHA] * cur + P[idx, _Col.BETA],
                    np.where(np.isnan(value), self._held[idx], value),
                    cur + P[idx, _Col.RATE] * (te - onset),
                    cur + P[idx, _Col.SIGMA] * noise,
                    P[idx, _Col.EFFECTIVENESS] * cur,
                ],
                default=0.0,  # rotor_off
            )
            out[v, c] = np.where(active, new, cur)
        return out, out - s

    def _draw_noise(self, entries: np.ndarray) -> np.ndarray:
        """The next standard normal of each noise fault in ``entries`` (its own stream, drawn in blocks)."""
        for e in entries[self._noise_pos[entries] >= _NOISE_BLOCK].tolist():
            self._noise_buffer[e] = self._generators[e].standard_normal(_NOISE_BLOCK)
            self._noise_pos[e] = 0
        pos = self._noise_pos[entries]
        self._noise_pos[entries] = pos + 1
        return self._noise_buffer[entries, pos]
