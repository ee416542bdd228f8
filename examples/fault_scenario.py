"""Paper scenario 1 on the MuJoCo plant, with and without fault-tolerant control.

All four actuator channels fail at once (alpha = 0.5, beta = [2, 0.3, 0.15, 0.1]); the PI observer estimates the
faults and the compensator cancels them. The onset is moved from 50 s to 2 s to keep the run short.

    python examples/fault_scenario.py [--duration SECONDS] [--out rollout.npz]
"""

from __future__ import annotations

import argparse

import numpy as np

from quadsim.faults import preset
from quadsim.simulation import SimulationConfig, simulate


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=8.0, help="simulated seconds (default 8)")
    parser.add_argument("--out", help="write the FTC rollout to this .npz file")
    args = parser.parse_args(argv)
    schedule = preset("paper-1", time_shift=-48.0)
    for ftc in (True, False):
        rollout = simulate(SimulationConfig(duration=args.duration, faults=schedule, ftc=ftc))
        error = np.abs(rollout.y_true - rollout.reference).max(axis=0)
        print(
            f"FTC {'on ' if ftc else 'off'}: {rollout.terminated or 'flew the whole run'}; "
            f"max |y - r| = {np.array2string(error, precision=3)} (z m, phi theta psi rad)"
        )
        if ftc:
            print("  channels:", rollout.channels)
            print("  final true fault:     ", np.array2string(rollout.f_true[-1], precision=4))
            print("  final fault estimate: ", np.array2string(rollout.f_hat[-1], precision=4))
            if args.out:
                rollout.save(args.out)
                print(f"  wrote {args.out}")


if __name__ == "__main__":
    main()
