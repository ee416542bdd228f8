"""Per-run metrics of quadsim.simulation.metrics on hand-made rollouts, where the right answer is known."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from quadsim.simulation import metrics


def rollout(error: np.ndarray, f_hat: np.ndarray | None = None, dt: float = 0.01):
    """A rollout whose tracking error is ``error`` (K, 4) around a zero reference."""
    k = len(error)
    return SimpleNamespace(
        t=np.arange(k) * dt, reference=np.zeros((k, 4)), y_true=np.asarray(error, dtype=float),
        f_hat=np.zeros((k, 1)) if f_hat is None else np.asarray(f_hat, dtype=float).reshape(k, -1),
        f_true=np.zeros((k, 1)),
    )  # fmt: skip


@pytest.mark.parametrize(
    ("reason", "name"),
    [
        (None, "survived"),
        ("crash: hit the floor", "crash"),
        ("flip: body z points down", "flip"),
        ("fly-away: more than 50 m from the start", "fly_away"),
        ("non-finite state", "non_finite"),
    ],
)
def test_outcome_of_each_termination(reason, name) -> None:
    assert metrics.outcome(reason) == name


def test_outcome_rejects_an_unknown_reason() -> None:
    with pytest.raises(ValueError, match="unknown termination reason"):
        metrics.outcome("exploded")


def test_recovery_time_peak_and_never_left() -> None:
    error = np.zeros((500, 4))
    error[100:180, 1] = 0.2  # outside a 0.05 band from t = 1.0 to 1.79 s
    ro = rollout(error)
    band = np.array([0.1, 0.05, 0.05, 0.05])
    assert metrics.recovery_time(ro, 1.0, band) == pytest.approx(0.8)
    assert metrics.recovery_time(ro, 2.0, band) == 0.0  # never left it after 2 s
    assert metrics.peak_deviation(ro, 1.0)[1] == pytest.approx(0.2)
    error[-1, 3] = 1.0  # outside at the end: not recovered
    assert math.isnan(metrics.recovery_time(rollout(error), 1.0, band))


def test_detection_delay_uses_the_trailing_mean() -> None:
    k = 400
    f = np.zeros(k)
    f[::7] = 0.5  # spikes above the threshold, whose trailing mean stays below it
    f[200:] += 0.1  # a step at t = 2.0 s
    ro = rollout(np.zeros((k, 4)), f)
    # each period alone: the first spike at or after 0.5 s (period 56) is a detection
    assert metrics.detection_delay(ro, 0.5, [0], np.array([0.2])) == pytest.approx(0.06)
    # the 0.2-s mean of the spikes is 0.05 to 0.075; with the step it reaches 0.15 within its first window
    delay = metrics.detection_delay(ro, 1.0, [0], np.array([0.15]), window=0.2)
    assert 1.0 < delay <= 1.2
    assert math.isnan(metrics.detection_delay(ro, 1.0, [0], np.array([0.3]), window=0.2))
    # no full window at the very start: a spike at t = 0 is not a detection
    early = np.zeros(k)
    early[0] = 3.0  # alone above 0.2, and its full-window mean (0.15) below it
    assert math.isnan(metrics.detection_delay(rollout(np.zeros((k, 4)), early), 0.0, [0], np.array([0.2]), 0.2))


def test_estimation_rmse_over_the_window() -> None:
    ro = rollout(np.zeros((300, 4)), np.full(300, 0.3))
    ro.f_true[:] = 0.2
    assert metrics.estimation_rmse(ro, 0, 1.0, 2.0) == pytest.approx(0.1)
    assert math.isnan(metrics.estimation_rmse(ro, 0, 5.0))
