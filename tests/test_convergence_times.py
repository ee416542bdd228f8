"""``convergence_times``, the judge of every observer-convergence claim, on hand-built signals whose answer is known:
the time from a fault's onset until |f_hat - f| stays within ``tolerance`` |f| (|f| at the end of the window), the
last exit from the band when the estimate leaves it again, inf when it never settles, no entry for a channel
without a fault."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsim.faults import FaultSchedule, FaultSpec
from quadsim.simulation import Rollout
from quadsim.simulation.metrics import convergence_times

DT = 0.01  # s, control period of the hand-built rollouts
CHANNELS = ("T", "tau_phi", "tau_theta", "tau_psi")


def rollout_of(f_true: np.ndarray, f_hat: np.ndarray, dt: float = DT) -> Rollout:
    """A rollout of len(f_true) periods that recorded only the fault signals (the others are empty (0, ...) arrays,
    as ``simulate(..., record=...)`` leaves them)."""
    n = len(f_true)
    empty = {
        name: np.zeros((0, width))
        for name, width in (
            ("position", 3), ("quat", 4), ("euler", 3), ("velocity", 3), ("body_rates", 3), ("reference", 4),
            ("y_true", 4), ("y_meas", 4), ("y_control", 4), ("u_cmd", 4), ("u", 4), ("u_applied", 4),
            ("thrusts", 4), ("saturation", 4), ("f_actuator", 4), ("f_sensor", 4), ("wind", 3),
        )
    }  # fmt: skip
    return Rollout(t=np.arange(n) * dt, f_true=np.asarray(f_true, dtype=float), f_hat=np.asarray(f_hat, dtype=float),
                   channels=CHANNELS, terminated=None, meta={}, **empty)  # fmt: skip


def bias(channel: str, onset: float, beta: float, end: float | None = None) -> FaultSpec:
    return FaultSpec(target=channel, kind="bias_gain", onset=onset, end=end, beta=beta)


def index(t: float) -> int:
    return round(t / DT)


def test_first_order_step_response_converges_at_its_two_percent_time():
    """f = F from the onset, f_hat = F (1 - exp(-s / tau)): |f_hat - f| = F exp(-s / tau) is within 2 % of F from
    s = tau ln 50 = 0.782 s on, i.e. from the first sample at or after it (0.79 s at 10 ms); 5 %: tau ln 20."""
    n, onset, value, tau = 500, 1.0, 2.0, 0.2
    t = np.arange(n) * DT
    s = np.clip(t - onset, 0.0, None)
    f_true, f_hat = np.zeros((n, 4)), np.zeros((n, 4))
    f_true[t >= onset - 1e-9, 0] = value
    f_hat[:, 0] = np.where(t >= onset - 1e-9, value * (1 - np.exp(-s / tau)), 5.0)  # junk before the onset
    rollout = rollout_of(f_true, f_hat)
    schedule = FaultSchedule([bias("T", onset, value)])
    two_percent = math.ceil(tau * math.log(50) / DT - 1e-9) * DT
    assert two_percent == pytest.approx(0.79)
    assert convergence_times(rollout, schedule) == {("T", onset): pytest.approx(two_percent, abs=1e-9)}
    five_percent = math.ceil(tau * math.log(20) / DT - 1e-9) * DT
    assert convergence_times(rollout, schedule, tolerance=0.05)[("T", onset)] == pytest.approx(five_percent, abs=1e-9)
    # A negative fault: the band is relative to |f|.
    negative = rollout_of(-f_true, -f_hat)
    assert convergence_times(negative, FaultSchedule([bias("T", onset, -value)]))[("T", onset)] == pytest.approx(
        two_percent, abs=1e-9
    )


def test_an_estimate_exact_from_the_onset_converges_at_zero():
    n, onset = 300, 0.5
    f = np.zeros((n, 4))
    f[index(onset) :, 1] = 0.3
    assert convergence_times(rollout_of(f, f.copy()), FaultSchedule([bias("tau_phi", onset, 0.3)])) == {
        ("tau_phi", onset): 0.0
    }


def test_the_time_is_the_last_exit_from_the_band():
    """Inside the band from 0.3 s after the onset, out again for 50 ms at 2 s (10 % off), back inside: the estimate
    has converged only once it stays inside, at 2.05 s after the onset; a later excursion within the band (1.6 %)
    does not count, one past it (3 %) does."""
    n, onset, value = 600, 1.0, 1.0
    t = np.arange(n) * DT
    f_true, f_hat = np.zeros((n, 4)), np.zeros((n, 4))
    f_true[index(onset) :, 3] = value
    f_hat[index(onset) :, 3] = value
    f_hat[index(onset) : index(onset + 0.3), 3] = 0.5 * value  # converging: 50 % off for 0.3 s
    leave = (t >= onset + 2.0 - 1e-9) & (t < onset + 2.05 - 1e-9)
    f_hat[leave, 3] = 1.1 * value
    f_hat[index(onset + 4.0), 3] = 1.015625 * value  # 1 + 2^-6: inside the band, exactly
    schedule = FaultSchedule([bias("tau_psi", onset, value)])
    assert convergence_times(rollout_of(f_true, f_hat), schedule)[("tau_psi", onset)] == pytest.approx(2.05, abs=1e-9)
    f_hat[index(onset + 4.0), 3] = 1.03 * value  # past the band: the last exit is now 4.01 s
    assert convergence_times(rollout_of(f_true, f_hat), schedule)[("tau_psi", onset)] == pytest.approx(4.01, abs=1e-9)


def test_an_estimate_that_never_settles_is_inf():
    """Never within 2 %: inf; inside all along but outside at the window's last sample: still inf (not converged
    by the end of the window)."""
    n, onset, value = 400, 1.0, 0.5
    f_true = np.zeros((n, 4))
    f_true[index(onset) :, 2] = value
    schedule = FaultSchedule([bias("tau_theta", onset, value)])
    stuck = np.zeros((n, 4))
    stuck[:, 2] = 0.9 * value  # 10 % off for good
    assert convergence_times(rollout_of(f_true, stuck), schedule) == {("tau_theta", onset): math.inf}
    late = f_true.copy()
    late[-1, 2] = 1.05 * value
    assert convergence_times(rollout_of(f_true, late), schedule) == {("tau_theta", onset): math.inf}


def test_channels_without_a_fault_have_no_entry():
    """Only (channel, onset) pairs of the schedule's faults on the rollout's channels are judged: the fault-free
    channels (whatever their estimates do) and a fault on a channel the observer does not estimate (a sensor) have
    no entry; an empty schedule gives an empty dict."""
    n, onset = 300, 1.0
    f_true, f_hat = np.zeros((n, 4)), np.zeros((n, 4))
    f_true[index(onset) :, 0] = 1.0
    f_hat[index(onset) :, 0] = 1.0
    f_hat[:, 1:] = 0.4  # spurious estimates on the fault-free channels
    rollout = rollout_of(f_true, f_hat)
    schedule = FaultSchedule([bias("T", onset, 1.0), FaultSpec(target="phi", kind="bias_gain", onset=0.5, beta=0.1)])
    assert convergence_times(rollout, schedule) == {("T", onset): 0.0}
    assert convergence_times(rollout, FaultSchedule(())) == {}


def test_each_onset_is_judged_in_its_own_window_against_its_own_value():
    """T: 1 N from 1 s and 3 N from 3 s (a second fault on top); tau_phi: 0.2 N m from 2 s. T's first window ends at
    the next onset of any fault (2 s) and its band is 2 % of |f| at the end of that window (1 N); its second window
    runs from 3 s to the end, against 3 N. An estimate that reaches the first value only just before the window
    closes converges late; one still off when its window closes is inf, though it settles later."""
    n = 600
    t = np.arange(n) * DT
    f_true, f_hat = np.zeros((n, 4)), np.zeros((n, 4))
    f_true[index(1.0) :, 0] = 1.0
    f_true[index(3.0) :, 0] = 3.0
    f_true[index(2.0) :, 1] = 0.2
    f_hat[index(1.0) :, 0] = 0.5
    f_hat[index(1.8) :, 0] = 1.0  # within its first window: converged 0.8 s after its onset
    f_hat[index(3.0) :, 0] = 2.0
    f_hat[index(3.5) :, 0] = 3.0  # 0.5 s after the second onset
    f_hat[index(2.0) :, 1] = np.where(t[index(2.0) :] < 3.2 - 1e-9, 0.0, 0.2)  # settles after its window closed
    schedule = FaultSchedule([bias("T", 1.0, 1.0, end=3.0), bias("T", 3.0, 3.0), bias("tau_phi", 2.0, 0.2)])
    times = convergence_times(rollout_of(f_true, f_hat), schedule)
    assert set(times) == {("T", 1.0), ("T", 3.0), ("tau_phi", 2.0)}
    # T's first window is [1, 2): f_hat reached 1 N at 1.8 s
    assert times[("T", 1.0)] == pytest.approx(0.8, abs=1e-9)
    assert times[("T", 3.0)] == pytest.approx(0.5, abs=1e-9)
    assert times[("tau_phi", 2.0)] == math.inf  # its window [2, 3) closed before it settled


def test_smooth_averages_the_error_over_a_trailing_window():
    """A settled estimate with a 10 % spike every 10th period: each spike leaves the 2 % band, so unsmoothed the
    estimate converges only after the last spike (3.91 s); averaged over 0.1 s (10 periods) the error is 1 %: within
    the band as soon as the transient has left the trailing window."""
    n, onset, value = 500, 1.0, 1.0
    f_true, f_hat = np.zeros((n, 4)), np.zeros((n, 4))
    f_true[index(onset) :, 0] = value
    f_hat[index(onset) :, 0] = value
    f_hat[index(onset) : index(onset + 0.5), 0] = 0.0  # 100 % off for the first 0.5 s
    spikes = np.arange(index(onset + 0.5), n, 10)
    f_hat[spikes, 0] = 1.1 * value
    schedule = FaultSchedule([bias("T", onset, value)])
    rollout = rollout_of(f_true, f_hat)
    assert convergence_times(rollout, schedule)[("T", onset)] == pytest.approx(spikes[-1] * DT + DT - onset, abs=1e-9)
    assert spikes[-1] * DT + DT - onset == pytest.approx(3.91)
    smoothed = convergence_times(rollout, schedule, smooth=0.1)[("T", onset)]
    # The trailing mean over periods j-9..j holds one spike (1 %) once the 0.5 s of transient (periods 0..49 of the
    # window) have left it: from period 59, 0.59 s after the onset.
    assert smoothed == pytest.approx(0.59, abs=1e-9)


def test_the_band_is_relative_to_the_value_at_the_end_of_the_window():
    """A fault that is 2 N at first and 1 N from 2 s on (a stuck channel whose nominal value moved): the band is 2 %
    of the 1 N it ends at, not of its 2 N peak. An estimate 0.03 N off after 2.5 s is outside (3 % of 1 N) though
    within 2 % of the peak; 0.015 N off it is inside from 2.5 s."""
    n, onset = 500, 1.0
    t = np.arange(n) * DT
    f_true = np.zeros((n, 4))
    f_true[index(onset) :, 0] = np.where(t[index(onset) :] < 2.0 - 1e-9, 2.0, 1.0)
    schedule = FaultSchedule([FaultSpec(target="T", kind="stuck", onset=onset, value=2.0)])
    late = t >= 2.5 - 1e-9
    f_hat = f_true.copy()
    f_hat[index(onset) : index(2.5), 0] = 0.0
    f_hat[late, 0] = 1.03
    assert convergence_times(rollout_of(f_true, f_hat), schedule) == {("T", onset): math.inf}
    f_hat[late, 0] = 1.015
    assert convergence_times(rollout_of(f_true, f_hat), schedule) == {("T", onset): pytest.approx(1.5, abs=1e-9)}


def test_smoothing_over_two_periods_already_averages():
    """The shortest smoothing, two periods (smooth = 2 dt): a 3 % spike one period long averages to 1.5 %, inside
    the 2 % band, so the estimate converges once its transient (0.3 s, 100 % off) has left the window, at 0.31 s,
    not after its last spike (1.51 s) as unsmoothed."""
    n, onset, value = 400, 1.0, 1.0
    f_true, f_hat = np.zeros((n, 4)), np.zeros((n, 4))
    f_true[index(onset) :, 0] = value
    f_hat[index(onset + 0.3) :, 0] = value
    f_hat[[index(onset + s) for s in (0.5, 1.0, 1.5)], 0] = 1.03 * value
    schedule = FaultSchedule([bias("T", onset, value)])
    rollout = rollout_of(f_true, f_hat)
    assert convergence_times(rollout, schedule)[("T", onset)] == pytest.approx(1.51, abs=1e-9)
    assert convergence_times(rollout, schedule, smooth=2 * DT)[("T", onset)] == pytest.approx(0.31, abs=1e-9)


def test_a_window_ends_before_the_next_onset():
    """T: 1 N from 1 s, 3 N from 2 s (a second fault); the estimate follows one period late. The first window is
    [1 s, 2 s): the sample at 2 s, where the estimate still shows 1 N, belongs to the second fault (converged 0.01 s
    after its onset), not to the first (converged at once)."""
    n = 400
    f_true = np.zeros((n, 4))
    f_true[index(1.0) :, 0] = 1.0
    f_true[index(2.0) :, 0] = 3.0
    f_hat = f_true.copy()
    f_hat[index(2.0), 0] = 1.0
    schedule = FaultSchedule([bias("T", 1.0, 1.0, end=2.0), bias("T", 2.0, 3.0)])
    times = convergence_times(rollout_of(f_true, f_hat), schedule)
    assert times == {("T", 1.0): 0.0, ("T", 2.0): pytest.approx(0.01, abs=1e-9)}


def test_the_band_is_inclusive_and_a_zero_fault_needs_an_exact_estimate():
    """|f_hat - f| <= tolerance |f| is within: an error exactly at the band's edge (binary-exact: 1/16 of 1 N at a
    tolerance of 1/16) has converged. A fault that is 0 at the end of its window has a band of width 0: an exact
    estimate is within it from the onset, one off by anything is not."""
    n, onset = 300, 1.0
    f_true = np.zeros((n, 4))
    f_true[index(onset) :, 0] = 1.0
    f_hat = f_true.copy()
    f_hat[index(onset) :, 0] = 1.0625
    schedule = FaultSchedule([bias("T", onset, 1.0)])
    assert convergence_times(rollout_of(f_true, f_hat), schedule, tolerance=0.0625) == {("T", onset): 0.0}
    f_hat[-1, 0] = 1.0625 + 2**-20
    assert convergence_times(rollout_of(f_true, f_hat), schedule, tolerance=0.0625) == {("T", onset): math.inf}
    zero = np.zeros((n, 4))
    nil = FaultSchedule([bias("tau_phi", onset, 0.0)])
    assert convergence_times(rollout_of(zero, zero.copy()), nil) == {("tau_phi", onset): 0.0}
    off = zero.copy()
    off[:, 1] = 1e-6
    assert convergence_times(rollout_of(zero, off), nil) == {("tau_phi", onset): math.inf}


def test_the_band_uses_the_window_s_very_last_sample():
    """The fault doubles at the last sample of the window (1 N to 2 N): the band is 2 % of 2 N there, so an estimate
    3 % of 1 N off (0.03 N, inside 0.04 N) has converged once its 0.5-s transient is over."""
    n, onset = 300, 1.0
    f_true = np.zeros((n, 4))
    f_true[index(onset) :, 0] = 1.0
    f_true[-1, 0] = 2.0
    f_hat = f_true.copy()
    f_hat[index(onset) : -1, 0] = 1.03
    f_hat[index(onset) : index(onset + 0.5), 0] = 0.0
    times = convergence_times(rollout_of(f_true, f_hat), FaultSchedule([bias("T", onset, 1.0)]))
    assert times == {("T", onset): pytest.approx(0.5, abs=1e-9)}


def test_a_rollout_read_back_from_its_file_is_judged_the_same(tmp_path):
    """Rollout.save then Rollout.load (channel names read back from the file) gives the same convergence times."""
    n, onset = 300, 1.0
    f_true = np.zeros((n, 4))
    f_true[index(onset) :, 1] = 0.3
    f_hat = f_true.copy()
    f_hat[index(onset) : index(onset + 0.4), 1] = 0.0
    schedule = FaultSchedule([bias("tau_phi", onset, 0.3), bias("tau_psi", 1.5, 0.1)])
    rollout = rollout_of(f_true, f_hat)
    rollout.save(tmp_path / "run.npz")
    loaded = Rollout.load(tmp_path / "run.npz")
    assert convergence_times(loaded, schedule) == convergence_times(rollout, schedule)
    assert convergence_times(loaded, schedule)[("tau_phi", onset)] == pytest.approx(0.4, abs=1e-9)


def test_tolerance_and_smooth_are_keyword_only():
    f = np.zeros((10, 4))
    with pytest.raises(TypeError):
        convergence_times(rollout_of(f, f), FaultSchedule(()), 0.05)


def test_a_window_ends_at_the_next_onset_not_a_later_one():
    """Onsets at 1 s (T), 2 s (tau_phi) and 3 s (tau_psi): T's window is [1 s, 2 s), so T's estimate drifting off
    at 2.5 s (after another fault began) does not undo its convergence 0.5 s after its onset."""
    n = 400
    f_true = np.zeros((n, 4))
    f_true[index(1.0) :, 0] = 1.0
    f_hat = f_true.copy()
    f_hat[index(1.0) : index(1.5), 0] = 0.0
    f_hat[index(2.5) :, 0] = 1.1
    schedule = FaultSchedule([bias("T", 1.0, 1.0), bias("tau_phi", 2.0, 0.0), bias("tau_psi", 3.0, 0.0)])
    assert convergence_times(rollout_of(f_true, f_hat), schedule)[("T", 1.0)] == pytest.approx(0.5, abs=1e-9)
