"""Rows of arrays gathered and scattered at the cost of the copy.

numpy 2's fancy indexing of whole rows (``a[idx]``, ``a[mask]``, ``a[idx] = v`` on a 2-D array) takes
a general path that costs 4–10× the bytes it moves; ``np.take``, ``np.compress`` and a raw-row view
move the same bytes.  The renderer and the grasp score do this on every ray and every line.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rows", "rows_where", "put_rows"]


def rows(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``a[idx]`` for integer ``idx`` along the first axis."""
    return np.take(a, idx, axis=0)


def rows_where(a: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``a[mask]`` for a boolean ``mask`` along the first axis."""
    return np.compress(mask, a, axis=0)


def put_rows(dst: np.ndarray, idx: np.ndarray, vals) -> None:
    """``dst[idx] = vals`` for integer ``idx``: a C-contiguous 2-D ``dst`` is written one raw row an element
    (``vals`` cast to its dtype and broadcast to the rows, as numpy's assignment would)."""
    if dst.ndim == 2 and dst.flags.c_contiguous:
        v = np.ascontiguousarray(np.broadcast_to(np.asarray(vals, dst.dtype), (len(idx), dst.shape[1])))
        row = np.dtype((np.void, dst.dtype.itemsize * dst.shape[1]))
        dst.view(row).reshape(-1)[idx] = v.view(row).reshape(-1)
    else:
        dst[idx] = vals
