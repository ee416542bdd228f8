"""Fly a scenario file and write its rollout and a Rerun recording (open it with `quadsim view FILE.rrd`).

python examples/record_scenario.py [SCENARIO] [--duration SECONDS] [--out DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from quadsim.simulation import simulate
from quadsim.simulation.metrics import summarize
from quadsim.simulation.recording import fault_events, save_rrd
from quadsim.simulation.scenario import load_scenario

DEFAULT = Path(__file__).with_name("scenarios") / "gusty_yaw_steps.toml"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=str(DEFAULT), help="scenario file or built-in name")
    parser.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    parser.add_argument("--out", default="out/example", help="output folder (default out/example)")
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    config = scenario.config
    if args.duration:
        config = dataclasses.replace(config, duration=args.duration)
    rollout = simulate(config, scenario.reference())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rollout.save(str(out / "rollout.npz"))
    onsets, labels = fault_events(scenario.faults)
    path = save_rrd(rollout, out / "recording.rrd", params=config.params, onsets=onsets, fault_labels=labels)
    summary = summarize(rollout, scenario.faults)
    print(f"{scenario.name}: {rollout.terminated or 'flew the whole run'}; RMSE {summary['rmse_all']}")
    print(f"wrote {out / 'rollout.npz'} and {path}")


if __name__ == "__main__":
    main()
