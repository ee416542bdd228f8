"""Rerun recordings of many vehicles at once: one entity tree per vehicle, every trajectory in one 3D view.

A batch (the rollouts of :func:`~quadsim.simulation.simulate_batch`, of a vector env, or the runs of a campaign
chunk) goes into one recording, each vehicle under ``vehicles/{id}/`` with the tree of a single recording
(:mod:`quadsim.simulation.recording`)::

    vehicles/{id}/world/quad     pose, arms, rotors and thrust arrows (m, N)
    vehicles/{id}/world/trail    flown path, labelled "{id}: {outcome}"
    vehicles/{id}/plots/...      outputs, faults (true and estimated), thrusts, saturation
    vehicles/{id}/events/faults  fault onsets (WARN) and an early stop (ERROR)
    vehicles/{id}/summary        its faults and its outcome (markdown)

:func:`batch_blueprint` opens on all trajectories in one 3D view with every vehicle's events beside it, and one tab
of plots per vehicle (the first ``plotted``; any other vehicle's plots are one click away: select its entity, or
edit a tab's origin). :func:`save_batch_rrd` writes the file; ``quadsim view FILE`` opens it.

Cost: logging is about 5 us per vehicle and control period with every signal (``quadsim bench recording --batch``),
while the batched loop flies a vehicle's period in 5 to 50 us: record the runs you will look at (``quadsim campaign
--record-runs``), or thin the periods (``every=10`` logs 10 Hz of a 100-Hz loop, the last period always kept).
"""

from __future__ import annotations

import dataclasses
import hashlib
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from quadsim.faults import FaultSchedule
from quadsim.physics.params import QuadParams
from quadsim.simulation.loop import Rollout
from quadsim.simulation.recording import _OUTPUTS, fault_events, log_rollout, write_rrd

__all__ = ["DEFAULT_PLOTTED", "batch_blueprint", "log_batch", "outcome_of", "save_batch_rrd", "thinned"]

#: Vehicles that get a tab of plots in :func:`batch_blueprint` by default.
DEFAULT_PLOTTED = 8


def outcome_of(rollout: Rollout) -> str:
    """``"survived"`` for a rollout that flew its whole duration, else why it stopped (crash, flip, ...)."""
    return "survived" if rollout.terminated is None else str(rollout.terminated)


def thinned(rollout: Rollout, every: int) -> Rollout:
    """``rollout`` with every ``every``-th control period (and always its last): a lighter recording of the same
    flight."""
    if not (isinstance(every, int) and every >= 1):
        raise ValueError(f"every must be an integer >= 1 (control periods), got {every!r}")
    k = rollout.t.size
    if every == 1 or k == 0:
        return rollout
    rows = np.unique(np.append(np.arange(0, k, every), k - 1))
    arrays = {
        f.name: getattr(rollout, f.name)[rows]
        for f in dataclasses.fields(rollout)
        if isinstance(getattr(rollout, f.name), np.ndarray) and getattr(rollout, f.name).shape[:1] == (k,)
    }
    return dataclasses.replace(rollout, **arrays)


def _ids(rollouts: Sequence[Rollout], ids: Sequence[str | int] | None) -> list[str]:
    names = [str(i) for i in (range(len(rollouts)) if ids is None else ids)]
    if len(names) != len(rollouts):
        raise ValueError(f"ids: need one id per rollout ({len(rollouts)}), got {len(names)}")
    if len(set(names)) != len(names):
        raise ValueError(f"ids must be distinct (one entity tree each), got {names}")
    bad = [n for n in names if not n or "/" in n or n.strip() != n]
    if bad:
        raise ValueError(f"ids must be non-empty without '/' or surrounding spaces (entity path parts), got {bad}")
    return names


