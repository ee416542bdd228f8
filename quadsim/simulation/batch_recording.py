"""Rerun recordings of many vehicles at once: one entity tree per vehicle, every trajectory in one 3D view.

A batch (the rollouts of :func:`~quadsim.simulation.simulate_batch`, of a vector env, or the runs of a campaign
chunk) goes into one recording. The 3D scene holds all vehicles in two entities; each vehicle has its own tree of
plots, events and summary (timeline ``sim_time``, a duration, s, the start of each control period)::

    world                           static view coordinates (right-handed, z up)
    world/trails                    static line strips, one per vehicle (m): its flown path, labelled
                                    "{id}: {outcome}", blue if it flew its whole duration, red if it stopped early
    world/fleet                     a static quad mesh (arms and rotors, rotor 1 red, at +x; an airframe's: an arm
                                    from the centre to each of its R rotor hubs) drawn once per vehicle
                                    by InstancePoses3D: instance i is vehicle i's pose (m, quaternion x, y, z, w),
                                    per period; a vehicle that stopped early stays at its last pose
    vehicles/{id}/plots             every series of the vehicle, per period, in one multi-value Scalars (names and
                                    colours in a static SeriesLines), in this order:
                                      0-3    reference z, phi, theta, psi (m, rad)
                                      4-7    true (fault-free) z, phi, theta, psi
                                      8-11   measured z, phi, theta, psi
                                      12-15  rotor 1-4 thrust (N)
                                      16-19  rotor 1-4 clipped by the mixer (1 = yes, else 0)
                                      20-    the true fault on each of the r observer channels (N, N m, m or
                                             rad), then the r estimates
                                    (an airframe of R rotors: 12 to 11 + R its thrusts, then R clipped flags,
                                    then the faults)
    vehicles/{id}/events/faults     TextLog at each fault onset (WARN) and at an early stop (ERROR)
    vehicles/{id}/summary           static markdown: the vehicle's id, its faults and its outcome

:func:`batch_blueprint` opens on every trajectory and vehicle in one 3D view (origin ``world``), every vehicle's
events beside it (origin ``vehicles``), and one tab of plots for each of the first ``plotted`` vehicles: outputs
z, phi, theta and psi (reference, true, measured), faults (true, estimated), rotor thrusts, saturation. Each view
shows its series of ``vehicles/{id}/plots`` (a ``visible_series`` default of the view; its legend lists the
other series greyed, a click shows one), so any other vehicle's plots are one drag away: drop its ``plots``
entity into a view, or edit a view's origin. :func:`save_batch_rrd` writes the file; ``quadsim view FILE`` opens
it.

Unlike a single recording (:mod:`quadsim.simulation.recording`) there is no entity per series, no per-vehicle
pose entity and no thrust arrows: these would cost an entity (and a chunk) each per vehicle.

Cost: Rerun charges about 0.2 ms per logging call and tens of microseconds per entity and per column, which the
batch's size multiplies; so the batch goes out as Arrow record batches of many entities each
(``RecordingStream.send_record_batch``), with one temporal entity per vehicle and the 3D scene shared by all.
What remains is the data: about half a microsecond per vehicle and control period at every period on the 2-core
development machine (``quadsim bench recording --batch 256``, 256 paper-1 flights of 20 s, against their simulation; the
docs/explanation/performance.md has the line); ``every=10`` costs half of that, since the blueprint, the static parts
and the file's fsync do not thin.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import uuid
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from quadsim.faults import FaultSchedule
from quadsim.physics.airframe import Airframe
from quadsim.physics.mixer import ROTOR_DIRECTIONS
from quadsim.physics.params import QuadParams
from quadsim.simulation.loop import Rollout
from quadsim.simulation.recording import (
    _COLORS,
    _FAULT_UNITS,
    _OTHER_ROTOR_COLOR,
    _OUTPUTS,
    _ROTOR_COLORS,
    TIMELINE,
    fault_events,
    geometry_of,
    rotor_geometry,
    write_rrd,
)

__all__ = ["DEFAULT_PLOTTED", "batch_blueprint", "log_batch", "outcome_of", "save_batch_rrd", "thinned"]

#: Vehicles that get a tab of plots in :func:`batch_blueprint` by default.
DEFAULT_PLOTTED = 8

#: Columns per record batch: Rerun's writer thread encodes one batch while the next is built.
_COLUMNS_PER_SEND = 32
#: Rollout signals a recording logs and the columns it needs of each (f_true and f_hat: the observer's channels).
#: (thrusts and saturation: their R columns, 4 on the plus quad).
_SIGNALS = (("position", 3), ("quat", 4), ("reference", 4), ("y_true", 4), ("y_meas", 4), ("thrusts", None),
            ("saturation", None))  # fmt: skip
#: Trail colours of a vehicle that flew its whole duration and of one that stopped early.
_TRAIL_COLORS = {False: (80, 160, 255), True: (230, 60, 60)}
#: Plot colours of rotors 1-4 (and of rotors 5-8, 9-12, ... in turn).
_ROTOR_PLOT_COLORS = ((230, 60, 60), (60, 170, 60), (60, 110, 230), (200, 150, 30))


def outcome_of(rollout: Rollout) -> str:
    """``"survived"`` for a rollout that flew its whole duration, else why it stopped (crash, flip, ...)."""
    return "survived" if rollout.terminated is None else str(rollout.terminated)


def _rows(k: int, every: int) -> np.ndarray:
    """Every ``every``-th of ``k`` rows, and the last."""
    return np.unique(np.append(np.arange(0, k, every), k - 1))


def _check_every(every: int) -> None:
    if not (isinstance(every, int) and every >= 1):
        raise ValueError(f"every must be an integer >= 1 (control periods), got {every!r}")


def thinned(rollout: Rollout, every: int) -> Rollout:
    """``rollout`` with every ``every``-th control period (and always its last): a lighter recording of the same
    flight."""
    _check_every(every)
    k = rollout.t.size
    if every == 1 or k == 0:
        return rollout
    rows = _rows(k, every)
    arrays = {
        f.name: getattr(rollout, f.name)[rows]
        for f in dataclasses.fields(rollout)
        if isinstance(getattr(rollout, f.name), np.ndarray) and getattr(rollout, f.name).shape[:1] == (k,)
    }
    return dataclasses.replace(rollout, **arrays)


@dataclasses.dataclass(frozen=True)
class _Flight:
    """One vehicle's signals that a batch recording logs: the rollout's arrays (not copied) and the rows logged."""

    signals: dict[str, np.ndarray]  # (K, columns) each, and "t" (K,)
    every: int  # the rows logged: every ``every``-th ...
    last: bool  # ... and the last, if not among them
    t: np.ndarray  # the logged times
    channels: tuple[str, ...]
    terminated: str | None
    rotors: int = 4  # R: the thrust and saturation columns

    def logged(self, signal: str, count: int) -> np.ndarray:
        """The first ``count`` columns of ``signal`` at the logged rows (a copy where the last is added)."""
        values = self.signals[signal][:, :count]
        return np.concatenate((values[:: self.every], values[-1:])) if self.last else values[:: self.every]


def _copy_rows(target: np.ndarray, source: np.ndarray, flight: _Flight, *, clipped: bool = False) -> None:
    """``target[...] = source`` at ``flight``'s logged rows (axis 0), or ``source != 0`` with ``clipped``: slices,
    not a gather, which is slow on a strided view."""
    parts = [(target, source[:: flight.every])]
    if flight.last:
        parts = [(target[:-1], source[:: flight.every]), (target[-1:], source[-1:])]
    for into, values in parts:
        if clipped:
            np.not_equal(values, 0, out=into, casting="unsafe")
        else:
            into[...] = values


def _flight(name: str, rollout: Rollout, every: int) -> _Flight:
    """Vehicle ``name``'s logged signals, at every ``every``-th period and the last (the rows of :func:`thinned`)."""
    k = np.size(rollout.t)
    if k == 0:
        raise ValueError(f"log_batch: vehicle {name}'s rollout has no control period to log")
    channels = tuple(rollout.channels)
    signals = {"t": np.asarray(rollout.t, dtype=float)}
    rotors = int(np.shape(rollout.thrusts)[1]) if np.ndim(rollout.thrusts) == 2 else 4
    for signal, width in (*_SIGNALS, ("f_true", len(channels)), ("f_hat", len(channels))):
        width = rotors if width is None else width
        values = np.asarray(getattr(rollout, signal), dtype=float)
        if values.ndim != 2 or values.shape[0] != k or values.shape[1] < width:
            raise ValueError(f"log_batch: vehicle {name}'s rollout has no {signal} of {k} periods ({values.shape})")
        signals[signal] = values
    last = (k - 1) % every != 0
    t = np.append(signals["t"][::every], signals["t"][-1]) if last else signals["t"][::every]
    return _Flight(signals, every, last, t, channels, rollout.terminated, rotors)


