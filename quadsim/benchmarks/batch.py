"""Batched closed-loop benchmark: N vehicles with faults, observer and FTC against ``mujoco.batch`` bare physics.

For each N (default 1, 16, 64, 256), measured in the same run, interleaved over rounds (median reported):

``loop``
    :func:`quadsim.simulation.simulate_batch` of N ``paper-1`` flights (onsets shifted to 5 s, so that the faults,
    the observer and the compensation act for most of the flight; seeds 0..N-1), recording nothing.
``physics``
    the same N vehicles and simulated time of bare physics: one persistent :class:`mujoco.batch.Batch` of the
    full model at the same step and thread count, a ``ctrl`` write and ``step(nstep)`` per 10-ms period.

Per N: ``ratio`` = loop / physics (goal <= 1.1 at N = 256) and the aggregate real-time factor, vehicles x simulated
seconds per wall second (goal >= 570 at N = 256 on the 2-core development machine). ``--airframe NAME`` flies that
airframe in both. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json

from quadsim.benchmarks.bare import bare_batch, interleaved_medians
from quadsim.faults import preset
from quadsim.simulation import SimulationConfig, simulate_batch

__all__ = ["main", "run"]


def run(
    *, sizes: tuple[int, ...] = (1, 16, 64, 256), duration: float = 20.0, rounds: int = 3, nthread: int = 0,
    airframe: str | None = None,
) -> dict:  # fmt: skip
    """Measure and return the benchmark record (``airframe``: a preset or TOML file; None, the paper's plus quad)."""
    vehicle = {} if airframe is None else {"airframe": airframe}
    simulate_batch([SimulationConfig(duration=0.1, faults=preset("paper-1"), **vehicle)], record=())  # design, imports
    rows = []
    for n in sizes:
        configs = [
            SimulationConfig(duration=duration, faults=preset("paper-1", time_shift=-45.0), seed=i, **vehicle)
            for i in range(n)
        ]
        first = configs[0]
        periods = round(duration / first.control_dt)
        physics = bare_batch(first.plant, n, physics_dt=first.physics_dt, periods=periods, nthread=nthread)

        def loop(configs=configs):
            out = simulate_batch(configs, record=(), nthread=nthread)
            assert all(r.terminated is None for r in out), [r.terminated for r in out]

        med = interleaved_medians({"physics": physics, "loop": loop}, rounds)
        rows.append({
            "n": n,
            "loop_s": round(med["loop"], 4),
            "physics_s": round(med["physics"], 4),
            "ratio": round(med["loop"] / med["physics"], 3),
            "aggregate_real_time_factor": round(n * duration / med["loop"], 1),
            "physics_aggregate_real_time_factor": round(n * duration / med["physics"], 1),
            "loop_us_per_vehicle_period": round(med["loop"] / (n * periods) * 1e6, 2),
        })  # fmt: skip
    return {
        "benchmark": "batch",
        "airframe": airframe if airframe is not None else "paper",
        "duration_s": duration,
        "rounds": rounds,
        "physics_dt_s": configs[0].physics_dt,
        "nthread": nthread,
        "goal_ratio_at_256": 1.1,
        "goal_aggregate_real_time_factor_at_256": 570,
        "sizes": rows,
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="quadsim bench batch", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256], help="numbers of vehicles")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds per flight (default 20)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds, median reported (default 3)")
    parser.add_argument("--nthread", type=int, default=0, help="threads of the physics batch (0: all CPUs)")
    parser.add_argument(
        "--airframe", default=None, help="an airframe preset (quadsim airframes) or .toml file (default: paper quad)"
    )
    args = parser.parse_args(argv)
    options = {"duration": args.duration, "rounds": args.rounds, "nthread": args.nthread, "airframe": args.airframe}
    record = run(sizes=tuple(args.sizes), **options)
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
