"""Tiny hover controllers at the two command levels below the virtual accelerations, for the tests of the levels
(tests/test_command_levels.py, tests/test_campaign_levels.py): what a user's CommandController looks like."""

from __future__ import annotations

import numpy as np

from quadsim.physics.airframe import Airframe
from quadsim.physics.mixer import Mixer

G = 9.81


class RotorHover:
    """Rotor thrusts: a PD on z and on the attitude (the true state's vertical velocity and body rates), mapped to
    the rotors by the pseudo-inverse of the design's B (the plus quad's mixer matrix, an airframe's effectiveness);
    ``seen`` keeps the states it was given."""

    command_level = "rotors"

    def __init__(self, design):
        airframe = isinstance(design, Airframe)
        self.B = design.effectiveness() if airframe else np.asarray(Mixer(design).matrix)
        self.m = design.mass if airframe else design.m
        self.inertia = np.asarray(design.rigid_body().inertia if airframe else design.inertia)
        self.seen = []

    def reset(self, ids=None):
        pass

    def command(self, reference, y, *, state):
        self.seen.append(state.copy())
        T = self.m * (G + 4.0 * (reference[:, 0] - y[:, 0]) - 3.0 * state[:, 9])
        tau = self.inertia * (30.0 * (reference[:, 1:] - y[:, 1:]) - 10.0 * state[:, 10:13])
        return np.column_stack([T, tau]) @ np.linalg.pinv(self.B).T


class RatesHover:
    """Collective thrust and body rates: rates proportional to the attitude error, T from a PD on z."""

    command_level = "thrust_rates"

    def __init__(self, m):
        self.m = m

    def reset(self, ids=None):
        pass

    def command(self, reference, y, *, gyro=None, state=None):
        T = self.m * (G + 4.0 * (reference[:, 0] - y[:, 0]) - 3.0 * state[:, 9])
        return np.column_stack([T, 6.0 * (reference[:, 1:] - y[:, 1:])])