def _time_major(flights: Sequence[_Flight], signal: str, count: int) -> np.ndarray | None:
    """The (K, n, count) time-major view of ``signal`` of the n ``flights``, when their arrays are evenly spaced
    columns of one buffer (simulate_batch's rollouts are columns of its (K, N, c) arrays), else None: the fleet's
    time-major poses copy from it at once, three times faster than vehicle by vehicle."""
    arrays = [f.signals[signal] for f in flights]
    first = arrays[0]
    if first.base is None:
        return None
    pointers = [a.__array_interface__["data"][0] for a in arrays]
    step = pointers[1] - pointers[0] if len(arrays) > 1 else 0
    for i, (a, pointer) in enumerate(zip(arrays, pointers, strict=True)):
        if a.base is not first.base or a.shape != first.shape or a.strides != first.strides:
            return None
        if pointer != pointers[0] + i * step:
            return None
    view = np.lib.stride_tricks.as_strided(
        first, shape=(first.shape[0], len(arrays), first.shape[1]), strides=(first.strides[0], step, first.strides[1]),
        writeable=False,
    )  # fmt: skip
    return view[:, :, :count]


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


# ---------------------------------------------------------------------------------------------------------------
# Arrow columns of many entities, sent in few calls.


class _Columns:
    """Component columns of many entities sharing one index (``times``, s) or none (static: one row), sent to
    ``rec`` in record batches of about :data:`_COLUMNS_PER_SEND` columns; each column holds one list (the
    component's instances) per row."""

    def __init__(self, rec: rr.RecordingStream, times: np.ndarray | None = None) -> None:
        self.rec = rec
        self.static = times is None
        self.rows = 1 if times is None else len(times)
        self.fields: list[pa.Field] = []
        self.arrays: list[pa.Array] = []
        if times is not None:
            # Rounded to whole ns, as recording._time_column: float seconds * 1e9 truncated would shift 0.01 s.
            ns = np.round(np.asarray(times, dtype=float) * 1e9).astype("timedelta64[ns]")
            self.fields.append(pa.field(TIMELINE, pa.duration("ns")))
            self.arrays.append(pa.array(ns))
        self._offsets: dict[int, pa.Array] = {}

    def offsets(self, width: int) -> pa.Array:
        """List offsets of ``width`` instances per row."""
        if width not in self._offsets:
            self._offsets[width] = pa.array(np.arange(self.rows + 1, dtype=np.int32) * width)
        return self._offsets[width]

    def add(self, entity: str, descriptor: rr.ComponentDescriptor, column: pa.Array) -> None:
        """Column ``column`` (a list array, one list per row) of component ``descriptor`` on ``entity``."""
        if len(column) != self.rows:
            raise ValueError(f"{entity}: {len(column)} rows, expected {self.rows}")
        # The entity goes in the column name ("/entity:component", Rerun's convention), so that every column of a
        # component shares one metadata object (a field's own costs 10 times more); a path with ":" would be cut
        # there, so it says its entity in its own metadata.
        metadata = _metadata(descriptor)
        if ":" in entity:
            metadata = pa.KeyValueMetadata({**metadata, "rerun:entity_path": f"/{entity}"})
        self.fields.append(pa.field(f"/{entity}:{descriptor.component}", column.type, metadata=metadata))
        self.arrays.append(column)

    def add_static(self, entity: str, parts: Iterable[tuple[rr.ComponentDescriptor, pa.Array]]) -> None:
        """Static components of ``entity``: (descriptor, one-row column) pairs (:func:`_static`)."""
        for descriptor, column in parts:
            self.add(entity, descriptor, column)

    def add_list(self, entity: str, component: str, values: np.ndarray | pa.Array, width: int) -> None:
        """Per-row component ``component`` (e.g. ``"Scalars:scalars"``) of ``entity``: ``width`` instances per row
        from the flat ``values`` (numbers; vectors are flattened)."""
        descriptor, column_type = _temporal_types()[component]
        values = values if isinstance(values, pa.Array) else pa.array(values)
        item = column_type.value_type
        if pa.types.is_fixed_size_list(item):
            values = pa.FixedSizeListArray.from_arrays(values, type=item)
        self.add(entity, descriptor, pa.ListArray.from_arrays(self.offsets(width), values, type=column_type))

    def entity_done(self) -> None:
        """Between entities (an entity's columns stay in one chunk): send once :data:`_COLUMNS_PER_SEND` are
        gathered."""
        if len(self.fields) >= _COLUMNS_PER_SEND:
            self.send()

    def send(self) -> None:
        """Send what is gathered."""
        first = 0 if self.static else 1  # the time column stays for the next batch
        if len(self.fields) > first:
            batch = pa.RecordBatch.from_arrays(self.arrays, schema=pa.schema(self.fields))
            self.rec.send_record_batch(batch, index=None if self.static else TIMELINE)
            del self.fields[first:], self.arrays[first:]


