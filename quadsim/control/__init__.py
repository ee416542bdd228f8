"""The control layer's models and interfaces: the controller and estimator protocols
(:mod:`~quadsim.control.protocols`), the feedback linearisation of eq (27)
(:mod:`~quadsim.control.feedback_linearization`) and the fault-augmented system with its estimability checks
(:mod:`~quadsim.control.augmented`). The plug-ins that implement them (PID, PI observer, FTC, learned policies)
are :mod:`quadsim.agents`.
"""

from quadsim.control.augmented import AugmentedSystem, FaultObservabilityError, augment
from quadsim.control.feedback_linearization import channel_damping, generalised_input
from quadsim.control.protocols import Controller, Estimator

__all__ = [
    "AugmentedSystem",
    "Controller",
    "Estimator",
    "FaultObservabilityError",
    "augment",
    "channel_damping",
    "generalised_input",
]
