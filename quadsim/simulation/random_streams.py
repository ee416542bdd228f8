"""Per-vehicle random streams drawn in blocks: random numbers that do not depend on what else is in a batch.

Every row (a vehicle's sensor noise) has its own seeded :class:`numpy.random.Generator`; rows
draw a block of ``block`` periods at a time, so a vehicle's k-th draw is the same whether it flies alone or as
vehicle i of a batch of any size, and the Python work (one generator call per row) happens once per block, not
once per control period. (Noise faults draw the same way, from the blocks of
:class:`quadsim.faults.bank.FaultBank`.)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["NormalStreams"]

Seed = int | np.random.SeedSequence | None


class NormalStreams:
    """``rows`` independent streams of standard normal vectors of length ``width``.

    Parameters
    ----------
    rows
        Number of streams.
    width
        Length of each draw (e.g. 4 for the four measured outputs).
    block
        Draws per generator call (periods).
    """

    def __init__(self, rows: int, width: int, *, block: int = 1024) -> None:
        self.rows, self.width, self.block = rows, width, block
        self._generators: list[np.random.Generator | None] = [None] * rows
        self._buffer = np.zeros((rows, block, width))
        self._pos = np.full(rows, block)
        self._rows = np.arange(rows)

    def reset(self, rows: Sequence[int] | np.ndarray, seeds: Sequence[Seed]) -> None:
        """Restart streams ``rows`` from ``seeds`` (one each); their next draw is their first."""
        for row, seed in zip(np.asarray(rows, dtype=int).tolist(), seeds, strict=True):
            self._generators[row] = np.random.default_rng(seed)
            self._pos[row] = self.block

    def draw(self, rows: np.ndarray | None = None) -> np.ndarray:
        """The next draw of each stream in ``rows`` (default: all), (len(rows), width); advances them."""
        if rows is None:  # every stream (each control period): the same draws with fewer gathers and scatters
            if self._pos.max() >= self.block:
                self._refill(self._rows[self._pos >= self.block])
            out = self._buffer[self._rows, self._pos]
            self._pos += 1
            return out
        rows = np.asarray(rows, dtype=int)
        self._refill(rows[self._pos[rows] >= self.block])
        pos = self._pos[rows]
        out = self._buffer[rows, pos]
        self._pos[rows] = pos + 1
        return out

    def _refill(self, rows: np.ndarray) -> None:
        """A new block for each stream of ``rows`` (once per block and row)."""
        for row in rows.tolist():
            generator = self._generators[row]
            if generator is None:
                raise RuntimeError(f"NormalStreams: stream {row} was never reset with a seed")
            self._buffer[row] = generator.standard_normal((self.block, self.width))
            self._pos[row] = 0
