"""Long runs: an hour of flight with faults, noise and wind (no drift, no memory growth, unit quaternions), and the
PI observer under 1e5 control periods of sensor noise (bounded estimates, no integrator wind-up)."""

from __future__ import annotations

import gc
import os

import numpy as np
import pytest
import scipy.linalg

from quadsim.agents.pi_observer import PIObserver, default_poles
from quadsim.faults import FaultSchedule, FaultSpec, preset
from quadsim.physics.model import HOVER_HEIGHT
from quadsim.physics.rotations import euler_from_quat
from quadsim.physics.validation import STEP_TOLERANCE
from quadsim.simulation import ClosedLoop, SimulationConfig
from quadsim.simulation.disturbances import DEFAULT_AUX_NOISE_STD, DEFAULT_SENSOR_NOISE_STD, wind_from_config
from quadsim.simulation.loop import _observer_design

HOUR = 360_000  # control periods of 10 ms
EVERY = 100  # sample the state once a second
#: A leak of one small array per control period (a (2, 4) float64 array is 64 bytes of data and about 112 of
#: header) grows the process by 360 000 x 176 B = 63 MB over the hour; the allowance is a quarter of that.
RSS_ALLOWANCE = 16 * 2**20


def rss_bytes() -> int:
    """Resident set size of this process (Linux /proc)."""
    with open(f"/proc/{os.getpid()}/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.slow
def test_an_hour_of_flight_with_faults_noise_and_wind():
    """Two vehicles in one batch for 3600 s of simulated time: a clean one (no fault, noise or wind) must hold the
    hover keyframe to the physics tolerance all hour; a rough one (paper-1's four actuator faults, 20 % loss of
    rotor 2, the default sensor noise, a 2.2 m/s mean wind plus Dryden turbulence, position hold on a noisy
    position fix) must stay near its set-point with its fault estimates as good in the last half-hour as in the
    first. Recording is off (the loop keeps nothing) and the process does not grow; quaternions stay unit."""
    faults = FaultSchedule(
        [*preset("paper-1", time_shift=-45.0).faults,
         FaultSpec(target="rotor2", kind="loss_of_effectiveness", onset=10.0, effectiveness=0.8)]
    )  # fmt: skip
    wind = [{"kind": "constant", "velocity": [2.0, 1.0, 0.0]},
            {"kind": "dryden", "wind_speed_6m": 3.0, "altitude": HOVER_HEIGHT}]  # fmt: skip
    rough = SimulationConfig(
        duration=3600.0, faults=faults, sensor_noise_std=DEFAULT_SENSOR_NOISE_STD, seed=3,
        wind=wind_from_config(wind, dt=0.01), sensors=("z", "phi", "theta", "psi", "x", "y"),
        aux_noise_std=DEFAULT_AUX_NOISE_STD, hold_position=(0.0, 0.0),
    )  # fmt: skip
    loop = ClosedLoop([SimulationConfig(duration=3600.0), rough], nthread=1)
    reference = np.array([HOVER_HEIGHT, 0.0, 0.0, 0.0])
    qpos, f_hat, f_true = [], [], []
    for k in range(HOUR):
        if k % EVERY:
            loop.step(reference, keep=())
            continue
        qpos.append(loop.plant.qpos[:, :7].copy())
        record = loop.step(reference, keep=("f_hat", "f_actuator"))
        f_hat.append(record["f_hat"][:, :4])
        f_true.append(record["f_actuator"])
        if k == HOUR // 10:  # after the start-up allocations (observer designs, noise blocks, wind blocks)
            gc.collect()
            rss_start = rss_bytes()
    gc.collect()
    grown = rss_bytes() - rss_start
    assert loop.terminated.tolist() == [None, None]
    assert loop.k.tolist() == [HOUR, HOUR]
    qpos, f_hat, f_true = np.array(qpos), np.array(f_hat), np.array(f_true)

    quat = qpos[:, :, 3:7]
    assert np.max(np.abs(np.linalg.norm(quat, axis=-1) - 1.0)) <= 1e-12
    # the clean vehicle: the hover keyframe, to the physics step's tolerance, for the whole hour
    clean = qpos[:, 0]
    assert np.max(np.abs(clean[:, :3] - [0.0, 0.0, HOVER_HEIGHT])) <= STEP_TOLERANCE
    assert np.max(np.abs(euler_from_quat(clean[:, 3:7]))) <= STEP_TOLERANCE
    # the rough vehicle, after the faults' transients (60 s): near its set-point, the position held against the
    # wind (without the hold the 2.2 m/s mean wind carries it 5 m in about 3 s), no crash or flip (asserted above),
    # and no drift: the last half-hour's RMS offsets are those of the first (within 1.5: the horizontal position
    # wanders with the turbulence, correlated over many seconds; a linear drift makes the ratio >= 2)
    settled = slice(60, None)
    rough_q = qpos[settled, 1]
    assert np.max(np.abs(rough_q[:, :2])) <= 5.0
    assert np.max(np.abs(rough_q[:, 2] - HOVER_HEIGHT)) <= 0.3
    offsets = np.column_stack([rough_q[:, :3] - [0.0, 0.0, HOVER_HEIGHT], euler_from_quat(rough_q[:, 3:7])])
    first, last = np.array_split(offsets, 2)
    rms_first, rms_last = np.sqrt(np.mean(first**2, axis=0)), np.sqrt(np.mean(last**2, axis=0))
    assert np.all(rms_last <= 1.5 * rms_first), (rms_first, rms_last)  # a drift doubles it; slow wander: 1.5
    # no wind-up: the estimation error of the last half-hour has the mean and spread of the first (samples a
    # second apart; 6 standard errors of a two-sample difference, for correlated samples)
    error = (f_hat - f_true)[settled, 1]
    first, last = np.array_split(error, 2)
    standard_error = np.sqrt(first.var(axis=0) / len(first) + last.var(axis=0) / len(last))
    assert np.all(np.abs(last.mean(axis=0) - first.mean(axis=0)) <= 6 * standard_error), (first.mean(0), last.mean(0))
    assert np.all(last.std(axis=0) <= 1.25 * first.std(axis=0)), (first.std(0), last.std(0))
    assert grown <= RSS_ALLOWANCE, f"the process grew by {grown / 2**20:.1f} MB over the hour"


# ---------------------------------------------------------------------- the observer under sensor noise
PERIODS = 100_000
VEHICLES = 16


def paper_design():
    """The loop's default design: the paper's 8-state model, the four actuator channels, pole placement."""
    from quadsim.faults import Channel
    from quadsim.physics.params import QuadParams

    act = (Channel.T, Channel.TAU_PHI, Channel.TAU_THETA, Channel.TAU_PSI)
    return _observer_design(QuadParams.preset("paper"), 0.01, act, ())


def test_default_observer_poles_are_pinned():
    """The default design places 12 distinct real poles evenly on [0.50, 0.75] (8 states + 4 fault channels)."""
    np.testing.assert_array_equal(default_poles(12), np.linspace(0.50, 0.75, 12))
    design = paper_design()
    assert design.method == "place"
    poles = design.poles
    np.testing.assert_allclose(np.sort(poles.real), np.linspace(0.50, 0.75, 12), atol=1e-8)
    np.testing.assert_allclose(poles.imag, 0.0, atol=1e-8)


def test_observer_estimates_stay_bounded_over_1e5_periods_of_sensor_noise():
    """1e5 control periods (1000 s) of the default sensor noise on a hovering vehicle, 16 vehicles side by side:
    the fault estimates' spread is the steady-state one of the error dynamics (discrete Lyapunov equation of
    Phi = A_bar - L_bar C_bar driven by L_bar v, v the noise), their mean stays zero, and the last tenth of the
    run is no wider than the first: the integral part does not wind up."""
    design = paper_design()
    observer = PIObserver(design, n=VEHICLES)
    plant = design.system.plant
    x0 = np.zeros(plant.n)
    x0[0] = HOVER_HEIGHT
    observer.reset(x0=x0)
    y0 = plant.C @ x0
    u = np.tile(plant.u_trim, (VEHICLES, 1))
    sigma = np.array(DEFAULT_SENSOR_NOISE_STD)
    rng = np.random.default_rng(0)
    f_hat = np.empty((PERIODS, VEHICLES, design.system.r))
    for k in range(PERIODS):
        y = y0 + sigma * rng.standard_normal((VEHICLES, 4))
        f_hat[k] = observer.update(u, y)[1]
    L = design.L_bar
    P = scipy.linalg.solve_discrete_lyapunov(design.error_matrix, L @ np.diag(sigma**2) @ L.T)
    expected = np.sqrt(np.diag(P)[-design.system.r :])
    steady = f_hat[1000:].reshape(-1, design.system.r)  # after the start-up transient (10 s, poles <= 0.75)
    # Sample std of ~1.6e6 correlated samples (correlation time of a few periods): within 2 % of the theory.
    np.testing.assert_allclose(steady.std(axis=0), expected, rtol=0.02)
    assert np.all(np.abs(steady.mean(axis=0)) <= 0.02 * expected)
    assert np.all(np.abs(steady).max(axis=0) <= 6.5 * expected)  # 1.6e6 Gaussian samples: max about 5.3 sigma
    tenth = PERIODS // 10
    first, last = f_hat[1000 : 1000 + tenth], f_hat[-tenth:]
    assert np.all(last.std(axis=(0, 1)) <= 1.05 * first.std(axis=(0, 1)))
    assert np.all(np.abs(last.mean(axis=(0, 1))) <= 0.05 * expected)
