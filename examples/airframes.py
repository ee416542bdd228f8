"""Airframes: the presets, their controllability after a rotor loss (ACAI), and a hexacopter flown in the loop.

``Airframe.preset(name)`` describes a multirotor with its sources; ``quadsim.physics.controllability.analyse`` is
the available control authority index of Du et al. (2015) at hover, healthy and with rotors lost; the closed loop
flies any airframe through ``SimulationConfig(airframe=...)``.

    python examples/airframes.py [--duration SECONDS]
"""

from __future__ import annotations

import argparse

import numpy as np

from quadsim.physics.airframe import Airframe
from quadsim.physics.controllability import analyse
from quadsim.simulation import SimulationConfig, simulate


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds of the flight (default 5)")
    args = parser.parse_args(argv)
    for name in ("paper", "firefly", "firefly_ppnnpn"):
        frame = Airframe.preset(name)
        healthy = analyse(frame)
        lost = [analyse(frame, failed=[i]).acai for i in range(frame.n_rotors)]
        print(
            f"{name:15s} {frame.n_rotors} rotors, {frame.mass:.3f} kg: ACAI healthy {healthy.acai:.3f}, "
            f"after losing rotor 1..{frame.n_rotors}: {np.array2string(np.array(lost), precision=3)}"
        )
    rollout = simulate(SimulationConfig(airframe="firefly", duration=args.duration),
                       lambda t: np.array([1.0, 0.0, 0.0, 0.3 if t > 1.0 else 0.0]))  # fmt: skip
    print(
        f"firefly: {rollout.terminated or 'flew the whole run'}; final z {rollout.position[-1, 2]:.3f} m, "
        f"psi {rollout.euler[-1, 2]:.3f} rad (set-point 0.3), {rollout.thrusts.shape[1]} rotor thrusts per period"
    )


if __name__ == "__main__":
    main()
