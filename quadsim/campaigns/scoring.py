"""One row of a campaign's result table per run: its parameters, its outcome and its metrics.

Columns after the run's parameters (:meth:`quadsim.campaigns.spec.Run.parameters`); t0 is the fault's onset (0 for a
healthy flight, whose "after" columns are its whole flight: the score table leaves them out of its post-fault
aggregates, :func:`quadsim.campaigns.report.score_table`), windows end with the flight; e = y_true - r is the
tracking error, its angles wrapped to [-pi, pi) (:func:`quadsim.simulation.metrics.tracking_error`):

``outcome``               survived, crash, flip, fly_away, non_finite, or error (the run raised: see ``error``)
``error``                 the exception of a run that raised ("" otherwise)
``flown_s``               simulated time flown (s)
``rmse_before_{axis}``    RMS of e over [0, t0), per output (m, rad); NaN for t0 = 0
``rmse_after_{axis}``     RMS of e over [t0, end), per output
``rmse_after_attitude``   sqrt(rmse_after_phi^2 + rmse_after_theta^2 + rmse_after_psi^2) (rad)
``peak_{axis}``           max |e| over [t0, end) (m, rad; at most pi on an angle)
``recovery_time_s``       from t0 until every output is back in the recovery band and stays there to the end, for at
                          least ``[metrics] recovery_hold`` (1 s by default) (0: never left it; NaN: not recovered,
                          or the run did not survive)
``detection_delay_s``     from t0 until the trailing mean of |f_hat| (over ``[metrics] detection_window``) of the
                          faulty channel (any estimated channel for a fault the observer does not estimate, e.g. a
                          rotor's) first exceeds its threshold; NaN: never, or no observer. On a healthy flight it
                          is the time of a false alarm
``estimation_rmse``       RMS of f_hat - f_true of the faulty channel over [t0 + settle, fault end); NaN where the
                          observer does not estimate that channel
``saturated_periods``     control periods with a rotor thrust clipped at its limits

Isolation columns (:data:`ISOLATION_COLUMNS`, :func:`quadsim.simulation.isolation.isolate`: per period, the
estimated channel or rotor whose direction, each channel scaled by its detection threshold, explains the most of
the estimate over the detection window, under an alarm; a flight is isolated to it once it has been the blame for
:data:`~quadsim.simulation.isolation.ISOLATION_HOLD` (0.3 s) of periods in a row; a rotor's direction is its
column of the effectiveness matrix B of the vehicle the controllers are designed on):

``isolated_target``       the channel (``T``, ``tau_phi``, ...) or rotor (``rotor1``, ...) isolated from t0, "" for
                          none (or no observer)
``isolation_correct``     whether it is the fault's target (not isolated: false); null on a healthy flight or
                          without an observer. A fault on a channel the observer does not estimate (a sensor's, with
                          the actuator channels estimated) can only be isolated wrongly
``isolation_delay_s``     from t0 until the isolation (the hold included); NaN: none. On a healthy flight it is
                          the time of a false isolation
``false_isolation``       an isolation while no fault acts, over [0, t0) (a healthy flight: its whole flight); null
                          without an observer
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from quadsim.agents.pid import AXES
from quadsim.campaigns.spec import CampaignSpec, Run
from quadsim.physics.mixer import Mixer
from quadsim.simulation import metrics
from quadsim.simulation.isolation import ISOLATION_HOLD, isolate

__all__ = ["ISOLATION_COLUMNS", "METRIC_COLUMNS", "RECORD", "error_row", "score"]

#: The signals a campaign run records (simulate_batch's ``record``).
RECORD = ("t", "reference", "y_true", "saturation", "f_hat", "f_actuator", "f_sensor")
METRIC_COLUMNS = (
    "outcome", "error", "flown_s", *(f"rmse_before_{a}" for a in AXES), *(f"rmse_after_{a}" for a in AXES),
    "rmse_after_attitude", *(f"peak_{a}" for a in AXES), "recovery_time_s", "detection_delay_s", "estimation_rmse",
    "saturated_periods",
)  # fmt: skip
#: The isolation columns, after :data:`METRIC_COLUMNS` (module docstring).
ISOLATION_COLUMNS = ("isolated_target", "isolation_correct", "isolation_delay_s", "false_isolation")


def error_row(run: Run, exc: BaseException) -> dict[str, Any]:
    """The row of a run that raised: its parameters, outcome ``error``, the exception, NaN metrics."""
    row: dict[str, Any] = run.parameters()
    row.update(dict.fromkeys(METRIC_COLUMNS, math.nan))
    row.update(outcome="error", error=f"{type(exc).__name__}: {exc}", flown_s=0.0, saturated_periods=0)
    row.update(isolated_target="", isolation_correct=None, isolation_delay_s=math.nan, false_isolation=None)
    return row


def score(spec: CampaignSpec, run: Run, rollout) -> dict[str, Any]:
    """The row of ``run`` flown as ``rollout`` (recorded with :data:`RECORD`)."""
    row: dict[str, Any] = run.parameters()
    fault = dict(run.fault)
    t0 = float(fault.get("onset", 0.0)) if fault else 0.0
    dt = spec.control_dt
    row["outcome"] = metrics.outcome(rollout.terminated)
    row["error"] = ""
    row["flown_s"] = float(len(rollout.t) * dt)
    before = metrics.tracking_rmse(rollout, 0.0, t0)
    after = metrics.tracking_rmse(rollout, t0)
    peak = metrics.peak_deviation(rollout, t0)
    for j, axis in enumerate(AXES):
        row[f"rmse_before_{axis}"] = float(before[j])
        row[f"rmse_after_{axis}"] = float(after[j])
        row[f"peak_{axis}"] = float(peak[j])
    row["rmse_after_attitude"] = float(np.sqrt(np.sum(after[1:] ** 2)))
    survived = row["outcome"] == "survived"
    row["recovery_time_s"] = (
        metrics.recovery_time(rollout, t0, np.array(spec.metrics.band), hold=spec.metrics.recovery_hold)
        if survived
        else math.nan
    )
    channels = list(rollout.channels) if run.observer else []
    target = fault.get("target")
    thresholds = dict(spec.metrics.detection)
    if target in channels:
        watched = [channels.index(target)]
    else:
        watched = list(range(len(channels)))
    row["detection_delay_s"] = metrics.detection_delay(
        rollout, t0, watched, np.array([thresholds[channels[c]] for c in watched]), spec.metrics.detection_window
    )
    if target in channels:
        end = t0 + fault["duration"] if math.isfinite(fault.get("duration", math.inf)) else math.inf
        row["estimation_rmse"] = metrics.estimation_rmse(rollout, channels.index(target), t0 + spec.metrics.settle, end)
    else:
        row["estimation_rmse"] = math.nan
    row["saturated_periods"] = int(np.count_nonzero(np.any(rollout.saturation != 0, axis=1)))
    row.update(_isolation(spec, run, rollout, t0, target or "", thresholds))
    return row


def _isolation(spec: CampaignSpec, run: Run, rollout, t0: float, target: str, thresholds) -> dict[str, Any]:
    """The isolation columns of ``run`` (module docstring)."""
    if not run.observer:
        return {"isolated_target": "", "isolation_correct": None, "isolation_delay_s": math.nan,
                "false_isolation": None}  # fmt: skip
    airframe = spec.airframe(run.airframe)
    B = airframe.effectiveness() if airframe is not None else Mixer(spec.params).matrix
    found = isolate(
        rollout, onset=t0, target=target, thresholds=thresholds, window=spec.metrics.detection_window,
        hold=ISOLATION_HOLD, effectiveness=B,
    )  # fmt: skip
    return {"isolated_target": found.target, "isolation_correct": found.correct,
            "isolation_delay_s": found.delay, "false_isolation": found.false_isolation}  # fmt: skip
