r"""Wind and sensor-noise disturbances: constant wind, the "1 - cos" gust, Dryden turbulence, noise levels.

Every wind model returns the wind VELOCITY w(t) (m/s, world frame, z up). The translational drag of the model is
-A zeta_dot (eqs 24-25, A = diag(Ax, Ay, Az) in kg/s); relative to moving air it becomes -A (zeta_dot - w), so
the wind enters the plant as the extra world-frame force :func:`wind_force` = A w (N), applied once per control
period (e.g. through MuJoCo's ``xfrc_applied``).

Models (all share the :class:`WindModel` protocol, ``reset(seed)`` and ``velocity(t)``):

:class:`ConstantWind`
    w(t) = w0.
:class:`GustWind`
    the standard discrete "1 - cos" gust (MIL-F-8785C, MIL-HDBK-1797):
    w(t) = A/2 (1 - cos(2 pi (t - t0)/d)) for t0 <= t <= t0 + d, 0 elsewhere.
:class:`DrydenTurbulence`
    Dryden turbulence, low-altitude model of MIL-F-8785C / MIL-HDBK-1797, as seeded discrete state-space filters.
:class:`CompositeWind`
    the sum of several models (e.g. mean wind + gust + turbulence).

:func:`wind_from_config` builds any of them from the plain mappings of a scenario file's ``[disturbances]``.
:data:`DEFAULT_SENSOR_NOISE_STD` gives realistic measurement-noise levels for y = [z, phi, theta, psi]; the
simulation loop keeps noise off unless a scenario asks for it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import scipy.linalg
import scipy.signal

from quadsim.physics.params import QuadParams

__all__ = [
    "DEFAULT_AUX_NOISE_STD",
    "DEFAULT_SENSOR_NOISE_STD",
    "FT",
    "WIND_KINDS",
    "CompositeWind",
    "ConstantWind",
    "DrydenConfig",
    "DrydenTurbulence",
    "GustWind",
    "WindBatch",
    "WindModel",
    "dryden_low_altitude",
    "mean_wind_at_altitude",
    "wind_force",
    "wind_from_config",
    "wind_series",
]

FT = 0.3048
"""One foot in metres (the MIL specifications are written in feet and knots)."""

DEFAULT_SENSOR_NOISE_STD: tuple[float, float, float, float] = (0.03, 0.003, 0.003, 0.008)
r"""Standard deviations of white measurement noise on y = [z (m), phi, theta, psi (rad)].

These are levels of the *estimated* outputs a small quadcopter's flight controller feeds its attitude and
altitude loops (after sensor fusion), not raw sensor noise:

z = 0.03 m
    A MEMS barometer of the MS5611 class resolves about 10 cm of altitude at its highest oversampling (its
    datasheet: "altitude resolution of 10 cm"); fused with the accelerometer in the usual altitude EKF or
    complementary filter, the hover altitude estimate is smoother, a few centimetres. 0.03 m sits in the
    0.02-0.05 m range of such estimates (a downward ToF/lidar range finder is similar or better at low height).
phi, theta = 0.003 rad (0.17 deg)
    An MPU-6000-class IMU (rate noise density about 0.005 deg/s/sqrt(Hz), accelerometer about 400 ug/sqrt(Hz))
    with a complementary/EKF attitude estimator: the accelerometer-derived tilt noise over a ~1 Hz crossover is
    400e-6 g * sqrt(1.57 Hz) ~ 5e-4 rad, but rotor vibration dominates in flight; our engineering estimate of
    the hover roll/pitch estimate jitter is 0.1-0.3 deg (0.002-0.005 rad), and 0.003 rad is the middle of it.
psi = 0.008 rad (0.46 deg)
    Yaw is observed through the magnetometer (or GNSS heading), which is noisier and disturbed by motor currents,
    so its estimate is a few times noisier than roll/pitch; our engineering estimate is 0.3-0.6 deg
    (0.005-0.01 rad), hence 0.008 rad.

Noise is OFF by default in the loop (``SimulationConfig.sensor_noise_std`` is zero); pass this tuple to turn it on.
"""

DEFAULT_AUX_NOISE_STD: tuple[float, float, float, float] = (0.02, 0.02, 0.1, 0.01)
r"""Standard deviations of white noise on the optional sensors [x, y (m), z_baro (m), psi_mag (rad)]
(``SimulationConfig.aux_noise_std``).

x, y = 0.02 m
    A horizontal position fix of the RTK-GNSS class (1-2 cm horizontal), or motion capture (below 1 mm) indoors;
    plain GNSS (1-3 m) is far worse, and too coarse for the tilt-from-drift estimate of the full model.
z_baro = 0.1 m
    The raw barometer as an independent altitude source (MS5611 class: 10 cm resolution), not fused.
psi_mag = 0.01 rad
    A calibrated magnetometer's heading, raw (about 0.5 deg), an independent source beside the gyro-integrated
    heading of psi.
