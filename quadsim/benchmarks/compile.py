"""Compile-time benchmark: the first ``gym.make`` + ``reset`` + ``step`` of a fresh process, with a cold and with a
warm cache of the compiled kernels (:mod:`quadsim.kernels`), against the same process importing MuJoCo alone.

Each measurement is a new Python process, timed from its start to the end of its first env step:

``cold``
    caches that are empty (``NUMBA_CACHE_DIR`` set to a new temporary directory, which Numba then uses in place of
    the ``__pycache__`` beside the package, and ``QUADSIM_CACHE_DIR`` for the observer's design,
    :mod:`quadsim.cache`): every kernel the step needs is compiled and the observer designed, as on the first run
    of a fresh install;
``warm``
    the same cache directories again: the kernels and the design load from them, as on every later run;
``bare``
    ``import mujoco`` and one ``mj_step`` of a one-body model: the floor of any MuJoCo program's start.

``cache_saving_s`` = ``cold_s - warm_s`` is what both caches save (compiling the kernels and designing the
observer); ``warm_s / bare_s`` what starting quadsim costs over starting MuJoCo.
``--env ID`` picks the env (default ``QuadFaultHover-v0``). Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

__all__ = ["main", "run"]

_ENV_STEP = """
import gymnasium as gym
import quadsim  # noqa: F401
env = gym.make({env!r})
env.reset(seed=0)
env.step(env.action_space.sample() * 0)
"""

_BARE = """
import mujoco
xml = "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
m = mujoco.MjModel.from_xml_string(xml)
d = mujoco.MjData(m)
mujoco.mj_step(m, d)
"""


def _time_process(code: str, env: dict[str, str]) -> float:
    """Wall time (s) of a new Python process running ``code``, from its start to its exit."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, timeout=600)
    return time.perf_counter() - start


def run(*, env_id: str = "QuadFaultHover-v0", rounds: int = 3) -> dict:
    """Measure and return the benchmark record: the median of ``rounds`` cold, warm and bare starts."""
    cold, warm, bare = [], [], []
    code = _ENV_STEP.format(env=f"quadsim:{env_id}")
    for _ in range(rounds):
        with tempfile.TemporaryDirectory(prefix="quadsim-numba-") as cache:
            env = os.environ | {"NUMBA_CACHE_DIR": cache, "QUADSIM_CACHE_DIR": os.path.join(cache, "quadsim")}
            cold.append(_time_process(code, env))
            warm.append(_time_process(code, env))
            bare.append(_time_process(_BARE, env))
    cold_s, warm_s, bare_s = (statistics.median(xs) for xs in (cold, warm, bare))
    return {
        "benchmark": "compile",
        "env": env_id,
        "rounds": rounds,
        "cold_s": round(cold_s, 3),
        "warm_s": round(warm_s, 3),
        "bare_s": round(bare_s, 3),
        "cache_saving_s": round(cold_s - warm_s, 3),
        "warm_ratio": round(warm_s / bare_s, 3),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="quadsim bench compile", description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="QuadFaultHover-v0", help="registered env id (default QuadFaultHover-v0)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds, median reported (default 3)")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    record = run(env_id=args.env, rounds=args.rounds)
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
