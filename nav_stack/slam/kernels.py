"""The SLAM's compiled kernels (numba): the hot loops of matching and mapping.

* :func:`score_blocks` — the branch-and-bound search's scores
  (:mod:`nav_stack.slam.matcher`): for each candidate ``(heading, ox, oy)`` the mean of
  one pyramid level over the scan's points at that heading, shifted by the offset, the
  look-ups clipped into the zero border, summed in float64.

They are compiled (or loaded from numba's disk cache) on first use, with
:class:`nav_stack.planner.search.jit`; :func:`warm_up` does that ahead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from nav_stack.planner.search import jit, once

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
I32 = NDArray[np.int32]
I64 = NDArray[np.int64]


@jit
def score_blocks(table: F32, cx: I32, cy: I32, cand: I64, out: F64) -> None:
    """``out[k]`` = mean over points i of ``table[cy[a, i] + oy, cx[a, i] + ox]`` for
    ``cand[k] = (a, ox, oy)``, row and column clipped into the table."""
    h, w = table.shape
    n = cx.shape[1]
    inv = 1.0 / max(n, 1)
    for k in range(cand.shape[0]):
        a = cand[k, 0]
        ox = cand[k, 1]
        oy = cand[k, 2]
        acc = 0.0
        for i in range(n):
            c = cx[a, i] + ox
            r = cy[a, i] + oy
            if c < 0:
                c = 0
            elif c > w - 1:
                c = w - 1
            if r < 0:
                r = 0
            elif r > h - 1:
                r = h - 1
            acc += table[r, c]
        out[k] = acc * inv


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel on tiny inputs, once per process."""
    table = np.zeros((4, 4), np.float32)
    cx = np.zeros((1, 2), np.int32)
    cand = np.zeros((1, 3), np.int64)
    score_blocks(table, cx, cx, cand, np.zeros(1))
