"""Airframes: the description of a multirotor with N >= 4 rotors, its presets and their published sources.

An :class:`Airframe` is everything the rigid-body model of a multirotor needs: where the rotors are, which way each
spins, what thrust and drag torque a rotor makes at a given speed and within which limits, how fast the motors
follow, the mass, the inertia tensor, the airframe's linear and rotational drag and gravity. Every field carries its
unit in the dataclass metadata and each preset its source, field by field (:meth:`Airframe.source`,
:func:`presets_table`).

Frames and signs (``../shared/paper/NOTES.md``): body x forward, z along the thrust, z up; positions relative to the
centre of mass. Rotor i at ``r_i`` (m) spins about body z with ``spin_i = +1`` when it turns counter-clockwise seen
from above (angular momentum along +z; the paper's rotors 1 and 3, :data:`quadsim.physics.mixer.ROTOR_SPIN`), and
``-1`` otherwise. Its thrust ``f_i = kf_i w_i^2`` (N) acts along body +z at ``r_i``; its aerodynamic drag torque
``km_i w_i^2`` (N m) turns the body against the rotor's spin: ``-spin_i (km_i / kf_i) f_i`` about body z. The
wrench on the body, ``u = [T, tau_x, tau_y, tau_z] = B f`` (:meth:`Airframe.effectiveness`):

    T     = sum_i f_i
    tau   = sum_i r_i x (0, 0, f_i) - spin_i (km_i / kf_i) f_i e3
          = sum_i (r_iy f_i, -r_ix f_i, -spin_i (km_i / kf_i) f_i)

which for the paper's plus quad is eq (8) with NOTES erratum 5b, tau_psi = b (-w1^2 + w2^2 - w3^2 + w4^2), and equals
:meth:`quadsim.physics.mixer.Mixer.wrench` exactly. (Written with the reaction-torque direction ``s_i = -spin_i``
it is the ``+ s_i (km/kf) f_i`` of RotorPy's ``rotor_directions``.) The rotors' net angular momentum about body z,
``h = I_r sum_i spin_i w_i`` (:meth:`Airframe.net_rotor_momentum`), gives the gyroscopic torque ``-omega x h e3`` of
eq (12) (the paper's Omega_Gamma = w1 - w2 + w3 - w4 for its quad).

Presets (:data:`AIRFRAME_PRESETS`, :meth:`Airframe.preset`): ``paper`` and ``luukkonen`` (today's
:class:`~quadsim.physics.params.QuadParams` presets, plus layout); ``crazyflie2x`` and ``crazyflie2p`` (Bitcraze
Crazyflie 2.x as gym-pybullet-drones' ``cf2x.urdf`` / ``cf2p.urdf`` carry it); ``hummingbird`` (AscTec
Hummingbird as RotorS parameterises it) and ``hummingbird_rotorpy`` (as RotorPy does); ``firefly`` (AscTec Firefly
hexacopter, RotorS, rotors P N P N P N) and ``firefly_ppnnpn`` (the same geometry with the P P N N P N spins that
Schneider et al. 2012 found keep full control after some single rotor losses).

Build one from a preset, a dict (:meth:`Airframe.from_dict`) or a TOML file (:meth:`Airframe.from_toml`); invalid
values raise :class:`ValueError` naming the field and the allowed range.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadsim import kernels
from quadsim.physics.params import PRESETS as QUAD_PRESETS
from quadsim.physics.params import QuadParams, RigidBodyParams

__all__ = [
    "AIRFRAME_PRESETS",
    "RPM",
    "Airframe",
    "presets_table",
    "ring_positions",
    "spins_from_string",
]

#: One revolution per minute in rad/s: kf in N/rpm^2 is kf / RPM^2 in N s^2/rad^2.
RPM = 2.0 * math.pi / 60.0
#: Smallest distance (m) between two rotors: closer than that they are one rotor given twice.
MIN_ROTOR_SEPARATION = 1e-6


def _f(unit: str, doc: str, **kwargs: Any) -> Any:
    return field(metadata={"unit": unit, "doc": doc}, **kwargs)


def ring_positions(n: int, arm: float, *, start_deg: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Positions (n, 3) (m) of ``n`` rotors evenly spaced on a circle of radius ``arm`` (m) about body z.

    Rotor i sits at angle ``start_deg + 360 i / n`` degrees from body x, counter-clockwise seen from above (towards
    body y), at height ``z`` (m): ``r_i = (arm cos a_i, arm sin a_i, z)``.
    """
    if n < 1:
        raise ValueError(f"n must be >= 1 rotor, got {n!r}")
    angles = np.deg2rad(start_deg + 360.0 * np.arange(n) / n)
    return np.column_stack([arm * np.cos(angles), arm * np.sin(angles), np.full(n, float(z))])


def spins_from_string(spins: str) -> tuple[int, ...]:
    """``"PNPNPN"`` -> (+1, -1, +1, -1, +1, -1): P for a counter-clockwise rotor (seen from above), N clockwise."""
    table = {"P": 1, "N": -1}
    bad = sorted({c for c in spins.upper() if c not in table})
    if bad:
        raise ValueError(f"Airframe.rotor_spins: a spin string holds only P and N, got {spins!r}")
    return tuple(table[c] for c in spins.upper())


