"""Three quadcopters in one MuJoCo scene, each with its own closed loop, set-point and faults.

python examples/arena_three_vehicles.py [--duration S] [--scene FILE.xml]

The vehicle is attached three times to an arena (the default floor, or your MJCF file) with MjSpec
(quadsim.physics.arena.build_arena); one ClosedLoop flies the three through their ScenePlant.
"""

from __future__ import annotations

import argparse

import numpy as np

from quadsim.faults import preset
from quadsim.physics.arena import build_arena
from quadsim.simulation import ClosedLoop, SimulationConfig


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds (default 20)")
    parser.add_argument("--scene", help="an MJCF file to place the vehicles in (default: a floor)")
    args = parser.parse_args(argv)
    arena = build_arena(positions=[(0.0, 0.0, 1.0), (1.5, 0.0, 1.0), (3.0, 0.0, 1.0)], scene=args.scene)
    configs = [
        SimulationConfig(seed=0),
        SimulationConfig(seed=1, faults=preset("paper-1", time_shift=-45.0)),  # faults from 5 s, FTC on
        SimulationConfig(seed=2, sensor_noise_std=(0.0, 0.003, 0.003, 0.008)),
    ]
    loop = ClosedLoop(configs, plant=arena.plant())
    reference = np.array([[1.0, 0.0, 0.0, 0.0], [1.5, 0.0, 0.0, 0.5], [0.8, 0.0, 0.0, -0.5]])
    closest = np.inf
    for _ in range(round(args.duration / loop.control_dt)):
        loop.step(reference)
        position = loop.plant.qpos[:, :3]
        closest = min(closest, np.linalg.norm(position[1:] - position[:-1], axis=1).min())
        if not loop.active.any():
            break
    for i, prefix in enumerate(arena.prefixes):
        z, psi = loop.plant.qpos[i, 2], loop.plant.euler[i, 2]
        print(f"{prefix:7s} z = {z:.3f} m (set-point {reference[i, 0]}), psi = {psi:+.3f} rad "
              f"(set-point {reference[i, 3]:+}), {loop.terminated[i] or 'flying'}")  # fmt: skip
    print(f"closest approach between neighbours: {closest:.3f} m; contacts now: {arena.data.ncon}")


if __name__ == "__main__":
    main()
