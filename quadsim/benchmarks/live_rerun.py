"""Live Rerun benchmark: the cost per agent step of streaming ``QuadFault-v0`` to a recording.

``steps`` agent steps of the single env (paper-1 faults, random actions) with and without
:class:`~quadsim.envs.live_rerun.RerunLive` writing to a ``.rrd`` file, interleaved over ``rounds`` rounds (median),
and the same for the native vector env of ``n`` envs with :class:`~quadsim.envs.live_rerun.RerunLiveVector`.
Reported: env steps/s each way, the wrapper's cost per step (us) and its ratio to the bare step. Prints one JSON
line.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

__all__ = ["main", "run"]


def run(*, steps: int = 500, n: int = 64, rounds: int = 3) -> dict:
    """Measure and return the benchmark record (module docstring)."""
    import quadsim  # noqa: F401  registers QuadFault-v0
    from quadsim.envs.live_rerun import RerunLive, RerunLiveVector

    samples: dict[str, list[float]] = {"single": [], "single_live": [], "vector": [], "vector_live": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            for name in samples:
                vector = name.startswith("vector")
                if vector:
                    env = gym.make_vec("quadsim:QuadFault-v0", num_envs=n, vectorization_mode="vector_entry_point",
                                       faults="paper-1")  # fmt: skip
                    if name.endswith("live"):
                        env = RerunLiveVector(env, path=Path(tmp) / f"{name}{r}.rrd")
                else:
                    env = gym.make("quadsim:QuadFault-v0", faults="paper-1")
                    if name.endswith("live"):
                        env = RerunLive(env, path=Path(tmp) / f"{name}{r}.rrd")
                env.reset(seed=r)
                actions = np.random.default_rng(r).uniform(-1, 1, (steps, *env.action_space.shape)).astype(np.float32)
                start = time.perf_counter()
                for a in actions:
                    out = env.step(a)
                    if not vector and (out[2] or out[3]):
                        env.reset()
                env.close()  # the live wrapper sends what it buffered and closes the file
                samples[name].append(time.perf_counter() - start)
    med = {k: float(np.median(v)) for k, v in samples.items()}
    record: dict = {"benchmark": "live_rerun", "steps": steps, "n": n, "rounds": rounds}
    for kind, count in (("single", 1), ("vector", n)):
        bare, live = med[kind] / steps, med[f"{kind}_live"] / steps
        record[kind] = {
            "env_steps_per_s": round(count / bare, 1),
            "env_steps_per_s_live": round(count / live, 1),
            "live_us_per_env_step": round((live - bare) / count * 1e6, 2),
            "ratio": round(live / bare, 3),
        }
    return record


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="quadsim bench live_rerun", description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="agent steps per round (default 500)")
    parser.add_argument("--n", type=int, default=64, help="envs of the vector env (default 64)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds, median reported (default 3)")
    args = parser.parse_args(argv)
    record = run(steps=args.steps, n=args.n, rounds=args.rounds)
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