@functools.cache
def _metadata(descriptor: rr.ComponentDescriptor) -> pa.KeyValueMetadata:
    """The Arrow field metadata of a component's column (without its entity)."""
    metadata = {"rerun:component": descriptor.component, "rerun:kind": "data"}
    if descriptor.archetype:
        metadata["rerun:archetype"] = descriptor.archetype
    if descriptor.component_type:
        metadata["rerun:component_type"] = descriptor.component_type
    return pa.KeyValueMetadata(metadata)


def _one_row(instances: pa.Array) -> pa.Array:
    """A one-row column holding ``instances``."""
    return pa.ListArray.from_arrays(pa.array([0, len(instances)], pa.int32()), instances)


def _static(archetype) -> list[tuple[rr.ComponentDescriptor, pa.Array]]:
    """(descriptor, one-row column) of each component of a Rerun archetype instance."""
    return [(b.component_descriptor(), _one_row(b.as_arrow_array())) for b in archetype.as_component_batches()]


@functools.cache
def _temporal_types() -> dict[str, tuple[rr.ComponentDescriptor, pa.DataType]]:
    """Descriptor and Arrow column type of each per-row component, as Rerun's archetypes make them."""
    columns = [
        *rr.InstancePoses3D.columns(
            translations=np.zeros((1, 3)), quaternions=np.array([[0.0, 0.0, 0.0, 1.0]]), scales=np.ones((1, 3))
        ),
        *rr.Scalars.columns(scalars=[0.0]),
        *rr.TextLog.columns(text=["x"], level=["WARN"]),
        *rr.LineStrips3D.columns(strips=[np.zeros((2, 3))], labels=["x"], colors=[(0, 0, 0)], radii=[1.0]),
    ]
    return {c.component_descriptor().component: (c.component_descriptor(), c.as_arrow_array().type) for c in columns}


