"""Fly the MuJoCo model and the paper's equations on the same random rotor commands and compare them.

python examples/validate_physics.py [--cases N]
"""

from __future__ import annotations

import argparse

from quadsim import QuadParams
from quadsim.physics.validation import random_case, run_case


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=3)
    args = parser.parse_args(argv)
    params = QuadParams.preset("paper")
    for seed in range(args.cases):
        result = run_case(random_case(seed, params), params)
        print(
            f"case {seed}: max position error {result.max_position_error:.2e} m, "
            f"max attitude error {result.max_attitude_error:.2e} rad"
        )


if __name__ == "__main__":
    main()