@dataclass(frozen=True, kw_only=True)
class Airframe:
    """A multirotor with N >= 4 rotors whose thrusts act along body z (SI units; module docstring for the signs).

    Array fields are stored as tuples (the dataclass is frozen, hashable and compares by value); read them as arrays
    through the properties without a trailing underscore (:attr:`positions`, :attr:`spins`, :attr:`kf_array`, ...).
    Per-rotor coefficients (``kf``, ``km``) may be given as one number shared by every rotor.

    Parameters
    ----------
    name
        Preset or user name.
    rotor_positions
        (N, 3) positions r_i of the rotor hubs in the body frame (m), relative to the centre of mass.
    rotor_spins
        (N,) +1 for a rotor turning counter-clockwise seen from above, -1 for clockwise (or a ``"PNPN..."`` string).
    kf
        Thrust coefficient per rotor, f_i = kf_i w_i^2 (N s^2/rad^2), > 0.
    km
        Drag-torque coefficient per rotor, |tau_i| = km_i w_i^2 (N m s^2/rad^2), > 0.
    omega_min, omega_max
        Rotor speed limits (rad/s), 0 <= omega_min < omega_max; every rotor's hover speed must lie inside.
    tau_up, tau_down
        First-order motor time constants (s) when speeding up / slowing down, >= 0 (0: ideal motors, paper eq 7).
    rotor_inertia
        Moment of inertia I_r of one rotor about its spin axis (kg m^2), >= 0 (0: no gyroscopic term).
    mass
        Total mass m (kg), > 0.
    inertia
        Inertia tensor about the centre of mass in body axes (kg m^2): (3,) principal moments or (3, 3) symmetric,
        positive-definite, with principal moments obeying the triangle inequality I1 + I2 >= I3 of every rigid body.
    linear_drag
        (Ax, Ay, Az) (kg/s), >= 0: the drag force -A zeta_dot in the world frame (eq 24-25).
    rotational_drag
        Ar (N m s/rad), >= 0: the drag torque -Ar omega in the body frame (NOTES erratum 2).
    g
        Gravity (m/s^2), > 0.
    prop_radius
        Propeller radius (m), > 0: the visuals of the MJCF (no aerodynamics depend on it).
    description
        One line on what the preset is.
    sources
        (field, citation) pairs: where each value comes from (a dict is accepted).
    """

    name: str = _f("", "preset or user name")
    rotor_positions: tuple[tuple[float, float, float], ...] = _f("m", "rotor hubs in the body frame, (N, 3)")
    rotor_spins: tuple[int, ...] = _f("", "+1 counter-clockwise seen from above, -1 clockwise, (N,)")
    kf: tuple[float, ...] = _f("N s^2/rad^2", "thrust coefficient, f = kf w^2, per rotor")
    km: tuple[float, ...] = _f("N m s^2/rad^2", "drag-torque coefficient, tau = km w^2, per rotor")
    omega_min: float = _f("rad/s", "lowest rotor speed", default=0.0)
    omega_max: float = _f("rad/s", "highest rotor speed")
    tau_up: float = _f("s", "motor time constant speeding up (0 = ideal)", default=0.0)
    tau_down: float = _f("s", "motor time constant slowing down (0 = ideal)", default=0.0)
    rotor_inertia: float = _f("kg m^2", "rotor inertia about its spin axis", default=0.0)
    mass: float = _f("kg", "total mass")
    inertia: tuple[tuple[float, float, float], ...] = _f("kg m^2", "inertia tensor about the centre of mass, body axes")
    linear_drag: tuple[float, float, float] = _f("kg/s", "(Ax, Ay, Az), world frame", default=(0.0, 0.0, 0.0))
    rotational_drag: float = _f("N m s/rad", "Ar, body frame", default=0.0)
    g: float = _f("m/s^2", "gravity", default=9.81)
    prop_radius: float = _f("m", "propeller radius (visuals)", default=0.1)
    description: str = _f("", "what the airframe is", default="")
    sources: tuple[tuple[str, str], ...] = _f("", "(field, citation) pairs", default=())

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Airframe.name must be a non-empty string, got {self.name!r}")
        positions = _real_array("rotor_positions", self.rotor_positions)
        if positions.ndim != 2 or positions.shape[1] != 3 or positions.shape[0] < 4:
            raise ValueError(
                f"Airframe.rotor_positions must be an (N, 3) array (m) with N >= 4 rotors, got shape {positions.shape}"
            )
        n = positions.shape[0]
        gaps = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=-1)
        np.fill_diagonal(gaps, np.inf)
        i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
        if gaps[i, j] < MIN_ROTOR_SEPARATION:
            raise ValueError(
                f"Airframe.rotor_positions must be unique (>= {MIN_ROTOR_SEPARATION:g} m apart): rotors "
                f"{min(i, j) + 1} and {max(i, j) + 1} are both at {positions[i].tolist()}"
            )
        set_(self, "rotor_positions", tuple(tuple(float(v) for v in row) for row in positions))

        spins = spins_from_string(self.rotor_spins) if isinstance(self.rotor_spins, str) else self.rotor_spins
        spins_arr = np.asarray(spins)
        if spins_arr.shape != (n,) or not all(s in (1, -1) for s in spins_arr.tolist()):
            raise ValueError(f"Airframe.rotor_spins must be {n} values, each +1 or -1, got {self.rotor_spins!r}")
        set_(self, "rotor_spins", tuple(int(s) for s in spins_arr.tolist()))

        for name in ("kf", "km"):
            values = _real_array(name, getattr(self, name))
            if values.ndim == 0:
                values = np.full(n, float(values))
            if values.shape != (n,):
                raise ValueError(f"Airframe.{name} must be one number or {n} (one per rotor), got {values.shape}")
            if np.any(values <= 0):
                raise ValueError(f"Airframe.{name} must be > 0 ({_unit(name)}), got {values.tolist()}")
            set_(self, name, tuple(float(v) for v in values))

        scalars = {
            "omega_min": (0.0, True), "omega_max": (0.0, False), "tau_up": (0.0, True), "tau_down": (0.0, True),
            "rotor_inertia": (0.0, True), "mass": (0.0, False), "rotational_drag": (0.0, True), "g": (0.0, False),
            "prop_radius": (0.0, False),
        }  # fmt: skip
        for name, (low, allow_equal) in scalars.items():
            value = float(_real_array(name, getattr(self, name), scalar=True))
            if value < low or (value == low and not allow_equal):
                relation = ">=" if allow_equal else ">"
                raise ValueError(f"Airframe.{name} must be {relation} {low:g} {_unit(name)}, got {value!r}")
            set_(self, name, value)
        if self.omega_max <= self.omega_min:
            raise ValueError(
                f"Airframe.omega_max must be > omega_min = {self.omega_min:g} rad/s, got {self.omega_max!r}"
            )

        drag = _real_array("linear_drag", self.linear_drag)
        if drag.shape != (3,) or np.any(drag < 0):
            raise ValueError(f"Airframe.linear_drag must be (Ax, Ay, Az), each >= 0 kg/s, got {drag.tolist()}")
        set_(self, "linear_drag", tuple(float(v) for v in drag))

        inertia = _real_array("inertia", self.inertia)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        if inertia.shape != (3, 3):
            raise ValueError(f"Airframe.inertia must be (3,) principal moments or a (3, 3) tensor, got {inertia.shape}")
        if not np.allclose(inertia, inertia.T, rtol=1e-12, atol=0.0):
            raise ValueError(f"Airframe.inertia must be symmetric (kg m^2), got {inertia.tolist()}")
        inertia = 0.5 * (inertia + inertia.T)
        _check_rigid_body("inertia", inertia, "")
        if self.rotor_inertia > 0:
            # The MJCF's flywheel takes I_r/2 from the transverse axes (quadsim.physics.airframe_model).
            reduced = inertia - np.diag([self.rotor_inertia / 2, self.rotor_inertia / 2, 0.0])
            _check_rigid_body(
                "rotor_inertia", reduced, f" once the rotor flywheel's I_r/2 = {self.rotor_inertia / 2:g} is taken"
            )
        set_(self, "inertia", tuple(tuple(float(v) for v in row) for row in inertia))

        sources = self.sources.items() if isinstance(self.sources, Mapping) else self.sources
        sources = tuple((str(k), str(v)) for k, v in sources)
        fields = {f.name for f in dataclasses.fields(self)}
        unknown = sorted({k for k, _ in sources} - fields - {"preset"})
        if unknown:
            raise ValueError(f"Airframe.sources names unknown field(s) {unknown}; allowed: {sorted(fields)}")
        set_(self, "sources", sources)
        if not isinstance(self.description, str):
            raise ValueError(f"Airframe.description must be a string, got {self.description!r}")

        # Derived quantities: finite, and a hover the rotors can hold.
        for label, value in (("thrust_max", self.thrust_max), ("yaw_per_thrust", self.yaw_per_thrust)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"Airframe: {label} is not finite; check kf, km and omega_max")
        hover = self.hover_thrusts()
        if not np.allclose(self.wrench(hover), self.hover_wrench, rtol=0.0, atol=1e-9 * self.hover_thrust):
            raise ValueError(
                f"Airframe {self.name!r}: no rotor thrusts hold the hover wrench [m g, 0, 0, 0] (the best give "
                f"{self.wrench(hover).round(6).tolist()}); check rotor_positions and rotor_spins"
            )
        speeds = np.sqrt(np.maximum(hover, 0.0) / self.kf_array)
        if np.any(hover < 0) or np.any(speeds >= self.omega_max) or np.any(speeds <= self.omega_min):
            worst = int(np.argmax(speeds))
            raise ValueError(
                f"Airframe.omega_max must exceed every rotor's hover speed (and omega_min stay below it): rotor "
                f"{worst + 1} hovers at {speeds[worst]:.1f} rad/s (f = {hover[worst]:.4g} N), limits "
                f"[{self.omega_min:g}, {self.omega_max:g}] rad/s"
            )

    # ------------------------------------------------------------------ arrays
    @property
    def n_rotors(self) -> int:
        """Number of rotors N."""
        return len(self.rotor_positions)

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) rotor positions (m), body frame."""
        return np.array(self.rotor_positions)

    @property
    def spins(self) -> np.ndarray:
        """(N,) spin directions (+1 counter-clockwise seen from above)."""
        return np.array(self.rotor_spins, dtype=float)

    @property
    def kf_array(self) -> np.ndarray:
        """(N,) thrust coefficients (N s^2/rad^2)."""
        return np.array(self.kf)

    @property
    def km_array(self) -> np.ndarray:
        """(N,) drag-torque coefficients (N m s^2/rad^2)."""
        return np.array(self.km)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """(3, 3) inertia tensor (kg m^2), body axes."""
        return np.array(self.inertia)

    @property
    def is_diagonal(self) -> bool:
        """Whether the inertia tensor is diagonal in body axes (no products of inertia)."""
        inertia = self.inertia_matrix
        return bool(np.all(inertia == np.diag(np.diag(inertia))))

    @property
    def yaw_per_thrust(self) -> np.ndarray:
        """(N,) km_i / kf_i (m): yaw reaction torque per newton of thrust."""
        return self.km_array / self.kf_array

    @property
    def thrust_min(self) -> np.ndarray:
        """(N,) lowest rotor thrusts kf_i omega_min^2 (N)."""
        return self.kf_array * self.omega_min**2

    @property
    def thrust_max(self) -> np.ndarray:
        """(N,) highest rotor thrusts kf_i omega_max^2 (N)."""
        return self.kf_array * self.omega_max**2

    @property
    def hover_thrust(self) -> float:
        """Total thrust that balances gravity, m g (N)."""
        return self.mass * self.g

    @property
    def thrust_to_weight(self) -> float:
        """sum_i kf_i omega_max^2 / (m g)."""
        return float(self.thrust_max.sum() / self.hover_thrust)

    @property
    def hover_wrench(self) -> np.ndarray:
        """[m g, 0, 0, 0] (N, N m): the wrench that holds the vehicle still."""
        return np.array([self.hover_thrust, 0.0, 0.0, 0.0])

    # ------------------------------------------------------------------ the maps
    def effectiveness(self) -> np.ndarray:
        """The 4 x N effectiveness matrix B: ``[T, tau_x, tau_y, tau_z] = B f`` (N, N m) for rotor thrusts f (N).

        Column i is ``(1, r_iy, -r_ix, -spin_i km_i / kf_i)``: the thrust along body z, its moment ``r_i x f_i e3``
        and the drag torque of the rotor against its spin (module docstring). For the ``paper`` preset it equals
        :attr:`quadsim.physics.mixer.Mixer.matrix` exactly.
        """
        p = self.positions
        return np.array([np.ones(self.n_rotors), p[:, 1], -p[:, 0], -self.spins * self.yaw_per_thrust])

    def wrench(self, thrusts: np.ndarray) -> np.ndarray:
        """[T, tau_x, tau_y, tau_z] (N, N m) of rotor thrusts (..., N) (N): ``B f``, batched over leading axes."""
        return kernels.matrix_product(self.effectiveness(), thrusts)  # the Mixer's sums (one vehicle alone or among N)

    def hover_thrusts(self) -> np.ndarray:
        """(N,) rotor thrusts (N) that hold the hover wrench [m g, 0, 0, 0] with the least sum of squares.

        Equal thrusts m g / N when they do (symmetric layouts: returned exactly, no round-off), otherwise the
        minimum-norm solution ``B^T (B B^T)^-1 [m g, 0, 0, 0]``. Rotor limits are not applied here.
        """
        B, u = self.effectiveness(), self.hover_wrench
        equal = np.full(self.n_rotors, self.hover_thrust / self.n_rotors)
        if np.allclose(B @ equal, u, rtol=0.0, atol=1e-12 * self.hover_thrust):
            return equal
        return np.linalg.lstsq(B, u, rcond=None)[0]

    def rotor_speeds(self, thrusts: np.ndarray) -> np.ndarray:
        """Rotor speeds w_i = sqrt(f_i / kf_i) (rad/s) of non-negative thrusts (..., N) (N)."""
        thrusts = np.asarray(thrusts, dtype=float)
        if np.any(thrusts < 0):
            raise ValueError(f"rotor thrusts must be >= 0 N to have a rotor speed, got {thrusts}")
        return np.sqrt(thrusts / self.kf_array)

    def net_rotor_speed(self, thrusts: np.ndarray) -> np.ndarray:
        """Omega_Gamma = sum_i spin_i w_i (rad/s) of thrusts (..., N): the paper's w1 - w2 + w3 - w4 (eq 12)."""
        return self.rotor_speeds(thrusts) @ self.spins

    def net_rotor_momentum(self, thrusts: np.ndarray) -> np.ndarray:
        """h = I_r sum_i spin_i w_i (N m s): the rotors' angular momentum about body z at thrusts (..., N) (N).

        The gyroscopic torque on the body is ``-omega x (0, 0, h)`` (eq 12); ``h = 0`` when ``rotor_inertia = 0``.
        """
        return self.rotor_inertia * self.net_rotor_speed(thrusts)

    def rigid_body(self) -> RigidBodyParams:
        """The airframe's mass, inertia tensor, drag and gravity as :class:`~quadsim.physics.params.RigidBodyParams`:
        all that eq (27), the PID design, the position hold and the observer's linear model need of it."""
        J = self.inertia_matrix
        Ax, Ay, Az = self.linear_drag
        return RigidBodyParams(
            name=self.name, m=self.mass, Ixx=J[0, 0], Iyy=J[1, 1], Izz=J[2, 2], Ixy=J[0, 1], Ixz=J[0, 2],
            Iyz=J[1, 2], Ax=Ax, Ay=Ay, Az=Az, Ar=self.rotational_drag, g=self.g,
        )  # fmt: skip

    @property
    def motor_lagged(self) -> bool:
        """Whether the motors have a first-order lag (tau_up or tau_down > 0)."""
        return self.tau_up > 0 or self.tau_down > 0

    def without_motor_lag(self) -> Airframe:
        """The same airframe with ideal motors (tau_up = tau_down = 0, paper eq 7)."""
        return self if not self.motor_lagged else self.replace(tau_up=0.0, tau_down=0.0)

    # ------------------------------------------------------------------ construction
    @classmethod
    def preset(cls, name: str = "paper", **overrides: Any) -> Airframe:
        """A named preset (:data:`AIRFRAME_PRESETS`) with optional field overrides."""
        if name not in AIRFRAME_PRESETS:
            raise ValueError(f"unknown airframe preset {name!r}; allowed: {sorted(AIRFRAME_PRESETS)}")
        base = _preset_cached(name)
        return base.replace(**overrides) if overrides else base

    def replace(self, **overrides: Any) -> Airframe:
        """A copy with some fields changed; unknown field names raise ValueError."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ValueError(f"unknown Airframe field(s) {unknown}; allowed: {sorted(names)}")
        return dataclasses.replace(self, **overrides)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Airframe:
        """An airframe from a mapping of its fields (numbers, lists, a ``"PNPN"`` spin string, a ``sources`` table).

        A ``preset`` key starts from that preset and changes the fields given; unknown keys raise ValueError.
        """
        data = dict(data)
        base = data.pop("preset", None)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown Airframe field(s) {unknown}; allowed: {sorted(names | {'preset'})}")
        if base is not None:
            if not isinstance(base, str):
                raise ValueError(f"Airframe preset must be a preset name, got {base!r}")
            start = cls.preset(base)
            if "sources" in data:
                data["sources"] = dict(start.sources) | dict(data["sources"])
            return start.replace(**data)
        missing = sorted(
            f.name
            for f in dataclasses.fields(cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING and f.name not in data
        )
        if missing:
            raise ValueError(f"Airframe: missing field(s) {missing} (or give a 'preset' to start from)")
        return cls(**data)

    @classmethod
    def from_toml(cls, path: str | Path) -> Airframe:
        """An airframe from a TOML file of its fields (:meth:`from_dict`), e.g.::

        preset = "firefly"          # optional: start from a preset
        name = "heavy-firefly"
        mass = 1.8                  # kg
        [sources]
        mass = "weighed, 2026-12-20"
        """
        with open(path, "rb") as fh:
            try:
                data = tomllib.load(fh)
            except tomllib.TOMLDecodeError as exc:
                raise ValueError(f"{path}: not valid TOML: {exc}") from exc
        return cls.from_dict(data)

    @classmethod
    def load(cls, spec: str | Path) -> Airframe:
        """A preset name or the path of a TOML file (``.toml``): what ``quadsim model --airframe`` takes."""
        text = str(spec)
        if text in AIRFRAME_PRESETS:
            return cls.preset(text)
        if text.endswith(".toml") or Path(text).is_file():
            return cls.from_toml(text)
        raise ValueError(f"airframe must be a preset {sorted(AIRFRAME_PRESETS)} or a .toml file, got {text!r}")

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain Python values (lists, a ``sources`` dict): ``Airframe.from_dict(a.to_dict()) == a``."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "sources":
                out[f.name] = dict(value)
            elif isinstance(value, tuple):
                out[f.name] = [list(v) if isinstance(v, tuple) else v for v in value]
            else:
                out[f.name] = value
        return out

    def source(self, name: str) -> str:
        """The citation of field ``name`` (or of the whole preset under ``"preset"``), empty if none is given."""
        return dict(self.sources).get(name, "")

    # ------------------------------------------------------------------ the paper's QuadParams
    @classmethod
    def from_quad_params(cls, params: QuadParams, *, name: str = "custom", sources: Mapping[str, str] | None = None):
        """The plus quad of :class:`~quadsim.physics.params.QuadParams`: rotors ``L * ROTOR_DIRECTIONS``, spins
        ``ROTOR_SPIN``, kf = k, km = b, tau_up = tau_down = motor_tau; sources from QuadParams' metadata."""
        from quadsim.physics.mixer import ROTOR_DIRECTIONS, ROTOR_SPIN

        meta = {name_: src for name_, _, _, src in QuadParams.describe()}
        cited = {
            "rotor_positions": f"plus layout of NOTES.md (rotor 1 on +x, 2 on -y, 3 on -x, 4 on +y); L: {meta['L']}",
            "rotor_spins": "NOTES.md: rotors 1 and 3 counter-clockwise, 2 and 4 clockwise (erratum 5b)",
            "kf": meta["k"], "km": meta["b"], "omega_min": meta["omega_min"], "omega_max": meta["omega_max"],
            "tau_up": meta["motor_tau"], "tau_down": meta["motor_tau"], "rotor_inertia": meta["Ir"],
            "mass": meta["m"], "inertia": f"Ixx, Iyy: {meta['Ixx']}; Izz: {meta['Izz']}",
            "linear_drag": f"Ax, Ay: {meta['Ax']}; Az: {meta['Az']}", "rotational_drag": meta["Ar"],
            "g": meta["g"], "prop_radius": "visual only (the MJCF template's propeller discs)",
        } | dict(sources or {})  # fmt: skip
        return cls(
            name=name,
            rotor_positions=params.L * ROTOR_DIRECTIONS,
            rotor_spins=tuple(int(s) for s in ROTOR_SPIN),
            kf=params.k,
            km=params.b,
            omega_min=params.omega_min,
            omega_max=params.omega_max,
            tau_up=params.motor_tau,
            tau_down=params.motor_tau,
            rotor_inertia=params.Ir,
            mass=params.m,
            inertia=params.inertia,
            linear_drag=params.translational_drag,
            rotational_drag=params.Ar,
            g=params.g,
            prop_radius=0.1,
            description="the paper's plus quadrotor (QuadParams)",
            sources=cited,
        )

    def plus_quad_mismatch(self) -> str:
        """Why this airframe is not the paper's plus quad (empty string when it is; :meth:`to_quad_params`)."""
        from quadsim.physics.mixer import ROTOR_DIRECTIONS, ROTOR_SPIN

        if self.n_rotors != 4:
            return f"it has {self.n_rotors} rotors, the paper's quad 4"
        arm = float(self.positions[0, 0])
        if arm <= 0:  # rotor 1 is not on +x: compare with the plus layout of its own arm length
            arm = float(np.linalg.norm(self.positions[0]))
        expected = arm * ROTOR_DIRECTIONS
        for i in range(4):
            if not np.allclose(self.positions[i], expected[i], rtol=1e-12, atol=1e-15):
                where = self.positions[i].tolist()
                return f"rotor {i + 1} is at {where}, the plus layout has it at {expected[i].tolist()}"
        if not np.array_equal(self.spins, ROTOR_SPIN):
            return f"its spins are {list(self.rotor_spins)}, the paper's {ROTOR_SPIN.astype(int).tolist()}"
        for name in ("kf", "km"):
            if len(set(getattr(self, name))) != 1:
                return f"its rotors have different {name} {list(getattr(self, name))}"
        if not self.is_diagonal:
            return "its inertia tensor has products of inertia"
        if self.tau_up != self.tau_down:
            return f"its motors have tau_up = {self.tau_up:g} s != tau_down = {self.tau_down:g} s"
        return ""

    def to_quad_params(self) -> QuadParams:
        """The :class:`~quadsim.physics.params.QuadParams` of a paper-layout plus quad (ValueError otherwise).

        ``Airframe.preset("paper").to_quad_params() == QuadParams.preset("paper")``, likewise ``luukkonen``.
        """
        why = self.plus_quad_mismatch()
        if why:
            raise ValueError(f"Airframe {self.name!r} is not the paper's plus quad ({why}): no QuadParams for it")
        Ixx, Iyy, Izz = np.diag(self.inertia_matrix).tolist()
        Ax, Ay, Az = self.linear_drag
        return QuadParams(
            m=self.mass, Ixx=Ixx, Iyy=Iyy, Izz=Izz, Ax=Ax, Ay=Ay, Az=Az, Ar=self.rotational_drag,
            L=float(self.positions[0, 0]), k=self.kf[0], b=self.km[0], Ir=self.rotor_inertia, g=self.g,
            omega_min=self.omega_min, omega_max=self.omega_max, motor_tau=self.tau_up,
        )  # fmt: skip

    @classmethod
    def describe(cls) -> list[tuple[str, str, str]]:
        """(field, unit, meaning) of every field."""
        return [(f.name, f.metadata["unit"], f.metadata["doc"]) for f in dataclasses.fields(cls)]


