"""A Crazyflie 2.x hovers under the PID and holds the paper's yaw step, with ideal sensors and with the paper's noise.

``SimulationConfig(airframe="crazyflie2x")`` flies the 27-g X quad of its preset (its own rotor layout, spins and
limits, the PID designed for its inertia, thrusts allocated over its four rotors); the set-point is the paper's:
hover at 1 m with psi = 0.5 rad from t = 0. Prints the hover error (the altitude's and the horizontal drift's) and
the yaw error.

    python examples/crazyflie_hover.py [--duration SECONDS]
"""

from __future__ import annotations

import argparse

import numpy as np

from quadsim.physics.airframe import Airframe
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.disturbances import DEFAULT_SENSOR_NOISE_STD

#: The paper's set-point: hover at 1 m, yaw 0.5 rad (a step at t = 0), roll and pitch level.
REFERENCE = np.array([1.0, 0.0, 0.0, 0.5])
#: Yaw band (rad) the settling time is measured to.
BAND = 0.01


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    args = parser.parse_args(argv)
    frame = Airframe.preset("crazyflie2x")
    print(f"crazyflie2x: {frame.n_rotors} rotors, {frame.mass:.3f} kg, hover thrust {frame.hover_thrust:.3f} N")
    for label, noise in (("ideal sensors", (0.0, 0.0, 0.0, 0.0)), ("paper's noise", DEFAULT_SENSOR_NOISE_STD)):
        config = SimulationConfig(airframe="crazyflie2x", duration=args.duration, sensor_noise_std=noise, seed=0)
        rollout = simulate(config, lambda t: REFERENCE)
        late = rollout.t >= rollout.t[-1] / 2  # the second half of the flight
        z_error = np.abs(rollout.position[:, 2] - REFERENCE[0])
        drift = np.linalg.norm(rollout.position[:, :2] - rollout.position[0, :2], axis=1)
        psi_error = np.abs(rollout.euler[:, 2] - REFERENCE[3])
        outside = np.nonzero(psi_error > BAND)[0]
        settled = rollout.t[outside[-1] + 1] if outside.size and outside[-1] + 1 < len(rollout.t) else 0.0
        print(
            f"{label:14s}: {rollout.terminated or 'flew the whole run'}; hover error |z - 1 m| max "
            f"{z_error.max():.4f} m ({z_error[late].max():.4f} m over the second half), horizontal drift max "
            f"{drift.max():.4f} m; yaw {rollout.euler[-1, 2]:.4f} rad (set-point {REFERENCE[3]}), "
            f"|psi - 0.5| {psi_error[late].max():.4f} rad over the second half, within {BAND} rad from "
            f"{settled:.2f} s"
        )


if __name__ == "__main__":
    main()
