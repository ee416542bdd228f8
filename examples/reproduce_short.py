"""The paper's experiments, shortened: scenarios 1-3 with and without FTC, PID against the shipped yaw policy.

``quadsim reproduce --out DIR`` (``make demo``) runs the whole reproduction, 5 seeds of 100-s flights with the
paper's onsets at 50-80 s (REPRODUCTION.md); this runs the same code on one seed with the onsets moved earlier so
the flights can be short, and prints the numbers table it writes.

    python examples/reproduce_short.py [--duration SECONDS] [--out DIR]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from quadsim.experiments.reproduction import ReproductionConfig, default_policy, reproduce


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=40.0, help="flight length in s (default 40)")
    parser.add_argument("--out", type=Path, help="output folder (default: a temporary one)")
    args = parser.parse_args(argv)
    shipped = default_policy()
    config = ReproductionConfig(
        seeds=1, duration=args.duration, time_shift=-(56.0 - args.duration / 2), step_duration=min(args.duration, 20.0),
        policy=str(shipped) if shipped else None, workers=1, sweep=False,
    )  # fmt: skip
    out = args.out or Path(tempfile.mkdtemp(prefix="quadsim-reproduce-"))
    result = reproduce(out, config, progress=False)
    print(f"{result['runs']} runs in {result['wall_time_s']:.1f} s; figures, numbers and recordings in {out}")
    print((out / "numbers.md").read_text())


if __name__ == "__main__":
    main()