# ---------------------------------------------------------------------------------------------------------------
# The series of a vehicle's plots entity.


@dataclasses.dataclass(frozen=True)
class _Series:
    """The series of ``vehicles/{id}/plots`` in their order: blocks of adjacent columns of Rollout signals."""

    blocks: tuple[tuple[str, int], ...]  # (signal, columns); signal "clipped" is saturation != 0
    names: tuple[str, ...]
    colors: tuple[tuple[int, int, int], ...]
    groups: dict[str, tuple[int, ...]]  # plot (blueprint view) -> its series' indices

    @property
    def width(self) -> int:
        return len(self.names)


@functools.cache
def _series(channels: tuple[str, ...], rotors: int = 4) -> _Series:
    """The series of a vehicle whose observer estimates ``channels``, of ``rotors`` rotors (module docstring)."""
    blocks, names, colors = [], [], []
    groups: dict[str, list[int]] = {y: [] for y, _ in _OUTPUTS}
    for signal, what in (("reference", "reference"), ("y_true", "true"), ("y_meas", "measured")):
        blocks.append((signal, len(_OUTPUTS)))
        for y, unit in _OUTPUTS:
            groups[y].append(len(names))
            names.append(f"{y} {what} ({unit})")
            colors.append(_COLORS[what])
    for signal, group, what in (("thrusts", "thrusts", "thrust (N)"), ("clipped", "saturation", "clipped (1 = yes)")):
        blocks.append((signal, rotors))
        groups[group] = []
        for i in range(rotors):
            groups[group].append(len(names))
            names.append(f"rotor {i + 1} {what}")
            colors.append(_ROTOR_PLOT_COLORS[i % len(_ROTOR_PLOT_COLORS)])
    groups["faults"] = []  # last: the only block whose width varies
    for signal, what in (("f_true", "true"), ("f_hat", "estimated")):
        blocks.append((signal, len(channels)))
        for c in channels:
            groups["faults"].append(len(names))
            names.append(f"{c} fault {what} ({_FAULT_UNITS.get(c, '?')})")
            colors.append(_COLORS[what])
    return _Series(tuple(blocks), tuple(names), tuple(colors), {k: tuple(v) for k, v in groups.items()})


@functools.cache
def _series_style(channels: tuple[str, ...], rotors: int = 4) -> list:
    series = _series(channels, rotors)
    return _static(rr.SeriesLines(names=list(series.names), colors=list(series.colors)))


def _plot_values(flight: _Flight, out: np.ndarray) -> None:
    """Fill ``out``, (K, series), with the values of the vehicle's ``plots``."""
    start = 0
    for signal, count in _series(flight.channels, flight.rotors).blocks:
        target = out[:, start : start + count]
        if signal == "clipped":
            _copy_rows(target, flight.signals["saturation"][:, :count], flight, clipped=True)
        else:
            _copy_rows(target, flight.signals[signal][:, :count], flight)
        start += count


# ---------------------------------------------------------------------------------------------------------------
# The 3D scene: a quad mesh instanced once per vehicle, and the trails.


def _box(center, half_size, color) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, normals, colours and triangles (counter-clockwise outside) of an axis-aligned box, 4 vertices a
    face so that each face shades flat."""
    positions, normals, triangles = [], [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            normal = np.zeros(3)
            normal[axis] = sign
            u, v = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            if sign < 0:
                u, v = v, u
            base = len(positions)
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                positions.append(center + half_size * (normal + a * u + b * v))
                normals.append(normal)
            triangles += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    n = len(positions)
    return np.array(positions), np.array(normals), np.array([color] * n), np.array(triangles)


def _arm_box(hub: np.ndarray, half_width: float, color) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_box` of an arm from the centre to ``hub`` (m), ``half_width`` wide, turned about z to point at it."""
    length = float(np.linalg.norm(hub[:2]))
    positions, normals, colors, triangles = _box(np.zeros(3), np.array([length / 2, half_width, 0.008]), color)
    angle = float(np.arctan2(hub[1], hub[0]))
    c, s = np.cos(angle), np.sin(angle)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    positions = (positions + np.array([length / 2, 0.0, 0.0])) @ turn.T + np.array([0.0, 0.0, hub[2]])
    return positions, normals @ turn.T, colors, triangles


