"""Quadsim's Rerun recordings read back through Rerun's public reader: the values a viewer shows, by entity and
component, whatever the file's chunking.

:class:`rerun.chunk.RrdReader` opens a file (its first recording unless a store is given); its chunks are filtered
by component and entity path; a component is named by the descriptor of a Rerun archetype
(``rr.Scalars.descriptor_scalars()``, ``rr.Transform3D.descriptor_translation()``, ...), and its column in a chunk's
Arrow record batch is the field whose metadata names that component (key ``rr.SORBET_COMPONENT``; the timeline's by
``rr.SORBET_INDEX_NAME``). The rows of every chunk are gathered and ordered by time, so a test sees neither how
the writer cut the rows into chunks nor Rerun's column names. Entity paths are as Rerun writes them, with a leading
``/`` and each part escaped: :func:`entity` builds one from its parts.

:func:`layout` reads a file's blueprint (a recording's default layout, or a ``.rbl`` file of
:meth:`rerun.blueprint.Blueprint.save`) as the viewer loads it: the views and containers of its blueprint store,
read with the descriptors of :mod:`rerun.blueprint.archetypes` (``ViewBlueprint``, ``ContainerBlueprint``), a
container's children by the blueprint paths it lists (:meth:`rerun.blueprint.View.blueprint_path`), and a view's
component defaults (e.g. ``SeriesLines:visible_series``) among the entities under its path.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

__all__ = ["TIMELINE", "LayoutNode", "entities", "entity", "layout", "read_rows", "read_series", "read_static",
           "timelines"]  # fmt: skip

#: The timeline quadsim logs every series on (a duration).
TIMELINE = "sim_time"


def entity(*parts: str) -> str:
    """The entity path of ``parts`` as the file holds it (``entity("vehicles", "a b", "plots")`` is
    ``/vehicles/a\\ b/plots``)."""
    return rr.new_entity_path(list(parts))


def _schema(path: Path):
    return rr.chunk.RrdReader(path).store().schema()


def entities(path: Path) -> set[str]:
    """The entity paths the file's first recording holds data on (Rerun's recording properties left out)."""
    return set(_schema(path).entity_paths())


def timelines(path: Path) -> set[str]:
    """The names of the timelines of the file's first recording."""
    return {column.name for column in _schema(path).index_columns()}


def _field(batch: pa.RecordBatch, key: bytes, value: str) -> pa.Array | None:
    """The column of ``batch`` whose field metadata has ``key`` = ``value``, None if there is none."""
    for i, field in enumerate(batch.schema):
        if field.metadata and field.metadata.get(key) == value.encode():
            return batch.column(i)
    return None


def _rows(
    path: Path, entity_path: str, component: rr.ComponentDescriptor, *, static: bool, store=None
) -> Iterator[tuple[pa.RecordBatch, pa.Array]]:
    """(record batch, component column) of each chunk of ``entity_path`` holding ``component``, in file order."""
    stream = rr.chunk.RrdReader(path).stream(store=store).filter(is_static=static, components=component)
    for chunk in stream.to_chunks():
        if chunk.entity_path != entity_path:
            continue
        batch = chunk.to_record_batch()
        column = _field(batch, rr.SORBET_COMPONENT, component.component)
        if column is not None:
            yield batch, column


def read_rows(
    path: Path, entity_path: str, component: rr.ComponentDescriptor, *, timeline: str = TIMELINE
) -> tuple[np.ndarray, list[list]]:
    """Every temporal row of ``component`` on ``entity_path``: times on ``timeline`` (s, a duration timeline) in
    increasing order (rows at one time in file order), and each row's instances as a Python list.

    Raises ``ValueError`` if a row of the component is not on ``timeline``."""
    times, rows = [], []
    for batch, column in _rows(path, entity_path, component, static=False):
        index = _field(batch, rr.SORBET_INDEX_NAME, timeline)
        if index is None:
            raise ValueError(f"{entity_path} {component.component}: rows without the timeline {timeline!r}")
        times.append(index.cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9)
        rows += column.to_pylist()
    t = np.concatenate(times) if times else np.zeros(0)
    order = np.argsort(t, kind="stable")
    return t[order], [rows[i] for i in order]


