"""Closed-loop benchmark of one vehicle: a 100-s faulty flight with observer and FTC, and ``QuadFault-v0`` steps,
against bare physics at the same step.

Measured in the same run, interleaved over rounds (median reported):

``flight``
    :func:`quadsim.simulation.simulate` of ``paper-1`` (faults at 50 s), PI observer and FTC on, recording nothing
    (``record=()``), at the default physics step.
``physics``
    the same simulated time of bare MuJoCo physics on the full model at the same step: ``mj_step(nstep)`` per
    10 ms period with a ``ctrl`` write, from a moving state (what the loop costs at least;
    :func:`quadsim.benchmarks.bare.bare_single`).
``env``
    ``QuadFault-v0`` steps (yaw agent, 10 control periods each) with a fixed action.
``hover``
    ``QuadFaultHover-v0`` steps (``thrust_rates`` actions, 2 control periods each, where the env's own per-step
    work weighs most) with the hover action.

``ratio`` = flight / physics (goal <= 2); ``env_ratio`` = env time per agent step / physics time of its 10
periods (goal <= 2); ``hover_ratio`` the same for a hover step's 2 periods (goal <= 3); real-time factors =
simulated seconds per wall second. ``--airframe NAME`` flies that airframe (its
model, its rotors, its motor lag) in all three. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from quadsim.benchmarks.bare import bare_single, interleaved_medians
from quadsim.faults import preset
from quadsim.simulation import SimulationConfig, simulate

__all__ = ["main", "run"]


def run(*, duration: float = 100.0, rounds: int = 3, env_steps: int = 500, airframe: str | None = None) -> dict:
    """Measure and return the benchmark record (``airframe``: a preset or TOML file; None, the paper's plus quad)."""
    import gymnasium as gym

    vehicle = {} if airframe is None else {"airframe": airframe}
    config = SimulationConfig(duration=duration, faults=preset("paper-1"), **vehicle)
    simulate(dataclasses.replace(config, duration=0.1))  # observer design cached, imports warm
    periods = round(duration / config.control_dt)
    physics = bare_single(config.plant, physics_dt=config.physics_dt, periods=periods, control_dt=config.control_dt)

    env = gym.make("quadsim:QuadFault-v0", **vehicle).unwrapped
    action = np.array([0.1], dtype=np.float32)

    hover = gym.make("quadsim:QuadFaultHover-v0", **vehicle).unwrapped
    hover_action = np.zeros(hover.action_space.shape, dtype=np.float32)
    if hover.task.loop.plant.physics_dt != config.physics_dt:  # its ratio is to the same physics per period
        raise RuntimeError(f"QuadFaultHover-v0 steps its physics at {hover.task.loop.plant.physics_dt} s, the "
                           f"flight at {config.physics_dt} s")  # fmt: skip

    def env_loop():
        env.reset(seed=0)
        for _ in range(env_steps):
            env.step(action)

    def hover_loop():
        hover.reset(seed=0)
        for _ in range(env_steps):
            if any(hover.step(hover_action)[2:4]):
                hover.reset()

    flight = lambda: simulate(config, record=())  # noqa: E731
    med = interleaved_medians({"physics": physics, "flight": flight, "env": env_loop, "hover": hover_loop}, rounds)
    physics_per_period = med["physics"] / periods
    env_per_step = med["env"] / env_steps
    return {
        "benchmark": "closed_loop",
        "airframe": config.vehicle_name if airframe is not None else "paper",
        "rotors": config.n_rotors,
        "duration_s": duration,
        "periods": periods,
        "rounds": rounds,
        "physics_s": round(med["physics"], 4),
        "flight_s": round(med["flight"], 4),
        "ratio": round(med["flight"] / med["physics"], 3),
        "goal_ratio": 2.0,
        "physics_dt_s": config.physics_dt,
        "flight_real_time_factor": round(duration / med["flight"], 1),
        "physics_real_time_factor": round(duration / med["physics"], 1),
        "env_real_time_factor": round(env.agent_dt * env_steps / med["env"], 1),
        "flight_us_per_period": round(med["flight"] / periods * 1e6, 1),
        "physics_us_per_period": round(physics_per_period * 1e6, 1),
        "env_steps_per_s": round(1.0 / env_per_step, 1),
        "env_ratio": round(env_per_step / (physics_per_period * env.control_periods), 3),
        "goal_env_ratio": 2.0,
        "hover_us_per_step": round(med["hover"] / env_steps * 1e6, 1),
        "hover_steps_per_s": round(env_steps / med["hover"], 1),
        "hover_ratio": round(med["hover"] / env_steps / (physics_per_period * hover.control_periods), 3),
        "goal_hover_ratio": 3.0,
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="quadsim bench closed_loop", description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=100.0, help="simulated seconds (default 100)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds, median reported (default 3)")
    parser.add_argument("--env-steps", type=int, default=500, help="env steps per round (default 500)")
    parser.add_argument(
        "--airframe", default=None, help="an airframe preset (quadsim airframes) or .toml file (default: paper quad)"
    )
    args = parser.parse_args(argv)
    record = run(duration=args.duration, rounds=args.rounds, env_steps=args.env_steps, airframe=args.airframe)
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
