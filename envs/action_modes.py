"""What an agent commands: the ``action=`` modes of the QuadFault envs (:class:`~quadsim.envs.axis_task.AxisTask`).

Every mode's action is a ``Box(-1, 1)`` of float32, mapped to physical commands by the formulas below; an action of
zeros hovers (where the mode commands the whole vehicle). Each mode turns the agent's action into the two hooks of
:meth:`quadsim.simulation.ClosedLoop.step`, once per control period: ``override`` (virtual accelerations, the input
of eq 27) and ``command`` (channels of the generalised input u = [T, tau_phi, tau_theta, tau_psi] after eq 27).

``"axis"`` (1,) -- the paper's task (QuadFault-v0)
    v_axis = a * v_max of one axis (:func:`quadsim.agents.pid.default_limits`: m/s^2 on z, rad/s^2 on the angles);
    the PID holds the other three channels.
``"virtual_accel"`` (4,)
    v = a * v_max on [z, phi, theta, psi], all four through eq (27); the PID's output is unused.
``"thrust_rates"`` (4,)
    a_0 the collective thrust T (N), a_1..3 body-rate set-points omega* = a * :data:`RATE_LIMIT` (rad/s, body
    frame), tracked every control period by an inner rate loop on the (ideal) gyro omega:

        tau = J (K (omega* - omega) + D omega) + omega x J omega

    with J = diag(Ixx, Iyy, Izz), K = :data:`RATE_GAIN` and D the channel damping of the linear model
    (:func:`quadsim.control.feedback_linearization.channel_damping`, Ar / I), so that, on the model,
    omega_dot = K (omega* - omega): a first-order rate response of time constant 1/K.
``"rotors"`` (R,)
    a_i the thrust f_i of rotor i (N), through the mixer's eq (8) (u = M f): the rotor thrusts themselves.

Thrusts map piecewise linearly so that a = 0 hovers: f = f_h + a (f_max - f_h) for a >= 0, f_h + a (f_h - f_min)
for a < 0, with f_h = m g / 4 per rotor (T: m g, and 4 f_max, 4 f_min).

Any airframe (the envs' ``airframe=``, an :class:`~quadsim.physics.airframe.Airframe` that is not the paper's plus
quad) has R rotors: ``"rotors"`` is (R,), each rotor mapped as above between its own limits f_min,i = kf_i
omega_min^2 and f_max,i = kf_i omega_max^2 about its hover thrust f_h,i (:meth:`Airframe.hover_thrusts`: m g / R on
symmetric layouts), and reaches the vehicle as its wrench u = B f (B the airframe's 4 x R effectiveness matrix),
which the loop allocates back to the rotors (:class:`~quadsim.physics.allocation.Allocator`): with R > 4 the part
of f in the null space of B (thrusts that cancel) is not flown, and a = 0 hovers (B f_h = [m g, 0, 0, 0]).
``"thrust_rates"``' collective thrust maps about m g between sum_i f_min,i and sum_i f_max,i; its rate loop uses
the airframe's inertia tensor J (with products of inertia where it has them). The plus quad (no airframe,
``"paper"``, ``"luukkonen"``) keeps the arithmetic above.

Where faults, the observer and FTC act (every mode flies the same loop from u on):

==============  =============  ================  ============  ========  =========================================
mode            sensor faults  actuator faults   rotor faults  observer  FTC
==============  =============  ================  ============  ========  =========================================
axis            yes            yes               yes           yes       input and output side (the PID's y)
virtual_accel   yes            yes               yes           yes       input side; output side on observations
thrust_rates    yes            yes               yes           yes       input side on T and tau; output side on
                                                                         observations (the rate loop reads the gyro)
rotors          yes            yes               yes           yes       input side (u = M f compensated, remixed);
                                                                         output side on observations
==============  =============  ================  ============  ========  =========================================

Sensor faults and noise corrupt what the controllers and the ``paper``/``sensors`` observations see; the
``state`` observation is the true state.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from quadsim import kernels
from quadsim.agents.pid import AXES, default_limits
from quadsim.control.feedback_linearization import channel_damping
from quadsim.control.rate_loop import RATE_GAIN, RateLoop
from quadsim.physics.airframe import Airframe
from quadsim.physics.mixer import Mixer
from quadsim.physics.params import QuadParams, RigidBodyParams

__all__ = ["ACTIONS", "RATE_GAIN", "RATE_LIMIT", "ActionMode", "action_mode", "hover_map"]

ACTIONS = ("axis", "virtual_accel", "thrust_rates", "rotors")
#: Body-rate set-points at a = +-1 of ``thrust_rates`` (roll, pitch, yaw; rad/s).
RATE_LIMIT = np.array([4.0, 4.0, 2.0])


def hover_map(a: np.ndarray, hover: float, low: float, high: float) -> np.ndarray:
    """Thrust (N) from a normalised action in [-1, 1]: ``hover`` at 0, ``high`` at +1, ``low`` at -1 (linear on
    each side)."""
    return np.where(a >= 0.0, hover + a * (high - hover), hover + a * (hover - low))


class ActionMode:
    """One ``action=`` mode for N vehicles (module docstring): its space and the loop hooks of a period.

    ``params`` is the vehicle's design (``SimulationConfig.design``): the plus quad's :class:`QuadParams`, or an
    :class:`~quadsim.physics.airframe.Airframe` flown through its allocation (module docstring).
    """

    def __init__(self, name: str, params: QuadParams | Airframe, *, axis_index: int = 3) -> None:
        self.name = name
        self.params = params
        self.axis_index = axis_index
        airframe = params if isinstance(params, Airframe) else None
        #: Rotors R: 4 on the plus quad.
        self.n_rotors = 4 if airframe is None else airframe.n_rotors
        self.dim = 1 if name == "axis" else (self.n_rotors if name == "rotors" else 4)
        self.space = spaces.Box(-1.0, 1.0, shape=(self.dim,), dtype=np.float32)
        limits = default_limits(params)
        #: v_max of [z, phi, theta, psi] (m/s^2, rad/s^2).
        self.accel_limit = np.array([limits[a][1] for a in AXES])
        body: QuadParams | RigidBodyParams = params if airframe is None else airframe.rigid_body()
        self.inertia = np.array(body.inertia)
        #: The inertia tensor J (kg m^2) where it has products of inertia (the rate loop's coupled torques), else None.
        self.inertia_matrix = body.inertia_matrix if getattr(body, "has_products", False) else None
        self.damping = channel_damping(body)[1:]
        #: The rate loop of ``thrust_rates`` (quadsim.control.rate_loop; any N rows), None for the other modes.
        self.rate_loop = RateLoop([body]) if name == "thrust_rates" else None
        self.airframe = airframe
        if airframe is None:
            self.mixer = Mixer(params)
            self.rotor = (params.hover_thrust / 4.0, params.thrust_min, params.thrust_max)
            self.collective = tuple(4 * x for x in self.rotor)
        else:
            self.mixer = None
            self.rotor = (airframe.hover_thrusts(), airframe.thrust_min, airframe.thrust_max)
            self.collective = (airframe.hover_thrust, float(airframe.thrust_min.sum()),
                               float(airframe.thrust_max.sum()))  # fmt: skip
        self._collective = np.array(self.collective, dtype=float)
        #: True when the mode reads the state every period (the rate loop); the others are fixed over an agent step.
        self.per_period = name == "thrust_rates"

    def hooks(self, a: np.ndarray, body_rates: np.ndarray | None = None) -> tuple[dict | None, dict | None]:
        """(override, command) of :meth:`~quadsim.simulation.ClosedLoop.step` for the (N, dim) clipped actions
        ``a`` (an override dict of the axes set, or the (N, 4) command of all four channels); ``body_rates`` (N, 3,
        rad/s) is the gyro for ``thrust_rates``."""
        if self.name == "axis":
            return {self.axis_index: a[:, 0] * self.accel_limit[self.axis_index]}, None
        if self.name == "virtual_accel":
            v = a * self.accel_limit
            return {i: v[:, i] for i in range(4)}, None
        if self.name == "rotors":
            f = hover_map(a, *self.rotor)
            return None, self.mixer.wrench(f) if self.airframe is None else self.airframe.wrench(f)
        omega = body_rates
        u = np.empty((len(a), 4))  # the command of all four channels: the loop's (N, 4) command hook
        if self.inertia_matrix is None:  # the whole command compiled (hover_map and the rate loop)
            kernels.thrust_rates(a, self._collective, RATE_LIMIT, RATE_GAIN, self.damping, self.inertia, omega, u)
            return None, u
        u[:, 0] = hover_map(a[:, 0], *self.collective)
        u[:, 1:] = self.rate_loop.torques(a[:, 1:] * RATE_LIMIT, omega)  # tau = J v + omega x (J omega), J a tensor
        return None, u


def action_mode(name: str, params: QuadParams | Airframe, axis: str) -> ActionMode:
    """The :class:`ActionMode` ``name`` (one of :data:`ACTIONS`); ``axis`` is the axis of the ``"axis"`` mode."""
    if not (isinstance(name, str) and name in ACTIONS):
        raise ValueError(f"QuadFaultEnv: action must be one of {ACTIONS}, got {name!r}")
    return ActionMode(name, params, axis_index=AXES.index(axis))
