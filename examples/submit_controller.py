"""Submitting a controller to the benchmark: a user's module with a factory, scored by ``quadsim benchmark``.

The factory ``make(params=..., control_dt=..., n=...)`` returns a :class:`quadsim.control.Controller` for ``n``
vehicles of one design: ``params`` is what the run's vehicle is designed with, a
:class:`~quadsim.physics.params.QuadParams` (the plus quad of benchmark version 1) or a
:class:`~quadsim.physics.airframe.Airframe` (version 2 flies ``paper``, ``crazyflie2x`` and ``firefly``). The
controller returns virtual accelerations v = [v_z, v_phi, v_theta, v_psi] (m/s^2, rad/s^2) for the measurements
y = [z, phi, theta, psi] (m, rad); the loop turns them into thrust and torques (eq 27) and allocates them to the
rotors. This one is a PD on the attitude with the gyro's body rates w (rad/s), the optional ``gyro`` keyword of the
protocol::

    v_eta = Kp (eta_ref - eta) - Kd w,    Kp = wn^2,  Kd = 2 zeta wn   (per axis, psi's error wrapped to [-pi, pi))

clipped to the vehicle's virtual-acceleration limits (:func:`quadsim.agents.pid.default_limits`), and the paper's
PID on z (:class:`quadsim.agents.pid.AttitudeAltitudePID`'s z channel). Score it, from the repository's root (the
module must be importable where the chunks run, hence ``PYTHONPATH=.``)::

    PYTHONPATH=. quadsim benchmark --version 2 --quick --out out/mine \\
        --controller mine=examples.submit_controller:make

Run as a script, it flies the controller a few seconds on each airframe of version 2, healthy and with a rotor
losing 30 % of its thrust, and prints how each flight ended.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from quadsim.agents.pid import AttitudeAltitudePID, default_limits
from quadsim.physics.airframe import Airframe
from quadsim.physics.params import QuadParams
from quadsim.physics.rotations import wrap_angle

#: Natural frequency (rad/s) of roll, pitch and yaw, and the damping ratio of every axis.
BANDWIDTH = (10.0, 10.0, 4.0)
DAMPING = 0.9


class AttitudePD:
    """A PD on roll, pitch and yaw from the gyro, the paper's PID on z, for ``n`` vehicles (module docstring)."""

    def __init__(self, params: QuadParams | Airframe, control_dt: float, n: int) -> None:
        wn = np.array(BANDWIDTH)
        self.kp, self.kd = wn**2, 2.0 * DAMPING * wn
        limits = default_limits(params)
        self.lo = np.array([limits[a][0] for a in ("phi", "theta", "psi")])
        self.hi = np.array([limits[a][1] for a in ("phi", "theta", "psi")])
        self.altitude = AttitudeAltitudePID(params, control_dt, n=n)
        self.control_dt = control_dt
        self.last = None  # the angles of the last period, for a call without the gyro

    def reset(self, ids: np.ndarray | None = None) -> None:
        """Clear the altitude PID's integrator (and the last angles) of vehicles ``ids`` (default: all)."""
        self.altitude.reset(ids)
        self.last = None

    def virtual_acceleration(
        self, reference: np.ndarray, y: np.ndarray, *, gyro: np.ndarray | None = None
    ) -> np.ndarray:
        """v (N, 4) for set-points ``reference`` and measurements ``y`` (N, 4); ``gyro`` (N, 3) the body rates."""
        y = np.atleast_2d(np.asarray(y, dtype=float))
        reference = np.broadcast_to(np.asarray(reference, dtype=float), y.shape)
        eta = y[:, 1:4]
        if gyro is None:  # the angles' difference quotient
            rate = np.zeros_like(eta) if self.last is None else wrap_angle(eta - self.last) / self.control_dt
        else:
            rate = np.asarray(gyro, dtype=float).reshape(eta.shape)
        self.last = eta.copy()
        error = reference[:, 1:4] - eta
        error[:, 2] = wrap_angle(error[:, 2])
        v = np.empty_like(y)
        v[:, 0] = np.atleast_2d(self.altitude.virtual_acceleration(reference, y))[:, 0]
        v[:, 1:4] = np.clip(self.kp * error - self.kd * rate, self.lo, self.hi)
        return v


def make(*, params: QuadParams | Airframe, control_dt: float, n: int) -> AttitudePD:
    """The factory the benchmark calls: the controller of ``n`` vehicles designed with ``params``."""
    return AttitudePD(params, control_dt, n)


def main(argv: Sequence[str] | None = None) -> None:
    from quadsim.faults import FaultSchedule, FaultSpec
    from quadsim.simulation.loop import SimulationConfig, constant_reference, simulate_batch

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=10.0, help="flight time (s)")
    args = parser.parse_args(argv)
    onset = args.duration / 2
    for name in ("paper", "crazyflie2x", "firefly"):
        loss = FaultSchedule([FaultSpec(target="rotor1", kind="loss_of_effectiveness", effectiveness=0.7, onset=onset)])
        configs = [
            SimulationConfig(airframe=name, duration=args.duration, physics_dt=0.005, faults=faults)
            for faults in (None, loss)
        ]
        controller = make(params=configs[0].design, control_dt=configs[0].control_dt, n=len(configs))
        rollouts = simulate_batch(configs, constant_reference(1.0, 0.0, 0.0, 0.5), controller=controller)
        for label, rollout in zip(("healthy", "rotor 1 at 70 %"), rollouts, strict=True):
            ended = rollout.terminated or "flew the whole run"
            error = float(np.max(np.abs(rollout.euler[-1, :2])))
            print(f"{name:12s} {label:16s} {ended}; final roll/pitch within {error:.3f} rad")


if __name__ == "__main__":
    main()
