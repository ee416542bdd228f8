"""A campaign's chunks, and flying one: what every backend runs.

Chunks are fixed by the spec: its runs in order, cut into groups of at most ``chunk_size`` runs that share a
controller and an airframe (the runs of one airframe are consecutive: :mod:`quadsim.campaigns.spec`). A chunk flies
as one :func:`~quadsim.simulation.simulate_batch` (one ``mujoco.batch`` of one model: a campaign of several
airframes flies one batch per airframe) and gives one row per run (:mod:`quadsim.campaigns.scoring`); every
vehicle's numbers depend on its own parameters and seed only, not on the chunk, the worker or the backend.

The backends import this module: the local one (:mod:`quadsim.campaigns.runner`) and Ray's
(:mod:`quadsim.campaigns.ray_backend`), whose tasks fly a chunk each; the runner imports the Ray backend, never the
other way round.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from quadsim.campaigns.scoring import RECORD, error_row, score
from quadsim.campaigns.spec import CampaignSpec, Run
from quadsim.control.protocols import command_level
from quadsim.simulation.loop import constant_reference, simulate_batch

__all__ = ["LEVEL_COLUMN", "Chunk", "chunks_of", "run_chunk"]

#: The column of every row that says what its controller commanded (quadsim.control.protocols.COMMAND_LEVELS): the
#: level of the controller built (a factory's is known once built); "" on an error row whose factory's level is
#: not known.
LEVEL_COLUMN = "command_level"

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Chunk:
    """Runs flown together: consecutive runs of one controller and one airframe."""

    index: int
    runs: tuple[Run, ...]

    @property
    def run_ids(self) -> list[str]:
        return [r.run_id for r in self.runs]


def chunks_of(spec: CampaignSpec) -> list[Chunk]:
    """The spec's runs cut into chunks (module docstring)."""
    chunks: list[Chunk] = []
    current: list[Run] = []
    for run in spec.runs:
        first = current[0] if current else None
        if first and (
            len(current) == spec.chunk_size or (run.controller, run.airframe) != (first.controller, first.airframe)
        ):
            chunks.append(Chunk(len(chunks), tuple(current)))
            current = []
        current.append(run)
    chunks.append(Chunk(len(chunks), tuple(current)))
    return chunks


def _fly(spec: CampaignSpec, runs: Sequence[Run], nthread: int) -> list[dict[str, Any]]:
    configs = [spec.config(r) for r in runs]
    # designed on the chunk's vehicle (one airframe a chunk): the airframe, or the plus quad's QuadParams
    controller = spec.controller(runs[0].controller).build(configs[0].design, spec.control_dt, len(runs))
    level = "virtual_acceleration" if controller is None else command_level(controller)  # None: the loop's PID
    rollouts = simulate_batch(
        configs, constant_reference(*spec.reference), controller=controller, record=RECORD, nthread=nthread
    )
    rows = [score(spec, run, rollout) for run, rollout in zip(runs, rollouts, strict=True)]
    for row in rows:
        row[LEVEL_COLUMN] = level
    return rows


def run_chunk(spec: CampaignSpec, runs: Sequence[Run], nthread: int = 1) -> list[dict[str, Any]]:
    """The rows of ``runs`` (one controller) flown in one batch; a run that raises becomes an error row."""
    try:
        return _fly(spec, runs, nthread)
    except Exception as exc:  # find the run that raised: fly them one at a time
        if len(runs) == 1:
            log.warning("run %s raised %s: %s", runs[0].run_id, type(exc).__name__, exc)
            row = error_row(runs[0], exc)
            row[LEVEL_COLUMN] = spec.controller(runs[0].controller).command_level or ""
            return [row]
        log.info("chunk of %d runs raised %s; flying its runs one at a time", len(runs), type(exc).__name__)
        return [row for run in runs for row in run_chunk(spec, [run], nthread)]
