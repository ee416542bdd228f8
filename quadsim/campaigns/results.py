"""A campaign's files: its manifest, one Parquet file per finished chunk, and the assembled result table.

Layout of a campaign folder::

    campaign.json            name, version, digest of the spec, run count, chunk size, quadsim version, per
                             controller the file scored and its SHA-256 (:func:`controller_files`), and in a
                             campaign with airframes each one's fields by name (``airframes``, Airframe.to_dict)
    spec.toml                a copy of the campaign file as given (absent for a shipped campaign given by name)
    chunks/chunk-00012.parquet   the rows of chunk 12, written atomically (temp file + rename) when it finishes
    results.parquet          every run's row, in run order (pyarrow), once every chunk has finished
    results.csv              the same table as CSV

Every write is a temp file renamed over its target, so a campaign killed at any moment leaves only whole files
(and perhaps a ``*.tmp`` file, which :func:`finished_chunks` ignores).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from quadsim.campaigns.scoring import ISOLATION_COLUMNS, METRIC_COLUMNS
from quadsim.campaigns.spec import CampaignSpec

__all__ = [
    "CampaignFileError",
    "chunk_path",
    "columns_of",
    "controller_files",
    "finished_chunks",
    "load_results",
    "read_manifest",
    "row_schema",
    "write_chunk",
    "write_manifest",
    "write_results",
]

_STRINGS = {
    "run_id", "controller", "fault_family", "fault_kind", "fault_target", "outcome", "error", "airframe", "reallocate",
    "isolated_target", "command_level",
}  # fmt: skip
_INTS = {"index", "seed", "saturated_periods"}
_BOOLS = {"observer", "ftc", "motor_lag", "isolation_correct", "false_isolation"}  # the last two: null where unscored


class CampaignFileError(ValueError):
    """A campaign folder or one of its files is not what it should be (the message names the file)."""


def _type(column: str) -> pa.DataType:
    if column in _STRINGS:
        return pa.string()
    if column in _INTS:
        return pa.int64()
    return pa.bool_() if column in _BOOLS else pa.float64()


def row_schema(columns: Sequence[str]) -> pa.Schema:
    """The Arrow schema of rows with these columns: strings, int64 counts and seeds, bool flags, float64 otherwise."""
    return pa.schema([(c, _type(c)) for c in columns])


def _atomic(path: Path, write) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    write(tmp)
    os.replace(tmp, path)


def _table(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> pa.Table:
    clean = [{c: (int(r[c]) if c in _INTS else r[c]) for c in columns} for r in rows]
    return pa.Table.from_pylist(clean, schema=row_schema(columns))


def columns_of(spec: CampaignSpec) -> list[str]:
    """The result table's columns: the runs' parameters, the level the controller commanded at
    (``command_level``: :data:`quadsim.control.protocols.COMMAND_LEVELS`, "" on an error row without one), then
    :data:`~quadsim.campaigns.scoring.METRIC_COLUMNS` and :data:`~quadsim.campaigns.scoring.ISOLATION_COLUMNS`."""
    return [*spec.runs[0].parameters(), "command_level", *METRIC_COLUMNS, *ISOLATION_COLUMNS]


def write_manifest(out: Path, spec: CampaignSpec, spec_text: str | None) -> None:
    """Write ``campaign.json`` (and ``spec.toml``) for a new campaign folder."""
    from importlib.metadata import version

    out.mkdir(parents=True, exist_ok=True)
    (out / "chunks").mkdir(exist_ok=True)
    manifest = {
        "name": spec.name, "version": spec.version, "digest": spec.digest, "runs": len(spec.runs),
        "chunk_size": spec.chunk_size, "quadsim": version("quadsim"), "controllers": controller_files(spec),
    }  # fmt: skip
    if spec.airframes:  # what the report's controllability table analyses (a TOML file's airframe included)
        manifest["airframes"] = {a.name: a.to_dict() for a in spec.airframes}
    _atomic(out / "campaign.json", lambda p: p.write_text(json.dumps(manifest, indent=2)))
    if spec_text is not None:
        _atomic(out / "spec.toml", lambda p: p.write_text(spec_text))


def controller_files(spec: CampaignSpec) -> dict[str, dict[str, str] | None]:
    """Per controller of ``spec``, the file scored and its SHA-256, ``{"file": path, "sha256": hex digest}``: the
    policy ``.zip``, or the factory module's source file
    (:meth:`~quadsim.campaigns.controllers.ControllerSpec.scored_file`); None for the PID or a module without a file.
    The spec's digest covers a policy's content; a module's is recorded here only (its change does not stop a
    ``--resume``)."""
    out = {}
    for controller in spec.controllers:
        scored = controller.scored_file()
        out[controller.name] = None if scored is None else {"file": scored[0], "sha256": scored[1]}
    return out


def read_manifest(out: Path) -> dict[str, Any]:
    """The manifest of a campaign folder; CampaignFileError naming the file if it is missing or unreadable."""
    path = out / "campaign.json"
    if not path.is_file():
        raise CampaignFileError(f"{path}: no campaign manifest; {out} is not a campaign folder")
    try:
        manifest = json.loads(path.read_text())
        _ = manifest["digest"], manifest["runs"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise CampaignFileError(f"{path}: not a campaign manifest ({exc})") from None
    return manifest


def chunk_path(out: Path, index: int) -> Path:
    return out / "chunks" / f"chunk-{index:05d}.parquet"


def write_chunk(out: Path, index: int, rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> None:
    """Write the rows of chunk ``index`` atomically."""
    table = _table(rows, columns)
    _atomic(chunk_path(out, index), lambda p: pq.write_table(table, p))


def finished_chunks(out: Path, expected: dict[int, list[str]]) -> dict[int, pa.Table]:
    """The chunk files of ``out`` whose run ids are those ``expected`` (chunk index -> run ids); a file that is
    unreadable or holds other runs raises CampaignFileError naming it (delete it to run that chunk again)."""
    done = {}
    for path in sorted((out / "chunks").glob("chunk-*.parquet")):
        try:
            index = int(path.stem.split("-")[1])
            table = pq.read_table(path)
        except (ValueError, OSError, pa.ArrowException) as exc:
            raise CampaignFileError(f"{path}: not a readable campaign chunk ({exc}); delete it to rerun it") from None
        ids = table.column("run_id").to_pylist() if "run_id" in table.column_names else None
        if index not in expected or ids != expected[index]:
            raise CampaignFileError(f"{path}: holds other runs than chunk {index} of this campaign; delete it")
        done[index] = table
    return done


def write_results(out: Path, tables: Iterable[pa.Table]) -> pa.Table:
    """Concatenate the chunk tables in run order into ``results.parquet`` and ``results.csv`` (atomically)."""
    table = pa.concat_tables(list(tables))
    table = table.sort_by("index")
    _atomic(out / "results.parquet", lambda p: pq.write_table(table, p))
    _atomic(out / "results.csv", lambda p: pacsv.write_csv(table, p))
    return table


def load_results(out: str | Path) -> pa.Table:
    """The result table of a finished campaign folder (``results.parquet``)."""
    path = Path(out) / "results.parquet"
    if not path.is_file():
        raise CampaignFileError(f"{path}: no result table; the campaign has not finished (run it with --resume)")
    try:
        return pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        raise CampaignFileError(f"{path}: not a readable result table ({exc})") from None
