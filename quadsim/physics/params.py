"""Physical parameters of the quadcopter: the single source of truth.

Every constant the model, the reference equations, the mixer and the linear model use lives in
:class:`QuadParams`. Each field carries its unit and its source in the dataclass metadata
(``QuadParams.describe()`` prints the table of docs/explanation/model.md).

Two presets are provided (see ``../shared/paper/NOTES.md``):

``paper``
    the values printed in the paper's Section VI (m, I, Ax, Ay, Az, Ar), completed by Luukkonen (2011)
    for the constants the paper does not print (L, k, b, I_r).
``luukkonen``
    Luukkonen (2011) throughout: Ax = Ay = Az = 0.25 kg/s and no rotational drag (Ar = 0).

Rotor speed limits are our choice (the paper gives none): ``omega_max = 1000 rad/s`` gives a maximum
thrust of ``4 k omega_max^2 = 11.92 N``, a thrust-to-weight ratio of 2.6 for the 0.468 kg vehicle, in the
2-3 range of small quadcopters; hover needs about 620 rad/s. ``omega_min = 0``: rotors do not reverse.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["PRESETS", "ParamsStack", "QuadParams", "RigidBodyParams", "stack_params"]


def _p(default: float, unit: str, source: str, *, allow_zero: bool = False) -> Any:
    return field(default=default, metadata={"unit": unit, "source": source, "allow_zero": allow_zero})


@dataclass(frozen=True, kw_only=True)
class QuadParams:
    """Physical constants of the plus-configuration quadcopter (SI units).

    Invalid values raise :class:`ValueError` naming the field and the allowed range.
    Build one from a preset with :meth:`preset`, change fields with :meth:`replace`.
    """

    m: float = _p(0.468, "kg", "paper §VI")
    Ixx: float = _p(4.856e-3, "kg m^2", "paper §VI")
    Iyy: float = _p(4.856e-3, "kg m^2", "paper §VI (Iyy = Ixx)")
    Izz: float = _p(8.801e-3, "kg m^2", "paper §VI")
    Ax: float = _p(0.3, "kg/s", "paper §VI (Luukkonen 2011: 0.25)", allow_zero=True)
    Ay: float = _p(0.3, "kg/s", "paper §VI (Luukkonen 2011: 0.25)", allow_zero=True)
    Az: float = _p(0.25, "kg/s", "paper §VI", allow_zero=True)
    Ar: float = _p(0.2, "N m s/rad", "paper §VI (not in Luukkonen 2011)", allow_zero=True)
    L: float = _p(0.225, "m", "Luukkonen 2011 (not printed in the paper)")
    k: float = _p(2.980e-6, "N s^2", "Luukkonen 2011, lift constant f_i = k w_i^2")
    b: float = _p(1.140e-7, "N m s^2", "Luukkonen 2011, drag constant tau_mi = b w_i^2")
    Ir: float = _p(3.357e-5, "kg m^2", "Luukkonen 2011, rotor inertia I_m", allow_zero=True)
    g: float = _p(9.81, "m/s^2", "standard gravity")
    omega_min: float = _p(0.0, "rad/s", "our choice: rotors do not reverse", allow_zero=True)
    omega_max: float = _p(1000.0, "rad/s", "our choice: thrust-to-weight 2.6")
    motor_tau: float = _p(0.0, "s", "our option: first-order motor lag, 0 = ideal (paper eq 7)", allow_zero=True)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"QuadParams.{f.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"QuadParams.{f.name} must be finite, got {value!r}")
            if f.metadata["allow_zero"]:
                if value < 0:
                    raise ValueError(f"QuadParams.{f.name} must be >= 0 ({f.metadata['unit']}), got {value!r}")
            elif value <= 0:
                raise ValueError(f"QuadParams.{f.name} must be > 0 ({f.metadata['unit']}), got {value!r}")
        if self.omega_max <= self.omega_min:
            raise ValueError(
                f"QuadParams.omega_max must be > omega_min = {self.omega_min} rad/s, got {self.omega_max!r}"
            )
        if self.hover_omega >= self.omega_max:
            raise ValueError(
                f"QuadParams.omega_max must exceed the hover rotor speed {self.hover_omega:.1f} rad/s "
                f"(sqrt(m g / 4 k)), got {self.omega_max!r}"
            )
        # Derived quantities overflow for huge (finite) fields: 1e154 rad/s squared is inf, k omega^2 an OverflowError.
        for name, formula, culprit in (
            ("thrust_max", "k omega_max^2", "omega_max"), ("thrust_min", "k omega_min^2", "omega_min"),
            ("yaw_per_thrust", "b / k", "b"), ("hover_thrust", "m g", "m"),
        ):  # fmt: skip
            try:
                derived = getattr(self, name)
            except OverflowError:
                derived = math.inf
            if not math.isfinite(derived):
                raise ValueError(
                    f"QuadParams.{culprit} must keep {name} = {formula} finite, got {getattr(self, culprit)!r}"
                )
        # The gyroscopic flywheel of the MJCF takes I_r/2 from the roll and pitch inertia (model.py).
        if min(self.Ixx, self.Iyy) <= 2 * self.Ir:
            raise ValueError(
                f"QuadParams.Ir must be < min(Ixx, Iyy)/2 = {min(self.Ixx, self.Iyy) / 2:g}, got {self.Ir!r}"
            )

    # ------------------------------------------------------------------ construction
    @classmethod
    def preset(cls, name: str = "paper", **overrides: float) -> QuadParams:
        """A named preset (``paper`` or ``luukkonen``) with optional field overrides."""
        if name not in PRESETS:
            raise ValueError(f"unknown vehicle preset {name!r}; allowed: {sorted(PRESETS)}")
        return PRESETS[name].replace(**overrides)

    def replace(self, **overrides: float) -> QuadParams:
        """A copy with some fields changed; unknown field names raise ValueError."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ValueError(f"unknown QuadParams field(s) {unknown}; allowed: {sorted(names)}")
        return dataclasses.replace(self, **overrides)

    # ------------------------------------------------------------------ derived quantities
    @property
    def hover_thrust(self) -> float:
        """Total thrust that balances gravity, m g (N)."""
        return self.m * self.g

    @property
    def hover_omega(self) -> float:
        """Rotor speed at hover, sqrt(m g / 4 k) (rad/s)."""
        return math.sqrt(self.m * self.g / (4.0 * self.k))

    @property
    def thrust_min(self) -> float:
        """Minimum thrust of one rotor, k omega_min^2 (N)."""
        return self.k * self.omega_min**2

    @property
    def thrust_max(self) -> float:
        """Maximum thrust of one rotor, k omega_max^2 (N)."""
        return self.k * self.omega_max**2

    @property
    def yaw_per_thrust(self) -> float:
        """Yaw reaction torque per newton of rotor thrust, b/k (m)."""
        return self.b / self.k

    @property
    def inertia(self) -> tuple[float, float, float]:
        """Principal moments of inertia (Ixx, Iyy, Izz) (kg m^2)."""
        return (self.Ixx, self.Iyy, self.Izz)

    @property
    def translational_drag(self) -> tuple[float, float, float]:
        """World-frame drag coefficients (Ax, Ay, Az) (kg/s), eq (25)."""
        return (self.Ax, self.Ay, self.Az)

    @classmethod
    def describe(cls) -> list[tuple[str, float, str, str]]:
        """(name, paper-preset value, unit, source) for every field."""
        base = PRESETS["paper"]
        return [
            (f.name, getattr(base, f.name), f.metadata["unit"], f.metadata["source"]) for f in dataclasses.fields(cls)
        ]


