"""A small fault campaign: rotor losses of three sizes on two rotors, PID against PID + observer + FTC, scored.

The campaign is a TOML document (here inline; ``quadsim campaign FILE.toml --out DIR`` reads a file), expanded
into runs, flown in batches and scored one row per run into ``results.parquet`` and ``results.csv``.

    python examples/small_campaign.py [--duration SECONDS] [--out DIR]
"""

from __future__ import annotations

import argparse
import tempfile
import tomllib
from pathlib import Path

from quadsim.campaigns import load_results
from quadsim.campaigns.runner import run_campaign
from quadsim.campaigns.spec import parse_campaign

CAMPAIGN = """
name = "small-rotor-loss"
controllers = ["pid", "pid+ftc"]

[flight]
duration = {duration}

[axes]
seed = [0]

[[faults]]
name = "rotor-loss"
kind = "loss_of_effectiveness"
target = ["rotor1", "rotor2"]
magnitude = [0.1, 0.3, 0.5]
onset = [2.0]
"""


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per flight (default 10)")
    parser.add_argument("--out", type=Path, help="campaign folder (default: a temporary one)")
    args = parser.parse_args(argv)
    text = CAMPAIGN.format(duration=args.duration)
    spec = parse_campaign(tomllib.loads(text))
    out = args.out or Path(tempfile.mkdtemp(prefix="quadsim-campaign-"))
    result = run_campaign(spec, out, spec_text=text, workers=1, progress=False)
    table = load_results(out)
    print(f"{table.num_rows} runs in {result.wall_time_s:.1f} s into {out}")
    columns = ["controller", "fault_target", "fault_magnitude", "outcome", "rmse_after_attitude"]
    for row in table.select(columns).to_pylist():
        print("  ".join(f"{row[c]:.4f}" if isinstance(row[c], float) else f"{row[c]!s:8}" for c in columns))


if __name__ == "__main__":
    main()
