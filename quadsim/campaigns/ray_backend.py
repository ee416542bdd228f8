"""The Ray backend of campaigns: each chunk a Ray task, on a local Ray instance or on a cluster.

Install with ``pip install quadsim[ray]``. With no ``address`` :func:`execute` starts a local instance with
``num_cpus`` CPUs and shuts it down at the end; with one (``ray start --head`` prints it, ``auto`` finds a running
local one) it joins that cluster, whose nodes need quadsim installed (and any user controller module importable).
A task flies a whole chunk (:func:`quadsim.campaigns.chunks.run_chunk`) with the spec shared once through the
object store; its rows come back to the driver, which writes them. Every run's seed is its own, so the table is
the local backend's, row for row.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

from quadsim.campaigns.chunks import Chunk, chunks_of, run_chunk
from quadsim.campaigns.spec import CampaignSpec

__all__ = ["execute"]


def _import_ray():
    try:
        import ray
    except ImportError:
        raise RuntimeError("the ray backend needs Ray: pip install 'quadsim[ray]'") from None
    return ray


def _chunk_task(spec: CampaignSpec, index: int, nthread: int) -> list[dict[str, Any]]:
    return run_chunk(spec, chunks_of(spec)[index].runs, nthread)


def execute(
    spec: CampaignSpec,
    pending: Sequence[Chunk],
    *,
    address: str | None = None,
    num_cpus: int | None = None,
    nthread: int = 1,
) -> Iterator[tuple[Chunk, list[dict[str, Any]]]]:
    """Yield (chunk, rows) for each of the ``pending`` chunks as their Ray tasks finish."""
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        started = True
    try:
        task = ray.remote(num_cpus=1)(_chunk_task)
        spec_ref = ray.put(spec)
        refs = {task.remote(spec_ref, chunk.index, nthread): chunk for chunk in pending}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                yield refs.pop(ref), ray.get(ref)
    finally:
        if started:
            ray.shutdown()
