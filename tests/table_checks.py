"""Comparing campaign tables in tests: equal column by column, bit for bit."""

from __future__ import annotations

import numpy as np


def same_table(a, b) -> bool:
    """Tables equal column by column, bit for bit (NaN equal to NaN, which pyarrow's equals does not allow)."""
    if a.schema != b.schema or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        x, y = a.column(name).to_numpy(zero_copy_only=False), b.column(name).to_numpy(zero_copy_only=False)
        if x.dtype.kind == "f":
            if not np.array_equal(x, y, equal_nan=True):
                return False
        elif x.tolist() != y.tolist():
            return False
    return True
