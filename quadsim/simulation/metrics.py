"""Numbers of a rollout: tracking RMSE around the faults, fault-estimation error and convergence time, and the
per-run metrics of fault campaigns (outcome, peak deviation, recovery time, detection delay).

All functions take a :class:`~quadsim.simulation.Rollout` and the fault schedule that produced it.

The tracking error is e = y_true - r per output [z (m), phi, theta, psi (rad)], the angles' wrapped to [-pi, pi)
(:func:`tracking_error`): a vehicle that has turned a whole turn is at its set heading, as the envs see it
(``AxisTask``), not 2 pi off.
"""

from __future__ import annotations

import numpy as np

from quadsim.agents.pid import AXES
from quadsim.faults import FaultSchedule
from quadsim.physics.rotations import wrap_angle

__all__ = [
    "convergence_times",
    "detection_delay",
    "estimation_rmse",
    "outcome",
    "peak_deviation",
    "recovery_time",
    "summarize",
    "tracking_error",
    "tracking_rmse",
]

#: Time after the last onset before "after the faults" is measured (s).
SETTLE = 5.0
#: Time (s) a flight must stay in the recovery band, to its end, to count as recovered (:func:`recovery_time`).
RECOVERY_HOLD = 1.0


def tracking_error(rollout, window: np.ndarray | slice = slice(None)) -> np.ndarray:
    """(K, 4) tracking error of the rows ``window``: e = y_true - r per output [z (m), phi, theta, psi (rad)], the
    angles' wrapped to [-pi, pi) (e = wrap(y - r)), so that a heading one turn from its set-point is no error."""
    error = np.asarray(rollout.y_true[window, :4] - rollout.reference[window], dtype=np.float64)
    error[:, 1:] = wrap_angle(error[:, 1:])
    return error


def tracking_rmse(rollout, t0: float = 0.0, t1: float = np.inf) -> np.ndarray:
    """RMS of the tracking error (:func:`tracking_error`, angles wrapped) over t0 <= t < t1 per output
    [z (m), phi, theta, psi (rad)]; NaN if empty."""
    window = (rollout.t >= t0) & (rollout.t < t1)
    if not window.any():
        return np.full(4, np.nan)
    return np.sqrt(np.mean(tracking_error(rollout, window) ** 2, axis=0))


def convergence_times(
    rollout, schedule: FaultSchedule, *, tolerance: float = 0.02, smooth: float = 0.0
) -> dict[tuple[str, float], float]:
    """Per (channel, onset): time (s) from the onset until |f_hat - f| stays within ``tolerance`` |f|.

    |f| is the fault's value at the end of its window (the next onset, or the end of the rollout); inf if the
    estimate is still outside at the end of the window. ``smooth`` (s) averages the error over a trailing window
    first, so that sensor noise on the estimate does not hide its convergence.
    """
    times = {}
    onsets = sorted(schedule.onsets)
    dt = float(rollout.t[1] - rollout.t[0]) if rollout.t.size > 1 else 0.0
    for j, channel in enumerate(rollout.channels):
        for onset in sorted({f.onset for f in schedule.faults if f.target.value == channel}):
            later = [o for o in onsets if o > onset]
            end = later[0] if later else rollout.t[-1] + dt
            window = (rollout.t >= onset) & (rollout.t < end)
            if not window.any():
                continue
            err = np.abs(rollout.f_hat[window, j] - rollout.f_true[window, j])
            width = round(smooth / dt) if dt else 0
            if width > 1:
                err = np.convolve(err, np.ones(width) / width)[: err.size]
            scale = abs(rollout.f_true[window, j][-1])
            outside = np.flatnonzero(err > tolerance * scale)
            if outside.size == 0:
                times[(channel, onset)] = 0.0
            elif outside[-1] == err.size - 1:
                times[(channel, onset)] = float("inf")
            else:
                times[(channel, onset)] = float((outside[-1] + 1) * dt)
    return times


def summarize(rollout, schedule: FaultSchedule) -> dict:
    """JSON-ready summary: tracking RMSE before the first and after the last onset (+ :data:`SETTLE`), estimation
    errors at the end and convergence times per channel, saturation and termination."""
    onsets = schedule.onsets
    first = onsets[0] if onsets else np.inf
    last = onsets[-1] if onsets else 0.0
    flown = float(rollout.t[-1]) if rollout.t.size else 0.0

    def per_axis(values: np.ndarray) -> dict[str, float | None]:
        return {a: (None if np.isnan(v) else float(v)) for a, v in zip(AXES, values, strict=True)}

    estimation = {}
    for j, channel in enumerate(rollout.channels):
        estimation[channel] = {
            "final_true": float(rollout.f_true[-1, j]),
            "final_estimate": float(rollout.f_hat[-1, j]),
            "final_abs_error": float(abs(rollout.f_hat[-1, j] - rollout.f_true[-1, j])),
        }
    for (channel, onset), t in convergence_times(rollout, schedule).items():
        # JSON has no infinity: null means "not within tolerance by the end of the window".
        estimation[channel].setdefault("convergence_time_s", {})[f"{onset:g}"] = t if np.isfinite(t) else None
    return {
        "faults": schedule.name,
        "onsets_s": list(onsets),
        "flown_s": flown,
        "terminated": rollout.terminated,
        "rmse_before_faults": per_axis(tracking_rmse(rollout, 0.0, first)),
        "rmse_after_faults": per_axis(tracking_rmse(rollout, last + SETTLE)) if onsets else None,
        "rmse_all": per_axis(tracking_rmse(rollout)),
        "estimation": estimation,
        "saturated_periods": int(np.count_nonzero(np.any(rollout.saturation != 0, axis=1))),
    }