def _mesh(boxes) -> list:
    """The static Mesh3D parts of boxes given as :func:`_box` tuples."""
    positions, normals, colors, triangles = [], [], [], []
    for p, n, c, t in boxes:
        triangles.append(t + sum(len(x) for x in positions))
        positions.append(p), normals.append(n), colors.append(c)
    mesh = rr.Mesh3D(
        vertex_positions=np.concatenate(positions),
        vertex_normals=np.concatenate(normals),
        vertex_colors=np.concatenate(colors),
        triangle_indices=np.concatenate(triangles),
    )
    return _static(mesh)


@functools.cache
def _airframe_mesh(hubs: tuple[tuple[float, float, float], ...], half: float) -> list:
    """The static mesh of an airframe: an arm to each rotor hub (m, body frame) and a rotor box of half width
    ``half`` there (rotor 1 red)."""
    points = np.array(hubs, dtype=float)
    arm = 0.04 * float(np.linalg.norm(points[:, :2], axis=1).mean())
    boxes = [_arm_box(hub, arm, (200, 200, 200)) for hub in points]
    boxes += [_box(hub, np.array([half, half, 0.01]), _ROTOR_COLORS[0] if i == 0 else _OTHER_ROTOR_COLOR)
              for i, hub in enumerate(points)]  # fmt: skip
    return _mesh(boxes)


@functools.cache
def _quad_mesh(arm_length: float) -> list:
    """The static mesh of a quad of arm length L: two arms and four rotor discs (rotor 1, at +x, red)."""
    arm = arm_length * ROTOR_DIRECTIONS
    boxes = [
        ((0.0, 0.0, 0.0), (arm_length, 0.04 * arm_length, 0.008), (200, 200, 200)),
        ((0.0, 0.0, 0.0), (0.04 * arm_length, arm_length, 0.008), (200, 200, 200)),
        *[(arm[i], (0.3 * arm_length, 0.3 * arm_length, 0.01), _ROTOR_COLORS[i]) for i in range(4)],
    ]
    return _mesh(_box(np.asarray(center, float), np.asarray(half, float), color) for center, half, color in boxes)


