"""quadsim: a MuJoCo quadcopter simulator for fault-tolerant, learning-oriented flight control.

Implements the system of "Advancing Fault-Tolerant Learning-Oriented Control for Unmanned Aerial Systems":
the MJCF quadcopter (:mod:`quadsim.model`, :mod:`quadsim.plant`), the paper's equations as an independent
reference (:mod:`quadsim.reference`), the mixer (:mod:`quadsim.mixer`) and the parameters (:mod:`quadsim.params`).
"""

import os
import sys

import quadsim.envs  # noqa: F401  registers QuadFault-v0 with Gymnasium

# Headless offscreen rendering: MuJoCo picks its OpenGL back-end when it is first imported, so choose EGL before
# that when nothing else was chosen and there is no display (set MUJOCO_GL yourself to override).
if sys.platform.startswith("linux") and "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from quadsim.mixer import Mixer, MixResult, Saturation
from quadsim.params import PRESETS, QuadParams
from quadsim.plant import QuadPlant

__version__ = "0.1.0"

__all__ = ["PRESETS", "MixResult", "Mixer", "QuadParams", "QuadPlant", "Saturation", "__version__"]
