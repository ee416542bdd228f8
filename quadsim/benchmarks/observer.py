"""Observer benchmark: PI observer update and fault injection against the physics of one control period.

Three loops, interleaved over several rounds so that machine noise hits them alike; the median of the rounds is
reported:

``physics``
    one control period of :class:`~quadsim.physics.plant.QuadPlant` at the default rates: ``apply_thrusts`` +
    ``step(nstep)`` (RK4 at the default physics step, 10 ms: one ``mj_step``), from a moving state, contacts off.
``observer``
    one :meth:`~quadsim.agents.pi_observer.PIObserver.update` per control period, for the paper-1 design (four
    actuator faults, eq 33, 12 states) and for the filter form of eq (30) (same faults with the filter, 16 states).
``faults``
    one :meth:`~quadsim.faults.FaultSchedule.apply` call of the paper-1 schedule with every fault active.

The headline ``ratio`` is observer cost / physics cost per control period (goal <= 0.1). Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np

from quadsim.agents.pi_observer import PIObserver, design_pi_observer
from quadsim.control.augmented import augment
from quadsim.faults import preset
from quadsim.physics.linear_model import linear_model
from quadsim.physics.params import QuadParams
from quadsim.physics.plant import QuadPlant

__all__ = ["main", "run"]


def _time(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def run(*, periods: int = 2000, rounds: int = 7, control_dt: float = 0.01) -> dict:
    """Measure and return the benchmark record (microseconds per call and the ratio to the physics)."""
    params = QuadParams.preset("paper")
    plant = QuadPlant(params)
    plant.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    substeps = round(control_dt / plant.physics_dt)
    lin = linear_model(params, dt=control_dt)
    schedule = preset("paper-1")
    channels = schedule.channels("actuator")
    obs = PIObserver(design_pi_observer(augment(lin, actuator_channels=channels)))
    obs_filter = PIObserver(design_pi_observer(augment(lin, actuator_channels=channels, use_filter=True)))
    rng = np.random.default_rng(0)
    thrusts = params.hover_thrust / 4 * (1 + 0.02 * rng.uniform(-1, 1, (periods, 4)))
    u = lin.u_trim + rng.normal(0.0, [0.05, 0.002, 0.002, 0.002], (periods, 4))
    y = rng.normal(0.0, 0.01, (periods, 4))
    t_fault = 60.0  # every paper-1 fault is active

    def physics():
        plant.reset()
        plant.data.qvel[:6] = (0.5, -0.3, 0.2, 0.4, -0.6, 0.3)
        for f in thrusts:
            plant.apply_thrusts(f)
            plant.step(substeps)

    def observer():
        obs.reset()
        for k in range(periods):
            obs.update(u[k], y[k])

    def observer_filter():
        obs_filter.reset()
        for k in range(periods):
            obs_filter.update(u[k], y[k])

    def faults():
        for k in range(periods):
            schedule.apply_actuator(t_fault, u[k])

    loops = {"physics": physics, "observer": observer, "observer_filter": observer_filter, "faults": faults}
    samples: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(rounds):
        for name, fn in loops.items():
            samples[name].append(_time(fn))
    us = {k: float(np.median(v)) / periods * 1e6 for k, v in samples.items()}
    return {
        "benchmark": "observer",
        "control_dt": control_dt,
        "physics_dt": plant.physics_dt,
        "periods": periods,
        "rounds": rounds,
        "physics_us_per_period": round(us["physics"], 2),
        "observer_us_per_update": round(us["observer"], 2),
        "observer_filter_us_per_update": round(us["observer_filter"], 2),
        "fault_injector_us_per_call": round(us["faults"], 2),
        "ratio": round(us["observer"] / us["physics"], 4),
        "ratio_filter": round(us["observer_filter"] / us["physics"], 4),
        "fault_injector_ratio": round(us["faults"] / us["physics"], 4),
        "goal_ratio": 0.1,
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="quadsim bench observer", description=__doc__.splitlines()[0])
    parser.add_argument("--periods", type=int, default=2000, help="control periods per measurement (default 2000)")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds, median reported (default 7)")
    args = parser.parse_args(argv)
    record = run(periods=args.periods, rounds=args.rounds)
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
