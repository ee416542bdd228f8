"""Numbers of a rollout: tracking RMSE around the faults, fault-estimation error and convergence time, and the
per-run metrics of fault campaigns (outcome, peak deviation, recovery time, detection delay).

All functions take a :class:`~quadsim.simulation.Rollout` and the fault schedule that produced it.
"""

from __future__ import annotations

import numpy as np

from quadsim.agents.pid import AXES
from quadsim.faults import FaultSchedule

__all__ = [
    "convergence_times",
    "detection_delay",
    "estimation_rmse",
    "outcome",
    "peak_deviation",
    "recovery_time",
    "summarize",
    "tracking_rmse",
]

#: Time after the last onset before "after the faults" is measured (s).
SETTLE = 5.0


def tracking_rmse(rollout, t0: float = 0.0, t1: float = np.inf) -> np.ndarray:
    """RMS of y_true - reference over t0 <= t < t1 per output [z (m), phi, theta, psi (rad)]; NaN if empty."""
    window = (rollout.t >= t0) & (rollout.t < t1)
    if not window.any():
        return np.full(4, np.nan)
    error = rollout.y_true[window, :4] - rollout.reference[window]
    return np.sqrt(np.mean(error**2, axis=0))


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
    """max |y_true - reference| over t >= t0 per output [z (m), phi, theta, psi (rad)]; NaN if empty."""
    window = rollout.t >= t0
    if not window.any():
        return np.full(4, np.nan)
    return np.max(np.abs(rollout.y_true[window, :4] - rollout.reference[window]), axis=0)


def recovery_time(rollout, t0: float, band: np.ndarray | tuple[float, ...]) -> float:
    """Time (s) from t0 until every output is back within ``band`` of its set-point [z (m), angles (rad)] and stays
    there to the end of the rollout: 0 if it never left, NaN if it is outside at the end (not recovered)."""
    window = rollout.t >= t0
    if not window.any():
        return float("nan")
    outside = np.flatnonzero(np.any(np.abs(rollout.y_true[window, :4] - rollout.reference[window]) > band, axis=1))
    if outside.size == 0:
        return 0.0
    if outside[-1] == window.sum() - 1:
        return float("nan")
    t = rollout.t[window]
    return float(t[outside[-1] + 1] - t0)


def detection_delay(rollout, t0: float, columns: list[int], thresholds: np.ndarray, window: float = 0.0) -> float:
    """Time (s) from t0 until the estimate of any of f_hat's ``columns`` first leaves its threshold band,
    |mean of f_hat over the trailing ``window`` (s)| > threshold (channel units); NaN if it never does.

    The trailing mean (over the periods in (t - window, t]; none before the first full window of the rollout) keeps
    sensor noise on the estimate from raising false alarms; ``window`` = 0 tests each period's estimate alone.
    """
    window_mask = rollout.t >= t0
    if not window_mask.any() or not columns:
        return float("nan")
    f = rollout.f_hat[:, columns]
    dt = float(rollout.t[1] - rollout.t[0]) if rollout.t.size > 1 else 1.0
    width = max(1, round(window / dt))
    if width > 1:
        total = np.cumsum(np.vstack([np.zeros((1, f.shape[1])), f]), axis=0)
        ends = np.arange(1, len(f) + 1)
        starts = np.maximum(ends - width, 0)
        f = (total[ends] - total[starts]) / width
        f[: width - 1] = 0.0  # no full window yet: no detection
    out = np.any(np.abs(f[window_mask]) > thresholds, axis=1)
    first = np.flatnonzero(out)
    return float(rollout.t[window_mask][first[0]] - t0) if first.size else float("nan")


def estimation_rmse(rollout, column: int, t0: float, t1: float = np.inf) -> float:
    """RMS of f_hat - f_true on f_hat's ``column`` over t0 <= t < t1 (channel units); NaN if the window is empty."""
    window = (rollout.t >= t0) & (rollout.t < t1)
    if not window.any():
        return float("nan")
    return float(np.sqrt(np.mean((rollout.f_hat[window, column] - rollout.f_true[window, column]) ** 2)))
