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


# ---------------------------------------------------------------------- windows and edges of each metric
def test_tracking_error_is_output_minus_set_point_on_the_four_tracked_outputs() -> None:
    """e = y_true - r on [z, phi, theta, psi], whatever the set-point, each angle wrapped (phi and theta as psi);
    a rollout with the extended output (+ x, y, z_baro, psi_mag: 8 columns) is scored on its first four."""
    k = 50
    ro = rollout(np.zeros((k, 4)))
    ro.reference = np.tile([1.0, 0.1, -0.2, 3.0], (k, 1))
    ro.y_true = np.hstack([np.tile([1.5, 0.1 + 2 * np.pi, -0.2 - 2 * np.pi + 0.05, 3.0], (k, 1)), np.full((k, 4), 9.0)])
    np.testing.assert_allclose(metrics.tracking_error(ro), np.tile([0.5, 0.0, 0.05, 0.0], (k, 1)), atol=1e-12)
    np.testing.assert_allclose(metrics.peak_deviation(ro), [0.5, 0.0, 0.05, 0.0], atol=1e-12)


def test_rmse_windows_are_half_open() -> None:
    """tracking_rmse and estimation_rmse are over t0 <= t < t1: a sample at t1 or before t0 is not in them."""
    error = np.zeros((300, 4))
    error[:100, 0] = 5.0  # before t0 = 1 s
    error[100:200, 0] = 0.2  # [1, 2 s)
    error[200:, 0] = 3.0  # from t1 = 2 s
    ro = rollout(error, f_hat=error[:, 0])
    assert metrics.tracking_rmse(ro, 1.0, 2.0)[0] == pytest.approx(0.2)
    assert metrics.estimation_rmse(ro, 0, 1.0, 2.0) == pytest.approx(0.2)
    error[200, 0] = 0.2  # the sample at t1 = 2 s alone
    error[201:, 0] = 0.0
    assert metrics.tracking_rmse(rollout(error), 1.0, 2.0)[0] == pytest.approx(0.2)
    assert metrics.tracking_rmse(rollout(error), 1.0)[0] == pytest.approx(0.2 * math.sqrt(101 / 200))
    assert metrics.tracking_rmse(rollout(error), 3.5).shape == (4,)
    assert np.isnan(metrics.tracking_rmse(rollout(error), 3.5)).all()  # after the flight: nothing to average
    at_t0 = np.zeros(300)
    at_t0[100] = 1.0  # the sample at t0 = 1 s alone: 1 of the 100 samples of [1, 2 s)
    ro = rollout(np.tile(at_t0[:, None], (1, 4)), f_hat=at_t0)
    assert metrics.estimation_rmse(ro, 0, 1.0, 2.0) == pytest.approx(0.1)
    assert metrics.tracking_rmse(ro, 1.0, 2.0)[0] == pytest.approx(0.1)


def test_peak_deviation_counts_from_t0_on() -> None:
    """max |e| over t >= t0: a larger error before t0 is not in it, the sample at t0 and every later one are."""
    error = np.zeros((300, 4))
    error[50, 1] = 0.9  # before t0 = 1 s
    error[100, 2] = 0.3  # at t0
    error[250, 1] = -0.4  # later
    ro = rollout(error)
    np.testing.assert_allclose(metrics.peak_deviation(ro, 1.0), [0.0, 0.4, 0.3, 0.0])
    peak = metrics.peak_deviation(ro, 3.0)  # after the flight
    assert peak.shape == (4,) and np.isnan(peak).all()


def test_the_recovery_band_is_inclusive() -> None:
    """|e_i| <= band_i is in the band: an error exactly at the band's edge (binary-exact values) has not left it."""
    band = np.array([0.125, 0.0625, 0.0625, 0.0625])
    error = np.zeros((500, 4))
    error[100:300, 0] = 0.125
    error[150:200, 2] = -0.0625
    assert metrics.recovery_time(rollout(error), 1.0, band) == 0.0
    error[150, 2] = -0.0625 - 2**-20  # just outside, at 1.5 s: back in from 1.51 s
    assert metrics.recovery_time(rollout(error), 1.0, band) == pytest.approx(0.51)