"""

_FT_PER_M = 1.0 / FT
_H_MIN_FT = 10.0  # MIL-F-8785C low-altitude model: 10 ft <= h <= 1000 ft
_H_MAX_FT = 1000.0
_Z0_FT = 0.15  # surface roughness of the logarithmic mean-wind profile (MIL-F-8785C, flight phase C)


# --------------------------------------------------------------------------------------------------------------
# validation helpers


def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def _positive(name: str, value: Any, unit: str) -> float:
    value = _finite(name, value)
    if value <= 0:
        raise ValueError(f"{name} must be > 0 ({unit}), got {value!r}")
    return value


def _nonneg(name: str, value: Any, unit: str) -> float:
    value = _finite(name, value)
    if value < 0:
        raise ValueError(f"{name} must be >= 0 ({unit}), got {value!r}")
    return value


def _vec3(name: str, value: Any, unit: str, *, nonneg: bool = False, positive: bool = False) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 real numbers ({unit}), got {value!r}") from None
    if arr.shape != (3,):
        raise ValueError(f"{name} must be 3 real numbers ({unit}), got shape {arr.shape}: {value!r}")
    if isinstance(value, (list, tuple)) and any(isinstance(v, bool) for v in value):
        raise ValueError(f"{name} must be 3 real numbers ({unit}), got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite ({unit}), got {value!r}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 per component ({unit}), got {value!r}")
    if nonneg and np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0 per component ({unit}), got {value!r}")
    arr.setflags(write=False)
    return arr


def _time(t: Any) -> float:
    return _finite("t", t)


# --------------------------------------------------------------------------------------------------------------
# protocol and simple models


@runtime_checkable
class WindModel(Protocol):
    """A wind field sampled along the vehicle's flight.

    ``reset(seed)`` restarts the model (stochastic models redraw their random stream from ``seed``; ``None``
    draws fresh OS entropy). ``velocity(t)`` returns the wind velocity w(t) (m/s, world frame, z up) as a new
    array of shape (3,). The loop calls it once per control period with non-decreasing t.
    """

    def reset(self, seed: int | np.random.SeedSequence | None = None) -> None:
        """Restart the model; stochastic models reseed from ``seed``."""
        ...

    def velocity(self, t: float) -> np.ndarray:
        """Wind velocity at time ``t`` (s): shape (3,), m/s, world frame."""
        ...


def wind_series(model: WindModel, times: np.ndarray) -> np.ndarray:
    """w at each of the non-decreasing ``times`` (s), (len(times), 3) m/s: ``model.velocities(times)`` where the
    model has it (every quadsim model, vectorised), else ``velocity(t)`` one time at a time."""
    if hasattr(model, "velocities"):
        return model.velocities(times)
    return np.array([model.velocity(float(t)) for t in times]).reshape(len(times), 3)


class ConstantWind:
    """Constant wind w(t) = ``velocity`` (m/s, world frame, z up).

    Parameters
    ----------
    velocity
        (vx, vy, vz) in m/s; finite. Kept as the read-only array ``velocity_vector``.
    """

    def __init__(self, *, velocity: Sequence[float] | np.ndarray) -> None:
        self.velocity_vector = _vec3("ConstantWind.velocity", velocity, "m/s")

    def reset(self, seed: int | np.random.SeedSequence | None = None) -> None:
        """Deterministic: nothing to reset."""

    def velocity(self, t: float) -> np.ndarray:
        """w(t) = w0 (m/s)."""
        _time(t)
        return self.velocity_vector.copy()

    def velocities(self, times: np.ndarray) -> np.ndarray:
        """w at each time (s), (n, 3) m/s."""
        return np.tile(self.velocity_vector, (len(times), 1))

    def __repr__(self) -> str:
        return f"ConstantWind(velocity={self.velocity_vector.tolist()})"


class GustWind:
    r"""The discrete "1 - cos" gust of MIL-F-8785C / MIL-HDBK-1797.

    .. math::

        w(t) = \frac{A}{2}\left(1 - \cos\frac{2\pi (t - t_0)}{d}\right), \quad t_0 \le t \le t_0 + d,
        \qquad w(t) = 0 \text{ elsewhere.}

    It peaks at w = A at t0 + d/2 and integrates to A d / 2 (m). The standard defines the gust over a length
    d_m along the flight path; for a hovering vehicle the gust is defined in time directly (a gust of length
    d_m convected at mean wind speed W has duration d = d_m / W).

    Parameters
    ----------
    amplitude
        Peak gust velocity A (m/s, world frame), 3 finite numbers.
    onset
        Start time t0 (s), finite and >= 0.
    duration
        Gust duration d (s), finite and > 0.
    """

    def __init__(self, *, amplitude: Sequence[float] | np.ndarray, onset: float, duration: float) -> None:
        self.amplitude = _vec3("GustWind.amplitude", amplitude, "m/s")
        self.onset = _nonneg("GustWind.onset", onset, "s")
        self.duration = _positive("GustWind.duration", duration, "s")

    def reset(self, seed: int | np.random.SeedSequence | None = None) -> None:
        """Deterministic: nothing to reset."""

    def velocity(self, t: float) -> np.ndarray:
        """w(t) of the 1 - cos gust (m/s)."""
        tau = _time(t) - self.onset
        if tau < 0 or tau > self.duration:
            return np.zeros(3)
        return 0.5 * self.amplitude * (1.0 - math.cos(2.0 * math.pi * tau / self.duration))

    def velocities(self, times: np.ndarray) -> np.ndarray:
        """w at each time (s), (n, 3) m/s (the same formula as :meth:`velocity`)."""
        tau = np.asarray(times, dtype=float) - self.onset
        inside = (tau >= 0) & (tau <= self.duration)
        shape = 0.5 * (1.0 - np.cos(2.0 * math.pi * tau / self.duration))
        return np.where(inside[:, None], shape[:, None] * self.amplitude, 0.0)

    def __repr__(self) -> str:
        return f"GustWind(amplitude={self.amplitude.tolist()}, onset={self.onset}, duration={self.duration})"


class CompositeWind:
    """The sum of several wind models, e.g. ``CompositeWind(ConstantWind(...), GustWind(...), DrydenTurbulence(...))``.

    ``reset(seed)`` gives each component an independent stream: the seed is split with
    :meth:`numpy.random.SeedSequence.spawn`; component i always receives child i, so a component's stream depends
    on the seed and its position only.
    """

    def __init__(self, *models: WindModel) -> None:
        if not models:
            raise ValueError("CompositeWind needs at least one wind model")
        for i, m in enumerate(models):
            if not isinstance(m, WindModel):
                raise ValueError(f"CompositeWind model {i} must have reset(seed) and velocity(t), got {m!r}")
        self.models: tuple[WindModel, ...] = tuple(models)

    def reset(self, seed: int | np.random.SeedSequence | None = None) -> None:
        """Reset every component with its own child of ``seed``."""
        if isinstance(seed, np.random.SeedSequence):  # a fresh copy: spawn() on the caller's object would advance it
            ss = np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key, pool_size=seed.pool_size)
        else:
            ss = np.random.SeedSequence(seed)
        for model, child in zip(self.models, ss.spawn(len(self.models)), strict=True):
            model.reset(child)

    def velocity(self, t: float) -> np.ndarray:
        """Sum of the components' velocities (m/s)."""
        total = np.zeros(3)
        for model in self.models:
            total += model.velocity(t)
        return total

    def velocities(self, times: np.ndarray) -> np.ndarray:
        """Sum of the components' series (m/s), (n, 3)."""
        total = np.zeros((len(times), 3))
        for model in self.models:
            total += wind_series(model, times)
        return total

    def __repr__(self) -> str:
        return "CompositeWind(" + ", ".join(repr(m) for m in self.models) + ")"