def outcome(terminated: str | None) -> str:
    """The outcome of a run from its termination reason: ``survived`` (None), ``crash``, ``flip``, ``fly_away`` or
    ``non_finite`` (:meth:`quadsim.simulation.ClosedLoop.step`'s reasons)."""
    if terminated is None:
        return "survived"
    for prefix, name in (("crash", "crash"), ("flip", "flip"), ("fly-away", "fly_away"), ("non-finite", "non_finite")):
        if terminated.startswith(prefix):
            return name
    raise ValueError(f"outcome: unknown termination reason {terminated!r}")


def peak_deviation(rollout, t0: float = 0.0) -> np.ndarray:
    """max |e| over t >= t0 per output [z (m), phi, theta, psi (rad)], e the tracking error (:func:`tracking_error`,
    angles wrapped, so at most pi); NaN if empty."""
    window = rollout.t >= t0
    if not window.any():
        return np.full(4, np.nan)
    return np.max(np.abs(tracking_error(rollout, window)), axis=0)


def recovery_time(rollout, t0: float, band: np.ndarray | tuple[float, ...], *, hold: float = RECOVERY_HOLD) -> float:
    """Time (s) from t0 until every output is back within ``band`` of its set-point [z (m), angles (rad)] and stays
    there to the end of the rollout, for at least ``hold`` (s); NaN if it does not (not recovered).

    With t_r the first instant after which |e_i(t)| <= band_i for every output i up to the end of the rollout
    T = t_K (e the tracking error, :func:`tracking_error`, angles wrapped), the recovery time is t_r - t0 if
    T - t_r >= ``hold`` (0 if the flight never left the band after t0), else NaN: a flight whose last second (by
    default) is not all in the band has not recovered, so that a flight that touches the band at its end does not
    count. T counts the last sample's period: K samples at dt from t0 span K dt.
    """
    if not hold >= 0:
        raise ValueError(f"recovery_time: hold must be a time >= 0 s, got {hold!r}")
    window = rollout.t >= t0
    if not window.any():
        return float("nan")
    t = rollout.t[window]
    dt = float(rollout.t[1] - rollout.t[0]) if rollout.t.size > 1 else 0.0
    outside = np.flatnonzero(np.any(np.abs(tracking_error(rollout, window)) > band, axis=1))
    first_in = outside[-1] + 1 if outside.size else 0  # the first sample of the final stretch in the band
    stretch = t.size - first_in  # its samples, to the end of the rollout
    if stretch == 0 or stretch * dt < hold * (1 - 1e-9):
        return float("nan")
    return 0.0 if first_in == 0 else float(t[first_in] - t0)


def detection_delay(rollout, t0: float, columns: list[int], thresholds: np.ndarray, window: float = 0.0) -> float:
    r"""Time (s) from t0 until the estimate of any of f_hat's ``columns`` first leaves its threshold band: the first
    t >= t0 where the mean of |f_hat| over the trailing ``window`` (s) exceeds the threshold (channel units),

    .. math:: J(t) = \frac{1}{W} \sum_{t - \mathrm{window} < t_k \le t} |\hat f(t_k)| > J_{th},

    W the periods in the window; NaN if it never does.

    The statistic is the windowed mean absolute value of the estimate (a residual evaluation function of the
    L1 kind, as a windowed RMS is of the L2 kind): it sees a bias (J -> |b|) and a zero-mean fault that makes the
    estimate noisy (J -> E|f_hat|) alike, where the absolute value of the trailing mean would average a zero-mean
    estimate away. The window (periods in (t - window, t]; none before the first full window of the rollout)
    smooths the estimate's noise, so the thresholds sit above what a healthy flight shows; ``window`` = 0 tests each
    period's |f_hat| alone.
    """
    window_mask = rollout.t >= t0
    if not window_mask.any() or not columns:
        return float("nan")
    f = np.abs(rollout.f_hat[:, columns])
    dt = float(rollout.t[1] - rollout.t[0]) if rollout.t.size > 1 else 1.0
    width = max(1, round(window / dt))
    if width > 1:
        total = np.cumsum(np.vstack([np.zeros((1, f.shape[1])), f]), axis=0)
        ends = np.arange(1, len(f) + 1)
        starts = np.maximum(ends - width, 0)
        f = (total[ends] - total[starts]) / width
        f[: width - 1] = 0.0  # no full window yet: no detection
    out = np.any(f[window_mask] > thresholds, axis=1)
    first = np.flatnonzero(out)
    return float(rollout.t[window_mask][first[0]] - t0) if first.size else float("nan")


def estimation_rmse(rollout, column: int, t0: float, t1: float = np.inf) -> float:
    """RMS of f_hat - f_true on f_hat's ``column`` over t0 <= t < t1 (channel units); NaN if the window is empty."""
    window = (rollout.t >= t0) & (rollout.t < t1)
    if not window.any():
        return float("nan")
    return float(np.sqrt(np.mean((rollout.f_hat[window, column] - rollout.f_true[window, column]) ** 2)))
