"""The module names of quadsim's former flat layout, kept importable.

Before the layer folders (physics, faults, control, simulation, experiments), every module sat directly in
``quadsim/``; code and docs that import ``quadsim.params``, ``quadsim.recording`` and so on keep working: a meta
path finder resolves each former name to its module in the layered layout (the same module object, so
``quadsim.params.QuadParams is quadsim.physics.params.QuadParams``). ``quadsim.faults`` and ``quadsim.simulation``
are packages that re-export what the former modules had.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

__all__ = ["MOVED", "install"]

#: Former module -> its module in the layered layout.
MOVED = {
    "quadsim.params": "quadsim.physics.params",
    "quadsim.model": "quadsim.physics.model",
    "quadsim.plant": "quadsim.physics.plant",
    "quadsim.batch_plant": "quadsim.physics.batch_plant",
    "quadsim.mixer": "quadsim.physics.mixer",
    "quadsim.rotations": "quadsim.physics.rotations",
    "quadsim.reference": "quadsim.physics.reference",
    "quadsim.linear_model": "quadsim.physics.linear_model",
    "quadsim.validation": "quadsim.physics.validation",
    "quadsim.fault_spec": "quadsim.faults.spec",
    "quadsim.fault_bank": "quadsim.faults.bank",
    "quadsim.fault_sampling": "quadsim.faults.sampling",
    "quadsim.augmented": "quadsim.control.augmented",
    "quadsim.feedback_linearization": "quadsim.control.feedback_linearization",
    "quadsim.protocols": "quadsim.control.protocols",
    "quadsim.disturbances": "quadsim.simulation.disturbances",
    "quadsim.random_streams": "quadsim.simulation.random_streams",
    "quadsim.scenario": "quadsim.simulation.scenario",
    "quadsim.metrics": "quadsim.simulation.metrics",
    "quadsim.recording": "quadsim.simulation.recording",
    "quadsim.reproduction": "quadsim.experiments.reproduction",
    "quadsim.training": "quadsim.experiments.training",
    "quadsim.evaluation": "quadsim.experiments.evaluation",
    "quadsim.step_response": "quadsim.experiments.step_response",
}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds a former name and loads it as the module it moved to."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        return importlib.import_module(MOVED[spec.name])  # the module itself, not a copy

    def exec_module(self, module) -> None:
        """Nothing to run: the target module is already executed."""


def install() -> None:
    """Put the finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.append(_Alias())