def log_batch(
    rec: rr.RecordingStream,
    rollouts: Sequence[Rollout],
    *,
    ids: Sequence[str | int] | None = None,
    schedules: Sequence[FaultSchedule | None] | None = None,
    outcomes: Sequence[str] | None = None,
    params: QuadParams | Sequence[QuadParams] | None = None,
    every: int = 1,
) -> list[str]:
    """Log every rollout of a batch to ``rec``, vehicle ``ids[i]`` under ``vehicles/{ids[i]}/`` (module docstring).

    Parameters
    ----------
    ids
        One distinct id per rollout (default 0 .. N-1), e.g. a campaign's run ids.
    schedules
        The fault schedule each vehicle flew (onsets logged as events, names in its summary); None for none.
    outcomes
        One outcome text per vehicle (default :func:`outcome_of`).
    params
        Vehicle parameters for the drawn geometry, one for all or one each (default ``paper``).
    every
        Log every ``every``-th control period (:func:`thinned`; default 1: all).

    Returns the ids as logged (strings).
    """
    names = _ids(rollouts, ids)
    n = len(rollouts)
    schedules = [None] * n if schedules is None else list(schedules)
    outcomes = [outcome_of(r) for r in rollouts] if outcomes is None else [str(o) for o in outcomes]
    geometry = [params] * n if params is None or isinstance(params, QuadParams) else list(params)
    for name, values in (("schedules", schedules), ("outcomes", outcomes), ("params", geometry)):
        if len(values) != n:
            raise ValueError(f"log_batch: {name} needs one entry per rollout ({n}), got {len(values)}")
    for name, rollout, schedule, outcome, p in zip(names, rollouts, schedules, outcomes, geometry, strict=True):
        root = f"vehicles/{name}/"
        onsets, labels = fault_events(schedule) if schedule is not None else ((), ())
        log_rollout(
            rec,
            thinned(rollout, every),
            params=p,
            onsets=onsets,
            fault_labels=labels,
            root=root,
            trail_label=f"{name}: {outcome}",
        )
        faults = schedule.name if schedule is not None and schedule.faults else "none"
        rec.log(
            f"{root}summary",
            rr.TextDocument(
                f"**vehicle {name}**\n\nfaults: {faults}\n\noutcome: {outcome}", media_type="text/markdown"
            ),
            static=True,
        )
    return names


def _vehicle_tab(name: str) -> rrb.Vertical:
    root = f"vehicles/{name}/plots"
    outputs = [rrb.TimeSeriesView(origin=f"{root}/outputs/{y}", name=f"{y} ({unit})") for y, unit in _OUTPUTS]
    return rrb.Vertical(
        rrb.Grid(*outputs, name="outputs"),
        rrb.TimeSeriesView(origin=f"{root}/faults", name="faults: true vs estimated"),
        rrb.Horizontal(
            rrb.TimeSeriesView(origin=f"{root}/thrusts", name="rotor thrusts (N)"),
            rrb.TimeSeriesView(origin=f"{root}/saturation", name="saturation"),
        ),
        row_shares=[2, 1, 1],
        name=f"vehicle {name}",
    )


def batch_blueprint(ids: Sequence[str | int], *, plotted: int = DEFAULT_PLOTTED) -> rrb.Blueprint:
    """The layout of a batch recording: every trajectory in one 3D view and every vehicle's events on the left; a
    tab of plots for each of the first ``plotted`` vehicles on the right."""
    names = [str(i) for i in ids]
    tabs = [_vehicle_tab(name) for name in names[: max(plotted, 1)]]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="vehicles", name=f"{len(names)} vehicles (m)"),
                rrb.TextLogView(origin="vehicles", name="events"),
                row_shares=[4, 1],
            ),
            rrb.Tabs(*tabs, name="vehicles"),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="expanded"),
        collapse_panels=False,
    )


def _recording_id(names: Sequence[str], rollouts: Sequence[Rollout], application_id: str) -> str:
    digest = hashlib.sha256(f"{application_id}|{list(names)}".encode())
    for rollout in rollouts:
        digest.update(rollout.position.tobytes())
    return str(uuid.UUID(bytes=digest.digest()[:16], version=5))


def save_batch_rrd(
    rollouts: Sequence[Rollout],
    path: str | Path,
    *,
    ids: Sequence[str | int] | None = None,
    schedules: Sequence[FaultSchedule | None] | None = None,
    outcomes: Sequence[str] | None = None,
    params: QuadParams | Sequence[QuadParams] | None = None,
    plotted: int = DEFAULT_PLOTTED,
    every: int = 1,
    application_id: str = "quadsim",
) -> Path:
    """Write a batch to the ``.rrd`` file ``path`` with :func:`batch_blueprint` as its layout (atomically, as
    :func:`~quadsim.simulation.recording.save_rrd`); arguments as :func:`log_batch`. Returns ``path``."""
    if not rollouts:
        raise ValueError("save_batch_rrd: no rollout to record")
    names = _ids(rollouts, ids)
    kwargs = {"ids": names, "schedules": schedules, "outcomes": outcomes, "params": params, "every": every}
    return write_rrd(
        path,
        lambda rec: log_batch(rec, rollouts, **kwargs),
        application_id=application_id,
        recording_id=_recording_id(names, rollouts, application_id),
        default_blueprint=batch_blueprint(names, plotted=plotted),
    )
