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
``delay``                                             s_f(t) = s(t - delay), from the channel's own history

Several faults on one channel of one vehicle compose in list order: the bank applies them layer by layer (layer l
= the l-th fault on that channel), each layer vectorised over every vehicle.

Random streams: fault j of a schedule with seed s draws its noise from ``SeedSequence(s).spawn(n_faults)[j]``,
one normal per active call, whatever else is in the bank.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from quadsim import kernels
from quadsim.faults.spec import _TIME_TOL, ChannelGroup, FaultKind

if TYPE_CHECKING:  # annotations only: quadsim.faults builds its schedules on this module
    from quadsim.faults.schedule import FaultSchedule

__all__ = ["FaultBank"]

_KIND = {kind: code for code, kind in enumerate(FaultKind)}
_GROUP = {group: code for code, group in enumerate(ChannelGroup)}
_NOISE_BLOCK = 256
_EVERY = np.zeros(0, dtype=bool)  # kernels.fault_layer's rows: every vehicle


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
    DELAY = 10


@dataclass(frozen=True)
class _Layer:
    """The faults of one composition layer (at most one per vehicle and channel), as columns."""

    idx: np.ndarray  # entries of the bank
    vehicle: np.ndarray
    channel: np.ndarray
    onset: np.ndarray
    start: np.ndarray  # onset - tolerance
    stop: np.ndarray  # end - tolerance (inf: no end)
    gain: np.ndarray  # s_f = gain s + bias for bias_gain, intermittent, loss_of_effectiveness, rotor_off
    bias: np.ndarray
    params: np.ndarray  # rows of the bank's parameter table
    intermittent: np.ndarray | None  # masks of the kinds that need more than gain and bias (None: none here)
    stuck: np.ndarray | None
    drift: np.ndarray | None
    noise: np.ndarray | None
    delay: np.ndarray | None
    record: np.ndarray  # start of the history a delay fault needs: onset - delay - tolerance (onset for the others)
    _flat: dict[int, np.ndarray] = field(default_factory=dict, compare=False)  # flat_index by signal width
    _columns: list = field(default_factory=list, compare=False)  # the compiled layer's arrays, made on first use

    def compiled_columns(self) -> tuple[np.ndarray, ...]:
        """The columns :func:`quadsim.kernels.fault_layer` takes after the time and the rows (start, stop, onset,
        gain, bias, rate, value, period, duty, the intermittent, stuck and drift masks, the bank entries), made once."""
        if not self._columns:
            none = np.zeros(len(self.idx), dtype=bool)
            P = self.params
            self._columns.extend(
                np.ascontiguousarray(a)
                for a in (self.start, self.stop, self.onset, self.gain, self.bias, P[:, _Col.RATE], P[:, _Col.VALUE],
                          P[:, _Col.PERIOD], P[:, _Col.DUTY], none if self.intermittent is None else self.intermittent,
                          none if self.stuck is None else self.stuck, none if self.drift is None else self.drift,
                          self.idx.astype(np.int64))
            )  # fmt: skip
        return tuple(self._columns)

    def flat_index(self, width: int) -> np.ndarray:
        """Where the layer's (vehicle, channel) entries are in the flat view of a C-ordered (N, width) signal:
        ``flat[index]`` is one 1-D gather where ``signal[vehicle, channel]`` is a slower 2-D one (same elements)."""
        index = self._flat.get(width)
        if index is None:
            index = self._flat[width] = self.vehicle * width + self.channel
        return index