def _poses(flights: Sequence[_Flight]) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The times of ``world/fleet`` (the union of the vehicles'), its translations (K, n, 3) and quaternions
    (K, n, 4; x, y, z, w) as float32, each vehicle at its latest pose (its first before it starts), and whether
    every vehicle has exactly these times."""
    times = flights[0].t
    shared = all(f.t.shape == times.shape and np.array_equal(f.t, times) for f in flights)
    if not shared:
        times = np.unique(np.concatenate([f.t for f in flights]))
    k, n = times.size, len(flights)
    position = _time_major(flights, "position", 3) if shared else None
    quat = _time_major(flights, "quat", 4) if shared else None
    if position is not None and quat is not None:
        translations = np.empty((k, n, 3), np.float32)
        quaternions = np.empty((k, n, 4), np.float32)
        _copy_rows(translations, position, flights[0])
        _copy_rows(quaternions[..., :3], quat[..., 1:], flights[0])  # (w, x, y, z) -> (x, y, z, w)
        _copy_rows(quaternions[..., 3], quat[..., 0], flights[0])
        return times, translations, quaternions, shared
    poses = np.empty((n, k, 7), np.float32)  # vehicle-major: each vehicle's rows at once
    for i, flight in enumerate(flights):
        rows = slice(None) if shared else np.searchsorted(flight.t, times, side="right") - 1
        rows = np.clip(rows, 0, flight.t.size - 1) if not shared else rows
        poses[i, :, :3] = flight.logged("position", 3)[rows]
        quat = flight.logged("quat", 4)[rows]
        poses[i, :, 3:6], poses[i, :, 6] = quat[:, 1:], quat[:, 0]
    poses = poses.transpose(1, 0, 2)  # time-major: a row per period, an instance per vehicle
    return times, np.ascontiguousarray(poses[..., :3]), np.ascontiguousarray(poses[..., 3:]), shared


def _add_fleet(
    rec: rr.RecordingStream, poses: tuple[np.ndarray, np.ndarray, np.ndarray, bool], arm_lengths: Sequence[float]
) -> None:
    """Every vehicle's pose per period as an instance of one quad mesh, ``world/fleet`` (:func:`_poses`)."""
    times, translations, quaternions, _ = poses
    k, n = translations.shape[:2]
    columns = _Columns(rec, times)
    columns.add_list("world/fleet", "InstancePoses3D:translations", translations.ravel(), n)
    columns.add_list("world/fleet", "InstancePoses3D:quaternions", quaternions.ravel(), n)
    scale = np.asarray(arm_lengths, dtype=np.float32) / np.float32(arm_lengths[0])
    if np.any(scale != 1):  # vehicles of other sizes than the mesh
        columns.add_list("world/fleet", "InstancePoses3D:scales", np.broadcast_to(scale[:, None], (k, n, 3)).ravel(), n)
    columns.send()


def _add_trails(
    columns: _Columns, flights: Sequence[_Flight], labels: Sequence[str], poses: tuple[np.ndarray, ...]
) -> None:
    """Every vehicle's flown path in one static LineStrips3D, ``world/trails``."""
    types = _temporal_types()
    strips_type = types["LineStrips3D:strips"][1].value_type  # list of points
    _, translations, _, shared = poses
    if shared:  # the fleet's translations are every vehicle's positions
        lengths = np.full(len(flights), translations.shape[0])
        points = np.ascontiguousarray(translations.transpose(1, 0, 2))
    else:
        lengths = np.array([f.t.size for f in flights])
        points = np.concatenate([f.logged("position", 3) for f in flights]).astype(np.float32)
    points = pa.FixedSizeListArray.from_arrays(pa.array(points.ravel()), type=strips_type.value_type)
    offsets = pa.array(np.append(0, np.cumsum(lengths)).astype(np.int32))
    strips = pa.ListArray.from_arrays(offsets, points, type=strips_type)
    stopped = [bool(f.terminated) for f in flights]
    style = _static(rr.LineStrips3D.from_fields(colors=[_TRAIL_COLORS[s] for s in stopped], radii=0.004))
    parts = [(types["LineStrips3D:strips"][0], _one_row(strips)), *style]
    parts.append((types["LineStrips3D:labels"][0], _one_row(pa.array(list(labels), pa.string()))))
    columns.add_static("world/trails", parts)


# ---------------------------------------------------------------------------------------------------------------
# Events and summary.


def _events(flight: _Flight, schedule: FaultSchedule | None) -> tuple[tuple[float, ...], list[str], list[str]]:
    """Times, texts and levels of a vehicle's events: onsets within its flight (WARN), an early stop (ERROR)."""
    onsets, labels = fault_events(schedule) if schedule is not None else ((), ())
    t0, t1 = float(flight.t[0]), float(flight.t[-1])
    keep = [i for i, onset in enumerate(onsets) if t0 <= onset <= t1]
    times, texts = [onsets[i] for i in keep], [labels[i] for i in keep]
    levels = ["WARN"] * len(keep)
    if flight.terminated:
        times.append(t1)
        texts.append(f"stopped early: {flight.terminated}")
        levels.append("ERROR")
    return tuple(times), texts, levels


@functools.cache
def _markdown() -> tuple[rr.ComponentDescriptor, pa.Array]:
    (media_type,) = [p for p in _static(rr.TextDocument("", media_type="text/markdown")) if "media" in p[0].component]
    return media_type


def _summary(name: str, faults: str, outcome: str) -> list:
    """The static parts of a vehicle's summary: markdown with its id, faults and outcome."""
    text = f"**vehicle {name}**\n\nfaults: {faults}\n\noutcome: {outcome}"
    return [(rr.TextDocument.descriptor_text(), _one_row(pa.array([text], pa.string()))), _markdown()]


# ---------------------------------------------------------------------------------------------------------------


def log_batch(
    rec: rr.RecordingStream,
    rollouts: Sequence[Rollout],
    *,
    ids: Sequence[str | int] | None = None,
    schedules: Sequence[FaultSchedule | None] | None = None,
    outcomes: Sequence[str] | None = None,
    params: QuadParams | Airframe | Sequence[QuadParams | Airframe | None] | None = None,
    every: int = 1,
) -> list[str]:
    """Log every rollout of a batch to ``rec``, vehicle ``ids[i]`` under ``vehicles/{ids[i]}/`` and as instance i
    of ``world/trails`` and ``world/fleet`` (module docstring).

    Parameters
    ----------
    ids
        One distinct id per rollout (default 0 .. N-1), e.g. a campaign's run ids.
    schedules
        The fault schedule each vehicle flew (onsets logged as events, names in its summary); None for none.
    outcomes
        One outcome text per vehicle (default :func:`outcome_of`).
    params
        The vehicles drawn: a :class:`QuadParams` (its arm length) or an
        :class:`~quadsim.physics.airframe.Airframe` (its rotor hubs), one for all or one each; default (None) the
        airframe preset each rollout flew, else the ``paper`` quad
        (:func:`~quadsim.simulation.recording.geometry_of`). Each must have its rollout's R rotors (ValueError);
        the fleet is one mesh, the first vehicle's, scaled to the others' arms, so every vehicle must have its
        rotor count.
    every
        Log every ``every``-th control period, and the last (as :func:`thinned`; default 1: all).

    Returns
    -------
    list of str
        The ids as logged.
    """
    names = _ids(rollouts, ids)
    _check_every(every)
    n = len(rollouts)
    if n == 0:
        return names
    schedules = [None] * n if schedules is None else list(schedules)
    outcomes = [outcome_of(r) for r in rollouts] if outcomes is None else [str(o) for o in outcomes]
    geometry = [params] * n if params is None or isinstance(params, QuadParams | Airframe) else list(params)
    for name, values in (("schedules", schedules), ("outcomes", outcomes), ("params", geometry)):
        if len(values) != n:
            raise ValueError(f"log_batch: {name} needs one entry per rollout ({n}), got {len(values)}")
    flights = [_flight(name, r, every) for name, r in zip(names, rollouts, strict=True)]
    try:
        geometry = [geometry_of(r, p) for r, p in zip(rollouts, geometry, strict=True)]
    except ValueError as exc:
        raise ValueError(f"log_batch: params: {exc}") from None
    for i, flight in enumerate(flights):
        if flight.rotors != flights[0].rotors:
            raise ValueError(
                f"log_batch: vehicle {names[i]} has {flight.rotors} rotors, vehicle {names[0]} {flights[0].rotors}: "
                "the fleet is drawn with one mesh; record vehicles of other rotor counts in separate files"
            )
    # the arm lengths the fleet mesh is scaled by: L, or an airframe's mean arm (0.3 of it is the rotor box)
    arm_lengths = [rotor_geometry(p)[1] / 0.3 for p in geometry]

    # Each vehicle's series first, the bulk of the data: Rerun's writer thread encodes them while the rest is built.
    # Vehicles with the same times and channels share record batches.
    groups: list[list[int]] = []
    by_span: dict[tuple, list[list[int]]] = {}
    for i, flight in enumerate(flights):
        t = flight.signals["t"]
        candidates = by_span.setdefault((t.size, float(t[0]), float(t[-1]), flight.channels), [])
        group = next((g for g in candidates if np.array_equal(flights[g[0]].signals["t"], t)), None)
        if group is None:
            group = []
            candidates.append(group)
            groups.append(group)
        group.append(i)
    for group in groups:
        columns = _Columns(rec, flights[group[0]].t)
        width = _series(flights[group[0]].channels, flights[group[0]].rotors).width
        for start in range(0, len(group), _COLUMNS_PER_SEND):
            chunk = group[start : start + _COLUMNS_PER_SEND]
            values = np.empty((len(chunk), columns.rows, width))  # one allocation: large pages
            for i, vehicle_values in zip(chunk, values, strict=True):
                _plot_values(flights[i], vehicle_values)
                columns.add_list(f"vehicles/{names[i]}/plots", "Scalars:scalars", vehicle_values.ravel(), width)
            columns.send()

    poses = _poses(flights)
    _add_fleet(rec, poses, arm_lengths)

    # Everything static: the scene, then each vehicle's series names and summary.
    static = _Columns(rec)
    static.add_static("world", _static(rr.ViewCoordinates.RIGHT_HAND_Z_UP))
    first = geometry[0]
    if isinstance(first, Airframe):
        hubs, half = rotor_geometry(first)
        static.add_static("world/fleet", _airframe_mesh(tuple(map(tuple, hubs.tolist())), half))
    else:
        static.add_static("world/fleet", _quad_mesh(arm_lengths[0]))
    labels = [f"{name}: {outcome}" for name, outcome in zip(names, outcomes, strict=True)]
    _add_trails(static, flights, labels, poses)
    for name, flight, schedule, outcome in zip(names, flights, schedules, outcomes, strict=True):
        static.entity_done()
        static.add_static(f"vehicles/{name}/plots", _series_style(flight.channels, flight.rotors))
        faults = schedule.name if schedule is not None and schedule.faults else "none"
        static.add_static(f"vehicles/{name}/summary", _summary(name, faults, outcome))
    static.send()

    # The events: vehicles with the same event times share record batches.
    by_events: dict[tuple[float, ...], list[tuple[str, list[str], list[str]]]] = {}
    for name, flight, schedule in zip(names, flights, schedules, strict=True):
        times, texts, levels = _events(flight, schedule)
        if times:
            by_events.setdefault(times, []).append((name, texts, levels))
    for times, vehicles in by_events.items():
        columns = _Columns(rec, np.array(times))
        for name, texts, levels in vehicles:
            entity = f"vehicles/{name}/events/faults"
            columns.add_list(entity, "TextLog:text", pa.array(texts, pa.string()), 1)
            columns.add_list(entity, "TextLog:level", pa.array(levels, pa.string()), 1)
            columns.entity_done()
        columns.send()
    return names


#: The views of a vehicle's tab: (series group of :func:`_series`, the plot's entity under ``plots/`` in a tree
#: of one entity per series, the view's name).
_TAB_VIEWS = (
    *((y, f"outputs/{y}", f"{y} ({unit})") for y, unit in _OUTPUTS),
    ("faults", "faults", "faults: true vs estimated"),
    ("thrusts", "thrusts", "rotor thrusts (N)"),
    ("saturation", "saturation", "saturation (1 = clipped)"),
)


def _vehicle_tab(name: str, channels: tuple[str, ...] | None, rotors: int = 4) -> rrb.Vertical:
    """A vehicle's tab: views on its multi-value ``plots`` entity, each showing its group of series (a default of
    the view, so that any vehicle's ``plots`` dropped into it shows the same), or, with ``channels`` None, on the
    subtrees of a tree of one entity per series."""
    plots = f"vehicles/{name}/plots"
    views = {}
    for group, subtree, title in _TAB_VIEWS:
        if channels is None:
            views[group] = rrb.TimeSeriesView(origin=f"{plots}/{subtree}", name=title)
            continue
        series = _series(channels, rotors)
        shown = np.zeros(series.width, dtype=bool)
        shown[list(series.groups[group])] = True
        if group == "faults":
            title = f"{title} ({', '.join(channels) or 'no channel'})"
        views[group] = rrb.TimeSeriesView(
            origin=plots, contents="$origin", name=title, defaults=[rr.SeriesLines.from_fields(visible_series=shown)]
        )
    return rrb.Vertical(
        rrb.Grid(*(views[y] for y, _ in _OUTPUTS), name="outputs"),
        views["faults"],
        rrb.Horizontal(views["thrusts"], views["saturation"]),
        row_shares=[2, 1, 1],
        name=f"vehicle {name}",
    )


def batch_blueprint(
    ids: Sequence[str | int],
    *,
    plotted: int = DEFAULT_PLOTTED,
    channels: Sequence[Sequence[str]] | None = None,
    rotors: Sequence[int] | None = None,
) -> rrb.Blueprint:
    """The layout of a batch recording: every trajectory and vehicle in one 3D view and every vehicle's events on
    the left; a tab of plots for each of the first ``plotted`` vehicles on the right.

    ``channels``: each vehicle's observer channels (``Rollout.channels``), which place its fault series in its
    ``vehicles/{id}/plots`` (:func:`save_batch_rrd` passes them). None: the layout of a vehicle tree of one
    entity per series instead, ``vehicles/{id}/plots/outputs/<y>/...``, ``.../faults/...``, ``.../thrusts/...``,
    with its 3D parts under ``vehicles/{id}/world`` (the live vector env's, :mod:`quadsim.envs.live_rerun`).
    ``rotors``: each vehicle's rotor count R (the thrust and saturation series of its ``plots``; default 4 each)."""
    names = [str(i) for i in ids]
    shown = names[: max(plotted, 1)]
    scene = "world"
    if channels is None:
        tabs = [_vehicle_tab(name, None) for name in shown]
        scene = "vehicles"  # each vehicle's vehicles/{id}/world/...
    else:
        if len(channels) != len(names):
            raise ValueError(f"batch_blueprint: channels needs one entry per id ({len(names)}), got {len(channels)}")
        counts = [4] * len(names) if rotors is None else [int(r) for r in rotors]
        if len(counts) != len(names):
            raise ValueError(f"batch_blueprint: rotors needs one entry per id ({len(names)}), got {len(counts)}")
        tabs = [_vehicle_tab(name, tuple(c), r) for name, c, r in zip(shown, channels, counts, strict=False)]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin=scene, name=f"{len(names)} vehicles (m)"),
                rrb.TextLogView(origin="vehicles", name="events"),
                row_shares=[4, 1],
            ),
            rrb.Tabs(*tabs, name="vehicles"),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="expanded"),
        collapse_panels=False,
    )