PRESETS: dict[str, QuadParams] = {
    "paper": QuadParams(),
    "luukkonen": QuadParams(Ax=0.25, Ay=0.25, Az=0.25, Ar=0.0),
}


@dataclass(frozen=True, kw_only=True)
class RigidBodyParams:
    """What the controllers, eq (27), the position hold and the observer's linear model need of any vehicle: its
    mass, inertia tensor, drag and gravity (SI units), with the field names of :class:`QuadParams`.

    The generalised input u = [T, tau_x, tau_y, tau_z] moves a rigid body the same way whatever makes it, so
    these designs need nothing of the rotors (the linear model's B matrix is [1/m; J^-1], its damping -A/m and
    -Ar J^-1; :mod:`quadsim.physics.linear_model`). :meth:`quadsim.physics.airframe.Airframe.rigid_body` gives an
    airframe's; the rotor-dependent parts (rotor limits, the allocation) stay with the
    :class:`~quadsim.physics.airframe.Airframe`.

    Parameters
    ----------
    name
        The airframe's name (for messages).
    m
        Mass (kg), > 0.
    Ixx, Iyy, Izz, Ixy, Ixz, Iyz
        Inertia tensor about the centre of mass in body axes (kg m^2): moments > 0, products (default 0).
    Ax, Ay, Az
        World-frame linear drag (kg/s), >= 0.
    Ar
        Body-frame rotational drag (N m s/rad), >= 0.
    g
        Gravity (m/s^2), > 0.
    """

    name: str = "rigid body"
    m: float
    Ixx: float
    Iyy: float
    Izz: float
    Ixy: float = 0.0
    Ixz: float = 0.0
    Iyz: float = 0.0
    Ax: float = 0.0
    Ay: float = 0.0
    Az: float = 0.0
    Ar: float = 0.0
    g: float = 9.81

    def __post_init__(self) -> None:
        rules = {"m": ">", "Ixx": ">", "Iyy": ">", "Izz": ">", "Ax": ">=", "Ay": ">=", "Az": ">=", "Ar": ">=", "g": ">"}
        for f in dataclasses.fields(self):
            if f.name == "name":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"RigidBodyParams.{f.name} must be a finite real number, got {value!r}")
            rule = rules.get(f.name)
            if (rule == ">" and value <= 0) or (rule == ">=" and value < 0):
                raise ValueError(f"RigidBodyParams.{f.name} must be {rule} 0, got {value!r}")
            object.__setattr__(self, f.name, float(value))

    @property
    def hover_thrust(self) -> float:
        """Total thrust that balances gravity, m g (N)."""
        return self.m * self.g

    @property
    def inertia(self) -> tuple[float, float, float]:
        """The moments of inertia (Ixx, Iyy, Izz) (kg m^2): the diagonal of :attr:`inertia_matrix`."""
        return (self.Ixx, self.Iyy, self.Izz)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """(3, 3) inertia tensor J (kg m^2), body axes."""
        return np.array(
            [[self.Ixx, self.Ixy, self.Ixz], [self.Ixy, self.Iyy, self.Iyz], [self.Ixz, self.Iyz, self.Izz]]
        )

    @property
    def has_products(self) -> bool:
        """Whether the inertia tensor has products of inertia (is not diagonal in body axes)."""
        return bool(self.Ixy or self.Ixz or self.Iyz)

    @property
    def translational_drag(self) -> tuple[float, float, float]:
        """World-frame drag coefficients (Ax, Ay, Az) (kg/s), eq (25)."""
        return (self.Ax, self.Ay, self.Az)


