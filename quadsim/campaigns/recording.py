"""The Rerun recording of chosen runs of a campaign: ``quadsim campaign SPEC --out DIR --record-runs N``.

A campaign's result table keeps one row per run, not its signals. :func:`record_runs` flies the chosen runs again
(the first ``count`` of the spec, or the runs named by id) with every signal recorded, and writes them into one
batch recording, ``DIR/recording.rrd``, each run under ``vehicles/{run_id}/``
(:mod:`quadsim.simulation.batch_recording`) with its fault family and outcome. A run flies the same whether alone or
in any batch (``tests/test_simulation.py``), so the recorded flight is the flight the table scored.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from quadsim.campaigns.spec import CampaignSpec, Run
from quadsim.simulation import metrics
from quadsim.simulation.batch_recording import save_batch_rrd
from quadsim.simulation.loop import constant_reference, simulate_batch

__all__ = ["RECORDING_FILE", "chosen_runs", "record_runs"]

#: Name of the recording in the campaign folder.
RECORDING_FILE = "recording.rrd"


def chosen_runs(spec: CampaignSpec, *, count: int | None = None, run_ids: Sequence[str] = ()) -> list[Run]:
    """The runs to record: those named in ``run_ids`` (in that order), then the first ``count`` of the spec not
    already named. An unknown id raises ValueError naming it."""
    by_id = {run.run_id: run for run in spec.runs}
    unknown = [i for i in run_ids if i not in by_id]
    if unknown:
        raise ValueError(
            f"record-ids: no run of campaign {spec.name!r} has the id(s) {unknown} (the run_id column of results.csv)"
        )
    if count is not None and not (isinstance(count, int) and count >= 0):
        raise ValueError(f"record-runs must be an integer >= 0, got {count!r}")
    chosen = [by_id[i] for i in dict.fromkeys(run_ids)]
    named = {run.run_id for run in chosen}
    chosen += [run for run in spec.runs[: count or 0] if run.run_id not in named]
    return chosen


def record_runs(
    spec: CampaignSpec,
    out: str | Path,
    *,
    count: int | None = None,
    run_ids: Sequence[str] = (),
    nthread: int = 0,
    every: int = 1,
) -> Path:
    """Fly the chosen runs (:func:`chosen_runs`) with every signal and write ``out/recording.rrd``; returns its
    path. ``every`` thins the recorded periods (:func:`~quadsim.simulation.batch_recording.thinned`)."""
    runs = chosen_runs(spec, count=count, run_ids=run_ids)
    if not runs:
        raise ValueError("record-runs / record-ids: no run chosen to record")
    configs = {run.run_id: spec.config(run) for run in runs}
    rollouts = {}
    for name, airframe in dict.fromkeys((run.controller, run.airframe) for run in runs):  # a batch per vehicle
        group = [run for run in runs if (run.controller, run.airframe) == (name, airframe)]
        design = configs[group[0].run_id].design  # the airframe, or the plus quad's QuadParams
        controller = spec.controller(name).build(design, spec.control_dt, len(group))
        flown = simulate_batch(
            [configs[run.run_id] for run in group], constant_reference(*spec.reference), controller=controller,
            nthread=nthread,
        )  # fmt: skip
        rollouts.update({run.run_id: rollout for run, rollout in zip(group, flown, strict=True)})
    configs = [configs[run.run_id] for run in runs]
    return save_batch_rrd(
        [rollouts[run.run_id] for run in runs],
        Path(out) / RECORDING_FILE,
        ids=[run.run_id for run in runs],
        schedules=[c.faults for c in configs],
        outcomes=[
            f"{run.controller}, {run.family}: {metrics.outcome(rollouts[run.run_id].terminated)}" for run in runs
        ],
        params=[c.plant for c in configs],
        every=every,
        application_id=f"quadsim-campaign-{spec.name}",
    )
