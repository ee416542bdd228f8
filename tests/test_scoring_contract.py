"""The row a campaign run scores as (:func:`quadsim.campaigns.scoring.score`), on hand-made rollouts whose right
answer is known: every column's window (before/after the onset, the estimation window [t0 + settle, fault end)),
the attitude RMSE of the angles alone, saturated periods, and the row of a run that raised."""

from __future__ import annotations

import math
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

from quadsim.campaigns import parse_campaign
from quadsim.campaigns.scoring import METRIC_COLUMNS, error_row, score

SPEC = """
name = "contract"
controllers = ["pid", "pid+ftc"]

[flight]
duration = 6.0

[axes]
seed = [0]

[[faults]]
kind = "none"

[[faults]]
name = "thrust-bias"
kind = "bias_gain"
target = "T"
magnitude = 2.0
onset = 1.0
duration = 3.0
"""
CHANNELS = ("T", "tau_phi", "tau_theta", "tau_psi")
K = 600  # 6 s at the spec's 10-ms control period
T = np.arange(K) * 0.01


def spec_and_run(controller: str = "pid+ftc", family: str = "thrust-bias"):
    spec = parse_campaign(tomllib.loads(SPEC))
    return spec, next(r for r in spec.runs if r.controller == controller and r.family == family)


def flight(**signals) -> SimpleNamespace:
    """A 6-s rollout at the set-point with no fault estimate, but for ``signals``."""
    base = {
        "t": T, "reference": np.zeros((K, 4)), "y_true": np.zeros((K, 4)), "terminated": None, "channels": CHANNELS,
        "f_hat": np.zeros((K, 4)), "f_true": np.zeros((K, 4)), "saturation": np.zeros((K, 4)),
    }  # fmt: skip
    return SimpleNamespace(**(base | signals))


def test_tracking_columns_split_at_the_onset_and_the_attitude_rmse_leaves_z_out() -> None:
    """z 0.3 m off before the onset (1 s) and 0.4 m after it, phi 0.1 rad and theta 0.2 rad off after it: the
    "before" columns cover [0, 1 s), the "after" ones [1 s, end), and rmse_after_attitude is the angles' alone,
    sqrt(0.1^2 + 0.2^2) rad, not z's 0.4 m with them."""
    spec, run = spec_and_run()
    y = np.zeros((K, 4))
    y[T < 1.0 - 1e-9, 0] = 0.3
    y[T >= 1.0 - 1e-9] = [0.4, 0.1, 0.2, 0.0]
    row = score(spec, run, flight(y_true=y))
    assert row["rmse_before_z"] == pytest.approx(0.3) and row["rmse_before_phi"] == 0.0
    assert row["rmse_after_z"] == pytest.approx(0.4) and row["peak_z"] == pytest.approx(0.4)
    assert row["rmse_after_phi"] == pytest.approx(0.1) and row["rmse_after_theta"] == pytest.approx(0.2)
    assert row["rmse_after_attitude"] == pytest.approx(math.hypot(0.1, 0.2))
    assert row["flown_s"] == pytest.approx(6.0)


def test_estimation_rmse_is_over_the_settled_part_of_the_fault() -> None:
    """The thrust bias acts on [1, 4 s) (onset 1 s, duration 3 s); settle = 2 s: the estimation RMSE is over
    [3, 4 s) only, where f_hat is 0.1 N off; the 1 N error of the transient before and the 0.5 N after the fault
    has ended are not in it."""
    spec, run = spec_and_run()
    assert spec.metrics.settle == 2.0
    f_true = np.zeros((K, 4))
    f_true[(T >= 1.0 - 1e-9) & (T < 4.0 - 1e-9), 0] = 2.0
    error = np.where(T < 3.0 - 1e-9, 1.0, np.where(T < 4.0 - 1e-9, 0.1, 0.5))
    f_hat = f_true.copy()
    f_hat[:, 0] += np.where(T >= 1.0 - 1e-9, error, 0.0)
    row = score(spec, run, flight(f_true=f_true, f_hat=f_hat))
    assert row["estimation_rmse"] == pytest.approx(0.1)
    # no observer: nothing estimated, no detection
    pid = score(spec, spec_and_run("pid")[1], flight(f_true=f_true, f_hat=f_hat))
    assert math.isnan(pid["estimation_rmse"]) and math.isnan(pid["detection_delay_s"])


