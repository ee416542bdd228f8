"""The Ray backend of campaigns: each chunk a Ray task, on a local Ray instance or on a cluster.

Install with ``pip install quadsim[ray]``. With no ``address`` (and no ``RAY_ADDRESS`` in the environment)
:func:`execute` starts a local instance with ``num_cpus`` CPUs, in a helper process of its own session
(:class:`~quadsim.simulation.lifetime.LocalRayHead`), and shuts it down at the end; the instance ends with this
process however it ends: a SIGKILLed driver leaves no Ray process behind. With an address (``ray start --head``
prints one, ``auto`` finds a running local one) it joins that cluster, which it never stops; its nodes need quadsim
installed (and any user controller module importable). Ray already initialised in this process (``ray.init`` by the
caller) is used as it is. A task flies a whole chunk (:func:`quadsim.campaigns.chunks.run_chunk`) with the spec
shared once through the object store; its rows come back to the driver, which writes them. Every run's seed is its
own, so the table is the local backend's, row for row. A chunk whose worker or node dies is flown again
(:data:`MAX_RETRIES`), so a cluster that loses a node part-way still gives that table (tests/test_ray_cluster.py).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from typing import Any

from quadsim.campaigns.chunks import Chunk, chunks_of, run_chunk
from quadsim.campaigns.spec import CampaignSpec
from quadsim.simulation.lifetime import LocalRayHead

__all__ = ["MAX_RETRIES", "execute"]

#: Times Ray flies a chunk again whose worker or node died under it (a killed node, an out-of-memory kill). An
#: exception of the chunk is not retried (``retry_exceptions=False``): :func:`~quadsim.campaigns.chunks.run_chunk`
#: already makes a raising run an error row, and flying it again would raise again. The driver writes each chunk that
#: comes back; a chunk that failed more often than this fails the campaign, whose finished chunks stay for
#: ``--resume``.
MAX_RETRIES = 3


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
    started, head = False, None
    if not ray.is_initialized():
        address = address or os.environ.get("RAY_ADDRESS") or None
        if address is None:
            head = LocalRayHead(num_cpus=num_cpus)
            address = head.address
        try:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        except BaseException:
            if head is not None:
                head.close()
            raise
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(_chunk_task)
        spec_ref = ray.put(spec)
        refs = {task.remote(spec_ref, chunk.index, nthread): chunk for chunk in pending}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                yield refs.pop(ref), ray.get(ref)
    finally:
        if started:
            ray.shutdown()
        if head is not None:
            head.close()
