"""Campaign throughput: runs/s and aggregate real-time factor of ``run_campaign`` against the batched loop alone,
local worker layouts against each other, and Ray against local on the same machine.

The campaign: ``--runs`` flights of 20 s (default 256; pid+ftc; a rotor loss of 10-50 % or a thrust bias of
+-1-2 N at 5 s, over seeds), in chunks of 64. Measured in the same run, interleaved over rounds (median reported):

``loop``        :func:`~quadsim.simulation.simulate_batch` of the same chunks one after the other in this process,
                all physics threads, recording nothing: the batched loop alone
``local_w1``    ``run_campaign(workers=1)``: chunks in this process, all physics threads, scored and written
``local_w2``    ``run_campaign(workers=2, nthread=1)``: two worker processes of one thread each (the default here)
``ray``         ``run_campaign(backend="ray", workers=2)`` on a local Ray instance started once before the rounds
                (its start-up time is reported apart, ``ray_start_s``)

Prints two JSON lines, ``campaign`` (the local variants and the loop) and ``campaign_ray`` (Ray against local_w2):
per variant the wall time, runs/s and aggregate real-time factor (vehicles x simulated seconds per wall second),
and the ratios ``local_w1 / loop``, ``local_w2 / loop`` and ``ray / local_w2``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

from quadsim.benchmarks.bare import interleaved_medians
from quadsim.campaigns.runner import chunks_of, run_campaign
from quadsim.campaigns.spec import parse_campaign
from quadsim.simulation.loop import constant_reference, simulate_batch

__all__ = ["main", "run"]


def _spec(runs: int):
    seeds = max(1, runs // 8)
    data = {
        "name": "bench-campaign",
        "controllers": ["pid+ftc"],
        "chunk_size": 64,
        "flight": {"duration": 20.0},
        "axes": {"seed": list(range(seeds))},
        "faults": [
            {"name": "rotor-loss", "kind": "loss_of_effectiveness", "target": ["rotor1", "rotor2"],
             "magnitude": [0.1, 0.5], "onset": 5.0},
            {"name": "thrust-bias", "kind": "bias_gain", "target": "T", "magnitude": [-2.0, -1.0, 1.0, 2.0],
             "onset": 5.0},
        ],
    }  # fmt: skip
    return parse_campaign(data)


def run(*, runs: int = 256, rounds: int = 3, ray: bool = True) -> list[dict]:
    """Measure and return the benchmark records: the local one, and the Ray one unless ``ray`` is False."""
    spec = _spec(runs)
    chunks = chunks_of(spec)
    simulated = len(spec.runs) * spec.duration
    cores = os.cpu_count() or 1

    def loop() -> None:
        for chunk in chunks:
            simulate_batch([spec.config(r) for r in chunk.runs], constant_reference(*spec.reference), record=())

    def campaign(**kwargs):
        def fly() -> None:
            with tempfile.TemporaryDirectory() as out:
                run_campaign(spec, out, progress=False, **kwargs)

        return fly

    variants = {"loop": loop, "local_w1": campaign(workers=1), "local_w2": campaign(workers=2, nthread=1)}
    record: dict = {"benchmark": "campaign", "runs": len(spec.runs), "chunks": len(chunks), "cores": cores}
    if ray:
        import ray as ray_module

        start = time.perf_counter()
        ray_module.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
        record["ray_start_s"] = round(time.perf_counter() - start, 2)
        variants["ray"] = campaign(backend="ray", workers=2, nthread=1)
    loop()  # warm-up: the observer design and imports
    try:
        med = interleaved_medians(variants, rounds)
    finally:
        if ray:
            ray_module.shutdown()
    for name, seconds in med.items():
        record[name] = {
            "wall_s": round(seconds, 3),
            "runs_per_s": round(len(spec.runs) / seconds, 2),
            "aggregate_real_time_factor": round(simulated / seconds, 1),
        }
    record["ratio_local_w1_to_loop"] = round(med["local_w1"] / med["loop"], 3)
    record["ratio_local_w2_to_loop"] = round(med["local_w2"] / med["loop"], 3)
    record["rounds"] = rounds
    if not ray:
        return [record]
    ray_record = {
        "benchmark": "campaign_ray", "runs": len(spec.runs), "rounds": rounds, "ray_start_s": record.pop("ray_start_s"),
        "ray": record.pop("ray"), "local_w2": record["local_w2"],
        "ratio_ray_to_local_w2": round(med["ray"] / med["local_w2"], 3),
    }  # fmt: skip
    return [record, ray_record]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="quadsim bench campaign", description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=256, help="flights of the campaign (default 256)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds, median reported (default 3)")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray variant")
    args = parser.parse_args(argv)
    records = run(runs=args.runs, rounds=args.rounds, ray=not args.no_ray)
    for record in records:
        print(json.dumps(record))
    return records


if __name__ == "__main__":
    main()
