"""Running a campaign: its runs in chunks (one batched closed loop each), on a backend, resumable.

Chunks are fixed by the spec (:mod:`quadsim.campaigns.chunks`): runs in order, cut into groups of at most
``chunk_size`` that share a controller and an airframe. A chunk flies as one
:func:`~quadsim.simulation.simulate_batch` (one ``mujoco.batch`` of one model: several airframes fly as one batch
per airframe, their rows in one table); its rows are written as one file when it finishes
(:mod:`quadsim.campaigns.results`), so a campaign stopped at any point (even by SIGKILL) resumes with
``resume=True`` from its finished chunks and gives the same table as an uninterrupted run: every vehicle's numbers
depend on its own parameters and seed only, not on the chunk, worker or backend.

A run that raises becomes a row with outcome ``error`` and the exception: a chunk whose batch raises is flown
again run by run, so that the error lands on the run that caused it.

Backends:

``local``   worker processes (``fork``), each flying whole chunks with ``nthread`` physics threads; ``workers=1``
            flies in this process with every core's thread. The default, ``workers=None``, is one process per
            core: on this 2-core machine two single-threaded processes beat one process with two physics threads,
            since the loop's NumPy stages between the physics steps run serially
            (``quadsim bench campaign`` measures both).
``ray``     each chunk a Ray task (:mod:`quadsim.campaigns.ray_backend`): a local Ray instance, or a cluster's
            (``address``).

Nothing a campaign started outlives it: the workers end with the driver however it ends, SIGKILL included
(:func:`~quadsim.simulation.lifetime.die_with_parent`), and on Ctrl-C or an error the chunks in flight are dropped
and the workers killed at once (the finished chunks stay for ``resume``); a local Ray instance ends with the driver
too (:class:`~quadsim.simulation.lifetime.LocalRayHead`), a cluster's is left as it was.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa

from quadsim.campaigns import ray_backend, results
from quadsim.campaigns.chunks import Chunk, chunks_of, run_chunk
from quadsim.campaigns.spec import CampaignSpec
from quadsim.simulation.lifetime import die_with_parent

__all__ = ["BACKENDS", "CampaignResult", "Chunk", "chunks_of", "run_campaign", "run_chunk"]

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class CampaignResult:
    """What :func:`run_campaign` did: the table, and the runs and chunks flown by this call (not resumed ones)."""

    table: pa.Table
    flown_runs: int
    flown_chunks: int
    resumed_chunks: int
    wall_time_s: float
    simulated_s: float


# ---------------------------------------------------------------------- local backend
_WORKER: tuple[CampaignSpec, list[Chunk]] | None = None  # a local worker's spec and chunks


def _init_worker(spec: CampaignSpec, driver: int) -> None:
    die_with_parent(driver)  # first: a worker never outlives its driver, even a SIGKILLed one
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle: it ends the workers
    global _WORKER
    _WORKER = (spec, chunks_of(spec))


def _worker_chunk(index: int, nthread: int) -> list[dict[str, Any]]:
    spec, chunks = _WORKER
    return run_chunk(spec, chunks[index].runs, nthread)


def _local(
    spec: CampaignSpec, pending: Sequence[Chunk], workers: int, nthread: int
) -> Iterator[tuple[Chunk, list[dict[str, Any]]]]:
    if workers == 1 or len(pending) == 1:
        for chunk in pending:
            yield chunk, run_chunk(spec, chunk.runs, nthread)
        return
    # fork: ProcessPoolExecutor forks every worker in the thread of the first submit (this generator's, which
    # waits for them to the end), the thread whose end fires their parent-death signal (lifetime.die_with_parent);
    # no max_tasks_per_child, which would fork replacements from the pool's own thread
    context = multiprocessing.get_context("fork")
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker, initargs=(spec, os.getpid()))
    try:
        futures = {pool.submit(_worker_chunk, chunk.index, nthread): chunk for chunk in pending}
        for future in as_completed(futures):
            yield futures[future], future.result()
    except BaseException:  # Ctrl-C, an error, or the caller stopped (GeneratorExit): drop the chunks in flight
        _kill_pool(pool)
        raise
    pool.shutdown()


def _kill_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the pool's pending chunks and SIGKILL its workers, without waiting for the chunks they fly."""
    kill = getattr(pool, "kill_workers", None)  # Python 3.14; before it, the pool's processes by their private name
    if kill is not None:
        kill()
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.kill()