def test_recovery_with_no_hold_and_short_rollouts() -> None:
    """hold = 0: recovered at the last sample if only that one is in the band, not if the last sample is outside.
    A rollout of one sample (no period known) is recovered only with hold = 0; hold is keyword-only."""
    band = np.array([0.1, 0.05, 0.05, 0.05])
    error = np.zeros((300, 4))
    error[100:299, 1] = 0.2
    assert metrics.recovery_time(rollout(error), 1.0, band, hold=0.0) == pytest.approx(1.99)
    error[299, 1] = 0.2  # outside to the end
    assert math.isnan(metrics.recovery_time(rollout(error), 1.0, band, hold=0.0))
    one = rollout(np.zeros((1, 4)))
    assert math.isnan(metrics.recovery_time(one, 0.0, band))
    assert metrics.recovery_time(one, 0.0, band, hold=0.0) == 0.0
    with pytest.raises(TypeError):
        metrics.recovery_time(rollout(error), 1.0, band, 0.5)


def test_detection_from_t0_itself_and_the_first_full_window() -> None:
    """An estimate above its threshold at t0 itself is detected at once (delay 0); a spike in the very first period
    counts in the first full window (periods 0..19 of a 0.2-s window at 10 ms: 5 / 20 = 0.25 > 0.2, at 0.19 s);
    a flight shorter than the window never fills one: no detection."""
    k = 400
    f = np.zeros(k)
    f[100:] = 1.0
    ro = rollout(np.zeros((k, 4)), f)
    assert metrics.detection_delay(ro, 1.0, [0], np.array([0.5])) == 0.0
    early = np.zeros(k)
    early[0] = 5.0
    assert metrics.detection_delay(rollout(np.zeros((k, 4)), early), 0.0, [0], np.array([0.2]), 0.2) == (
        pytest.approx(0.19)
    )
    short = rollout(np.zeros((2, 4)), np.array([5.0, 5.0]))
    assert math.isnan(metrics.detection_delay(short, 0.0, [0], np.array([0.2]), 0.2))
    assert metrics.detection_delay(short, 0.0, [0], np.array([0.2])) == 0.0  # each period alone
    # a flight that ended in its first period (a crash at once) is scored too, its period unknown
    one = rollout(np.zeros((1, 4)), np.array([5.0]))
    assert metrics.detection_delay(one, 0.0, [0], np.array([0.2])) == 0.0
    assert math.isnan(metrics.detection_delay(one, 0.0, [0], np.array([6.0])))


# ---------------------------------------------------------------------- summarize (the summary of `quadsim run`)
def summary_rollout(y_true: np.ndarray, f_true: np.ndarray, f_hat: np.ndarray, saturation: np.ndarray, **kw):
    """A Rollout (the real class) of hand-made signals; the signals summarize does not read are empty."""
    from quadsim.simulation import Rollout

    k = len(y_true)
    empty = {
        name: np.zeros((0, 4))
        for name in ("position", "quat", "euler", "velocity", "body_rates", "y_meas", "y_control", "u_cmd", "u",
                     "u_applied", "thrusts", "f_actuator", "f_sensor", "wind")
    }  # fmt: skip
    return Rollout(t=np.arange(k) * 0.01, reference=np.zeros((k, 4)), y_true=y_true, saturation=saturation,
                   f_true=f_true, f_hat=f_hat, channels=("T", "tau_phi"), meta={}, **empty, **kw)  # fmt: skip


