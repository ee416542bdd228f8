"""Make QuadFault-v0 with Gymnasium and step it with a random agent (and a simple proportional one).

python examples/env_random_agent.py [--steps N]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import quadsim  # noqa: F401  registers QuadFault-v0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="agent steps per episode (default 200)")
    args = parser.parse_args(argv)
    env = gym.make("quadsim:QuadFault-v0", faults="paper-1", episode_steps=args.steps)
    for name, policy in (
        ("random", lambda obs: env.action_space.sample()),
        ("proportional", lambda obs: np.clip([3.0 * obs[1]], -1.0, 1.0).astype(np.float32)),
    ):
        obs, info = env.reset(seed=0)
        total, steps = 0.0, 0
        terminated = truncated = False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += reward
            steps += 1
        print(
            f"{name:12s} set-point {info['setpoint']:+.3f} rad: return {total:.0f} over {steps} steps, "
            f"final |e| = {abs(obs[1]):.4f} rad"
        )
    env.close()


if __name__ == "__main__":
    main()
