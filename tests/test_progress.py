"""Progress bars read as numbers: simulated seconds rounded to the control period."""

from __future__ import annotations

import re

import numpy as np

from quadsim.simulation import SimulationConfig, simulate


def test_simulated_seconds_are_shown_rounded(capsys):
    simulate(SimulationConfig(duration=0.35), lambda t: np.array([1.0, 0.0, 0.0, 0.0]), progress=True)
    bar = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    assert re.search(r"\| 0\.35/0\.35 sim-s \[", bar), bar  # 35 periods of 0.01 s, not 0.35000000000000003
    assert re.search(r"sim-s/s\]", bar), bar
