"""Fly the shipped PPO policy of QuadFaultRotors-v0 (the four rotor thrusts, one rotor losing effectiveness
mid-flight) beside open-loop hover thrusts, and optionally stream the episodes to a Rerun file.

python examples/rotor_fault_policy.py [--episodes N] [--rerun FILE.rrd]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO

import quadsim  # noqa: F401  registers the ids
from quadsim.assets import rotor_fault_policy
from quadsim.envs.live_rerun import RerunLive


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3, help="episodes per controller (default 3)")
    parser.add_argument("--rerun", default=None, help="also write the policy's episodes to this .rrd file")
    args = parser.parse_args(argv)
    model = PPO.load(rotor_fault_policy(), device="cpu")
    controllers = {
        "policy": lambda obs: model.predict(obs, deterministic=True)[0],
        "hover thrusts": lambda obs: np.zeros(4, dtype=np.float32),
    }
    for name, act in controllers.items():
        env = gym.make("quadsim:QuadFaultRotors-v0")
        if args.rerun and name == "policy":
            env = RerunLive(env, path=args.rerun)
        for episode in range(args.episodes):
            obs, info = env.reset(seed=100 + episode)
            terminated = truncated = False
            while not (terminated or truncated):
                obs, _, terminated, truncated, info = env.step(act(obs))
            fault = env.unwrapped.loop.schedules[0].faults[0]
            outcome = info["termination"] or f"{info['error']:.3f} m from the start"
            print(
                f"{name:13s} episode {episode}: {fault.target.value} at {fault.effectiveness:.2f} from "
                f"{fault.onset:.1f} s -> {outcome} ({'success' if info['is_success'] else 'failure'})"
            )
        env.close()


if __name__ == "__main__":
    main()
