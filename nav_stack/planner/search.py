"""The planner's compiled search: Dijkstra and A* that stop at the goal (numba).

The graph is :mod:`nav_stack.planner.graph`'s: the padded costmap ``P`` (uint8, one
ring of blocked cells around it) and the traversal-cost table ``lut`` (cost of entering
a cell of each costmap value, ``inf`` where impassable). Neighbours are found by index
arithmetic, so nothing is built per map but ``P`` itself.

**Queue.** Keys (``g`` for Dijkstra, ``f = g + h`` for A*) fall into buckets of width
``Δ`` held in a ring (Dial's bucket queue), each bucket a stack. ``Δ`` is at most the
smallest key increase along a step: the smallest traversal cost for Dijkstra, that
minus ``hmin`` for A* with ``h = hmin ×`` octile distance (so the planner takes
``hmin`` a little below ``min_cost``: :data:`ASTAR_SCALE`). A cell settled from bucket
``i`` then only reaches cells of later buckets, so every cell in the current bucket
already has its final cost, the bucket is emptied in any order without a heap, each
cell is settled once, and the search stops when it settles the goal. Where a step can
weigh nothing (``neutral_cost`` 0) no such ``Δ`` exists: the buckets are made wider,
a settled cell that a step improves is settled again, and the search stops once every
bucket left holds keys above the goal's cost (still exact, :func:`queue_params`).
A goal the search cannot reach leaves every reachable cell settled
(:meth:`SearchSpace.settled`), which the planner uses to move the goal by
``default_tolerance``.

**Work arrays** (:class:`SearchSpace`): the tentative cost of every cell (float64,
``inf`` when not reached) and a flag byte per cell (the direction of the step that
reached it, and a settled bit). They are kept between searches and only the span of
cells a search touched is reset before the next one.

**Compilation.** numba is imported and the kernels compiled on first use (:class:`jit`),
and cached on disk (``cache=True``: in ``NUMBA_CACHE_DIR`` when set, else in
``__pycache__`` beside this file, else in the user's cache directory,
``~/.cache/numba``; with no writable place, as a read-only install run by a user
without a home, they are compiled in memory in every process). A first compile takes
several seconds, a load from the cache about half a second. :func:`warm_up` does it
ahead, on a tiny grid; :class:`~nav_stack.planner.global_planner.GlobalPlanner` calls it when it is
constructed, so the compile never lands inside a control tick. The kernels release
the GIL, so the control thread runs while the planner server's thread searches.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

SQRT2 = math.sqrt(2.0)

#: Flag bits: low 3 bits the direction index (nav_stack.planner.graph.MOVES) of the step that
#: reached the cell, then the settled bit.
SETTLED = 8

#: The ring holds at most this many buckets (beyond it the buckets are made wider and
#: the search improves settled cells again where needed).
MAX_RING = 1 << 16

#: Entries in a new bucket ring (all buckets); it doubles when a bucket fills up.
RING_ROOM = 1 << 18

#: A*'s heuristic is this share of ``min_cost`` × the octile distance: still
#: consistent, and it leaves every step a key increase of at least ``min_cost / 64``,
#: which lets A* use the same exact bucket order as Dijkstra (module docstring).
ASTAR_SCALE = 1.0 - 1.0 / 64.0


class jit:  # noqa: N801 (used as a decorator)
    """``numba.njit(cache=True, nogil=True)``, made on the first call, without the disk
    cache where numba finds no writable cache directory (it would refuse otherwise).

    numba is imported then too, so that importing the planner (every ``navexec``
    command does, to list its options) does not cost numba's import (about 0.5 s).
    The planner modules' kernels are all made with it.
    """

    def __init__(self, fn: Any) -> None:
        self.py_func = fn
        self._compiled: Any = None
        functools.update_wrapper(self, fn)

    @property
    def dispatcher(self) -> Any:
        """The numba dispatcher (its ``signatures`` list what has been compiled)."""
        if self._compiled is None:
            import numba

            try:
                self._compiled = numba.njit(cache=True, nogil=True)(self.py_func)
            except RuntimeError:  # "cannot cache function ...: no locator available"
                self._compiled = numba.njit(nogil=True)(self.py_func)
        return self._compiled

    def __call__(self, *args: Any) -> Any:
        compiled = self._compiled
        if compiled is None:
            compiled = self.dispatcher
        try:
            return compiled(*args)
        except ImportError:
            # a disk cache numba cannot load: written by another layout of the package
            # (an older navexec's modules); dropped, and the kernel compiled anew
            cache = getattr(compiled, "_cache", None)
            if cache is None or getattr(self, "_flushed", False):
                raise
            self._flushed = True
            cache.flush()
            return compiled(*args)

    @property
    def _numba_type_(self) -> Any:
        """What numba sees when a kernel calls this one: its dispatcher (so compiled
        kernels can share compiled helpers)."""
        from numba.core import types

        return types.Dispatcher(self.dispatcher)


def once(fn: Any) -> Any:
    """Make the argument-less ``fn`` (a kernels' warm-up) run once per process: callers
    on other threads wait for the first run, a call from inside it (a warm-up that
    builds an object whose constructor warms up) returns at once, and a run that
    raises is tried again by the next caller. ``done()`` on the result tells whether it
    has run to its end."""
    lock = threading.RLock()
    done = [False]
    running = [False]  # only the running thread can see True: it holds the lock

    @functools.wraps(fn)
    def run() -> None:
        if done[0]:
            return
        with lock:
            if done[0] or running[0]:
                return
            running[0] = True
            try:
                fn()
                done[0] = True
            finally:
                running[0] = False

    run.done = lambda: done[0]  # type: ignore[attr-defined]  # has it run to its end?
    return run


#: Kernel status: done (found or every reachable cell settled), or stopped to have the
#: bucket ring grown by :func:`search` (then called again to go on).
DONE, GROW_RING = 0, 1


@jit
def _search_kernel(P, lut, fit, s, g, hmin, delta, exact, dist, flag,
                   ring_n, ring_k, spill_b, spill_n, st):
    """Settle cells from ``s`` in key order until ``g`` (node indices of ``P``).

    ``lut[P[v]]``: cost of entering ``v`` (inf: blocked). ``fit``: per-cell bits, bit
    ``d`` set where a step in direction ``d`` may leave or enter the cell (the
    footprint rule; ``fit.size != P.size``: no such rule). ``hmin > 0``: A* with
    ``hmin`` × octile distance to ``g`` as the heuristic. ``exact``: ``delta`` is at
    most the smallest key step, so a cell taken from the current bucket is final;
    otherwise a settled cell can be improved (a zero-weight step) and is then settled
    again, and the search ends once the buckets passed the goal's cost. ``ring_n``,
    ``ring_k``: the bucket ring and its counts; ``spill_*``: pushes to a full bucket.
    ``st``: the state carried between calls: [cur, pending, settled, found, lowest
    node touched, highest, spilled]. Returns DONE or GROW_RING.
    """
    hp, wp = P.shape
    n = hp * wp
    Pf = P.ravel()
    ff = fit.ravel()
    use_fit = ff.size == n
    inf = np.inf
    lut2 = lut * SQRT2
    off = np.array([1, -1, wp, -wp, wp + 1, wp - 1, -wp + 1, -wp - 1], np.int64)
    mdr = np.array([0, 0, 1, -1, 1, 1, -1, -1], np.int64)
    mdc = np.array([1, -1, 0, 0, 1, -1, 1, -1], np.int64)
    need = np.array([0, 0, 0, 0, 5, 6, 9, 10], np.int64)
    nb = ring_k.size
    mask = nb - 1
    cap = ring_n.shape[1]
    inv = 1.0 / delta
    inv_wp = 1.0 / wp
    astar = hmin > 0.0
    gr = 0
    gc = 0
    if g >= 0:
        gr = g // wp
        gc = g - gr * wp
    k1 = SQRT2 - 1.0
    cur = st[0]
    pending = st[1]
    settled = st[2]
    lo = st[4]
    hi = st[5]
    nspill = 0
    while pending > 0:
        b = cur & mask
        k = ring_k[b]
        if k == 0:
            cur += 1
            if not exact and st[3] == 1 and cur * delta > dist[g]:
                break  # every cell left costs more than the goal: it is final
            continue
        k -= 1
        ring_k[b] = k
        pending -= 1
        u = ring_n[b, k]
        if flag[u] >= SETTLED:
            continue  # a stale entry: settled from an earlier bucket
        flag[u] |= SETTLED
        settled += 1
        if u == g:
            st[3] = 1
            if exact:
                break
            continue
        gu = dist[u]
        ur = 0
        uc = 0
        if astar:
            ur = int(u * inv_wp)
            if ur * wp > u:
                ur -= 1
            elif (ur + 1) * wp <= u:
                ur += 1
            uc = u - ur * wp
        fu = 255
        if use_fit and u != s:
            fu = ff[u]
        side = 0
        for d in range(8):
            v = u + off[d]
            if d < 4:
                w = lut[Pf[v]]
                if w < inf:
                    side |= 1 << d
            else:
                w = lut2[Pf[v]]
                if (side & need[d]) != need[d]:
                    w = inf
            if use_fit and ((fu & ff[v]) >> d) & 1 == 0:
                w = inf
            nd = gu + w
            old = dist[v]
            if nd >= old:
                continue
            fv = flag[v]
            if fv >= SETTLED:
                if exact:
                    continue  # settled cells are final (a guard against rounding)
                fv = 0  # improved: settle it again
                old = inf
            dist[v] = nd
            flag[v] = d
            if v < lo:
                lo = v
            if v > hi:
                hi = v
            hv = 0.0
            if astar:
                ar = abs(ur + mdr[d] - gr)
                ac = abs(uc + mdc[d] - gc)
                hv = hmin * (max(ar, ac) + k1 * min(ar, ac))
            kb = int((nd + hv) * inv)
            if exact:
                if kb <= cur:
                    kb = cur + 1  # rounding: a step moves a key on by one bucket at least
                if old < inf and int((old + hv) * inv) == kb:
                    continue  # its entry is in that bucket already
            else:
                if kb < cur:
                    kb = cur
                if old < inf and int((old + hv) * inv) == kb and kb != cur:
                    continue
            b = kb & mask
            if ring_k[b] == cap:
                spill_b[nspill] = b
                spill_n[nspill] = v
                nspill += 1
            else:
                ring_n[b, ring_k[b]] = v
                ring_k[b] += 1
            pending += 1
        if nspill:
            break
    st[0] = cur
    st[1] = pending
    st[2] = settled
    st[4] = lo
    st[5] = hi
    st[6] = nspill
    return GROW_RING if nspill else DONE


@jit
def _walk_kernel(flag, wp, s, g):
    """Node indices from ``s`` to ``g`` along the directions in ``flag``."""
    o = np.array([1, -1, wp, -wp, wp + 1, wp - 1, -wp + 1, -wp - 1], np.int64)
    limit = flag.size
    count = 1
    v = g
    while v != s:
        v -= o[flag[v] & 7]
        count += 1
        if count > limit or v < 0 or v >= limit:
            return np.empty(0, np.int64)  # a broken chain: cannot happen for a settled g
    out = np.empty(count, np.int64)
    v = g
    for i in range(count - 1, -1, -1):
        out[i] = v
        if i:
            v -= o[flag[v] & 7]
    return out


class SearchSpace:
    """The work arrays of searches on one padded grid shape (module docstring)."""

    def __init__(self, hp: int, wp: int) -> None:
        self.shape = (hp, wp)
        n = hp * wp
        self.dist = np.full(n, np.inf)
        self.flag = np.zeros(n, np.uint8)
        self._lo, self._hi = n, -1
        self.ring_n = np.empty((8, RING_ROOM // 8), np.int32)
        self.spill_b = np.empty(8, np.int64)
        self.spill_n = np.empty(8, np.int32)

    def reset(self) -> None:
        """Forget the last search (only the span of cells it touched is cleared)."""
        if self._hi >= self._lo:
            self.dist[self._lo : self._hi + 1] = np.inf
            self.flag[self._lo : self._hi + 1] = 0
        self._lo, self._hi = self.dist.size, -1

    def ring(self, nb: int) -> NDArray[np.int32]:
        """The bucket ring, ``nb`` buckets long (its contents are not kept)."""
        if self.ring_n.shape[0] != nb:
            cap = max(self.ring_n.size // nb, RING_ROOM // nb, 64)
            self.ring_n = np.empty((nb, cap), np.int32)
        return self.ring_n

    def grow_ring(self) -> None:
        """Twice the room in every bucket, keeping the contents."""
        nb, cap = self.ring_n.shape
        new = np.empty((nb, 2 * cap), np.int32)
        new[:, :cap] = self.ring_n
        self.ring_n = new

    def settled(self) -> NDArray[np.bool_]:
        """Which cells (padded node order) the last search settled."""
        return self.flag >= SETTLED


@dataclass
class Found:
    """One search: ``nodes`` from start to goal (empty when not found)."""

    found: bool
    nodes: NDArray[np.int64]
    settled: int


_NO_FIT = np.zeros((1, 1), np.uint8)


def queue_params(lut: NDArray[np.float64], hmin: float) -> tuple[float, int, bool]:
    """Bucket width, ring length (a power of two) and exactness of the bucket order.

    Every step weighs at least the smallest traversal cost ``m`` (a diagonal one
    √2 times it) and changes the heuristic by at most ``hmin`` (√2 ``hmin``), so a
    key grows by at least ``m − hmin`` per step. When that is positive the buckets
    are ``(m − hmin)(1 − 1e-9)`` wide (the slack keeps rounding from putting a later
    cell into the current bucket) and a cell taken from the current bucket is final.
    Otherwise (``m`` = 0: ``neutral_cost`` 0) the buckets are an eighth of the largest
    cost wide and settled cells are improved again where a step allows it.
    """
    finite = lut[np.isfinite(lut)]
    tmin = float(finite.min()) if finite.size else 0.0
    tmax = float(finite.max()) if finite.size else 0.0
    span = SQRT2 * (tmax + hmin)  # the largest key step along one edge
    gap = tmin - hmin
    if gap > 0.0 and span / gap < MAX_RING - 4:
        delta, exact = gap * (1.0 - 1e-9), True
    else:
        delta, exact = (max(span / 8.0, span / (MAX_RING - 4)) if span > 0 else 1.0), False
    nb = 1 << max(3, math.ceil(math.log2(span / delta + 3.0)))
    return delta, nb, exact


def search(
    P: NDArray[np.uint8],
    lut: NDArray[np.float64],
    space: SearchSpace,
    s: int,
    g: int,
    hmin: float = 0.0,
    fit: NDArray[np.uint8] | None = None,
) -> Found:
    """Minimum-cost path from node ``s`` to node ``g`` of the padded grid ``P``.

    ``hmin > 0``: A* with ``hmin`` × octile distance as the heuristic (consistent for
    ``hmin`` at most the smallest traversal cost; below it, the bucket order is
    exact, see :func:`queue_params`). ``fit``: the footprint bits (see
    :func:`_search_kernel`), same shape as ``P``. ``g = -1`` settles everything
    reachable. The work arrays in ``space`` keep the result until the next search.
    """
    if space.shape != P.shape:
        raise ValueError(f"search space {space.shape} does not match the grid {P.shape}")
    if fit is not None and fit.shape != P.shape:
        raise ValueError(f"footprint bits {fit.shape} do not match the grid {P.shape}")
    if g < 0:
        hmin = 0.0
    space.reset()
    delta, nb, exact = queue_params(lut, hmin)
    ring = space.ring(nb)
    wp = P.shape[1]
    hs = 0.0
    if hmin > 0.0:
        ar, ac = abs(s // wp - g // wp), abs(s % wp - g % wp)
        hs = hmin * (max(ar, ac) + (SQRT2 - 1.0) * min(ar, ac))
    cur = int(hs / delta)
    ring_k = np.zeros(nb, np.int64)
    space.dist[s] = 0.0
    space.flag[s] = 0
    ring[cur & (nb - 1), 0] = s
    ring_k[cur & (nb - 1)] = 1
    st = np.array([cur, 1, 0, 0, s, s, 0], np.int64)
    f = _NO_FIT if fit is None else fit
    while True:
        status = _search_kernel(
            P, lut, f, int(s), int(g), float(hmin), float(delta), bool(exact),
            space.dist, space.flag, space.ring_n, ring_k, space.spill_b, space.spill_n, st,
        )
        space._lo, space._hi = int(st[4]), int(st[5])
        if status == DONE:
            break
        space.grow_ring()  # and put the spilled entries in it
        for i in range(int(st[6])):
            b = int(space.spill_b[i])
            space.ring_n[b, ring_k[b]] = space.spill_n[i]
            ring_k[b] += 1
    found = bool(st[3])
    nodes = walk(space, int(s), int(g)) if found else np.empty(0, np.int64)
    return Found(found, nodes, int(st[2]))


def walk(space: SearchSpace, s: int, g: int) -> NDArray[np.int64]:
    """Nodes from ``s`` to a settled node ``g`` of the last search."""
    if g == s:
        return np.array([s], dtype=np.int64)
    nodes = _walk_kernel(space.flag, space.shape[1], int(s), int(g))
    if nodes.size == 0:
        raise RuntimeError("broken predecessor chain")  # cannot happen for a settled g
    return nodes


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel, on a 4 × 4 grid, once per
    process. Seconds the first time on a machine, a fraction of one with the cache."""
    P = np.full((6, 6), 254, np.uint8)
    P[1:-1, 1:-1] = 0
    lut = np.full(256, np.inf)
    lut[:253] = 1.0
    space = SearchSpace(6, 6)
    fit = np.full((6, 6), 255, np.uint8)
    search(P, lut, space, 7, 28)  # Dijkstra
    search(P, lut, space, 7, 28, hmin=ASTAR_SCALE, fit=fit)  # A*, footprint bits
