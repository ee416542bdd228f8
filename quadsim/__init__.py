"""quadsim: a MuJoCo quadcopter simulator for fault-tolerant, learning-oriented flight control.

Implements the system of "Advancing Fault-Tolerant Learning-Oriented Control for Unmanned Aerial Systems", in
layers: :mod:`quadsim.physics` (parameters, the MJCF model, plants for one and for N vehicles, the paper's
equations), :mod:`quadsim.faults`, :mod:`quadsim.control` (protocols, feedback linearisation, the augmented
system), :mod:`quadsim.agents` (PID, PI observer, FTC, learned policies), :mod:`quadsim.simulation` (the one closed
loop for N vehicles, disturbances, scenarios, metrics, recordings), :mod:`quadsim.envs` (QuadFault-v0, single and
vector), :mod:`quadsim.suite` (the dm_env task suite), :mod:`quadsim.experiments` (reproduction, training,
evaluation), :mod:`quadsim.campaigns` and :mod:`quadsim.benchmarks`. The former
flat module names (``quadsim.params``, ``quadsim.recording``, ...) still import (:mod:`quadsim._flat_names`).
"""

import os
import sys

import quadsim.envs  # noqa: F401  registers QuadFault-v0 with Gymnasium
from quadsim.gl_backend import import_mujoco

# Headless offscreen rendering: MuJoCo picks its OpenGL back-end when it is first imported, so choose EGL before
# that when nothing else was chosen and there is no display (set MUJOCO_GL yourself to override).
if sys.platform.startswith("linux") and "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

import_mujoco()  # a MUJOCO_GL back-end that cannot load: one line (the quadsim command exits 2), not a traceback
# the imports below load MuJoCo: after MUJOCO_GL is chosen and checked

from quadsim import _flat_names  # noqa: E402
from quadsim.physics.mixer import Mixer, MixResult, Saturation  # noqa: E402
from quadsim.physics.params import PRESETS, QuadParams  # noqa: E402
from quadsim.physics.plant import QuadPlant  # noqa: E402

_flat_names.install()

__version__ = "0.1.0"

__all__ = ["PRESETS", "MixResult", "Mixer", "QuadParams", "QuadPlant", "Saturation", "__version__"]