class FaultBank:
    """The fault schedules of N vehicles, applied together (module docstring).

    Parameters
    ----------
    schedules
        One :class:`~quadsim.faults.FaultSchedule` per vehicle (an empty one for a healthy vehicle).
    """

    def __init__(self, schedules: Sequence[FaultSchedule]) -> None:
        # the specs and seeds only: a schedule that owns a bank must not be referenced back (no cycle)
        self._specs = [tuple(s.faults) for s in schedules]
        self._seeds = [s.seed for s in schedules]
        self.n = len(self._specs)
        self._build()
        self.reset()

    # ------------------------------------------------------------------ layout
    def _build(self) -> None:
        rows, owner, local = [], [], []
        for v, specs in enumerate(self._specs):
            for j, spec in enumerate(specs):
                value = math.nan if spec.value is None else spec.value
                end = math.inf if spec.end is None else spec.end
                rows.append(
                    (spec.onset, end, spec.alpha, spec.beta, value, spec.rate, spec.sigma, spec.period, spec.duty,
                     spec.effectiveness, spec.delay)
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
        self._layers = {}
        for g in _GROUP.values():
            idxs = [np.nonzero((self._group == g) & (layer == lv))[0] for lv in range(int(layer.max(initial=-1)) + 1)]
            self._layers[g] = [self._layer(idx) for idx in idxs if idx.size]
        # a delay fault needs the channel's history from onset - delay on
        first = self._params[:, _Col.ONSET] - np.where(
            self._kind == _KIND[FaultKind.DELAY], self._params[:, _Col.DELAY], 0
        )
        self._earliest = {g: float(first[self._group == g].min(initial=math.inf)) - _TIME_TOL for g in _GROUP.values()}
        self._held = np.full(len(rows), math.nan)
        self._generators: list[np.random.Generator | None] = [None] * len(rows)
        self._noise_buffer: dict[int, np.ndarray] = {}  # noise faults' blocks of draws, by entry
        self._noise_pos = np.full(len(rows), _NOISE_BLOCK)
        self._history: dict[int, deque] = {}  # delay faults' (t, s) pairs, by entry

    def _layer(self, idx: np.ndarray) -> _Layer:
        """The precomputed columns of one layer: s_f = gain s + bias, plus the kinds that need more."""
        P, kind = self._params[idx], self._kind[idx]

        def mask(k: FaultKind) -> np.ndarray | None:
            m = kind == _KIND[k]
            return m if m.any() else None

        affine = np.isin(kind, [_KIND[FaultKind.BIAS_GAIN], _KIND[FaultKind.INTERMITTENT]])
        gain = np.select(
            [affine,
             kind == _KIND[FaultKind.LOSS_OF_EFFECTIVENESS],
             np.isin(kind, [_KIND[FaultKind.STUCK], _KIND[FaultKind.ROTOR_OFF]])],
            [P[:, _Col.ALPHA], P[:, _Col.EFFECTIVENESS], 0.0],
            default=1.0,  # drift, noise: s + (their term)
        )  # fmt: skip
        bias = np.where(
            np.isin(kind, [_KIND[FaultKind.BIAS_GAIN], _KIND[FaultKind.INTERMITTENT]]), P[:, _Col.BETA], 0.0
        )
        return _Layer(
            idx=idx, vehicle=self._vehicle[idx], channel=self._channel[idx], onset=P[:, _Col.ONSET],
            start=P[:, _Col.ONSET] - _TIME_TOL, stop=P[:, _Col.END] - _TIME_TOL, gain=gain, bias=bias,
            params=P, intermittent=mask(FaultKind.INTERMITTENT), stuck=mask(FaultKind.STUCK),
            drift=mask(FaultKind.DRIFT), noise=mask(FaultKind.NOISE), delay=mask(FaultKind.DELAY),
            record=P[:, _Col.ONSET] - np.where(kind == _KIND[FaultKind.DELAY], P[:, _Col.DELAY], 0.0) - _TIME_TOL,
        )  # fmt: skip

    def set_schedules(
        self, vehicles: Sequence[int], schedules: Sequence[FaultSchedule], seeds: Sequence[int | None] | None = None
    ) -> None:
        """Replace the faults of ``vehicles`` (one schedule each; their fault state restarts from ``seeds``, default
        each schedule's own, as after :meth:`reset`); the other vehicles keep theirs. One rebuild of the columns."""
        vehicles = [int(v) for v in vehicles]
        old_vehicle, old_held = self._vehicle, self._held
        old_generators, old_buffer, old_pos = self._generators, self._noise_buffer, self._noise_pos
        old_history = self._history
        for v, schedule in zip(vehicles, schedules, strict=True):
            self._specs[v], self._seeds[v] = tuple(schedule.faults), schedule.seed
        self._build()
        kept_old = np.nonzero(~np.isin(old_vehicle, vehicles))[0]
        kept_new = np.nonzero(~np.isin(self._vehicle, vehicles))[0]  # the same faults, in the same order
        self._held[kept_new] = old_held[kept_old]
        self._noise_pos[kept_new] = old_pos[kept_old]
        for new, old in zip(kept_new.tolist(), kept_old.tolist(), strict=True):
            self._generators[new] = old_generators[old]
            if old in old_buffer:
                self._noise_buffer[new] = old_buffer[old]
            if old in old_history:
                self._history[new] = old_history[old]
        self.reset(vehicles, seeds)

    def reset(self, ids: Sequence[int] | np.ndarray | None = None, seeds: Sequence[int | None] | None = None) -> None:
        """Restart the fault state of vehicles ``ids`` (default: all): forget held ``stuck`` values and ``delay``
        histories, restart the noise streams from ``seeds`` (one per vehicle; default: each schedule's seed, which
        they then keep)."""
        vehicles = list(range(self.n)) if ids is None else np.asarray(ids, dtype=int).tolist()
        seeds = [self._seeds[v] for v in vehicles] if seeds is None else list(seeds)
        for v, seed in zip(vehicles, seeds, strict=True):
            self._seeds[v] = seed
            entries = np.nonzero(self._vehicle == v)[0]
            self._held[entries] = math.nan
            for e in entries.tolist():
                self._history.pop(e, None)
            children = np.random.SeedSequence(seed).spawn(len(entries))
            for e in entries.tolist():
                if self._kind[e] == _KIND[FaultKind.NOISE]:
                    self._generators[e] = np.random.default_rng(children[self._local[e]])
                    self._noise_pos[e] = _NOISE_BLOCK

    # ------------------------------------------------------------------ injection
    def idle(self, group: ChannelGroup, t_max: float) -> bool:
        """Whether no fault of ``group`` can act yet at any vehicle's time (all times <= ``t_max`` s): then
        :meth:`apply` would return the signal unchanged and zero faults."""
        return not self._layers[_GROUP[group]] or t_max < self._earliest[_GROUP[group]]

    def apply(
        self,
        group: ChannelGroup,
        t: np.ndarray | float,
        signal: np.ndarray,
        rows: np.ndarray | None = None,
        *,
        t_max: float | None = None,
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
        t_max
            max(t), when the caller has it (the closed loop computes it once per period); default: computed.
        """
        g = _GROUP[group]
        s = np.asarray(signal, dtype=float)
        layers = self._layers[g]
        if not layers or (np.max(t) if t_max is None else t_max) < self._earliest[g]:  # no fault here yet (or ever)
            return s.copy(), np.zeros_like(s)
        out = s.copy()
        flat = out.reshape(-1)  # a view: out is a fresh C-ordered (N, width) copy
        scalar_t = np.ndim(t) == 0
        times = None
        for L in layers:
            index = L.flat_index(out.shape[1])
            if L.noise is None and L.delay is None:  # the layer's arithmetic compiled (kernels.fault_layer)
                if times is None:
                    times = np.full(self.n, float(t)) if scalar_t else np.ascontiguousarray(t, dtype=float)
                columns = L.compiled_columns()
                kernels.fault_layer(flat, index, times, L.vehicle, _EVERY if rows is None else rows, *columns[:12],
                                    self._held, columns[12], _TIME_TOL)  # fmt: skip
                continue
            te = t if scalar_t else t[L.vehicle]
            active = (te >= L.start) & (te < L.stop)
            if rows is not None:
                active &= rows[L.vehicle]
            if L.intermittent is not None:
                P = L.params
                phase = ((te - L.onset + _TIME_TOL) % P[:, _Col.PERIOD]) / P[:, _Col.PERIOD]
                active &= ~L.intermittent | (phase < P[:, _Col.DUTY])
            cur = flat[index]
            if L.delay is not None:  # the history runs from before the onset: record before skipping
                recording = L.delay & (te >= L.record) & (te < L.stop)
                if rows is not None:
                    recording &= rows[L.vehicle]
                delayed = self._delayed(L, te, cur, recording) if recording.any() else cur
            n_active = np.count_nonzero(active)  # a direct C call: several times cheaper than active.any()
            if not n_active:
                continue
            new = L.gain * cur + L.bias
            if L.drift is not None:
                new = np.where(L.drift, new + L.params[:, _Col.RATE] * (te - L.onset), new)
            if L.noise is not None:
                draw = active & L.noise
                n = np.zeros(len(L.idx))
                if draw.any():
                    n[draw] = self._draw_noise(L.idx[draw])
                new = np.where(L.noise, new + L.params[:, _Col.SIGMA] * n, new)
            if L.stuck is not None:
                value = L.params[:, _Col.VALUE]
                held = self._held[L.idx]
                capture = active & L.stuck & np.isnan(value) & np.isnan(held)
                if capture.any():
                    held[capture] = cur[capture]
                    self._held[L.idx] = held
                new = np.where(L.stuck, np.where(np.isnan(value), held, value), new)
            if L.delay is not None:
                new = np.where(L.delay, delayed, new)
            flat[index] = new if n_active == len(active) else np.where(active, new, cur)
        return out, out - s

    def _delayed(self, L: _Layer, t: np.ndarray | float, cur: np.ndarray, recording: np.ndarray) -> np.ndarray:
        """Push (t, s) into the history of each recording delay fault of layer ``L`` and return s(t - delay): the
        newest stored value at or before t - delay (the oldest stored, before the history reaches back that far)."""
        out = cur.copy()
        times = np.broadcast_to(t, cur.shape)
        for j in np.nonzero(recording)[0].tolist():
            e = int(L.idx[j])
            history = self._history.setdefault(e, deque())
            now = float(times[j])
            history.append((now, float(cur[j])))
            back = now - L.params[j, _Col.DELAY] + _TIME_TOL
            while len(history) > 1 and history[1][0] <= back:
                history.popleft()
            out[j] = history[0][1]
        return out

    def _draw_noise(self, entries: np.ndarray) -> np.ndarray:
        """The next standard normal of each noise fault in ``entries`` (its own stream, drawn in blocks)."""
        for e in entries[self._noise_pos[entries] >= _NOISE_BLOCK].tolist():
            self._noise_buffer[e] = self._generators[e].standard_normal(_NOISE_BLOCK)
            self._noise_pos[e] = 0
        pos = self._noise_pos[entries]
        self._noise_pos[entries] = pos + 1
        return np.array([self._noise_buffer[e][p] for e, p in zip(entries.tolist(), pos.tolist(), strict=True)])
