"""quadsim: a MuJoCo quadcopter simulator for fault-tolerant, learning-oriented flight control.

Implements the system of "Advancing Fault-Tolerant Learning-Oriented Control for Unmanned Aerial Systems":
the MJCF quadcopter (:mod:`quadsim.model`, :mod:`quadsim.plant`), the paper's equations as an independent
reference (:mod:`quadsim.reference`), the mixer (:mod:`quadsim.mixer`) and the parameters (:mod:`quadsim.params`).
"""

from quadsim.mixer import Mixer, MixResult, Saturation
from quadsim.params import PRESETS, QuadParams
from quadsim.plant import QuadPlant

__version__ = "0.1.0"

__all__ = ["PRESETS", "MixResult", "Mixer", "QuadParams", "QuadPlant", "Saturation", "__version__"]