def _default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def run_campaign(
    spec: CampaignSpec,
    out: str | Path,
    *,
    spec_text: str | None = None,
    backend: str = "local",
    workers: int | None = None,
    nthread: int | None = None,
    address: str | None = None,
    resume: bool = False,
    progress: bool = True,
) -> CampaignResult:
    """Fly every run of ``spec`` into the folder ``out`` and return the result table.

    Parameters
    ----------
    spec_text
        The campaign file's text, copied to ``out/spec.toml``.
    backend
        ``local`` or ``ray`` (module docstring).
    workers
        Local worker processes (default: one per core); for Ray, the CPUs of the local instance it starts.
    nthread
        Physics threads per chunk (default: the cores divided among the workers).
    address
        Ray: the cluster to join (``ray start --head`` prints it; ``auto`` finds a local one), never stopped by
        quadsim; None: ``RAY_ADDRESS`` if set, else a local instance that ends with this process.
    resume
        Keep the finished chunks of an earlier run of the same spec, by the same quadsim version, in ``out`` and
        fly the rest. Without it, a folder that already holds a campaign is an error (nothing is overwritten).
    """
    if backend not in BACKENDS:
        raise ValueError(f"run_campaign: backend must be one of {list(BACKENDS)}, got {backend!r}")
    if workers is not None and workers < 1:
        raise ValueError(f"run_campaign: workers must be >= 1, got {workers}")
    out = Path(out)
    chunks = chunks_of(spec)
    expected = {c.index: c.run_ids for c in chunks}
    if (out / "campaign.json").exists():
        manifest = results.read_manifest(out)
        if not resume:
            raise results.CampaignFileError(
                f"{out} already holds campaign {manifest.get('name')!r}; pass --resume to finish it, or another --out"
            )
        from importlib.metadata import version

        if manifest.get("quadsim") != version("quadsim"):
            raise results.CampaignFileError(
                f"{out / 'campaign.json'}: made by quadsim {manifest.get('quadsim')}, this is {version('quadsim')}: "
                "its finished chunks may not match what this version flies; use another --out"
            )
        if manifest["digest"] != spec.digest:
            raise results.CampaignFileError(
                f"{out / 'campaign.json'}: holds another campaign ({manifest.get('name')!r}, digest "
                f"{manifest['digest'][:12]}) than this spec ({spec.name!r}, {spec.digest[:12]}); use another --out"
            )
        done = results.finished_chunks(out, expected)
    else:
        results.write_manifest(out, spec, spec_text)
        done = {}
    pending = [c for c in chunks if c.index not in done]
    workers = workers or _default_workers()
    cores = os.cpu_count() or 1
    nthread = nthread or max(1, cores // min(workers, max(1, len(pending))))
    columns = results.columns_of(spec)
    start = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(spec.runs), initial=sum(len(expected[i]) for i in done), unit="run", desc=spec.name)
    simulated = 0.0
    stream = None
    try:
        if backend == "ray":
            stream = ray_backend.execute(spec, pending, address=address, num_cpus=workers, nthread=nthread)
        else:
            stream = _local(spec, pending, workers, nthread)
        for chunk, rows in stream:
            results.write_chunk(out, chunk.index, rows, columns)
            simulated += sum(r["flown_s"] for r in rows)
            if bar is not None:
                bar.update(len(rows))
    finally:
        if stream is not None:  # now, not when collected: a stopped stream ends its workers or its Ray instance
            stream.close()
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start
    tables = results.finished_chunks(out, expected)
    missing = sorted(set(expected) - set(tables))
    if missing:  # every run has a row: a chunk that did not come back is an error, never a shorter table
        raise RuntimeError(f"run_campaign: chunks {missing} of {out} did not finish; rerun with --resume")
    table = results.write_results(out, (tables[c.index] for c in chunks))
    return CampaignResult(
        table=table, flown_runs=sum(len(c.runs) for c in pending), flown_chunks=len(pending),
        resumed_chunks=len(chunks) - len(pending), wall_time_s=wall, simulated_s=simulated,
    )  # fmt: skip