class WindBatch:
    """The winds of N vehicles (a model, or None for still air, each), sampled once per control period.

    Each vehicle's series is taken ``block`` periods at a time with :func:`wind_series`, so the Python work is one
    call per vehicle and block, and vehicle i's wind does not depend on the others.

    Parameters
    ----------
    models
        One wind model or None per vehicle.
    dt
        Control period (s): sample k of a vehicle is w(k dt) after its reset.
    block
        Periods per refill.
    """

    def __init__(self, models: Sequence[WindModel | None], *, dt: float, block: int = 256) -> None:
        self.models = list(models)
        self.n = len(self.models)
        self.dt = _positive("WindBatch.dt", dt, "s")
        self.block = block
        self.windy = [i for i, m in enumerate(self.models) if m is not None]
        self._buffer = np.zeros((self.n, block, 3))
        self._pos = np.full(self.n, block)
        self._k0 = np.zeros(self.n, dtype=np.int64)

    def reset(self, ids: Sequence[int], seeds: Sequence[int | np.random.SeedSequence | None]) -> None:
        """Restart the winds of vehicles ``ids`` at t = 0, reseeded from ``seeds`` (one each)."""
        for i, seed in zip(np.asarray(ids, dtype=int).tolist(), seeds, strict=True):
            if self.models[i] is not None:
                self.models[i].reset(seed)
            self._k0[i] = -self.block
            self._pos[i] = self.block

    def sample(self) -> np.ndarray:
        """w of every vehicle in its next period (m/s, world frame), (N, 3); zeros in still air."""
        for i in self.windy:
            if self._pos[i] >= self.block:
                self._k0[i] += self.block
                times = (self._k0[i] + np.arange(self.block)) * self.dt
                self._buffer[i] = wind_series(self.models[i], times)
                self._pos[i] = 0
        out = self._buffer[np.arange(self.n), np.minimum(self._pos, self.block - 1)]
        self._pos += 1
        return out


