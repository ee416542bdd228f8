"""QuadFault-v0 with stable-baselines3: train a DDPG agent on the paper's yaw task, then fly it and the shipped policy.

The env is a plain Gymnasium env, so any SB3 algorithm trains on it; quadsim's own DDPG (separate actor and
critic learning rates) is what ``quadsim train`` uses. A few thousand steps are far from the spec (the shipped
policy took 16 000 steps, ``quadsim train --config fast``); the point is the loop.

    python examples/train_sb3.py [--steps N] [--out DIR]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import gymnasium as gym

import quadsim  # noqa: F401  registers QuadFault-v0
from quadsim.agents.ddpg import DDPG, load_policy
from quadsim.experiments.reproduction import default_policy


def fly(model, env: gym.Env, seed: int) -> tuple[float, float]:
    """One episode of ``model``'s deterministic actions: (return, final |error| in rad)."""
    obs, info = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return total, abs(float(info["error"]))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="training env steps (default 3000)")
    parser.add_argument("--out", type=Path, help="folder for the trained model (default: a temporary one)")
    args = parser.parse_args(argv)

    env = gym.make("quadsim:QuadFault-v0", reward="dense", episode_steps=150)  # 15-s episodes of 0.1-s steps
    model = DDPG("MlpPolicy", env, learning_starts=min(100, args.steps), seed=0, verbose=0)
    model.learn(total_timesteps=args.steps)
    out = args.out or Path(tempfile.mkdtemp(prefix="quadsim-sb3-"))
    path = out / "psi_ddpg_example.zip"
    model.save(path)
    print(f"trained {args.steps} env steps; saved {path}")

    test = gym.make("quadsim:QuadFault-v0", episode_steps=150)  # the paper's reward: 10 a step within 0.01 rad
    trained = load_policy(path)
    ret, err = fly(trained, test, seed=1)
    print(f"this agent    : return {ret:7.1f}, final |psi error| {err:.4f} rad")
    shipped = default_policy()
    if shipped is not None:
        ret, err = fly(load_policy(shipped), test, seed=1)
        print(f"shipped policy: return {ret:7.1f}, final |psi error| {err:.4f} rad ({shipped.name})")


if __name__ == "__main__":
    main()
