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
    assert metrics.recovery_time(ro, 1.0, band, hold=3.2) == pytest.approx(0.8)  # in the band 3.2 s from 1.8 s
    assert math.isnan(metrics.recovery_time(ro, 1.0, band, hold=3.3))
    error[-1, 3] = 1.0  # outside at the end: not recovered
    assert math.isnan(metrics.recovery_time(rollout(error), 1.0, band))


def test_a_heading_one_turn_off_is_at_its_set_point() -> None:
    """Angle errors are wrapped to [-pi, pi): a vehicle that has turned a whole turn scores no error."""
    k = 1000
    error = np.zeros((k, 4))
    error[:, 3] = 2 * np.pi  # psi one turn off its set-point: at the set heading
    ro = rollout(error)
    band = np.array([0.1, 0.05, 0.05, 0.05])
    np.testing.assert_allclose(metrics.tracking_rmse(ro), 0.0, atol=1e-12)
    np.testing.assert_allclose(metrics.peak_deviation(ro), 0.0, atol=1e-12)
    assert metrics.recovery_time(ro, 0.0, band) == 0.0
    # pi + 0.1 off is 0.1 short of a turn: an error of pi - 0.1 the other way, never more than pi
    error[:, 3] = np.pi + 0.1
    assert metrics.peak_deviation(rollout(error))[3] == pytest.approx(np.pi - 0.1)
    assert metrics.tracking_rmse(rollout(error))[3] == pytest.approx(np.pi - 0.1)
    np.testing.assert_allclose(metrics.tracking_error(rollout(error))[:, 3], -(np.pi - 0.1))
    # z is a length, not wrapped
    error[:, 0] = 7.0
    assert metrics.peak_deviation(rollout(error))[0] == pytest.approx(7.0)


def test_recovery_needs_the_band_held_to_the_end_for_the_hold_time() -> None:
    band = np.array([0.1, 0.05, 0.05, 0.05])
    error = np.zeros((2000, 4))  # 20 s at 10 ms
    error[500:, 1] = 0.06  # phi 0.06 rad off from t = 5 s, outside the 0.05 band ...
    error[-1, 1] = 0.0  # ... but for the last sample
    assert math.isnan(metrics.recovery_time(rollout(error), 5.0, band))  # not 14.99 s
    error[1900:, 1] = 0.0  # back in the band for the last 1.00 s: recovered at 19 s
    assert metrics.recovery_time(rollout(error), 5.0, band) == pytest.approx(14.0)
    error[1900, 1] = 0.06  # in the band for the last 0.99 s only
    assert math.isnan(metrics.recovery_time(rollout(error), 5.0, band))
    assert metrics.recovery_time(rollout(error), 5.0, band, hold=0.5) == pytest.approx(14.01)
    # never out of the band after t0: 0, if the window is at least the hold time
    assert metrics.recovery_time(rollout(np.zeros((2000, 4))), 5.0, band) == 0.0
    assert math.isnan(metrics.recovery_time(rollout(np.zeros((2000, 4))), 19.5, band))
    with pytest.raises(ValueError, match="hold must be a time >= 0 s"):
        metrics.recovery_time(rollout(error), 5.0, band, hold=-1.0)


def test_detection_sees_a_zero_mean_estimate_by_its_mean_absolute_value() -> None:
    """The statistic is the trailing mean of |f_hat|: an estimate alternating +-0.05 is 0.05 on average in absolute
    value, above a 0.03 threshold, though its mean is 0."""
    k = 400
    f = np.zeros(k)
    f[100:] = 0.05 * (-1.0) ** np.arange(k - 100)  # from t = 1 s
    ro = rollout(np.zeros((k, 4)), f)
    delay = metrics.detection_delay(ro, 0.5, [0], np.array([0.03]), window=0.2)
    # the mean of |f_hat| over the 20 periods in (t - 0.2, t] first exceeds 0.03 with 13 of them nonzero
    assert delay == pytest.approx(1.12 - 0.5)
    assert math.isnan(metrics.detection_delay(ro, 0.5, [0], np.array([0.06]), window=0.2))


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
