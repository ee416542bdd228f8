"""The simulation layer: the one closed loop for N >= 1 vehicles (:mod:`~quadsim.simulation.loop`), its
disturbances and per-vehicle random streams (:mod:`~quadsim.simulation.disturbances`,
:mod:`~quadsim.simulation.random_streams`), scenario files (:mod:`~quadsim.simulation.scenario`), the metrics of a
rollout (:mod:`~quadsim.simulation.metrics`) and its Rerun recording (:mod:`~quadsim.simulation.recording`).
"""

from quadsim.simulation.loop import (
    ALL_CHANNELS,
    FLY_AWAY,
    RECORDED,
    ClosedLoop,
    Rollout,
    SimulationConfig,
    constant_reference,
    simulate,
    simulate_batch,
)

__all__ = [
    "ALL_CHANNELS",
    "FLY_AWAY",
    "RECORDED",
    "ClosedLoop",
    "Rollout",
    "SimulationConfig",
    "constant_reference",
    "simulate",
    "simulate_batch",
]