def wind_force(w: Sequence[float] | np.ndarray, params: QuadParams) -> np.ndarray:
    """The drag force of the wind, F = A w with A = diag(Ax, Ay, Az) (N, world frame).

    Drag relative to the air is -A (zeta_dot - w) = -A zeta_dot + A w (eqs 24-25 with wind); the model already
    applies -A zeta_dot, so the wind adds A w.

    Parameters
    ----------
    w
        Wind velocity (m/s, world frame), shape (3,).
    params
        Vehicle parameters (Ax, Ay, Az in kg/s).
    """
    w = _vec3("wind_force.w", w, "m/s")
    return np.array([params.Ax, params.Ay, params.Az]) * w


# --------------------------------------------------------------------------------------------------------------
# Dryden turbulence


def mean_wind_at_altitude(wind_speed_6m: float, altitude: float) -> float:
    r"""Mean wind speed at ``altitude`` from the wind at 20 ft (6.1 m), MIL-F-8785C logarithmic profile.

    .. math:: W(h) = W_{20} \frac{\ln(h / z_0)}{\ln(20\,\mathrm{ft} / z_0)}, \quad z_0 = 0.15\ \mathrm{ft}

    (flight phase C). ``altitude`` in m, clamped below at 10 ft (3.05 m) as the low-altitude turbulence model;
    speeds in m/s.
    """
    w20 = _nonneg("wind_speed_6m", wind_speed_6m, "m/s")
    h_ft = max(_positive("altitude", altitude, "m") * _FT_PER_M, _H_MIN_FT)
    return w20 * math.log(h_ft / _Z0_FT) / math.log(20.0 / _Z0_FT)