def _unit(name: str) -> str:
    return Airframe.__dataclass_fields__[name].metadata["unit"]


def _real_array(name: str, value: Any, *, scalar: bool = False) -> np.ndarray:
    """``value`` as a finite float array; ValueError naming ``Airframe.name`` otherwise."""
    try:
        if isinstance(value, bool) or (scalar and isinstance(value, str)):
            raise TypeError
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"Airframe.{name} must be real numbers ({_unit(name)}), got {value!r}") from None
    if scalar and array.ndim != 0:
        raise ValueError(f"Airframe.{name} must be one number ({_unit(name)}), got {value!r}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"Airframe.{name} must be finite ({_unit(name)}), got {value!r}")
    return array


def _check_rigid_body(name: str, inertia: np.ndarray, context: str) -> None:
    """Positive-definite with principal moments I1 + I2 >= I3 (every rigid body's; MuJoCo refuses others)."""
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0:
        raise ValueError(
            f"Airframe.{name}: the inertia tensor{context} must be positive-definite (kg m^2), principal moments "
            f"{moments.tolist()}"
        )
    if moments[0] + moments[1] < moments[2] * (1 - 1e-12):
        raise ValueError(
            f"Airframe.{name}: the principal moments of inertia{context} must obey I1 + I2 >= I3 (every rigid body "
            f"does; MuJoCo refuses others), got {moments.tolist()} kg m^2 "
            f"({moments[0] + moments[1]:g} < {moments[2]:g})"
        )


# ---------------------------------------------------------------------- presets
_GPD = "gym-pybullet-drones (github:utiasDSL/gym-pybullet-drones)"
_ROTORS = "RotorS (github:ethz-asl/rotors_simulator)"
_ROTORPY = "RotorPy (github:spencerfolk/rotorpy), rotorpy/vehicles/hummingbird_params.py"


def _paper() -> Airframe:
    return Airframe.from_quad_params(QUAD_PRESETS["paper"], name="paper", sources={"preset": "paper §VI, NOTES.md"})


def _luukkonen() -> Airframe:
    return Airframe.from_quad_params(
        QUAD_PRESETS["luukkonen"],
        name="luukkonen",
        sources={
            "preset": "Luukkonen 2011 throughout (QuadParams.preset('luukkonen'))",
            "linear_drag": "Luukkonen 2011: Ax = Ay = Az = 0.25 kg/s",
            "rotational_drag": "Luukkonen 2011: no rotational drag (Ar = 0)",
        },
    ).replace(description="Luukkonen's (2011) plus quadrotor (QuadParams)")


def _crazyflie(layout: str) -> Airframe:
    """Crazyflie 2.x as gym-pybullet-drones' cf2x.urdf / cf2p.urdf and BaseAviary carry it."""
    urdf = f"gym_pybullet_drones/assets/cf2{layout}.urdf"
    m, arm, g, t2w = 0.027, 0.0397, 9.8, 2.25
    kf, km = 3.16e-10 / RPM**2, 7.94e-12 / RPM**2  # N/rpm^2 -> N s^2/rad^2, N m/rpm^2 -> N m s^2/rad^2
    if layout == "x":
        a = arm / math.sqrt(2)  # BaseAviary._dynamics: x/y torques with L/sqrt(2); the urdf rounds it to 0.028 m
        positions = [(a, -a, 0.0), (-a, -a, 0.0), (-a, a, 0.0), (a, a, 0.0)]
        inertia = (1.4e-5, 1.4e-5, 2.17e-5)
        where = "prop0..3_link at (0.028, -0.028), (-0.028, -0.028), (-0.028, 0.028), (0.028, 0.028) m"
    else:
        positions = [(arm, 0.0, 0.0), (0.0, arm, 0.0), (-arm, 0.0, 0.0), (0.0, -arm, 0.0)]
        inertia = (2.3951e-5, 2.3951e-5, 3.2347e-5)
        where = "prop0..3_link at (+L, 0), (0, +L), (-L, 0), (0, -L)"
    hover = math.sqrt(m * g / (4 * kf))  # rad/s, as BaseAviary's HOVER_RPM
    citation = "Förster 2015 (ETH), Landry 2015 (MIT), Luis and Le Ny 2016, as cited in the urdf"
    return Airframe(
        name=f"crazyflie2{layout}",
        rotor_positions=positions,
        rotor_spins=(1, -1, 1, -1),
        kf=kf,
        km=km,
        omega_min=0.0,
        omega_max=math.sqrt(t2w * m * g / (4 * kf)),
        rotor_inertia=0.0,
        mass=m,
        inertia=inertia,
        linear_drag=(9.1785e-7 * 4 * hover, 9.1785e-7 * 4 * hover, 10.311e-7 * 4 * hover),
        rotational_drag=0.0,
        g=g,
        prop_radius=2.31348e-2,
        description=f"Bitcraze Crazyflie 2.x, {'X' if layout == 'x' else 'plus'} layout (gym-pybullet-drones)",
        sources={
            "preset": f"{_GPD}, {urdf} and gym_pybullet_drones/envs/BaseAviary.py; {citation}",
            "rotor_positions": f"{urdf}: arm = 0.0397 m, {where}",
            "rotor_spins": "BaseAviary._dynamics: z_torque = -t0 + t1 - t2 + t3 (rotors 0 and 2 counter-clockwise)",
            "kf": f"{urdf}: kf = 3.16e-10 N/rpm^2 = 3.16e-10 (60 / 2 pi)^2 N s^2/rad^2",
            "km": f"{urdf}: km = 7.94e-12 N m/rpm^2 = 7.94e-12 (60 / 2 pi)^2 N m s^2/rad^2",
            "omega_max": f"{urdf}: thrust2weight = 2.25 -> sqrt(2.25 m g / (4 kf)) (BaseAviary MAX_RPM)",
            "omega_min": "BaseAviary: rotor speeds clipped to [0, MAX_RPM]",
            "tau_up": "none: gym-pybullet-drones applies rotor speeds at once",
            "tau_down": "none: gym-pybullet-drones applies rotor speeds at once",
            "rotor_inertia": "0: gym-pybullet-drones has no gyroscopic rotor term",
            "mass": f"{urdf}: mass 0.027 kg",
            "inertia": f"{urdf}: ixx = iyy = {inertia[0]:g}, izz = {inertia[2]:g} kg m^2",
            "linear_drag": f"hover linearisation of BaseAviary._drag (Physics.PYB_DRAG; Physics.PYB has none): "
            f"{urdf} drag_coeff_xy = 9.1785e-7, drag_coeff_z = 10.311e-7 kg/rad times the sum of the 4 hover "
            "rotor speeds (rad/s); body frame there, world frame here (equal at hover)",
            "rotational_drag": "0: none in gym-pybullet-drones",
            "g": "BaseAviary: G = 9.8 m/s^2",
            "prop_radius": f"{urdf}: prop_radius = 2.31348e-2 m",
        },
    )


def _rotor_box_inertia(mass_rotor: float, radius_rotor: float) -> float:
    """RotorS' rotor as a cuboid (multirotor_base.xacro box_inertia, x = radius, y = 0.015 m, z = 0.003 m): I_zz
    = m (x^2 + y^2) / 12 at the real rotor mass (the xacro multiplies mass by rotor_velocity_slowdown_sim = 10 and
    divides the simulated rotor speed by 10: the same angular momentum)."""
    return 0.0833333 * mass_rotor * (radius_rotor**2 + 0.015**2)


def _rotors_drag(n: int, mass: float, kf: float, g: float = 9.81) -> tuple[float, float, float]:
    """Hover linearisation of RotorS' rotor drag -|w| c v_perp (gazebo_motor_model.cpp) summed over n rotors."""
    hover = math.sqrt(mass * g / (n * kf))
    c = n * hover * 8.06428e-5
    return (c, c, 0.0)


def _hummingbird() -> Airframe:
    xacro = "rotors_description/urdf/hummingbird.xacro"
    kf, m, arm, top = 8.54858e-06, 0.68, 0.17, 0.01
    return Airframe(
        name="hummingbird",
        rotor_positions=[(arm, 0.0, top), (0.0, arm, top), (-arm, 0.0, top), (0.0, -arm, top)],
        rotor_spins=(-1, 1, -1, 1),
        kf=kf,
        km=0.016 * kf,
        omega_min=0.0,
        omega_max=838.0,
        tau_up=0.0125,
        tau_down=0.025,
        rotor_inertia=_rotor_box_inertia(0.009, 0.1),
        mass=m,
        inertia=(0.007, 0.007, 0.012),
        linear_drag=_rotors_drag(4, m, kf),
        rotational_drag=0.0,
        g=9.81,
        prop_radius=0.1,
        description="AscTec Hummingbird quadrotor, plus layout (RotorS)",
        sources={
            "preset": f"{_ROTORS}, {xacro} (values from Wang et al., 'Novel Dynamic Inversion Architecture Design "
            "for Quadrocopter Control', per the xacro)",
            "rotor_positions": f"{xacro}: arm_length 0.17 m, rotor_offset_top 0.01 m; rotors front (+x), left "
            "(+y), back (-x), right (-y)",
            "rotor_spins": f"{xacro}: front cw, left ccw, back cw, right ccw; gazebo_motor_model.cpp drag torque "
            "-turning_direction * thrust * moment_constant with ccw = +1",
            "kf": f"{xacro}: motor_constant 8.54858e-06 (N s^2/rad^2)",
            "km": f"{xacro}: moment_constant 0.016 m times motor_constant",
            "omega_max": f"{xacro}: max_rot_velocity 838 rad/s",
            "tau_up": f"{xacro}: time_constant_up 0.0125 s (RotorS lags the rotor speed)",
            "tau_down": f"{xacro}: time_constant_down 0.025 s",
            "rotor_inertia": f"{xacro}: cuboid rotor, mass_rotor 0.009 kg, radius_rotor 0.1 m (box_inertia)",
            "mass": f"{xacro}: mass 0.68 kg",
            "inertia": f"{xacro}: body_inertia ixx = iyy = 0.007, izz = 0.012 kg m^2",
            "linear_drag": "hover linearisation of RotorS rotor drag (rotor_drag_coefficient 8.06428e-05 kg/rad, "
            "-|w| c v_perpendicular per rotor): Ax = Ay = 4 w_hover c, Az = 0",
            "rotational_drag": "0: RotorS has no body-rate damping (its rolling moment is a rotor-drag effect)",
            "g": "standard gravity",
            "prop_radius": f"{xacro}: radius_rotor 0.1 m",
        },
    )


def _hummingbird_rotorpy() -> Airframe:
    d, kf, m = 0.17, 5.57e-06, 0.500
    s = 0.70710678118 * d
    hover = math.sqrt(m * 9.81 / (4 * kf))
    return Airframe(
        name="hummingbird_rotorpy",
        rotor_positions=[(s, s, 0.0), (s, -s, 0.0), (-s, -s, 0.0), (-s, s, 0.0)],
        rotor_spins=(-1, 1, -1, 1),
        kf=kf,
        km=1.36e-07,
        omega_min=0.0,
        omega_max=1500.0,
        tau_up=0.005,
        tau_down=0.005,
        rotor_inertia=0.0,
        mass=m,
        inertia=(3.65e-3, 3.68e-3, 7.03e-3),
        linear_drag=(4 * hover * 1.19e-04, 4 * hover * 1.19e-04, 4 * hover * 2.32e-04),
        rotational_drag=0.0,
        g=9.81,
        prop_radius=0.10,
        description="AscTec Hummingbird quadrotor, X layout (RotorPy)",
        sources={
            "preset": _ROTORPY,
            "rotor_positions": "rotor_pos r1..r4 = 0.17 (+-0.70710678118, +-0.70710678118, 0) m",
            "rotor_spins": "rotor_directions [1, -1, 1, -1] is the yaw torque's sign (multirotor.py M_yaw = "
            "rotor_dir k_m w^2): the rotor spins the other way",
            "kf": "k_eta 5.57e-06 N/(rad/s)^2",
            "km": "k_m 1.36e-07 N m/(rad/s)^2",
            "omega_min": "rotor_speed_min 0 rad/s",
            "omega_max": "rotor_speed_max 1500 rad/s",
            "tau_up": "tau_m 0.005 s (one time constant both ways)",
            "tau_down": "tau_m 0.005 s",
            "rotor_inertia": "0: RotorPy has no gyroscopic rotor term",
            "mass": "mass 0.500 kg",
            "inertia": "Ixx 3.65e-3, Iyy 3.68e-3, Izz 7.03e-3 kg m^2, no products",
            "linear_drag": "hover linearisation of RotorPy's rotor drag H = -w diag(k_d, k_d, k_z) v per rotor "
            "(k_d 1.19e-04, k_z 2.32e-04 kg/rad): A = 4 w_hover (k_d, k_d, k_z); its quadratic parasitic drag "
            "c_D is zero at hover",
            "rotational_drag": "0: RotorPy's rotor drag also damps body rates through the hub velocities; not modelled",
            "g": "multirotor.py: g = 9.81 m/s^2",
            "prop_radius": "rotor_radius 0.10 m",
        },
    )


#: Firefly spins in RotorS' rotor order (front_left, left, back_left, back_right, right, front_right).
FIREFLY_SPINS = "PNPNPN"


def _firefly(spins: str = FIREFLY_SPINS) -> Airframe:
    xacro = "rotors_description/urdf/firefly.xacro"
    kf, m, arm, top = 8.54858e-06, 1.5, 0.215, 0.037
    rotor_inertia = _rotor_box_inertia(0.005, 0.1)
    name = "firefly" if spins == FIREFLY_SPINS else f"firefly_{spins.lower()}"
    spin_source = (
        f"{xacro}: front_left ccw, left cw, back_left ccw, back_right cw, right ccw, front_right cw (P N P N P N)"
        if spins == FIREFLY_SPINS
        else f"the {spins} hexacopter of Schneider et al. 2012 (fault-tolerant hexacopter; Du, Quan and Cai 2015 "
        f"compare it with P N P N P N) on RotorS' firefly geometry: rotors in RotorS' order, P = counter-clockwise"
    )
    return Airframe(
        name=name,
        rotor_positions=ring_positions(6, arm, start_deg=30.0, z=top),
        rotor_spins=spins,
        kf=kf,
        km=0.016 * kf,
        omega_min=0.0,
        omega_max=838.0,
        tau_up=0.0125,
        tau_down=0.025,
        rotor_inertia=rotor_inertia,
        mass=m,
        inertia=(0.0347563, 0.0458929, 0.0806),
        linear_drag=_rotors_drag(6, m, kf),
        rotational_drag=0.0,
        g=9.81,
        prop_radius=0.1,
        description=f"AscTec Firefly hexacopter, rotors {' '.join(spins)} (RotorS geometry)",
        sources={
            "preset": f"{_ROTORS}, {xacro}",
            "rotor_positions": f"{xacro}: arm_length 0.215 m at 30, 90, ..., 330 degrees (cos30, sin30 of the "
            "xacro), rotor_offset_top 0.037 m",
            "rotor_spins": spin_source,
            "kf": f"{xacro}: motor_constant 8.54858e-06 (N s^2/rad^2)",
            "km": f"{xacro}: moment_constant 0.016 m times motor_constant",
            "omega_max": f"{xacro}: max_rot_velocity 838 rad/s",
            "tau_up": f"{xacro}: time_constant_up 0.0125 s (RotorS lags the rotor speed)",
            "tau_down": f"{xacro}: time_constant_down 0.025 s",
            "rotor_inertia": f"{xacro}: cuboid rotor, mass_rotor 0.005 kg, radius_rotor 0.1 m (box_inertia)",
            "mass": f"{xacro}: mass 1.5 kg",
            "inertia": f"{xacro}: ixx 0.0347563, iyy 0.0458929 kg m^2. Its izz 0.0977 violates Ixx + Iyy >= Izz "
            "(0.0806492 kg m^2), which every rigid body obeys and MuJoCo enforces: izz = 0.0806 here, just below "
            "that flat-body limit (the rotor flywheel takes I_r/2 from each transverse axis)",
            "linear_drag": "hover linearisation of RotorS rotor drag (rotor_drag_coefficient 8.06428e-05 kg/rad, "
            "-|w| c v_perpendicular per rotor): Ax = Ay = 6 w_hover c, Az = 0",
            "rotational_drag": "0: RotorS has no body-rate damping",
            "g": "standard gravity",
            "prop_radius": f"{xacro}: radius_rotor 0.1 m",
        },
    )


#: Preset name -> builder (each call returns the same, equal Airframe).
AIRFRAME_PRESETS: dict[str, Callable[[], Airframe]] = {
    "paper": _paper,
    "luukkonen": _luukkonen,
    "crazyflie2x": lambda: _crazyflie("x"),
    "crazyflie2p": lambda: _crazyflie("p"),
    "hummingbird": _hummingbird,
    "hummingbird_rotorpy": _hummingbird_rotorpy,
    "firefly": _firefly,
    "firefly_ppnnpn": lambda: _firefly("PPNNPN"),
}


@functools.cache
def _preset_cached(name: str) -> Airframe:
    return AIRFRAME_PRESETS[name]()


def presets_table(names: Sequence[str] | None = None) -> str:
    """A Markdown table of the presets: rotors, mass, arm, thrust-to-weight, hover speed, motor lag and source."""
    lines = [
        "| preset | rotors | mass | arm | thrust/weight | hover speed | motor lag up/down | source |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in names or AIRFRAME_PRESETS:
        a = Airframe.preset(name)
        arm = float(np.max(np.linalg.norm(a.positions[:, :2], axis=1)))
        hover = float(np.max(a.rotor_speeds(a.hover_thrusts())))
        spins = "".join("P" if s > 0 else "N" for s in a.rotor_spins)
        lag = "none" if a.tau_up == a.tau_down == 0 else f"{a.tau_up * 1e3:g}/{a.tau_down * 1e3:g} ms"
        lines.append(
            f"| `{name}` | {a.n_rotors} ({spins}) | {a.mass:g} kg | {arm:.4g} m | {a.thrust_to_weight:.2f} | "
            f"{hover:.0f} rad/s | {lag} | {a.source('preset')} |"
        )
    return "\n".join(lines)