def _recording_id(names: Sequence[str], rollouts: Sequence[Rollout], application_id: str, every: int) -> str:
    """A deterministic id from the application id, the ids, ``every`` and the vehicles' paths (every 10th row: the
    digest of every row would cost a tenth of the recording)."""
    digest = hashlib.sha256(f"{application_id}|{every}|{list(names)}".encode())
    for rollout in rollouts:
        digest.update(np.ascontiguousarray(rollout.position[::10]).tobytes())
        digest.update(np.ascontiguousarray(rollout.position[-1:]).tobytes())
    return str(uuid.UUID(bytes=digest.digest()[:16], version=5))


def save_batch_rrd(
    rollouts: Sequence[Rollout],
    path: str | Path,
    *,
    ids: Sequence[str | int] | None = None,
    schedules: Sequence[FaultSchedule | None] | None = None,
    outcomes: Sequence[str] | None = None,
    params: QuadParams | Airframe | Sequence[QuadParams | Airframe | None] | None = None,
    plotted: int = DEFAULT_PLOTTED,
    every: int = 1,
    application_id: str = "quadsim",
) -> Path:
    """Write a batch to the ``.rrd`` file ``path`` with :func:`batch_blueprint` as its layout (atomically, as
    :func:`~quadsim.simulation.recording.save_rrd`); arguments as :func:`log_batch`. Returns ``path``."""
    if not rollouts:
        raise ValueError("save_batch_rrd: no rollout to record")
    names = _ids(rollouts, ids)
    _check_every(every)
    kwargs = {"ids": names, "schedules": schedules, "outcomes": outcomes, "params": params, "every": every}
    return write_rrd(
        path,
        lambda rec: log_batch(rec, rollouts, **kwargs),
        application_id=application_id,
        recording_id=_recording_id(names, rollouts, application_id, every),
        default_blueprint=batch_blueprint(
            names,
            plotted=plotted,
            channels=[r.channels for r in rollouts],
            rotors=[int(np.shape(r.thrusts)[1]) for r in rollouts],
        ),
    )
