"""The yaw task through dm_env: quadsim.suite.load("quadfault", "yaw"), a random agent and a proportional one.

python examples/dm_env_yaw.py [--steps N]

With a display, watch it in dm_control's viewer instead: ``from dm_control import viewer;
viewer.launch(quadsim.suite.load("quadfault", "yaw"), policy=lambda timestep: ...)``.
"""

from __future__ import annotations

import argparse

import numpy as np

from quadsim import suite


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="agent steps per episode (default 200)")
    args = parser.parse_args(argv)
    env = suite.load("quadfault", "yaw", task_kwargs={"random": 0, "faults": "paper-1", "episode_steps": args.steps})
    spec = env.action_spec()
    rng = np.random.default_rng(0)
    for name, policy in (
        ("random", lambda ts: rng.uniform(spec.minimum, spec.maximum, spec.shape)),
        ("proportional", lambda ts: np.clip(3.0 * ts.observation["error"], -1.0, 1.0).astype(np.float64)),
    ):
        timestep = env.reset()
        total, steps = 0.0, 0
        while not timestep.last():
            timestep = env.step(policy(timestep))
            total += timestep.reward
            steps += 1
        error = float(timestep.observation["error"][0])
        print(f"{name:12s} return {total:.0f} over {steps} steps of {env.control_timestep():g} s, final |e| = "
              f"{abs(error):.4f} rad, discount {timestep.discount}")  # fmt: skip


if __name__ == "__main__":
    main()