def dryden_low_altitude(*, wind_speed_6m: float, altitude: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Intensities and scale lengths of the MIL-F-8785C low-altitude Dryden model (h <= 1000 ft).

    With h in feet (clamped below at 10 ft, the model's lower limit) and W20 the wind speed at 20 ft (6.1 m):

    .. math::

        L_w = h, \quad L_u = L_v = \frac{h}{(0.177 + 0.000823 h)^{1.2}}, \quad
        \sigma_w = 0.1 W_{20}, \quad \frac{\sigma_u}{\sigma_w} = \frac{\sigma_v}{\sigma_w}
        = \frac{1}{(0.177 + 0.000823 h)^{0.4}}

    (light turbulence W20 = 15 kn = 7.7 m/s, moderate 30 kn, severe 45 kn). At h = 1000 ft the model becomes
    isotropic: L_u = L_v = L_w = h and sigma_u = sigma_v = sigma_w.

    Parameters
    ----------
    wind_speed_6m
        W20, m/s (>= 0).
    altitude
        Height above ground, m (> 0 and <= 304.8 m = 1000 ft; below 3.048 m the 10 ft values are used).

    Returns
    -------
    sigma, scale_length
        (sigma_u, sigma_v, sigma_w) in m/s and (L_u, L_v, L_w) in m.
    """
    w20 = _nonneg("wind_speed_6m", wind_speed_6m, "m/s")
    h = _positive("altitude", altitude, "m")
    if h > _H_MAX_FT * FT * (1 + 1e-12):
        raise ValueError(
            f"altitude must be <= {_H_MAX_FT * FT} m (1000 ft, the low-altitude Dryden model), got {altitude!r}"
        )
    h_ft = max(h * _FT_PER_M, _H_MIN_FT)
    base = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * w20
    sigma_uv = sigma_w / base**0.4
    l_uv = h_ft / base**1.2 * FT
    return np.array([sigma_uv, sigma_uv, sigma_w]), np.array([l_uv, l_uv, h_ft * FT])


_DRYDEN_FIELDS = ("wind_speed_6m", "altitude", "sigma", "scale_length", "airspeed", "v_min", "direction")


@dataclass(frozen=True, kw_only=True)
class DrydenConfig:
    r"""Parameters of :class:`DrydenTurbulence` (validated; frozen).

    Either give the MIL-F-8785C low-altitude inputs (``wind_speed_6m`` and ``altitude``, see
    :func:`dryden_low_altitude`) or the intensities and scale lengths directly (``sigma`` and ``scale_length``
    override the derived values; a missing one is derived from ``wind_speed_6m``/``altitude``).

    Airspeed V in the forms (Taylor's frozen-field hypothesis, omega = V Omega): the speed of the air mass
    relative to the vehicle. For a hovering vehicle that is the mean wind, so by default

    .. math:: V = \max(W(h), V_{min})

    with W(h) the mean wind at the altitude from the logarithmic profile (:func:`mean_wind_at_altitude`; 0 when
    ``wind_speed_6m`` is not given) and V_min = ``v_min`` (default 1 m/s). Without a floor, V -> 0 makes the
    correlation times L/V infinite and the filters degenerate; with V_min = 1 m/s the longest correlation time
    is L_u / 1 m/s (67 s at 10 m altitude), i.e. the turbulence becomes a slowly wandering wind, which is what a
    hovering vehicle in near-calm air sees. ``airspeed`` overrides V (e.g. for forward flight).

    The turbulence components are aligned with the mean wind (MIL-HDBK-1797 low-altitude axes): u along the
    horizontal direction ``direction`` (rad, from world +x towards +y, i.e. the direction the wind blows TO),
    v horizontal and perpendicular to it, w vertical (up).

    Attributes
    ----------
    wind_speed_6m
        W20, wind speed at 20 ft = 6.1 m (m/s, >= 0), or None.
    altitude
        Height above ground h (m, 0 < h <= 304.8), or None.
    sigma
        (sigma_u, sigma_v, sigma_w), m/s, each >= 0, or None.
    scale_length
        (L_u, L_v, L_w), m, each > 0, or None.
    airspeed
        V (m/s, > 0), or None for max(W(h), v_min).
    v_min
        Floor V_min of the default airspeed (m/s, > 0).
    direction
        Heading of the mean wind (rad, finite).
    """

    wind_speed_6m: float | None = None
    altitude: float | None = None
    sigma: tuple[float, float, float] | None = None
    scale_length: tuple[float, float, float] | None = None
    airspeed: float | None = None
    v_min: float = 1.0
    direction: float = 0.0

    def __post_init__(self) -> None:
        def set_(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        if self.wind_speed_6m is not None:
            set_("wind_speed_6m", _nonneg("DrydenConfig.wind_speed_6m", self.wind_speed_6m, "m/s"))
        if self.altitude is not None:
            h = _positive("DrydenConfig.altitude", self.altitude, "m")
            if h > _H_MAX_FT * FT:
                raise ValueError(
                    f"DrydenConfig.altitude must be in (0, {_H_MAX_FT * FT}] m (the low-altitude model, "
                    f"h <= 1000 ft), got {self.altitude!r}"
                )
            set_("altitude", h)
        if self.sigma is not None:
            set_("sigma", tuple(_vec3("DrydenConfig.sigma", self.sigma, "m/s", nonneg=True).tolist()))
        if self.scale_length is not None:
            set_(
                "scale_length",
                tuple(_vec3("DrydenConfig.scale_length", self.scale_length, "m", positive=True).tolist()),
            )
        if self.airspeed is not None:
            set_("airspeed", _positive("DrydenConfig.airspeed", self.airspeed, "m/s"))
        set_("v_min", _positive("DrydenConfig.v_min", self.v_min, "m/s"))
        set_("direction", _finite("DrydenConfig.direction", self.direction))
        derived_needed = self.sigma is None or self.scale_length is None
        if derived_needed and (self.wind_speed_6m is None or self.altitude is None):
            missing = [n for n in ("sigma", "scale_length") if getattr(self, n) is None]
            raise ValueError(
                f"DrydenConfig needs wind_speed_6m and altitude to derive {' and '.join(missing)} "
                "(or give sigma and scale_length directly)"
            )

    @property
    def intensities(self) -> np.ndarray:
        """(sigma_u, sigma_v, sigma_w), m/s."""
        if self.sigma is not None:
            return np.array(self.sigma)
        return dryden_low_altitude(wind_speed_6m=self.wind_speed_6m, altitude=self.altitude)[0]

    @property
    def scale_lengths(self) -> np.ndarray:
        """(L_u, L_v, L_w), m."""
        if self.scale_length is not None:
            return np.array(self.scale_length)
        return dryden_low_altitude(wind_speed_6m=self.wind_speed_6m, altitude=self.altitude)[1]

    @property
    def speed(self) -> float:
        """The airspeed V used in the forms (m/s): ``airspeed`` or max(W(h), v_min)."""
        if self.airspeed is not None:
            return self.airspeed
        mean = 0.0
        if self.wind_speed_6m is not None and self.altitude is not None:
            mean = mean_wind_at_altitude(self.wind_speed_6m, self.altitude)
        return max(mean, self.v_min)


class DrydenTurbulence:
    r"""Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797 forms) as seeded discrete state-space filters.

    Continuous shaping filters, driven by unit-intensity white noise n(t) (E[n(t) n(s)] = delta(t - s)), with
    T_i = L_i / V:

    .. math::

        H_u(s) = \sigma_u \sqrt{\frac{2 L_u}{V}} \frac{1}{1 + T_u s}, \qquad
        H_{v,w}(s) = \sigma_{v,w} \sqrt{\frac{L_{v,w}}{V}} \frac{1 + \sqrt{3}\, T_{v,w} s}{(1 + T_{v,w} s)^2}

    These are the MIL-F-8785C forms (MIL-HDBK-1797 writes the lateral one with 2 L_v and L_v = L_u / 2, the same
    filter). The handbooks' gains carry an extra 1/sqrt(pi) because their spectra are one-sided in rad/s
    (sigma^2 = integral_0^inf Phi(omega) d omega); with unit-intensity white noise the gains above give exactly
    the variances sigma_i^2. They realise the spectra
    Phi_u(Omega) = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2) and
    Phi_w(Omega) = sigma_w^2 (L_w / pi) (1 + 3 (L_w Omega)^2) / (1 + (L_w Omega)^2)^2 with omega = V Omega. The
    autocorrelation of u is exp(-V tau / L_u).

    Discretisation: each filter becomes a state-space model (:func:`scipy.signal.tf2ss`) discretised with a
    zero-order hold (:func:`scipy.signal.cont2discrete`, ``method="zoh"``) at the fixed sample time ``dt``, driven
    by piecewise-constant white noise of variance 1/dt (the sampled equivalent of unit-intensity white noise).
    The longitudinal pole is then exact, exp(-dt/T_u), so the sampled autocorrelation of u is exactly
    exp(-V k dt / L_u). The stationary output variance of the discrete model (from
    :func:`scipy.linalg.solve_discrete_lyapunov`) differs from sigma^2 by O((dt/T)^2) (2-5 % at the allowed limit
    dt = T/2, below 1e-3 for dt <= T/20); the output matrix is rescaled so that it equals sigma_i^2 exactly
    (:attr:`variance_correction` holds the factors applied to the variances). The initial state is drawn from the
    stationary distribution, so the series is stationary from the first sample (no start-up transient).

    Sampling: sample k belongs to t_k = k dt. ``velocity(t)`` needs t on that grid (within 1e-6 dt) and
    non-decreasing: calling with the same t returns the same sample, a later t advances the filter by
    round(t / dt) - k steps, an earlier or off-grid t raises ``ValueError``.

    Parameters
    ----------
    config
        Intensities, scale lengths, airspeed and direction (:class:`DrydenConfig`).
    dt
        Sample time (s, > 0 and <= min(L_i / V) / 2, at least two samples per correlation time): the control
        period at which the loop calls :meth:`velocity`. With the low-altitude model the shortest time is
        L_w / V >= 3.05 m / V, so 10 ms suits any V up to 150 m/s.
    seed
        Seed of the white noise (``None``: fresh entropy); :meth:`reset` reseeds.
    """

    _BLOCK = 1024

    def __init__(self, config: DrydenConfig, *, dt: float, seed: int | np.random.SeedSequence | None = None) -> None:
        if not isinstance(config, DrydenConfig):
            raise ValueError(f"DrydenTurbulence.config must be a DrydenConfig, got {config!r}")
        self.config = config
        self.dt = _positive("DrydenTurbulence.dt", dt, "s")
        self.sigma = config.intensities
        self.scale_length = config.scale_lengths
        self.airspeed = config.speed
        c, s = math.cos(config.direction), math.sin(config.direction)
        self._rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

        taus = self.scale_length / self.airspeed
        if self.dt > 0.5 * taus.min():
            raise ValueError(
                f"DrydenTurbulence.dt must be <= half the shortest correlation time min(L_i / V) / 2 = "
                f"{0.5 * taus.min():.6g} s (L = {self.scale_length.tolist()} m, V = {self.airspeed:.6g} m/s), "
                f"got {dt!r}"
            )

        # The discrete model and its block evaluation depend on (config, dt) alone: designed once per process for
        # every turbulence of the same settings (a campaign's flights share them), read-only, the same arrays.
        (self._ad, self._bd, self._c, self.variance_correction, self._p_sqrt, self._c_pow, self._ad_n, self._g,
         self._tf) = _dryden_design(config, self.dt)  # fmt: skip
        self._noise_scale = 1.0 / math.sqrt(self.dt)
        self.reset(seed)

    @property
    def discrete_model(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Ad, Bd, C) of the discrete model (states of u, v, w stacked; C includes the variance rescaling).

        Noise input: 3 channels of variance 1/dt; output (u, v, w) in the mean-wind axes.
        """
        return self._ad.copy(), self._bd.copy(), self._c.copy()

    def continuous_filter(self, axis: int) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator (descending powers of s) of the continuous shaping filter of ``axis``.

        ``axis`` 0 = u (longitudinal, first order), 1 = v (lateral), 2 = w (vertical), both second order.
        """
        return self._form(axis, self.sigma[axis])

    def _form(self, axis: int, sigma: float) -> tuple[np.ndarray, np.ndarray]:
        return _dryden_form(self.config, axis, sigma)

    def reset(self, seed: int | np.random.SeedSequence | None = None) -> None:
        """Reseed the noise, draw the initial state from the stationary distribution, restart at k = 0."""
        self._rng = np.random.default_rng(seed)
        self._x_next = self._p_sqrt @ self._rng.standard_normal(self._ad.shape[0])  # state at the next block start
        self._block_start = -self._BLOCK
        self._block = np.empty((0, 3))
        self._k = 0

    def _next_block(self) -> None:
        noise = self._rng.standard_normal((self._BLOCK, 3)) * self._noise_scale
        x_s = self._x_next
        y = self._c_pow @ x_s
        for i, (b, a) in enumerate(self._tf):
            y[:, i] += scipy.signal.lfilter(b, a, noise[:, i])
        self._block = y @ self._rot.T
        self._x_next = self._ad_n @ x_s + np.einsum("ism,im->s", self._g, noise)
        self._block_start += self._BLOCK

    def velocity(self, t: float) -> np.ndarray:
        """Turbulence velocity at the grid time ``t`` = k dt (m/s, world frame); advances the filters to k."""
        return self.velocities(np.array([_time(t)]))[0]

    def velocities(self, times: np.ndarray) -> np.ndarray:
        """Turbulence velocity at non-decreasing grid times k dt (s), (n, 3) m/s; advances the filters."""
        times = np.asarray(times, dtype=float)
        kf = times / self.dt
        ks = np.round(kf).astype(np.int64)
        off = (np.abs(kf - ks) > 1e-6) | (ks < 0)
        if off.any():
            t = float(times[np.argmax(off)])
            raise ValueError(
                f"DrydenTurbulence.velocities: t = {t!r} s is not on the sample grid k * dt (dt = {self.dt} s, k >= 0)"
            )
        previous = np.concatenate([[self._k], ks[:-1]])
        if np.any(ks < previous):
            i = int(np.argmax(ks < previous))
            raise ValueError(
                f"DrydenTurbulence.velocities: t must be non-decreasing, got t = {float(times[i])!r} s after "
                f"{previous[i] * self.dt} s"
            )
        out = np.empty((len(ks), 3))
        i = 0
        while i < len(ks):
            while ks[i] >= self._block_start + self._BLOCK:
                self._next_block()
            j = int(np.searchsorted(ks, self._block_start + self._BLOCK))
            out[i:j] = self._block[ks[i:j] - self._block_start]
            i = j
        if len(ks):
            self._k = int(ks[-1])
        return out

    def __repr__(self) -> str:
        return f"DrydenTurbulence({self.config!r}, dt={self.dt})"


# --------------------------------------------------------------------------------------------------------------
# factory for scenario files

WIND_KINDS = ("constant", "gust", "dryden", "none")
_KIND_KEYS: dict[str, tuple[str, ...]] = {
    "constant": ("velocity",),
    "gust": ("amplitude", "onset", "duration"),
    "dryden": _DRYDEN_FIELDS,
    "none": (),
}
_REQUIRED: dict[str, tuple[str, ...]] = {"constant": ("velocity",), "gust": ("amplitude", "onset", "duration")}


@functools.lru_cache(maxsize=32)
def _dryden_design(config: DrydenConfig, dt: float) -> tuple:
    """The discrete Dryden model of ``config`` at ``dt`` and its block evaluation (DrydenTurbulence's docstring):
    (Ad, Bd, C, variance correction, stationary covariance's square root, C Ad^j for a block, Ad^N, the block's
    input gains, the per-axis discrete transfer functions), every array read-only."""
    # Realise the unit-intensity forms (sigma = 1); the output matrix carries sigma_i.
    blocks_a, blocks_b, blocks_c = [], [], []
    for i in range(3):
        num, den = _dryden_form(config, i, 1.0)
        ss_c = scipy.signal.tf2ss(num, den)
        ad, bd, cd, _dd, _ = scipy.signal.cont2discrete(ss_c, dt, method="zoh")
        blocks_a.append(ad)
        blocks_b.append(bd)
        blocks_c.append(cd)
    ad = scipy.linalg.block_diag(*blocks_a)
    bd = scipy.linalg.block_diag(*blocks_b)
    c_mat = scipy.linalg.block_diag(*blocks_c)
    # stationary state covariance under noise of variance 1/dt per channel
    p = scipy.linalg.solve_discrete_lyapunov(ad, bd @ bd.T / dt)
    p = 0.5 * (p + p.T)
    var = np.einsum("ij,jk,ik->i", c_mat, p, c_mat)
    corr = 1.0 / var
    variance_correction = corr
    c = c_mat * (config.intensities * np.sqrt(corr))[:, None]
    evals, evecs = np.linalg.eigh(p)
    p_sqrt = evecs * np.sqrt(np.clip(evals, 0.0, None))

    # Block evaluation of the same recursion (x_{k+1} = Ad x_k + Bd n_k, y_k = C x_k), BLOCK samples at a time:
    # y_{s+j} = C Ad^j x_s + (forced response, scipy.signal.lfilter of each axis' discrete transfer function),
    # x_{s+N} = Ad^N x_s + sum_i Ad^(N-1-i) Bd n_{s+i}.
    n_blk = DrydenTurbulence._BLOCK
    powers = [np.eye(ad.shape[0])]
    for _ in range(n_blk):
        powers.append(ad @ powers[-1])
    c_pow = np.stack([c @ a for a in powers[:n_blk]])  # (N, 3, ns)
    ad_n = powers[n_blk]
    g = np.stack([powers[n_blk - 1 - i] @ bd for i in range(n_blk)])  # (N, ns, 3)
    tf = []
    offsets = np.cumsum([0] + [a.shape[0] for a in blocks_a])
    for i in range(3):
        sl = slice(offsets[i], offsets[i + 1])
        b, a = scipy.signal.ss2tf(ad[sl, sl], bd[sl, i : i + 1], c[i : i + 1, sl], 0.0)
        tf.append((b[0], a))
    arrays = (ad, bd, c, variance_correction, p_sqrt, c_pow, ad_n, g)
    for a in arrays:
        a.flags.writeable = False
    return (*arrays, tuple(tf))


def _dryden_form(config: DrydenConfig, axis: int, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (descending powers of s) of the continuous shaping filter of ``axis`` with
    intensity ``sigma`` (DrydenTurbulence's docstring)."""
    tau = config.scale_lengths[axis] / config.speed
    if axis == 0:
        return np.array([sigma * math.sqrt(2 * tau)]), np.array([tau, 1.0])
    gain = sigma * math.sqrt(tau)
    return gain * np.array([math.sqrt(3.0) * tau, 1.0]), np.array([tau * tau, 2 * tau, 1.0])


def _one(mapping: Any, path: str, dt: float, seed: int | None) -> WindModel | None:
    if not isinstance(mapping, Mapping):
        raise ValueError(f"{path} must be a table with a 'kind' key, got {mapping!r}")
    if "kind" not in mapping:
        raise ValueError(f"{path}.kind is missing; allowed: {', '.join(WIND_KINDS)}")
    kind = mapping["kind"]
    if not isinstance(kind, str) or kind not in _KIND_KEYS:
        raise ValueError(f"{path}.kind: unknown kind {kind!r}; allowed: {', '.join(WIND_KINDS)}")
    allowed = _KIND_KEYS[kind]
    for key in mapping:
        if key != "kind" and key not in allowed:
            names = ", ".join(("kind", *allowed))
            raise ValueError(f"{path}.{key}: unknown key for kind {kind!r}; allowed: {names}")
    for key in _REQUIRED.get(kind, ()):
        if key not in mapping:
            raise ValueError(f"{path}.{key} is missing (required for kind {kind!r})")
    kwargs = {k: v for k, v in mapping.items() if k != "kind"}
    try:
        if kind == "none":
            return None
        if kind == "constant":
            return ConstantWind(**kwargs)
        if kind == "gust":
            return GustWind(**kwargs)
        return DrydenTurbulence(DrydenConfig(**kwargs), dt=dt, seed=seed)
    except ValueError as err:
        msg = str(err)
        for cls in ("ConstantWind.", "GustWind.", "DrydenConfig."):
            if msg.startswith(cls):
                raise ValueError(f"{path}.{msg[len(cls) :]}") from None
        raise ValueError(f"{path}: {msg}") from None


def wind_from_config(
    mapping: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None,
    *,
    dt: float,
    seed: int | None = None,
    path: str = "disturbances.wind",
) -> WindModel | None:
    """Build a wind model from the plain mapping(s) of a scenario file.

    Accepted forms (keys per kind; every other key is an error):

    - ``{"kind": "constant", "velocity": [vx, vy, vz]}``
    - ``{"kind": "gust", "amplitude": [ax, ay, az], "onset": t0, "duration": d}``
    - ``{"kind": "dryden", "wind_speed_6m": W20, "altitude": h}`` plus optional ``sigma``, ``scale_length``,
      ``airspeed``, ``v_min``, ``direction`` (see :class:`DrydenConfig`)
    - ``{"kind": "none"}``, ``None`` or an empty list: no wind (returns ``None``)
    - a list of the above: a :class:`CompositeWind` summing them (a single element is returned as itself).

    Parameters
    ----------
    mapping
        The table(s).
    dt
        Control period (s, > 0): the Dryden sample time.
    seed
        Seed for the stochastic models (the loop normally calls ``reset(seed)`` anyway).
    path
        Key path used in error messages (e.g. ``disturbances.wind[1].onset``).

    Raises
    ------
    ValueError
        naming the key path and the allowed kinds, keys or range.
    """
    dt = _positive("dt", dt, "s")
    if mapping is None:
        return None
    if isinstance(mapping, Mapping):
        model = _one(mapping, path, dt, seed)
        if model is not None:
            model.reset(seed)
        return model
    if isinstance(mapping, (str, bytes)) or not isinstance(mapping, Sequence):
        raise ValueError(f"{path} must be a table or a list of tables, got {mapping!r}")
    models = [m for i, item in enumerate(mapping) if (m := _one(item, f"{path}[{i}]", dt, None)) is not None]
    if not models:
        return None
    model = models[0] if len(models) == 1 else CompositeWind(*models)
    model.reset(seed)
    return model
