"""Progress bars read as numbers: simulated seconds rounded to the control period."""

from __future__ import annotations

import re

import numpy as np

from quadsim.simulation import SimulationConfig, simulate


def test_simulated_seconds_are_shown_rounded(capsys):
    simulate(SimulationConfig(duration=0.37), lambda t: np.array([1.0, 0.0, 0.0, 0.0]), progress=True)
    bar = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    assert re.search(r"\| 0\.37/0\.37 sim-s \[", bar), bar  # 37 periods of 0.01 s, not 0.37000000000000005
    assert re.search(r"sim-s/s\]", bar), bar
