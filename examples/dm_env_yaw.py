"""The yaw task through dm_env: quadsim.suite.load("quadfault", "yaw"), a random agent and a proportional one.

python examples/dm_env_yaw.py [--steps N] [--seed S]

Both agents fly the same episode (set-point, noise): the task's ``random`` is reseeded with S before each reset, and
the suite draws each episode from it (dm_control's convention), so the same seed gives the same episode, the one
``QuadFault-v0`` flies after ``reset(seed=S)``. Through Gymnasium: ``shimmy.DmControlCompatibilityV0(env)``, whose
``reset(seed=S)`` does the same.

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
    parser.add_argument("--seed", type=int, default=0, help="seed of the episode both agents fly (default 0)")
    args = parser.parse_args(argv)
    env = suite.load("quadfault", "yaw", task_kwargs={"faults": "paper-1", "episode_steps": args.steps})
    spec = env.action_spec()
    rng = np.random.default_rng(0)
    for name, policy in (
        ("random", lambda ts: rng.uniform(spec.minimum, spec.maximum, spec.shape)),
        ("proportional", lambda ts: np.clip(3.0 * ts.observation["error"], -1.0, 1.0).astype(np.float64)),
    ):
        env.task.random.seed(args.seed)  # the same episode for both agents
        timestep = env.reset()
        first = float(timestep.observation["measured"][0] + timestep.observation["error"][0])
        total, steps = 0.0, 0
        while not timestep.last():
            timestep = env.step(policy(timestep))
            total += timestep.reward
            steps += 1
        error = float(timestep.observation["error"][0])
        print(
            f"{name:12s} set-point {first:+.3f} rad, return {total:.0f} over {steps} steps of "
            f"{env.control_timestep():g} s, final |e| = {abs(error):.4f} rad, discount {timestep.discount}"
        )


if __name__ == "__main__":
    main()
