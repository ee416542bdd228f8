"""Wind models and noise defaults: properties of the gust, the Dryden statistics, the factory and validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsim.physics.params import QuadParams
from quadsim.simulation.disturbances import (
    DEFAULT_SENSOR_NOISE_STD,
    FT,
    CompositeWind,
    ConstantWind,
    DrydenConfig,
    DrydenTurbulence,
    GustWind,
    WindModel,
    dryden_low_altitude,
    mean_wind_at_altitude,
    wind_force,
    wind_from_config,
)

from hypothesis_profiles import examples

DT = 0.01
P = r"disturbances\.wind"  # key path of the factory's error messages
N_LONG = 200_000  # 2000 s at 10 ms
# Short correlation times (T = L/V = 0.5, 0.5, 0.2 s) so that 2000 s holds thousands of correlation times.
STAT_CONFIG = DrydenConfig(sigma=(1.0, 0.8, 0.5), scale_length=(5.0, 5.0, 2.0), airspeed=10.0)

finite = st.floats(-20, 20, allow_nan=False)


def series(model: WindModel, n: int, *, dt: float = DT) -> np.ndarray:
    return np.array([model.velocity(k * dt) for k in range(n)])


@pytest.fixture(scope="module")
def long_series() -> tuple[DrydenTurbulence, np.ndarray]:
    model = DrydenTurbulence(STAT_CONFIG, dt=DT, seed=2026)
    return model, series(model, N_LONG)


def stationary_autocorrelation(model: DrydenTurbulence, n_lags: int) -> np.ndarray:
    """rho_i(k) of the discrete model, (n_lags, 3), from its stationary covariance (theory for the tests)."""
    ad, bd, c = model.discrete_model
    p = scipy.linalg.solve_discrete_lyapunov(ad, bd @ bd.T / model.dt)
    rows, m = [], p @ c.T
    for _ in range(n_lags):
        rows.append(np.einsum("ij,ji->i", c, m))
        m = ad @ m
    cov = np.array(rows)
    return cov / cov[0]


# ---------------------------------------------------------------------------------------------- constant and gust


@given(v=st.tuples(finite, finite, finite), ts=st.lists(st.floats(0, 1e4), min_size=1, max_size=20))
def test_constant_wind_is_constant(v: tuple[float, float, float], ts: list[float]) -> None:
    wind = ConstantWind(velocity=v)
    for t in ts:
        np.testing.assert_array_equal(wind.velocity(t), v)
    wind.velocity(0.0)[0] = 1e9  # a returned array is a copy
    np.testing.assert_array_equal(wind.velocity(0.0), v)


@settings(max_examples=examples(30))
@given(
    a=st.tuples(finite, finite, finite),
    t0=st.floats(0, 100),
    d=st.floats(0.05, 20),
)
def test_gust_peak_support_and_integral(a: tuple[float, float, float], t0: float, d: float) -> None:
    gust = GustWind(amplitude=a, onset=t0, duration=d)
    amp = np.array(a)
    np.testing.assert_allclose(gust.velocity(t0 + d / 2), amp, rtol=1e-12, atol=1e-12)
    for t in (0.0, t0 - 1e-6 * d, t0 + d * (1 + 1e-6), t0 + 2 * d, t0 + 1e3):
        if t >= 0 and (t < t0 or t > t0 + d):
            np.testing.assert_array_equal(gust.velocity(t), 0.0)
    np.testing.assert_allclose(gust.velocity(t0), 0.0, atol=1e-12)
    np.testing.assert_allclose(gust.velocity(t0 + d), 0.0, atol=1e-12 * (1 + np.abs(amp).max()))
    # inside, each component lies between 0 and A and the gust is symmetric about its middle
    for frac in np.linspace(0, 1, 11):
        w = gust.velocity(t0 + frac * d)
        assert np.all(np.abs(w) <= np.abs(amp) + 1e-12) and np.all(w * amp >= -1e-12)
        np.testing.assert_allclose(w, gust.velocity(t0 + (1 - frac) * d), atol=1e-9 * (1 + np.abs(amp).max()))
    for i in range(3):
        integral, _ = scipy.integrate.quad(lambda t, i=i: gust.velocity(t)[i], t0 - d, t0 + 2 * d, points=[t0, t0 + d])
        assert integral == pytest.approx(a[i] * d / 2, rel=1e-8, abs=1e-10)


# --------------------------------------------------------------------------------------------------------- Dryden


def test_dryden_same_seed_same_series_different_seed_differs() -> None:
    a = series(DrydenTurbulence(STAT_CONFIG, dt=DT, seed=7), 3000)
    b = series(DrydenTurbulence(STAT_CONFIG, dt=DT, seed=7), 3000)
    c = series(DrydenTurbulence(STAT_CONFIG, dt=DT, seed=8), 3000)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.abs(a - c).max(axis=0) > 0.1)
    model = DrydenTurbulence(STAT_CONFIG, dt=DT, seed=1)
    series(model, 500)
    model.reset(7)
    np.testing.assert_array_equal(series(model, 3000), a)


def test_dryden_time_grid_semantics() -> None:
    ref = series(DrydenTurbulence(STAT_CONFIG, dt=DT, seed=3), 2500)
    model = DrydenTurbulence(STAT_CONFIG, dt=DT, seed=3)
    np.testing.assert_array_equal(model.velocity(0.0), ref[0])
    np.testing.assert_array_equal(model.velocity(0.0), ref[0])  # same t, same sample
    np.testing.assert_array_equal(model.velocity(2100 * DT), ref[2100])  # a jump advances the filter, across blocks
    np.testing.assert_array_equal(model.velocity(2100 * DT + 1e-12), ref[2100])  # rounding noise on t is fine
    with pytest.raises(ValueError, match="non-decreasing"):
        model.velocity(2000 * DT)
    with pytest.raises(ValueError, match="sample grid"):
        model.velocity(2100.5 * DT)
    with pytest.raises(ValueError, match="finite"):
        model.velocity(math.nan)


def test_dryden_blocks_equal_the_state_space_recursion() -> None:
    model = DrydenTurbulence(STAT_CONFIG, dt=DT, seed=11)
    out = series(model, 2 * DrydenTurbulence._BLOCK + 10)
    ad, bd, c = model.discrete_model
    rng = np.random.default_rng(11)
    x = model._p_sqrt @ rng.standard_normal(ad.shape[0])
    ref = []
    while len(ref) < len(out):
        for n in rng.standard_normal((DrydenTurbulence._BLOCK, 3)) / math.sqrt(DT):
            ref.append(c @ x)
            x = ad @ x + bd @ n
    np.testing.assert_allclose(out, np.array(ref[: len(out)]), atol=1e-10)


def test_dryden_sample_std_matches_sigma(long_series: tuple[DrydenTurbulence, np.ndarray]) -> None:
    """Tolerance: 4 standard errors of the sample std, from the model's own autocorrelation.

    For a Gaussian stationary series, var(s^2) / sigma^4 ~ (2 / N) sum_k rho(k)^2 (k over all lags, both signs), so
    the relative standard error of s is half the square root; here it is about 1.1 % (u, v) and 0.7 % (w).
    """
    model, y = long_series
    rho = stationary_autocorrelation(model, 4000)
    rel_se = 0.5 * np.sqrt(2.0 * (2.0 * (rho**2).sum(axis=0) - 1.0) / len(y))
    rel_err = y.std(axis=0) / model.sigma - 1.0
    print(f"sigma rel. error {rel_err}, tolerance {4 * rel_se}")
    assert np.all(np.abs(rel_err) < 4 * rel_se)
    assert np.all(4 * rel_se < 0.05)  # "within a few percent"
    np.testing.assert_allclose(model.variance_correction, 1.0, atol=1e-3)


def test_dryden_longitudinal_autocorrelation_is_exponential(long_series: tuple[DrydenTurbulence, np.ndarray]) -> None:
    """r_u(tau) against exp(-V tau / L_u); tolerance 4 Bartlett standard errors of an AR(1) autocorrelation.

    With phi = exp(-dt V / L_u) and lag k: var(r_k) ~ [(1 + phi^2)(1 - phi^2k) / (1 - phi^2) - 2 k phi^2k] / N,
    about 0.012 at tau = T_u for N = 2e5.
    """
    model, y = long_series
    u = y[:, 0] - y[:, 0].mean()
    n = len(u)
    v, length = model.airspeed, model.scale_length[0]
    phi = math.exp(-DT * v / length)
    # the discrete model's own autocorrelation is exactly exponential (ZOH keeps the pole)
    rho = stationary_autocorrelation(model, 200)[:, 0]
    np.testing.assert_allclose(rho, np.exp(-v * np.arange(200) * DT / length), rtol=1e-9)
    for tau in (0.25, 0.5, 1.0):
        k = round(tau / DT)
        r = float(np.dot(u[:-k], u[k:]) / np.dot(u, u))
        se = math.sqrt(((1 + phi**2) * (1 - phi ** (2 * k)) / (1 - phi**2) - 2 * k * phi ** (2 * k)) / n)
        expected = math.exp(-v * tau / length)
        print(f"tau {tau}: r {r:.4f} vs {expected:.4f} (se {se:.4f})")
        assert abs(r - expected) < 4 * se


def test_dryden_spectrum_has_the_dryden_shape(long_series: tuple[DrydenTurbulence, np.ndarray]) -> None:
    """Welch PSD vs the one-sided analytic 2 |H(j 2 pi f)|^2: flat below the corner, f^-2 above it, every axis.

    The log-log slope is fitted over 4-12 Hz, at least 5 times the corner frequencies, where the Dryden forms
    fall as f^-2 (within 0.1 of it at 4 Hz for the second-order forms, whose zero cancels one pole).

    Low band 0.05-0.2 Hz (below the corners V / (2 pi L) = 0.32 Hz (u, v) and 0.8 Hz (w)); high band 1-5 Hz, far
    below the 50 Hz Nyquist frequency, where the zero-order hold changes the spectrum by < 1 %. The mean ratio of
    ~100 averaged segments times several bins has a few-percent scatter; tolerances 15 % (low) and 8 % (high).
    """
    model, y = long_series
    f, pxx = scipy.signal.welch(y, fs=1 / DT, nperseg=4096, axis=0)
    low = (f >= 0.05) & (f <= 0.2)
    high = (f >= 1.0) & (f <= 5.0)
    for i in range(3):
        num, den = model.continuous_filter(i)
        _, h = scipy.signal.freqs(num, den, worN=2 * np.pi * f)
        analytic = 2.0 * np.abs(h) ** 2
        ratio_low = pxx[low, i].mean() / analytic[low].mean()
        ratio_high = np.mean(pxx[high, i] / analytic[high])
        tail = (f >= 4.0) & (f <= 12.0)  # x = 2 pi f L / V >= 5 for every axis: asymptotic
        slope = np.polyfit(np.log(f[tail]), np.log(pxx[tail, i]), 1)[0]
        print(f"axis {i}: low {ratio_low:.3f} high {ratio_high:.3f} slope {slope:.3f}")
        assert ratio_low == pytest.approx(1.0, abs=0.15)
        assert ratio_high == pytest.approx(1.0, abs=0.08)
        assert slope == pytest.approx(-2.0, abs=0.15)  # Dryden: -2 for u and (because of the zero) for v, w
        # the plateau lies far above the tail
        assert pxx[low, i].mean() / pxx[tail, i].mean() > 10


def test_dryden_direction_rotates_the_horizontal_components() -> None:
    a = series(DrydenTurbulence(STAT_CONFIG, dt=DT, seed=5), 500)
    rotated = DrydenConfig(
        sigma=STAT_CONFIG.sigma, scale_length=STAT_CONFIG.scale_length, airspeed=10.0, direction=math.pi / 2
    )
    b = series(DrydenTurbulence(rotated, dt=DT, seed=5), 500)
    np.testing.assert_allclose(b[:, 0], -a[:, 1], atol=1e-12)
    np.testing.assert_allclose(b[:, 1], a[:, 0], atol=1e-12)
    np.testing.assert_allclose(b[:, 2], a[:, 2], atol=1e-12)


def test_low_altitude_parameters_follow_mil_f_8785c() -> None:
    # h = 1000 ft: isotropic, L = h, sigma_u = sigma_v = sigma_w = 0.1 W20
    sigma, length = dryden_low_altitude(wind_speed_6m=10.0, altitude=1000 * FT)
    np.testing.assert_allclose(sigma, 1.0, rtol=1e-12)
    np.testing.assert_allclose(length, 1000 * FT, rtol=1e-12)
    # h = 10 m, formulas in feet
    h_ft = 10.0 / FT
    base = 0.177 + 0.000823 * h_ft
    sigma, length = dryden_low_altitude(wind_speed_6m=5.0, altitude=10.0)
    np.testing.assert_allclose(sigma, [0.5 / base**0.4, 0.5 / base**0.4, 0.5], rtol=1e-12)
    np.testing.assert_allclose(length, [h_ft / base**1.2 * FT, h_ft / base**1.2 * FT, 10.0], rtol=1e-12)
    assert sigma[0] > sigma[2] and length[0] > length[2]  # near the ground: more horizontal, longer scales
    # below 10 ft the 10 ft values are used
    np.testing.assert_array_equal(
        dryden_low_altitude(wind_speed_6m=5.0, altitude=1.0)[1],
        dryden_low_altitude(wind_speed_6m=5.0, altitude=10 * FT)[1],
    )
    # the log profile gives W20 at 20 ft
    assert mean_wind_at_altitude(5.0, 20 * FT) == pytest.approx(5.0)
    cfg = DrydenConfig(wind_speed_6m=5.0, altitude=10.0)
    assert cfg.speed == pytest.approx(mean_wind_at_altitude(5.0, 10.0)) and cfg.speed > 5.0
    assert DrydenConfig(wind_speed_6m=0.5, altitude=10.0).speed == 1.0  # V_min floor
    assert DrydenConfig(wind_speed_6m=5.0, altitude=10.0, airspeed=12.0).speed == 12.0
    np.testing.assert_allclose(cfg.intensities, dryden_low_altitude(wind_speed_6m=5.0, altitude=10.0)[0])


# ------------------------------------------------------------------------------------------- composite and force


def test_composite_is_the_sum() -> None:
    parts = (
        ConstantWind(velocity=(2.0, -1.0, 0.0)),
        GustWind(amplitude=(3.0, 0.0, 1.0), onset=1.0, duration=2.0),
        DrydenTurbulence(DrydenConfig(wind_speed_6m=5.0, altitude=10.0), dt=DT),
    )
    comp = CompositeWind(*parts)
    comp.reset(42)
    for k in range(400):
        t = k * DT
        np.testing.assert_allclose(comp.velocity(t), sum(m.velocity(t) for m in parts), atol=1e-14)
    comp.reset(42)
    first = series(comp, 400)
    comp.reset(42)
    np.testing.assert_array_equal(series(comp, 400), first)
    seq = np.random.SeedSequence(9)
    comp.reset(seq)
    again = series(comp, 300)
    comp.reset(seq)  # resetting twice with the same SeedSequence object gives the same draws
    np.testing.assert_array_equal(series(comp, 300), again)
    with pytest.raises(ValueError, match="at least one"):
        CompositeWind()
    with pytest.raises(ValueError, match="model 1"):
        CompositeWind(parts[0], object())  # type: ignore[arg-type]


@given(w=st.tuples(finite, finite, finite))
def test_wind_force_is_a_times_w(w: tuple[float, float, float]) -> None:
    for preset in ("paper", "luukkonen"):
        p = QuadParams.preset(preset)
        np.testing.assert_allclose(wind_force(w, p), np.diag([p.Ax, p.Ay, p.Az]) @ np.array(w), rtol=1e-15)


def test_wind_force_rejects_bad_shapes(params: QuadParams) -> None:
    with pytest.raises(ValueError, match=r"wind_force\.w must be 3"):
        wind_force([1.0, 2.0], params)
    with pytest.raises(ValueError, match="finite"):
        wind_force([1.0, math.inf, 0.0], params)


# ------------------------------------------------------------------------------------------------------- factory


def test_factory_builds_each_kind() -> None:
    const = wind_from_config({"kind": "constant", "velocity": [1, 0, 0]}, dt=DT)
    assert isinstance(const, ConstantWind)
    np.testing.assert_array_equal(const.velocity(3.0), [1, 0, 0])
    gust = wind_from_config({"kind": "gust", "amplitude": [3, 0, 0], "onset": 5.0, "duration": 2.0}, dt=DT)
    assert isinstance(gust, GustWind)
    np.testing.assert_allclose(gust.velocity(6.0), [3, 0, 0])
    dry = wind_from_config({"kind": "dryden", "wind_speed_6m": 5.0, "altitude": 10.0}, dt=DT, seed=1)
    assert isinstance(dry, DrydenTurbulence) and dry.dt == DT
    np.testing.assert_array_equal(dry.config.intensities, DrydenConfig(wind_speed_6m=5.0, altitude=10.0).intensities)
    comp = wind_from_config(
        [
            {"kind": "constant", "velocity": [1, 0, 0]},
            {"kind": "gust", "amplitude": [3, 0, 0], "onset": 5.0, "duration": 2.0},
        ],
        dt=DT,
    )
    assert isinstance(comp, CompositeWind)
    np.testing.assert_allclose(comp.velocity(6.0), [4, 0, 0])
    assert isinstance(wind_from_config([{"kind": "constant", "velocity": [1, 0, 0]}], dt=DT), ConstantWind)
    assert wind_from_config(None, dt=DT) is None
    assert wind_from_config([], dt=DT) is None
    assert wind_from_config({"kind": "none"}, dt=DT) is None
    a = series(wind_from_config({"kind": "dryden", "wind_speed_6m": 5.0, "altitude": 10.0}, dt=DT, seed=3), 100)
    b = series(wind_from_config({"kind": "dryden", "wind_speed_6m": 5.0, "altitude": 10.0}, dt=DT, seed=3), 100)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("mapping", "match"),
    [
        ({"kind": "hurricane"}, P + r"\.kind: unknown kind 'hurricane'; allowed: constant, gust, dryden"),
        ({"velocity": [1, 0, 0]}, P + r"\.kind is missing; allowed: constant"),
        ({"kind": "constant", "velocity": [1, 0, 0], "speed": 3}, P + r"\.speed: unknown key .*allowed"),
        ({"kind": "constant"}, P + r"\.velocity is missing"),
        ({"kind": "constant", "velocity": [1, 0]}, P + r"\.velocity must be 3 real numbers"),
        ({"kind": "gust", "amplitude": [1, 0, 0], "onset": 1.0, "duration": -2.0}, P + r"\.duration must be > 0"),
        ({"kind": "gust", "amplitude": [1, 0, 0], "onset": -1.0, "duration": 2.0}, P + r"\.onset must be >= 0"),
        ({"kind": "dryden", "wind_speed_6m": -5.0, "altitude": 10.0}, P + r"\.wind_speed_6m must be >= 0"),
        ({"kind": "dryden", "wind_speed_6m": 5.0}, P + r": DrydenConfig needs wind_speed_6m and altitude"),
        ({"kind": "dryden", "wind_speed_6m": 5.0, "altitude": 500.0}, P + r"\.altitude must be in"),
        ({"kind": "dryden", "wind_speed_6m": 5.0, "altitude": 10.0, "gain": 2}, P + r"\.gain: unknown key"),
        (
            [{"kind": "constant", "velocity": [1, 0, 0]}, {"kind": "gust", "amplitude": [1, 0, 0], "onset": 1.0}],
            P + r"\[1\]\.duration is missing",
        ),
        ([{"kind": "constant", "velocity": [1, 0, 0]}, 3], P + r"\[1\] must be a table"),
        ("constant", P + r" must be a table or a list"),
    ],
)
def test_factory_rejects_bad_input_naming_the_path(mapping: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        wind_from_config(mapping, dt=DT)  # type: ignore[arg-type]


def test_factory_validates_dt() -> None:
    with pytest.raises(ValueError, match="dt must be > 0"):
        wind_from_config({"kind": "none"}, dt=0.0)


# ---------------------------------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: ConstantWind(velocity=(1.0, math.nan, 0.0)), r"ConstantWind\.velocity must be finite"),
        (lambda: ConstantWind(velocity=np.zeros((3, 1))), r"ConstantWind\.velocity must be 3 real numbers"),
        (lambda: GustWind(amplitude=(1, 0, 0), onset=0.0, duration=0.0), r"GustWind\.duration must be > 0"),
        (lambda: GustWind(amplitude=(1, 0, 0), onset=math.inf, duration=1.0), r"GustWind\.onset must be finite"),
        (lambda: GustWind(amplitude=(1, 0), onset=0.0, duration=1.0), r"GustWind\.amplitude must be 3"),
        (lambda: DrydenConfig(sigma=(1, -1, 1), scale_length=(1, 1, 1)), r"DrydenConfig\.sigma must be >= 0"),
        (lambda: DrydenConfig(sigma=(1, 1, 1), scale_length=(1, 0, 1)), r"DrydenConfig\.scale_length must be > 0"),
        (lambda: DrydenConfig(wind_speed_6m=5.0, altitude=0.0), r"DrydenConfig\.altitude must be > 0"),
        (lambda: DrydenConfig(wind_speed_6m=5.0, altitude=10.0, v_min=0.0), r"DrydenConfig\.v_min must be > 0"),
        (lambda: DrydenConfig(wind_speed_6m=5.0, altitude=10.0, airspeed=-1.0), r"DrydenConfig\.airspeed must be > 0"),
        (lambda: DrydenConfig(wind_speed_6m=True, altitude=10.0), r"DrydenConfig\.wind_speed_6m must be a real"),
        (lambda: DrydenConfig(sigma=(1, 1, 1)), r"needs wind_speed_6m and altitude to derive scale_length"),
        (lambda: DrydenTurbulence(STAT_CONFIG, dt=0.0), r"DrydenTurbulence\.dt must be > 0"),
        (lambda: DrydenTurbulence(STAT_CONFIG, dt=math.nan), r"DrydenTurbulence\.dt must be finite"),
        (lambda: DrydenTurbulence(STAT_CONFIG, dt=0.11), r"DrydenTurbulence\.dt must be <= half the shortest"),
        (lambda: DrydenTurbulence({"sigma": 1}, dt=DT), r"DrydenTurbulence\.config must be a DrydenConfig"),
    ],
)
def test_invalid_parameters_raise(build, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        build()


def test_every_model_satisfies_the_protocol() -> None:
    for model in (
        ConstantWind(velocity=(0, 0, 0)),
        GustWind(amplitude=(1, 0, 0), onset=0.0, duration=1.0),
        DrydenTurbulence(STAT_CONFIG, dt=DT),
    ):
        assert isinstance(model, WindModel)
        assert model.velocity(0.0).shape == (3,)


def test_default_sensor_noise_levels_are_in_the_documented_ranges() -> None:
    z, phi, theta, psi = DEFAULT_SENSOR_NOISE_STD
    assert 0.02 <= z <= 0.05
    assert 0.002 <= phi <= 0.005 and phi == theta
    assert 0.005 <= psi <= 0.01
    from quadsim.simulation import SimulationConfig

    assert SimulationConfig().sensor_noise_std == (0.0, 0.0, 0.0, 0.0)  # off by default
    assert SimulationConfig(sensor_noise_std=DEFAULT_SENSOR_NOISE_STD).sensor_noise_std == DEFAULT_SENSOR_NOISE_STD
