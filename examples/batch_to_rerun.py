"""Fly a batch of vehicles with random faults and write them into one Rerun recording, one entity tree each.

python examples/batch_to_rerun.py [--vehicles N] [--duration S] [--out DIR]

Open the file with ``quadsim view DIR/batch.rrd``: every trajectory in one 3D view, a tab of plots for each of the
first 8 vehicles (the others one drag away).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from quadsim.faults.sampling import FaultDistribution
from quadsim.simulation import SimulationConfig, simulate_batch
from quadsim.simulation.batch_recording import outcome_of, save_batch_rrd


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=16, help="vehicles in the batch (default 16)")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds (default 20)")
    parser.add_argument("--out", default="out/examples", help="folder of batch.rrd (default out/examples)")
    args = parser.parse_args(argv)
    faults = FaultDistribution(probability=1.0, onset=(0.2 * args.duration, 0.5 * args.duration))
    rng = np.random.default_rng(0)
    configs = [
        SimulationConfig(duration=args.duration, faults=faults.sample(rng), seed=i) for i in range(args.vehicles)
    ]
    rollouts = simulate_batch(configs)
    path = save_batch_rrd(rollouts, Path(args.out) / "batch.rrd", schedules=[c.faults for c in configs])
    outcomes = [outcome_of(r) for r in rollouts]
    print(
        f"wrote {path}: {args.vehicles} vehicles, {outcomes.count('survived')} survived; open it: quadsim view {path}"
    )


if __name__ == "__main__":
    main()
