"""The planner's search graph: the costmap's cells, 8-connected, held as a padded grid.

Graph (the exact definition :mod:`nav_stack.planner.global_planner` documents and the
tests rebuild):

* one node per cell; a cell is *passable* when its traversal cost ``tc`` is finite
  (see :func:`nav_stack.planner.global_planner.traversal_cost`);
* from every cell an edge to each of its 8 neighbours that is passable, weighted
  ``len · tc(target)`` with ``len`` 1 for the 4 axial steps and √2 for the 4 diagonal
  ones; a diagonal step also needs both cells beside it (sharing the corner it crosses)
  passable, so a path never slips between two blocked cells that touch at a corner.

Layout. ``tc`` depends only on a cell's costmap value, so the graph is the costmap
itself, copied into a grid padded with one ring of blocked cells (:func:`padded_grid`:
no neighbour falls off the map, and the outline rule blocks the map's border cells
there too), plus a table of the traversal cost of each of the 256 values
(:func:`cost_table`, ``inf`` where impassable). Node ``i`` is padded cell
``divmod(i, width + 2)``; its neighbour in direction ``d`` is ``i + offset[d]``. Nothing
else is built per map: a plan on a new or changed costmap costs one copy of it.
:mod:`nav_stack.planner.search` searches this graph.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

SQRT2 = math.sqrt(2.0)

#: The 8 moves as (d_row, d_col, length in cells); row = +y, col = +x. The search
#: kernels (nav_stack.planner.search) use this order.
MOVES: tuple[tuple[int, int, float], ...] = (
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (1, 1, SQRT2),
    (1, -1, SQRT2),
    (-1, 1, SQRT2),
    (-1, -1, SQRT2),
)
MOVE_LEN = np.array([m[2] for m in MOVES])
#: Heading of each move in the world (radians).
MOVE_HEADING = np.array([math.atan2(dr, dc) for dr, dc, _ in MOVES])

#: The padding's value: LETHAL_OBSTACLE, impassable whatever the parameters
#: (a cell is passable below lethal_cost − 1 <= 254, or as 255 with allow_unknown).
BLOCKED = 254


def cost_table(
    lethal_cost: int, neutral_cost: float, cost_factor: float, allow_unknown: bool
) -> NDArray[np.float64]:
    """Traversal cost of each costmap value 0..255 (``inf`` where impassable)."""
    c = np.arange(256, dtype=np.float64)
    tc = np.minimum(neutral_cost + cost_factor * c, lethal_cost - 1.0)
    passable = c < lethal_cost - 1
    if allow_unknown:
        passable[255] = True
    tc[~passable] = np.inf
    return tc


def padded_grid(
    data: NDArray[np.uint8], outline_map: bool, out: NDArray[np.uint8] | None = None
) -> NDArray[np.uint8]:
    """``data`` inside one ring of :data:`BLOCKED` cells; with ``outline_map`` the
    map's own border cells are blocked too. ``out`` (the right shape) is reused."""
    h, w = data.shape
    if out is None or out.shape != (h + 2, w + 2):
        out = np.empty((h + 2, w + 2), np.uint8)
    out[1:-1, 1:-1] = data
    out[0, :] = out[-1, :] = BLOCKED
    out[:, 0] = out[:, -1] = BLOCKED
    if outline_map:
        out[1, :] = out[-2, :] = BLOCKED
        out[:, 1] = out[:, -2] = BLOCKED
    return out


def node(width: int, row: int, col: int) -> int:
    """Node index of costmap cell (row, col) in the padded grid of a map ``width`` wide."""
    return (row + 1) * (width + 2) + (col + 1)


def cells_of(width: int, nodes: NDArray[np.int64]) -> NDArray[np.int64]:
    """Costmap cells ``(N, 2)`` ``[row, col]`` of padded node indices."""
    r, c = np.divmod(np.asarray(nodes, dtype=np.int64), width + 2)
    return np.stack([r - 1, c - 1], axis=1)


def octile(a: tuple[int, int], b: tuple[int, int]) -> float:
    """The octile distance between two cells (cells): the shortest 8-connected path's
    length on an empty grid."""
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc)


def ellipse_window(
    shape: tuple[int, int], s: tuple[int, int], g: tuple[int, int], radius: float
) -> tuple[int, int, int, int]:
    """Rows ``r0:r1`` and columns ``c0:c1`` holding every cell ``v`` with
    ``oct(s, v) + oct(v, g) <= radius`` (cells), plus one cell so that the sides of
    diagonal steps are inside too. Uses ``oct(a, b) >= |Δrow|`` and ``>= |Δcol|``."""
    h, w = shape
    half = radius / 2.0
    mr, mc = (s[0] + g[0]) / 2.0, (s[1] + g[1]) / 2.0
    r0 = max(math.floor(mr - half) - 1, 0)
    r1 = min(math.ceil(mr + half) + 2, h)
    c0 = max(math.floor(mc - half) - 1, 0)
    c1 = min(math.ceil(mc + half) + 2, w)
    return r0, r1, c0, c1