def read_series(
    path: Path, entity_path: str, component: rr.ComponentDescriptor, *, timeline: str = TIMELINE
) -> tuple[np.ndarray, np.ndarray]:
    """Times (s, increasing) and values of a numeric component of ``entity_path``: values (K, instances, ...) for
    K rows, e.g. (K, 1) for a scalar series, (K, 1, 3) for a translation, (K, vehicles, 3) for instance poses."""
    t, rows = read_rows(path, entity_path, component, timeline=timeline)
    if len({len(r) for r in rows}) > 1:
        raise ValueError(f"{entity_path} {component.component}: rows of different instance counts")
    return t, np.array(rows, dtype=float)


def read_static(path: Path, entity_path: str, component: rr.ComponentDescriptor, *, store=None) -> list:
    """The instances of the static ``component`` of ``entity_path`` (its last static row); ``LookupError`` if
    it has none."""
    found = [column.to_pylist()[-1] for _, column in _rows(path, entity_path, component, static=True, store=store)]
    if not found:
        raise LookupError(f"{entity_path} has no static {component.component}")
    return found[-1]


@dataclasses.dataclass(frozen=True)
class LayoutNode:
    """A view or container of a blueprint as the viewer loads it.

    ``kind``: a view's class (``"3D"``, ``"TimeSeries"``, ``"TextLog"``, ...) or a container's kind (``"Tabs"``,
    ``"Horizontal"``, ``"Vertical"``, ``"Grid"``); ``name`` its title; ``origin`` a view's origin (None for a
    container); ``visible_series`` the indices of the series a view shows by default (its ``SeriesLines``
    ``visible_series`` default), None without one; ``children`` a container's views and containers in order.
    """

    kind: str
    name: str | None
    origin: str | None = None
    visible_series: tuple[int, ...] | None = None
    children: tuple[LayoutNode, ...] = ()

    def walk(self) -> Iterator[LayoutNode]:
        """This node and every node under it, depth first."""
        yield self
        for child in self.children:
            yield from child.walk()

    def views(self) -> list[LayoutNode]:
        """Every view under this node (itself if it is one), in order."""
        return [node for node in self.walk() if node.origin is not None]


def layout(path: Path) -> LayoutNode:
    """The root container of the file's (first) blueprint."""
    reader = rr.chunk.RrdReader(path)
    (store, *_) = reader.blueprints()
    values: dict[str, dict[str, list]] = {}  # entity -> component -> instances (its last row)
    for chunk in reader.stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        for i, field in enumerate(batch.schema):
            component = (field.metadata or {}).get(rr.SORBET_COMPONENT)
            if component is not None:
                values.setdefault(chunk.entity_path, {})[component.decode()] = batch.column(i).to_pylist()[-1]

    view, container = rrb.archetypes.ViewBlueprint, rrb.archetypes.ContainerBlueprint
    kinds = {kind.value: kind.name for kind in rrb.components.ContainerKind}
    visible = rr.SeriesLines.descriptor_visible_series().component
    contents = container.descriptor_contents().component

    def one(entity_path: str, descriptor: rr.ComponentDescriptor):
        found = values.get(entity_path, {}).get(descriptor.component)
        return found[0] if found else None

    def node(entity_path: str) -> LayoutNode:
        name = one(entity_path, view.descriptor_display_name()) or one(entity_path, container.descriptor_display_name())
        view_class = one(entity_path, view.descriptor_class_identifier())
        if view_class is not None:
            shown = [v[visible] for e, v in values.items() if e.startswith(entity_path + "/") and visible in v]
            series = tuple(int(i) for i in np.nonzero(shown[0])[0]) if shown else None
            return LayoutNode(view_class, name, one(entity_path, view.descriptor_space_origin()), series)
        children = values.get(entity_path, {}).get(contents) or []
        kind = kinds[one(entity_path, container.descriptor_container_kind())]
        return LayoutNode(kind, name, children=tuple(node("/" + child.lstrip("/")) for child in children))

    # The root: the one container no container lists as a child.
    containers = [e for e, v in values.items() if container.descriptor_container_kind().component in v]
    listed = {"/" + child.lstrip("/") for e in containers for child in values[e].get(contents, [])}
    (root,) = [e for e in containers if e not in listed]
    return node(root)