def test_summary_of_a_two_fault_flight() -> None:
    """10 s, T biased from 1 s and tau_phi from 2 s: "before" is [0, 1 s) (the first onset), "after" from the last
    onset + SETTLE (7 s), "all" the whole flight; the final estimation numbers are the last sample's; T's estimate
    converges 0.5 s after its onset, tau_phi's never (null); a period with any rotor clipped, either way, counts
    once; flown_s is the last sample's time."""
    from quadsim.faults import FaultSchedule, FaultSpec

    k = 1000
    t = np.arange(k) * 0.01
    y = np.zeros((k, 4))
    y[t < 1.0 - 1e-9, 1] = 0.2  # phi before the first onset
    y[(t >= 6.0 - 1e-9) & (t < 7.0 - 1e-9), 0] = 0.4  # z between first + SETTLE and last + SETTLE
    y[t >= 8.0 - 1e-9, 2] = 0.1  # theta from 8 s
    f_true, f_hat = np.zeros((k, 2)), np.zeros((k, 2))
    f_true[t >= 1.0 - 1e-9, 0] = 1.0
    f_hat[t >= 1.5 - 1e-9, 0] = 1.0
    f_true[t >= 2.0 - 1e-9, 1] = 0.2
    f_true[-1, 1] = 0.25
    f_hat[:, 1] = np.linspace(0.0, 0.1, k)  # far from tau_phi's fault to the end
    saturation = np.zeros((k, 4))
    saturation[10, 0], saturation[20, 3], saturation[30] = 0.1, -0.1, [0.1, 0.05, -0.1, 0.2]  # 4 rotors
    schedule = FaultSchedule(
        [FaultSpec(target="T", kind="bias_gain", onset=1.0, beta=1.0),
         FaultSpec(target="tau_phi", kind="bias_gain", onset=2.0, beta=0.2)], name="two"
    )  # fmt: skip
    s = metrics.summarize(summary_rollout(y, f_true, f_hat, saturation, terminated=None), schedule)
    assert s["faults"] == "two" and s["onsets_s"] == [1.0, 2.0] and s["terminated"] is None
    assert s["flown_s"] == pytest.approx(9.99)
    assert s["rmse_before_faults"] == pytest.approx({"z": 0.0, "phi": 0.2, "theta": 0.0, "psi": 0.0})
    assert s["rmse_after_faults"] == pytest.approx({"z": 0.0, "phi": 0.0, "theta": 0.1 * math.sqrt(2 / 3), "psi": 0.0})
    assert s["rmse_all"] == pytest.approx(
        {"z": 0.4 * math.sqrt(0.1), "phi": 0.2 * math.sqrt(0.1), "theta": 0.1 * math.sqrt(0.2), "psi": 0.0}
    )
    assert s["estimation"]["T"] == {"final_true": 1.0, "final_estimate": 1.0, "final_abs_error": 0.0,
                                    "convergence_time_s": {"1": pytest.approx(0.5)}}  # fmt: skip
    phi = s["estimation"]["tau_phi"]
    assert phi["final_true"] == 0.25 and phi["final_estimate"] == pytest.approx(0.1)
    assert phi["final_abs_error"] == pytest.approx(0.15) and phi["convergence_time_s"] == {"2": None}
    assert s["saturated_periods"] == 3
    # no faults: no "after", "before" is the whole flight; a fault at 0 s leaves "before" empty (null per axis)
    healthy = metrics.summarize(summary_rollout(y, f_true, f_hat, saturation, terminated="crash: floor"),
                                FaultSchedule(()))  # fmt: skip
    assert healthy["rmse_after_faults"] is None and healthy["rmse_before_faults"] == healthy["rmse_all"]
    assert healthy["onsets_s"] == [] and healthy["terminated"] == "crash: floor"
    at_start = FaultSchedule([FaultSpec(target="T", kind="bias_gain", onset=0.0, beta=1.0)])
    assert metrics.summarize(summary_rollout(y, f_true, f_hat, saturation, terminated=None), at_start)[
        "rmse_before_faults"
    ] == dict.fromkeys(("z", "phi", "theta", "psi"))


def test_a_two_period_detection_window_already_averages_and_an_off_grid_t0_never_left_is_zero() -> None:
    """A 0.02-s window (two periods at 10 ms) averages |f_hat|: 0.3 every other period is 0.15 on average, below 0.2;
    a flight in the band all along after an onset between two samples has a recovery time of 0, not the offset of
    the next sample."""
    k = 400
    f = np.zeros(k)
    f[::2] = 0.3
    ro = rollout(np.zeros((k, 4)), f)
    assert math.isnan(metrics.detection_delay(ro, 0.5, [0], np.array([0.2]), window=0.02))
    assert metrics.detection_delay(ro, 0.5, [0], np.array([0.2])) == 0.0
    band = np.array([0.1, 0.05, 0.05, 0.05])
    assert metrics.recovery_time(rollout(np.zeros((2000, 4))), 5.005, band) == 0.0