#: What a :class:`ParamsStack` holds: the plus quad's parameters, or any vehicle's rigid body.
_STACKABLE = (QuadParams, RigidBodyParams)


class ParamsStack:
    """The parameters of N vehicles side by side: every field and derived property of :class:`QuadParams` (or of
    :class:`RigidBodyParams`, for vehicles described by an airframe) as an array with a leading vehicle axis ((N,)
    for a number, (N, 3) for ``inertia``), computed by the items themselves (one source of truth), so code written
    for one vehicle's ``params.m`` runs unchanged on arrays.

    Parameters
    ----------
    params
        One :class:`QuadParams` or :class:`RigidBodyParams` per vehicle (at least one; they may be mixed, and then
        offer the attributes they share).
    """

    def __init__(self, params: Sequence[QuadParams | RigidBodyParams]) -> None:
        items = tuple(params)
        if not items or not all(isinstance(p, _STACKABLE) for p in items):
            raise ValueError("ParamsStack needs one or more QuadParams (or RigidBodyParams)")
        self.items = items
        self.uniform = all(p == items[0] for p in items)

    def __len__(self) -> int:
        return len(self.items)

    def __getattr__(self, name: str) -> np.ndarray:
        if name.startswith("_") or name in ("items", "uniform"):
            raise AttributeError(name)
        for cls in {type(p) for p in self.items}:
            known = name in cls.__dataclass_fields__ or isinstance(getattr(cls, name, None), property)
            if not known or name == "name":
                raise AttributeError(f"ParamsStack has no field or property {name!r} of {cls.__name__}")
        values = np.array([getattr(p, name) for p in self.items], dtype=float)
        values.flags.writeable = False
        self.__dict__[name] = values  # found by plain attribute lookup from now on
        return values


def stack_params(params: QuadParams | RigidBodyParams | Sequence[QuadParams | RigidBodyParams], n: int) -> ParamsStack:
    """A :class:`ParamsStack` of ``n`` vehicles from one QuadParams or RigidBodyParams (shared) or a sequence of
    ``n``."""
    items = (params,) * n if isinstance(params, _STACKABLE) else tuple(params)
    if len(items) != n:
        raise ValueError(f"params: need one QuadParams or {n} of them (one per vehicle), got {len(items)}")
    return ParamsStack(items)