def test_detection_watches_the_faulty_channel_with_its_own_threshold() -> None:
    """A thrust fault is detected on T's estimate alone, against T's threshold (0.4 N) on the 0.2-s trailing mean of
    |f_hat|: 3 N from the onset crosses it once 3 of the 20 periods hold it (0.02 s after the onset). A spurious
    estimate on tau_phi (far above tau_phi's 0.03 N m) from 0.5 s is not a detection of a thrust fault."""
    spec, run = spec_and_run()
    f_hat = np.zeros((K, 4))
    f_hat[T >= 1.0 - 1e-9, 0] = 3.0
    f_hat[T >= 0.5 - 1e-9, 1] = 0.5
    assert score(spec, run, flight(f_hat=f_hat))["detection_delay_s"] == pytest.approx(0.02)
    f_hat[:, 0] = 0.35  # below T's threshold, though above every torque channel's
    assert math.isnan(score(spec, run, flight(f_hat=f_hat))["detection_delay_s"])


def test_a_healthy_flight_is_scored_from_its_start() -> None:
    """A healthy flight has t0 = 0: its "after" columns are its whole flight, its "before" ones empty (NaN), and its
    detection delay is the time of its first false alarm on any estimated channel, each against its own threshold:
    tau_phi's estimate of 0.5 N m from 0.5 s crosses 0.03 N m with 2 of the 20 periods (at 0.51 s); T's 0.35 N all
    along stays below T's 0.4 N."""
    spec, run = spec_and_run(family="none")
    y = np.zeros((K, 4))
    y[T < 0.5 - 1e-9, 0] = 0.3
    f_hat = np.zeros((K, 4))
    f_hat[:, 0] = 0.35
    f_hat[T >= 0.5 - 1e-9, 1] = 0.5
    row = score(spec, run, flight(y_true=y, f_hat=f_hat))
    assert row["rmse_after_z"] == pytest.approx(0.3 * math.sqrt(50 / 600)) and row["peak_z"] == pytest.approx(0.3)
    assert math.isnan(row["rmse_before_z"])
    assert row["recovery_time_s"] == pytest.approx(0.5)
    assert row["detection_delay_s"] == pytest.approx(0.51)
    assert math.isnan(row["estimation_rmse"])
    f_hat[:, 1] = 0.0
    assert math.isnan(score(spec, run, flight(f_hat=f_hat))["detection_delay_s"])


def test_saturated_periods_count_periods_with_any_rotor_clipped_either_way() -> None:
    """A period counts once whatever the number of rotors clipped in it, and whichever way (requested above the
    limit: positive; below: negative)."""
    spec, run = spec_and_run()
    saturation = np.zeros((K, 4))
    saturation[10, 0] = 1.0
    saturation[20, 3] = -0.3
    saturation[30] = [0.5, 1.0, -1.0, 0.0]
    assert score(spec, run, flight(saturation=saturation))["saturated_periods"] == 3


def test_recovery_only_for_a_survivor() -> None:
    spec, run = spec_and_run()
    assert score(spec, run, flight())["recovery_time_s"] == 0.0  # never left the band
    crashed = score(spec, run, flight(terminated="crash: hit the floor"))
    assert crashed["outcome"] == "crash" and math.isnan(crashed["recovery_time_s"])


def test_a_run_that_raised_has_an_error_row() -> None:
    """Its parameters, outcome ``error``, the exception, nothing flown and nothing saturated, NaN metrics."""
    _, run = spec_and_run()
    row = error_row(run, RuntimeError("boom"))
    assert set(METRIC_COLUMNS) <= set(row) and row["run_id"] == run.run_id
    assert row["outcome"] == "error" and row["error"] == "RuntimeError: boom"
    assert row["flown_s"] == 0.0 and row["saturated_periods"] == 0
    others = set(METRIC_COLUMNS) - {"outcome", "error", "flown_s", "saturated_periods"}
    assert all(math.isnan(row[c]) for c in others)
