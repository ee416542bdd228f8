"""Faults: what a fault is (:mod:`~quadsim.faults.spec`), one vehicle's schedule and the paper's scenarios
(:mod:`~quadsim.faults.schedule`), the fault models applied to N vehicles as arrays (:mod:`~quadsim.faults.bank`)
and random fault schedules (:mod:`~quadsim.faults.sampling`).

The kinds, channels and the formulas of each kind are in :mod:`quadsim.faults.schedule`'s docstring.
"""

from quadsim.faults.bank import FaultBank
from quadsim.faults.sampling import PAPER_BETA, FaultDistribution, RotorFaultDistribution
from quadsim.faults.schedule import FaultSchedule, available_presets, paper_1, paper_2, paper_3, preset
from quadsim.faults.spec import Channel, ChannelGroup, FaultKind, FaultSpec

__all__ = [
    "PAPER_BETA",
    "Channel",
    "ChannelGroup",
    "FaultBank",
    "FaultDistribution",
    "FaultKind",
    "FaultSchedule",
    "FaultSpec",
    "RotorFaultDistribution",
    "available_presets",
    "paper_1",
    "paper_2",
    "paper_3",
    "preset",
]
