"""Rerun recordings of closed-loop rollouts: a ``.rrd`` file with the 3D flight, the signals and the fault events.

Library code here takes a :class:`rerun.RecordingStream` and never calls the global ``rr.log``/``rr.init``; every
time series goes out in one :func:`rerun.RecordingStream.send_columns` call on the timeline ``sim_time`` (a
duration, s, the start of each control period). Entity paths::

    world                        static view coordinates (right-handed, z up)
    world/quad                   body pose per period: Transform3D, translation (m) + quaternion (x, y, z, w)
    world/quad/arms              static arm lines (m, body frame): the plus quad's two crossed arms, or one arm
                                 from the centre of mass to each rotor hub of an airframe
    world/quad/rotors            static rotor boxes at the arm tips (the R rotor hubs of an airframe), rotor 1 red
    world/quad/thrust            rotor thrust arrows per period (body z, 0.05 m per N)
    world/trail                  static line strip of the flown path (m)
    plots/outputs/<y>/reference  reference of y in z (m), phi, theta, psi (rad)
    plots/outputs/<y>/true       fault-free output
    plots/outputs/<y>/measured   measured output (sensor faults and noise)
    plots/faults/<c>/true        true additive fault on channel c (N, N m, m or rad)
    plots/faults/<c>/estimated   the observer's estimate used in that period
    plots/thrusts/rotor<i>       rotor thrust (N), i = 1..R (R = 4 on the plus quad, an airframe's rotor count)
    plots/saturation/rotor<i>    1 where the mixer clipped rotor i, else 0
    events/faults                TextLog at each fault onset (WARN) and at an early stop (ERROR)

:func:`blueprint` lays these out (3D view, outputs, faults, thrusts and saturation, events); :func:`save_rrd`
writes one file offline; :func:`view` opens the viewer on it.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import uuid
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from quadsim.faults import FaultSchedule
from quadsim.physics.airframe import AIRFRAME_PRESETS, Airframe
from quadsim.physics.mixer import ROTOR_DIRECTIONS
from quadsim.physics.params import QuadParams
from quadsim.physics.rotations import quat_wxyz_to_xyzw
from quadsim.simulation.atomic import replacing
from quadsim.simulation.loop import Rollout

__all__ = [
    "RRD_MAGIC",
    "TIMELINE",
    "RecordingFileError",
    "blueprint",
    "check_rrd",
    "fault_events",
    "log_rollout",
    "save_rrd",
    "view",
    "write_rrd",
]

#: Name of the timeline every series is logged on (duration, s).
TIMELINE = "sim_time"

#: Output channels of ``Rollout.reference`` / ``y_true`` / ``y_meas`` with their units.
_OUTPUTS = (("z", "m"), ("phi", "rad"), ("theta", "rad"), ("psi", "rad"))
#: Units of the fault channels (actuator: thrust and torques; sensor: the output's unit).
_FAULT_UNITS = {"T": "N", "tau_phi": "N m", "tau_theta": "N m", "tau_psi": "N m", **dict(_OUTPUTS)}
_COLORS = {"reference": (160, 160, 160), "true": (40, 120, 230), "measured": (240, 150, 30), "estimated": (230, 60, 60)}
_ROTOR_COLORS = ((230, 60, 60), (90, 90, 90), (90, 90, 90), (90, 90, 90))
_OTHER_ROTOR_COLOR = (90, 90, 90)


def rotor_geometry(params: QuadParams | Airframe) -> tuple[np.ndarray, float]:
    """(R, 3) rotor hubs in the body frame (m) and the half width of their boxes (m) of a vehicle: the plus quad's
    ``L * ROTOR_DIRECTIONS`` and 0.3 L, or an airframe's rotor positions and 0.3 of its mean arm (the hubs' mean
    distance from the body z axis)."""
    if isinstance(params, Airframe):
        hubs = params.positions
        return hubs, 0.3 * float(np.linalg.norm(hubs[:, :2], axis=1).mean())
    return params.L * ROTOR_DIRECTIONS, 0.3 * params.L


def geometry_of(rollout: Rollout, params: QuadParams | Airframe | None) -> QuadParams | Airframe:
    """The vehicle a recording of ``rollout`` draws: ``params``, else the airframe preset the rollout flew
    (``rollout.meta["airframe"]``) or the ``paper`` quad; ValueError when its rotors are not the rollout's thrust
    columns (a custom airframe must be given)."""
    rotors = np.asarray(rollout.thrusts).shape[1]
    if params is None:
        name = (getattr(rollout, "meta", None) or {}).get("airframe")
        params = Airframe.preset(name) if name in AIRFRAME_PRESETS else QuadParams.preset("paper")
        if isinstance(params, Airframe) and params.n_rotors == 4 and not params.plus_quad_mismatch():
            params = params.to_quad_params()  # the paper's and luukkonen's plus quads draw as today
    if not isinstance(params, QuadParams | Airframe):
        raise ValueError(f"params must be a QuadParams, an Airframe or None, got {type(params).__name__}")
    drawn = params.n_rotors if isinstance(params, Airframe) else 4
    if drawn != rotors:
        raise ValueError(
            f"the rollout has {rotors} rotor thrust columns, the vehicle drawn "
            f"({getattr(params, 'name', 'QuadParams')}) {drawn} rotors: give params= the rollout's airframe"
        )
    return params


_THRUST_ARROW_M_PER_N = 0.05  # m of arrow per N of thrust


def fault_events(schedule: FaultSchedule) -> tuple[tuple[float, ...], tuple[str, ...]]:
    """Onsets of ``schedule`` (s) and one label per onset naming the faults that start then.

    Returns
    -------
    onsets, labels
        Sorted distinct onset times and, for each, e.g. ``"fault onset: T bias_gain (alpha=0.5, beta=2)"``.
    """
    by_onset: dict[float, list[str]] = {}
    for spec in schedule.faults:
        target = getattr(spec.target, "value", spec.target)
        kind = getattr(spec.kind, "value", spec.kind)
        text = f"{target} {kind} (alpha={spec.alpha:g}, beta={spec.beta:g})"
        if spec.end is not None:
            text += f" until {spec.end:g} s"
        by_onset.setdefault(float(spec.onset), []).append(text)
    onsets = tuple(sorted(by_onset))
    return onsets, tuple("fault onset: " + "; ".join(by_onset[t]) for t in onsets)


def blueprint() -> rrb.Blueprint:
    """The layout a recording opens on: 3D flight left; outputs, faults, thrusts and events right."""
    outputs = [rrb.TimeSeriesView(origin=f"plots/outputs/{name}", name=f"{name} ({unit})") for name, unit in _OUTPUTS]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="flight (m)"),
                rrb.TextLogView(origin="events", name="events"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(
                rrb.Grid(*outputs, name="outputs: reference, true, measured"),
                rrb.TimeSeriesView(origin="plots/faults", name="faults: true vs estimated"),
                rrb.Horizontal(
                    rrb.TimeSeriesView(origin="plots/thrusts", name="rotor thrusts (N)"),
                    rrb.TimeSeriesView(origin="plots/saturation", name="saturation (1 = clipped)"),
                ),
                row_shares=[2, 1, 1],
            ),
            column_shares=[2, 3],
        ),
        rrb.TimePanel(state="expanded"),
        collapse_panels=False,
    )


def _time_column(t: np.ndarray) -> rr.TimeColumn:
    # Rounded to whole ns ourselves: rerun truncates float seconds * 1e9, so 0.01 s would become 9 999 999 ns.
    return rr.TimeColumn(TIMELINE, duration=np.round(np.asarray(t, dtype=float) * 1e9).astype("timedelta64[ns]"))


def _series(
    rec: rr.RecordingStream,
    path: str,
    times: rr.TimeColumn,
    values: np.ndarray,
    label: str,
    color: tuple[int, int, int] | None = None,
    *,
    style: bool = True,
) -> None:
    if style:
        rec.log(path, rr.SeriesLines(names=label, colors=color), static=True)
    rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def log_rollout(
    rec: rr.RecordingStream,
    rollout: Rollout,
    *,
    params: QuadParams | Airframe | None = None,
    onsets: Sequence[float] = (),
    fault_labels: Sequence[str] | None = None,
    root: str = "",
    trail_label: str | None = None,
) -> None:
    """Log every signal of ``rollout`` to ``rec`` (entity paths in the module docstring).

    Parameters
    ----------
    rec
        The recording to log to (its sinks are the caller's business).
    rollout
        A :class:`~quadsim.simulation.Rollout`; K rows, one per control period.
    params
        The vehicle drawn: :class:`QuadParams` (its arm length L, m) or an
        :class:`~quadsim.physics.airframe.Airframe` (its R rotor hubs); default the airframe preset the rollout flew
        (``rollout.meta["airframe"]``), else the ``paper`` quad. Its rotors must be the rollout's R thrust columns
        (ValueError otherwise); one thrust and one saturation series per rotor.
    onsets
        Fault onset times (s), logged as WARN events on ``events/faults``; onsets outside the rollout's time span
        are left out. :func:`fault_events` gives them for a schedule.
    fault_labels
        One text per onset (default ``"fault onset at <t> s"``).
    root
        Prefix of every entity path (e.g. ``"vehicles/3/"``: :mod:`quadsim.simulation.batch_recording` logs one
        tree per vehicle), "" for the paths of the module docstring.
    trail_label
        Text drawn at the trail in the 3D view (e.g. the vehicle's id and outcome), None for none.
    """
    params = geometry_of(rollout, params)
    onsets = tuple(float(t) for t in onsets)
    if fault_labels is None:
        fault_labels = tuple(f"fault onset at {t:g} s" for t in onsets)
    if len(fault_labels) != len(onsets):
        raise ValueError(f"fault_labels needs one label per onset: {len(onsets)} onsets, {len(fault_labels)} labels")
    t = np.asarray(rollout.t, dtype=float)
    if t.size == 0:
        raise ValueError("log_rollout: the rollout has no control period to log")
    times = _time_column(t)

    # 3D: static geometry, then the pose, thrust arrows and trail.
    log_vehicle_geometry(rec, params, root=root)
    rec.send_columns(
        f"{root}world/quad",
        indexes=[times],
        columns=rr.Transform3D.columns(
            translation=np.asarray(rollout.position, dtype=float),
            quaternion=quat_wxyz_to_xyzw(rollout.quat),
        ),
    )
    thrusts = np.asarray(rollout.thrusts, dtype=float)
    send_thrust_arrows(rec, times, thrusts, root=root)
    trail = rr.LineStrips3D([rollout.position], colors=(80, 160, 255), radii=0.004, labels=trail_label)
    rec.log(f"{root}world/trail", trail, static=True)

    # Time series.
    for i, (name, unit) in enumerate(_OUTPUTS):
        for key, what in (("reference", "reference"), ("y_true", "true"), ("y_meas", "measured")):
            label = f"{name} {what} ({unit})"
            _series(rec, f"{root}plots/outputs/{name}/{what}", times, getattr(rollout, key)[:, i], label, _COLORS[what])
    for j, channel in enumerate(rollout.channels):
        unit = _FAULT_UNITS.get(channel, "?")
        for what, values in (("true", rollout.f_true[:, j]), ("estimated", rollout.f_hat[:, j])):
            label = f"{channel} fault {what} ({unit})"
            _series(rec, f"{root}plots/faults/{channel}/{what}", times, values, label, _COLORS[what])
    saturated = (np.abs(np.asarray(rollout.saturation, dtype=float)) > 0).astype(float)
    for i in range(thrusts.shape[1]):
        _series(rec, f"{root}plots/thrusts/rotor{i + 1}", times, thrusts[:, i], f"rotor {i + 1} thrust (N)")
        _series(rec, f"{root}plots/saturation/rotor{i + 1}", times, saturated[:, i], f"rotor {i + 1} clipped (1 = yes)")

    # Events.
    keep = [i for i, onset in enumerate(onsets) if t[0] <= onset <= t[-1]]
    texts = [fault_labels[i] for i in keep]
    event_times = [onsets[i] for i in keep]
    levels = ["WARN"] * len(keep)
    if rollout.terminated:
        texts.append(f"stopped early: {rollout.terminated}")
        event_times.append(float(t[-1]))
        levels.append("ERROR")
    if texts:
        rec.send_columns(
            f"{root}events/faults",
            indexes=[_time_column(np.array(event_times))],
            columns=rr.TextLog.columns(text=texts, level=levels),
        )


def log_vehicle_geometry(rec: rr.RecordingStream, params: QuadParams | Airframe, *, root: str = "") -> None:
    """The static part of a vehicle's tree under ``root``: view coordinates, arms, rotors, thrust-arrow origins
    (the plus quad's four rotors, or an airframe's R at its rotor hubs: :func:`rotor_geometry`)."""
    arm, half = rotor_geometry(params)
    r = len(arm)
    if isinstance(params, Airframe):
        strips = [[np.zeros(3), hub] for hub in arm]
        colors = [_ROTOR_COLORS[0]] + [_OTHER_ROTOR_COLOR] * (r - 1)
    else:
        strips = [[arm[0], arm[2]], [arm[1], arm[3]]]
        colors = _ROTOR_COLORS
    rec.log(f"{root}world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        f"{root}world/quad/arms",
        rr.LineStrips3D(strips, colors=(200, 200, 200), radii=0.008),
        static=True,
    )
    rec.log(
        f"{root}world/quad/rotors",
        rr.Boxes3D(
            centers=arm,
            half_sizes=[(half, half, 0.01)] * r,
            colors=colors,
            labels=[f"rotor {i + 1}" for i in range(r)],
            fill_mode="solid",
        ),
        static=True,
    )
    rec.log(f"{root}world/quad/thrust", rr.Arrows3D.from_fields(origins=arm, colors=(255, 170, 0)), static=True)


def send_thrust_arrows(rec: rr.RecordingStream, times: rr.TimeColumn, thrusts: np.ndarray, *, root: str = "") -> None:
    """The rotor thrust arrows (body z, :data:`_THRUST_ARROW_M_PER_N` m per N) of (K, R) ``thrusts`` at ``times``."""
    thrusts = np.asarray(thrusts, dtype=float)
    k, r = thrusts.shape
    vectors = np.zeros((k * r, 3))
    vectors[:, 2] = _THRUST_ARROW_M_PER_N * thrusts.reshape(-1)
    rec.send_columns(
        f"{root}world/quad/thrust", indexes=[times], columns=rr.Arrows3D.columns(vectors=vectors).partition([r] * k)
    )


def _recording_id(rollout: Rollout, application_id: str) -> str:
    """A deterministic id from the application id, the rollout's metadata and its time, pose and thrust arrays."""
    digest = hashlib.sha256(f"{application_id}|{rollout.meta!r}|{rollout.channels}".encode())
    for name in ("t", "position", "quat", "thrusts"):
        digest.update(np.ascontiguousarray(getattr(rollout, name), dtype=float).tobytes())
    return str(uuid.UUID(bytes=digest.digest()[:16], version=5))


class RecordingFileError(ValueError):
    """A file given as a Rerun recording is not one, not a whole one, or lacks the data asked for (the message
    names the file; :func:`check_rrd`)."""


#: The first bytes of an ``.rrd`` file (Rerun's stream header; 0.41 to 0.46 write ``RRF2``). :func:`check_rrd`
#: does not read it: Rerun's reader judges the file.
RRD_MAGIC = b"RRF"


def save_rrd(
    rollout: Rollout,
    path: str | Path,
    *,
    params: QuadParams | Airframe | None = None,
    onsets: Sequence[float] = (),
    fault_labels: Sequence[str] | None = None,
    application_id: str = "quadsim",
) -> Path:
    """Write ``rollout`` to a ``.rrd`` file with :func:`blueprint` as its default layout; no viewer is started.

    The recording goes to a temporary file beside ``path`` and replaces ``path`` only once it is complete
    (``os.replace``): a failed or killed save leaves an existing file untouched.

    Parameters
    ----------
    rollout, params, onsets, fault_labels
        As for :func:`log_rollout`.
    path
        The file to write (its folder is created).
    application_id
        Rerun application id; the recording id is derived from it and the rollout, so reruns give the same id.

    Returns
    -------
    Path
        ``path``.
    """
    rec_id = _recording_id(rollout, application_id)
    log = lambda rec: log_rollout(rec, rollout, params=params, onsets=onsets, fault_labels=fault_labels)  # noqa: E731
    return write_rrd(path, log, application_id=application_id, recording_id=rec_id, default_blueprint=blueprint())


def write_rrd(
    path: str | Path,
    log: Callable[[rr.RecordingStream], None],
    *,
    application_id: str,
    recording_id: str,
    default_blueprint: rrb.Blueprint,
) -> Path:
    """Write what ``log(rec)`` logs to the ``.rrd`` file ``path`` (its folder created), atomically: into a temporary
    file beside it that replaces ``path`` only once complete (``os.replace``), so a failed or killed save leaves an
    existing file untouched. Returns ``path``."""
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    with replacing(path) as tmp:
        rec.save(tmp, default_blueprint=default_blueprint)
        try:
            log(rec)
        finally:
            rec.flush()
            rec.disconnect()  # closes the file sink: the footer is written
    return Path(path)


def _rerun_command() -> list[str]:
    exe = Path(sys.executable).with_name("rerun")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "rerun"]


def check_rrd(path: str | Path, *, application_id: str | None = None, entities: Sequence[str] = ()) -> None:
    """Check that ``path`` is a whole Rerun recording with data, read back through Rerun's reader.

    The file is opened with :class:`rerun.chunk.RrdReader` and must

    - be an ``.rrd`` file with its footer (Rerun writes the footer when the recording is closed: a file without one
      was cut short, or is still being written);
    - hold at least one recording (of ``application_id``, if given), each of whose chunks decodes;
    - have data on at least one entity (beyond Rerun's own recording properties): a recording nothing was logged
      to fails, although ``rerun rrd verify`` accepts it;
    - have data on every entity path of ``entities`` (e.g. ``"/world/quad"``) in a recording of ``application_id``.

    Parameters
    ----------
    path
        The file.
    application_id
        The application id a recording of the file must have (:func:`save_rrd`'s default: ``"quadsim"``), None for
        any.
    entities
        Entity paths that recording must hold data on, as Rerun writes them (leading ``/``, parts escaped as by
        :func:`rerun.escape_entity_path_part`).

    Raises
    ------
    FileNotFoundError
        If there is no file at ``path``.
    RecordingFileError
        If the file is empty, is not a Rerun recording, is truncated or corrupt, has no recording (of
        ``application_id``), no data, or lacks an entity of ``entities``; the message names the file and what is
        wrong.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"no Rerun recording at {path}: write one first (quadsim.simulation.recording.save_rrd)"
        )
    if path.stat().st_size == 0:
        raise RecordingFileError(f"{path} is empty, not a Rerun recording (.rrd)")
    not_whole = f"{path} is not a whole Rerun recording (truncated or corrupt)"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            reader = rr.chunk.RrdReader(path)
        except (RuntimeError, ValueError, OSError) as exc:
            raise RecordingFileError(f"{path} is not a Rerun recording (.rrd): {_first_line(exc)}") from exc
    # Rerun warns on opening a file without a footer; ask no more of it (its whole-file scan logs to stderr).
    complaints = [w for w in caught if issubclass(w.category, rr.error_utils.RerunWarning)]
    if complaints:
        raise RecordingFileError(f"{not_whole}: {_first_line(complaints[0].message)}")
    try:
        recordings = reader.recordings()
        wanted = [r for r in recordings if application_id is None or r.application_id == application_id]
        columns = []
        for entry in wanted:
            store = reader.store(store=entry)  # needs the footer
            for _ in store.stream():  # decodes every chunk
                pass
            columns += [c for c in store.schema().component_columns() if not c.is_property]
    except (RuntimeError, ValueError, OSError) as exc:
        raise RecordingFileError(f"{not_whole}: {_first_line(exc)}") from exc
    if not recordings:
        raise RecordingFileError(f"{path} holds no Rerun recording ({len(reader.blueprints())} blueprint(s) only)")
    if not wanted:
        found = sorted({r.application_id for r in recordings})
        raise RecordingFileError(f"{path} holds no recording of application {application_id!r}, only of {found}")
    if not columns:
        raise RecordingFileError(f"{path} is a Rerun recording with no data: nothing was logged to it")
    missing = sorted(set(entities) - {c.entity_path for c in columns})
    if missing:
        raise RecordingFileError(f"{path} has no data on the entities {missing}")


def _first_line(message: object) -> str:
    lines = [line.strip() for line in str(message).splitlines() if line.strip()]
    return lines[0] if lines else type(message).__name__


def view(path: str | Path) -> subprocess.Popen:
    """Open the Rerun viewer on ``path`` (returns the viewer process without waiting for it).

    The file is checked first (:func:`check_rrd`: ``FileNotFoundError`` or :class:`RecordingFileError`). Uses the
    ``rerun`` executable next to ``sys.executable`` if there is one, else ``python -m rerun``.
    """
    path = Path(path)
    check_rrd(path)
    return subprocess.Popen([*_rerun_command(), str(path)])
