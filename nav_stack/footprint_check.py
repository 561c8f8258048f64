"""Footprint collision and cost for many robot poses at once, exact for collision.

The DWA local planner checks the robot's footprint at every point of every sampled
trajectory: about 16 000 poses per cycle with the heavy parameter set. This module
answers, for each pose ``(x, y, θ)`` of the polygon ``P`` on a local
:class:`~nav_stack.costmap.grid.Costmap2D`:

* **collision** (exact): does ``P`` (closed) overlap a LETHAL (254) or
  NO_INFORMATION (255) cell, or leave the map? A cell is a closed square, so a
  footprint that touches a lethal cell counts. ROS's ``CostmapModel`` checks only
  the Bresenham outline of ``P`` (an obstacle wholly inside the footprint goes
  unseen); here the whole area counts, the stricter rule.
* **cost**: an upper bound of the largest costmap value under ``P`` (ROS: the
  largest cost on the outline, which for an inflated costmap is the same number
  since inflation falls with distance and so peaks on the outline).

How, in three tiers, run pose by pose in one compiled kernel (numba, as
:mod:`nav_stack.planner.search`; :func:`warm_up` compiles it when a checker is built):

1. **Circle cover.** ``P ⊆ ⋃ disk(cᵢ, rᵢ)`` with every disk inside ``P`` grown by
   ``bulge`` (:func:`circle_cover`; 10–20 circles for the reference robot). With
   ``E`` the Euclidean distance transform of the bad cells (cell centre to nearest
   bad cell centre), a circle centre ``c`` in cell ``q`` is at least
   ``E(q) − h√2`` from every bad cell centre (``h`` = half a cell), so its disk
   misses every bad *square* when ``E(q) − res·√2 > rᵢ``: all circles passing
   proves the pose free. A bad cell centre is certainly inside ``P`` when
   ``E(q) + h√2 < ρᵢ`` (``ρᵢ`` = distance from ``cᵢ`` to the outline): one circle
   failing that way proves a collision.
2. **Exact scanline** for the poses left undecided (a bad cell within about
   ``bulge + res·√2`` of the outline): ``P`` is split into convex pieces
   (:func:`convex_pieces`). A piece whose bounding box holds no bad cell (summed-area
   table) is clear; otherwise, for each grid row of the box that holds a bad cell
   within the box's columns, the piece's exact x-extent inside that row's band comes
   from its edge half-planes, and the row's bad cells in that extent are counted with
   a prefix sum. Conservative by ``1e-6`` cell, exact otherwise. A trajectory is
   checked from its first step and no further than its first rejected pose.
3. **Cost bound.** With an :class:`InflationCostModel` (the costmap is the
   costmap_2d inflation of its lethal cells), the lethal-distance transform at the
   circle centres gives a lower bound of the footprint's distance to the nearest
   lethal cell, ``minᵢ(E_lethal(qᵢ) − rᵢ − res·√2)``, and the model turns it into an
   upper bound of the cost. Without a model, each circle reads a max-filtered copy
   of the costmap (grey dilation by its grown disk), slower but good for any
   costmap. Either way the bound is loose by at most ``bulge + res·√2`` of distance.

The kernel's arithmetic is written out operation by operation (float32 in tier 1,
float64 in the scanline, no fused multiply-adds, the headings' sines and cosines
taken from numpy), so its verdicts and bounds are bit for bit those of the same
formulas evaluated with numpy arrays; the cost model's ``exp`` stays in numpy (numba's
may differ in the last bit), applied to the kernel's clearance bounds (for DWA's
largest cost along each trajectory, only where the cost depends on it, between two
compiled passes). With a cost model and no unknown cell, the bad-cell distance is the
lesser of the lethal distance and the distance to the map's edge, so one distance
transform serves both. :meth:`FootprintChecker.prepare` keeps the arrays of the last
two costmaps and reuses them for a costmap with the same cells (compared by value).

Poses are ``(x, y, θ)`` of ``base_link`` in the costmap's frame. A pose whose
``base_link`` lies off the map is rejected on its own (ROS: ``footprintCost`` −7).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.costmap.grid import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Costmap2D,
)
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.planner.search import jit, once

#: ``costs()`` value of a pose whose footprint overlaps a lethal/unknown/off-map cell.
COLLISION = -1.0
#: ``costs()`` value of a pose whose ``base_link`` is off the map.
OFF_MAP = -2.0

_SQRT2 = math.sqrt(2.0)
_F32_SLACK = 1e-5  # metres: covers float32 rounding of grid coordinates in tier 1
_EXACT_EPS = 1e-6  # cells: the scanline grows each row interval by this much
_NX_TOL = 1e-6  # an edge whose world normal has |n_x| below this is treated as horizontal


# --------------------------------------------------------------------------- polygons


def as_footprint(footprint: ArrayLike) -> NDArray[np.float64]:
    """A simple polygon ``(N, 2)``, N >= 3, counter-clockwise; else :class:`InputError`."""
    try:
        poly = np.array(footprint, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            f"footprint: must be a list of [x, y] points, got {footprint!r:.80}"
        ) from None
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
        raise InputError(f"footprint: must be (N, 2) with N >= 3 points, got shape {poly.shape}")
    if not np.all(np.isfinite(poly)):
        raise InputError("footprint: every coordinate must be a finite number")
    n = len(poly)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue
            if _segments_intersect(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]):
                raise InputError(
                    f"footprint: edges {i}-{(i + 1) % n} and {j}-{(j + 1) % n} cross; "
                    "the polygon must be simple"
                )
    area = _signed_area(poly)
    if abs(area) < 1e-12:
        raise InputError("footprint: the polygon has no area")
    if area < 0.0:
        poly = poly[::-1].copy()
    return poly


def _signed_area(poly: NDArray[np.float64]) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _cross(o: NDArray, a: NDArray, b: NDArray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _segments_intersect(p1: NDArray, p2: NDArray, q1: NDArray, q2: NDArray) -> bool:
    """Whether two closed segments share a point."""
    d1, d2 = _cross(q1, q2, p1), _cross(q1, q2, p2)
    d3, d4 = _cross(p1, p2, q1), _cross(p1, p2, q2)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return True

    def on(a: NDArray, b: NDArray, p: NDArray, d: float) -> bool:
        return d == 0 and min(a[0], b[0]) <= p[0] <= max(a[0], b[0]) and min(
            a[1], b[1]
        ) <= p[1] <= max(a[1], b[1])

    return on(q1, q2, p1, d1) or on(q1, q2, p2, d2) or on(p1, p2, q1, d3) or on(p1, p2, q2, d4)


def footprint_radii(footprint: ArrayLike) -> tuple[float, float]:
    """costmap_2d's (inscribed, circumscribed) radii: the smallest distance from
    ``base_link`` to an edge segment, the largest distance to a vertex."""
    return fpt.inscribed_radius(footprint), fpt.circumscribed_radius(footprint)


def convex_pieces(footprint: ArrayLike) -> list[NDArray[np.float64]]:
    """Split a simple polygon into convex pieces (counter-clockwise, no collinear
    vertices): ear-clipping triangulation, then Hertel–Mehlhorn merging of
    neighbouring pieces while the union stays convex. The triangulation depends on
    the starting vertex, so every start is tried and the split that is cheapest for
    the scanline (sum over pieces of edges × diameter) is kept."""
    poly = as_footprint(footprint)
    best: list[NDArray[np.float64]] | None = None
    best_cost = math.inf
    for start in range(len(poly)):
        pieces = _hertel_mehlhorn(np.roll(poly, -start, axis=0))
        cost = sum(len(p) * _diameter(p) for p in pieces)
        if cost < best_cost - 1e-12:
            best, best_cost = pieces, cost
    assert best is not None
    return best


def _diameter(pts: NDArray[np.float64]) -> float:
    return float(np.max(np.hypot(*(pts[:, None, :] - pts[None, :, :]).T)))


def _hertel_mehlhorn(poly: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    pieces = [list(t) for t in _ear_clip(poly)]
    merged = True
    while merged:
        merged = False
        for i in range(len(pieces)):
            for j in range(i + 1, len(pieces)):
                union = _merge(pieces[i], pieces[j])
                if union is not None and _is_convex(poly[union]):
                    pieces[i] = union
                    del pieces[j]
                    merged = True
                    break
            if merged:
                break
    return [_drop_collinear(poly[p]) for p in pieces]


def _ear_clip(poly: NDArray[np.float64]) -> list[tuple[int, int, int]]:
    idx = list(range(len(poly)))
    tris: list[tuple[int, int, int]] = []
    guard = 0
    while len(idx) > 3:
        guard += 1
        if guard > 10 * len(poly) ** 2:
            raise InputError("footprint: could not triangulate the polygon")
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = poly[i0], poly[i1], poly[i2]
            if _cross(a, b, c) <= 1e-15:
                continue  # reflex or degenerate corner: not an ear
            others = [poly[m] for m in idx if m not in (i0, i1, i2)]
            if any(_in_triangle(p, a, b, c) for p in others):
                continue
            tris.append((i0, i1, i2))
            del idx[k]
            break
    tris.append((idx[0], idx[1], idx[2]))
    return tris


def _in_triangle(p: NDArray, a: NDArray, b: NDArray, c: NDArray) -> bool:
    return _cross(a, b, p) >= 0 and _cross(b, c, p) >= 0 and _cross(c, a, p) >= 0


def _merge(p: list[int], q: list[int]) -> list[int] | None:
    """The union of two CCW index loops sharing one edge, or None."""
    for k in range(len(p)):
        a, b = p[k], p[(k + 1) % len(p)]
        for m in range(len(q)):
            if q[m] == b and q[(m + 1) % len(q)] == a:
                # p from b round to a, then q from a round to b (shared ends once).
                pp = p[(k + 1) :] + p[: (k + 1)]  # starts at b, ends at a
                qq = q[(m + 1) :] + q[: (m + 1)]  # starts at a, ends at b
                return pp + qq[1:-1]
    return None


def _is_convex(pts: NDArray[np.float64]) -> bool:
    n = len(pts)
    return all(_cross(pts[k - 1], pts[k], pts[(k + 1) % n]) >= -1e-12 for k in range(n))


def _drop_collinear(pts: NDArray[np.float64]) -> NDArray[np.float64]:
    n = len(pts)
    keep = [k for k in range(n) if abs(_cross(pts[k - 1], pts[k], pts[(k + 1) % n])) > 1e-12]
    return pts[keep].copy()


# --------------------------------------------------------------------------- circles


@dataclass(frozen=True)
class CircleCover:
    """Disks covering a footprint: centres ``(K, 2)`` in base_link, outer radii
    ``radius`` (the union covers the polygon; each disk lies within the polygon
    grown by ``bulge``) and inner radii ``inner`` (the distance from each centre to
    the outline: that disk lies inside the polygon)."""

    centres: NDArray[np.float64]
    radius: NDArray[np.float64]
    inner: NDArray[np.float64]
    bulge: float


def circle_cover(footprint: ArrayLike, bulge: float = 0.04, spacing: float = 0.01) -> CircleCover:
    """A small set of disks whose union covers ``footprint``, none sticking out of it
    by more than ``bulge`` (metres).

    Greedy set cover: the polygon is tiled by squares of side ``spacing`` (every square
    touching it); candidate centres lie on a grid inside the polygon, each with the
    largest radius that stays within the polygon grown by ``bulge``, i.e. its distance
    to the outline plus ``bulge`` (the segment from the centre to any point of the disk
    leaves the polygon at most ``bulge`` before its end). A candidate covers a square
    when the whole square is inside its disk, so the union covers the polygon exactly,
    not only the sample points. Cached per footprint.
    """
    poly = as_footprint(footprint)
    if not (math.isfinite(bulge) and bulge > 0.0):
        raise InputError(f"circle cover: bulge must be > 0 m, got {bulge}")
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise InputError(f"circle cover: spacing must be > 0 m, got {spacing}")
    key = (tuple(map(tuple, poly.tolist())), float(bulge), float(spacing))
    return _circle_cover_cached(key)


@functools.lru_cache(maxsize=32)
def _circle_cover_cached(key: tuple) -> CircleCover:
    pts, bulge, g = key
    poly = np.array(pts, dtype=float)
    lo = poly.min(axis=0) - g
    hi = poly.max(axis=0) + g
    half_diag = g / _SQRT2
    xs = np.arange(lo[0], hi[0] + g, g)
    ys = np.arange(lo[1], hi[1] + g, g)
    z = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    near = fpt.polygon_contains(poly, z) | (fpt.edge_distance(poly, z) <= half_diag)
    z = z[near]
    gc = 1.5 * g
    xs = np.arange(lo[0], hi[0] + gc, gc)
    ys = np.arange(lo[1], hi[1] + gc, gc)
    cand = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    cand = np.concatenate([cand, poly])  # vertices help cover thin parts and corners
    inner = fpt.edge_distance(poly, cand)
    inside = fpt.polygon_contains(poly, cand) | (inner <= 1e-12)
    cand, inner = cand[inside], inner[inside]
    radius = inner + bulge
    chosen, ok = _greedy_cover(
        np.ascontiguousarray(cand[:, 0]), np.ascontiguousarray(cand[:, 1]),
        np.ascontiguousarray(radius), np.ascontiguousarray(z[:, 0]),
        np.ascontiguousarray(z[:, 1]), half_diag,
    )
    if not ok:
        raise InputError(
            f"circle cover: cannot cover the footprint with bulge {bulge} m; "
            "use a larger bulge or a finer spacing"
        )
    c = cand[chosen]
    return CircleCover(c, radius[chosen], inner[chosen], bulge)



@jit
def _greedy_cover(cx, cy, radius, zx, zy, half_diag):  # type: ignore[no-untyped-def]
    """The greedy set cover of :func:`circle_cover`: candidate ``i`` (centre ``cx, cy``,
    radius ``radius``) covers square ``j`` (centre ``zx, zy``, half diagonal
    ``half_diag``) when ``|c − z|² <= (r − h)²`` and ``r >= h``; repeatedly the candidate
    with the most squares not yet covered wins (``gain + 1e-3·radius``, the first of
    equals). Returns the chosen indices in order and False when some square cannot be
    covered. The formulas of the vectorised version (squares, no root), operation for
    operation, so the same choice; compiled because the candidates × squares table of
    a real footprint has ~10⁷ entries (most of a second in numpy at start-up)."""
    n = cx.size
    m = zx.size
    covers = np.zeros((m, n), np.bool_)  # square-major: the gains of a square's coverers
    gain = np.zeros(n, np.int64)  # squares each candidate would newly cover
    for i in range(n):
        if not radius[i] >= half_diag:
            continue
        reach = max(radius[i] - half_diag, 0.0)
        r2 = reach * reach
        for j in range(m):
            dx = cx[i] - zx[j]
            dx *= dx
            dy = cy[i] - zy[j]
            dy *= dy
            dx += dy
            if dx <= r2:
                covers[j, i] = True
                gain[i] += 1
    uncovered = np.ones(m, np.bool_)
    left = m
    chosen = np.empty(n, np.int64)
    n_c = 0
    while left > 0:
        best = 0
        top = -np.inf
        for i in range(n):
            v = gain[i] + 1e-3 * radius[i]
            if v > top:
                top = v
                best = i
        if gain[best] == 0:
            return chosen[:n_c].copy(), False
        chosen[n_c] = best
        n_c += 1
        for j in range(m):
            if covers[j, best] and uncovered[j]:
                uncovered[j] = False
                left -= 1
                for i in range(n):
                    if covers[j, i]:
                        gain[i] -= 1
    return chosen[:n_c].copy(), True


# --------------------------------------------------------------------------- cost model


@dataclass(frozen=True)
class InflationCostModel:
    """costmap_2d's inflation cost as a function of the distance ``d`` (m) from a
    cell's centre to the nearest lethal cell's centre: 254 at 0, 253 while
    ``d <= inscribed_radius``, ``trunc(252·exp(−k·(d − inscribed)))`` out to
    ``ceil(inflation_radius / res)`` whole cells, FREE beyond (the layer's cut)."""

    inscribed_radius: float
    inflation_radius: float
    cost_scaling_factor: float

    def __post_init__(self) -> None:
        for name in ("inscribed_radius", "inflation_radius", "cost_scaling_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"inflation cost model: {name} must be >= 0, got {v}")

    def cost(self, distance: ArrayLike, resolution: float) -> NDArray[np.float64]:
        """Cost (float, 0..254) at lethal distance ``distance`` (m)."""
        d = np.asarray(distance, dtype=float)
        reach = math.ceil(self.inflation_radius / resolution) * resolution
        # floor(252·min(exp(−k·(d − inscribed)), 1)), in place (the same operations)
        out = np.subtract(d, self.inscribed_radius, out=np.empty_like(d))
        np.multiply(out, -self.cost_scaling_factor, out=out)
        with np.errstate(over="ignore"):
            np.exp(out, out=out)
        np.minimum(out, 1.0, out=out)
        np.multiply(out, INSCRIBED_INFLATED_OBSTACLE - 1, out=out)
        np.floor(out, out=out)
        out[d > reach + 1e-12] = 0.0
        out[d <= self.inscribed_radius] = float(INSCRIBED_INFLATED_OBSTACLE)
        out[d <= 0.0] = float(LETHAL_OBSTACLE)
        return out


# --------------------------------------------------------------------------- the checker


@dataclass
class TrajectoryFootprint:
    """Footprint results for ``S`` trajectories.

    ``cost``: the largest (or, with ``sum_scores``, the summed) cost bound along each
    trajectory, NaN where it was not evaluated or is rejected; ``collision_step``:
    index of the first pose in collision (−1: none); ``off_map``: some pose's
    ``base_link`` left the map; ``valid``: evaluated, on the map and collision-free.
    """

    cost: NDArray[np.float64]
    collision_step: NDArray[np.int64]
    off_map: NDArray[np.bool_]
    valid: NDArray[np.bool_]


@dataclass
class CheckStats:
    """How the last call decided its poses (for tuning and the bench)."""

    poses: int = 0
    quick_free: int = 0
    quick_collision: int = 0
    exact: int = 0
    exact_collision: int = 0


class FootprintChecker:
    """Collision (exact) and cost (upper bound) of a footprint at many poses.

    ``footprint`` is the (padded) polygon in base_link; ``resolution`` the costmaps'
    cell size, used to size the precomputed pieces; ``bulge`` how far the circle cover
    may stick out of the polygon (smaller: tighter cost bound and fewer undecided
    poses, but more circles); ``cost_model`` the costmap's inflation (see the module
    docstring; None reads max-filtered costmaps instead). Call :meth:`prepare` once per
    costmap update, then :meth:`costs` / :meth:`evaluate_trajectories` as often as needed.
    """

    def __init__(
        self,
        footprint: ArrayLike,
        resolution: float,
        *,
        bulge: float = 0.04,
        cost_model: InflationCostModel | None = None,
    ) -> None:
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise InputError(f"FootprintChecker: resolution must be > 0, got {resolution}")
        self.footprint = as_footprint(footprint)
        self.resolution = float(resolution)
        self.cost_model = cost_model
        self.cover = circle_cover(self.footprint, bulge)
        self.pieces = convex_pieces(self.footprint)
        self.inscribed_radius, self.circumscribed_radius = footprint_radii(self.footprint)
        self.stats = CheckStats()
        self._costmap: Costmap2D | None = None
        self._prepared: list[tuple[tuple, NDArray[np.uint8], dict]] = []  # newest last
        self._setup_resolution(self.resolution)
        warm_up()

    # -- precomputation ------------------------------------------------------------
    def _setup_resolution(self, res: float) -> None:
        self.resolution = res
        cov = self.cover
        slack = res * _SQRT2 + _F32_SLACK
        self._r_out = (cov.radius + slack).astype(np.float32)  # free when E > r_out
        self._r_in = (cov.inner - res / _SQRT2 - _F32_SLACK).astype(np.float32)
        self._cx = (cov.centres[:, 0] / res).astype(np.float32)
        self._cy = (cov.centres[:, 1] / res).astype(np.float32)
        reach = float(np.hypot(cov.centres[:, 0], cov.centres[:, 1]).max())
        self._pad = math.ceil(reach / res) + 3  # beyond the 1-cell ring
        # Grey-dilation kernels for the no-model cost bound, shared between equal radii.
        self._kernel_of: list[int] = []
        kernels: list[NDArray[np.uint8]] = []
        seen: dict[int, int] = {}
        for r in cov.radius:
            rc = (r + res * _SQRT2) / res + 1e-9
            n = math.floor(rc)
            key = math.floor(rc * rc)
            if key not in seen:
                yy, xx = np.mgrid[-n : n + 1, -n : n + 1]
                seen[key] = len(kernels)
                kernels.append((xx * xx + yy * yy <= rc * rc).astype(np.uint8))
            self._kernel_of.append(seen[key])
        self._kernels = kernels
        # Convex pieces: CCW vertices (cells) stacked, and outward edge normals.
        self._piece_geo = []
        for piece in self.pieces:
            edges = np.roll(piece, -1, axis=0) - piece
            normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
            normals /= np.hypot(normals[:, 0], normals[:, 1])[:, None]
            bands = math.floor(_diameter(piece) / res) + 2
            self._piece_geo.append((normals, bands))
        # The same, packed for the kernel (see _footprint_kernel).
        sizes = np.array([len(p) for p in self.pieces], dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        bands = np.array([b for _, b in self._piece_geo], dtype=np.int64)
        self._kpieces = np.ascontiguousarray(np.stack([starts, sizes, bands], axis=1))
        normals = np.concatenate([n for n, _ in self._piece_geo])
        self._kverts = np.ascontiguousarray(
            np.concatenate([np.concatenate(self.pieces) / res, normals], axis=1)
        )
        self._kcircle = np.ascontiguousarray(
            np.stack([self._cx, self._cy, self._r_out, self._r_out - self._r_in])
        )
        self._prepared = []  # per-costmap arrays depend on the resolution

    #: Costmaps whose precomputation is kept (the escape rule alternates two a cycle).
    KEEP_PREPARED = 2

    def prepare(self, costmap: Costmap2D) -> None:
        """Precompute the distance transforms and prefix sums of one costmap.

        The last :attr:`KEEP_PREPARED` costmaps' arrays are kept: a costmap with the
        same cells, origin and resolution as one of them (compared by value, so a
        costmap changed in place is prepared again) reuses its arrays."""
        if not isinstance(costmap, Costmap2D):
            raise TypeError(f"prepare() needs a Costmap2D, got {type(costmap).__name__}")
        if abs(costmap.resolution - self.resolution) > 1e-12:
            self._setup_resolution(float(costmap.resolution))
        data = costmap.data
        key = (float(costmap.origin[0]), float(costmap.origin[1]), float(costmap.resolution))
        for k, (old_key, old_data, state) in enumerate(self._prepared):
            if old_key == key and old_data.shape == data.shape and np.array_equal(old_data, data):
                self._prepared.append(self._prepared.pop(k))
                self.__dict__.update(state)
                self._costmap = costmap
                return
        state = self._precompute(costmap)
        self._prepared.append((key, data.copy(), state))
        del self._prepared[: max(0, len(self._prepared) - self.KEEP_PREPARED)]
        self.__dict__.update(state)
        self._costmap = costmap

    def _precompute(self, costmap: Costmap2D) -> dict:
        """The per-costmap arrays of :meth:`prepare`, as attribute values."""
        res = self.resolution
        data = costmap.data
        h, w = data.shape
        bad = np.ones((h + 2, w + 2), dtype=bool)  # a ring of off-map cells counts as bad
        inner_bad = bad[1:-1, 1:-1]
        np.greater_equal(data, LETHAL_OBSTACLE, out=inner_bad)
        p = self._pad
        out: dict = {"_width": w + 2 + 2 * p, "_offset": 1 + p}
        # Padded by p with zeros (a bad distance of 0 beyond the ring), scaled to metres.
        padded_e = np.zeros((h + 2 + 2 * p, w + 2 + 2 * p), dtype=np.float32)
        k_n = len(self._kernel_of)
        if self.cost_model is not None:
            clear = data != LETHAL_OBSTACLE
            padded_l = np.zeros_like(padded_e)
            inner = padded_l[p + 1 : p + 1 + h, p + 1 : p + 1 + w]
            e_let = None
            if not clear.all():
                e_let = cv2.distanceTransform(
                    clear.view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
                )
                np.multiply(e_let, np.float32(res), out=inner)
            else:
                inner[:] = np.float32(1e6)
            if not (data == NO_INFORMATION).any():
                # bad = lethal + the ring: the distance to the nearest bad cell centre is
                # the lesser of the lethal distance and the (whole-cell) distance to the
                # ring, so the second transform is not needed (the transform is exact,
                # the same float32 square roots, so the same values)
                near = self._ring_distance(h, w)
                if e_let is not None:
                    near = np.minimum(e_let, near)
                inner_e = padded_e[p + 1 : p + 1 + h, p + 1 : p + 1 + w]
                np.multiply(near, np.float32(res), out=inner_e)
            else:
                e_bad = cv2.distanceTransform(
                    (~bad).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
                )
                np.multiply(e_bad, np.float32(res), out=padded_e[p : p + h + 2, p : p + w + 2])
            out["_e_let"] = padded_l.ravel()
            out["_maxed"] = np.zeros(0, dtype=np.uint8)
            out["_koffs"] = np.zeros(k_n, dtype=np.int64)
        else:
            e_bad = cv2.distanceTransform(
                (~bad).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
            )
            np.multiply(e_bad, np.float32(res), out=padded_e[p : p + h + 2, p : p + w + 2])
            padded = np.pad(data, p + 1, constant_values=NO_INFORMATION)
            maps = [
                cv2.dilate(padded, k, borderType=cv2.BORDER_CONSTANT, borderValue=NO_INFORMATION)
                for k in self._kernels
            ]
            out["_maxed"] = np.stack(maps).ravel()
            out["_map_size"] = padded.size
            out["_e_let"] = np.zeros(0, dtype=np.float32)
            out["_koffs"] = np.asarray(self._kernel_of, dtype=np.int64) * padded.size
        out["_e_bad"] = padded_e.ravel()
        sat = cv2.integral(bad.view(np.uint8))  # (h + 3, w + 3) int32, a leading 0 row/col
        out["_sat"] = np.ascontiguousarray(sat.ravel(), np.int32)
        out["_prefix"] = (sat[1:] - sat[:-1]).ravel()  # per row: bad cells left of each col
        out["_ring_shape"] = (h + 2, w + 2)
        ox, oy = costmap.origin
        out["_kmap"] = np.array(
            [ox, oy, res, w, h, 1 + p, w + 2 + 2 * p, h + 2, w + 2,
             1.0 if self.cost_model is not None else 0.0],
            dtype=np.float64,
        )
        return out

    @staticmethod
    @functools.lru_cache(maxsize=8)
    def _ring_distance(h: int, w: int) -> NDArray[np.float32]:
        """``(h, w)`` float32: from each cell's centre to the nearest centre of the ring
        of off-map cells around the map, in cells (straight across to the nearest side).
        Read-only: shared between costmaps of one shape."""
        rows = np.arange(h, dtype=np.int64)[:, None]
        cols = np.arange(w, dtype=np.int64)[None, :]
        d = np.minimum(np.minimum(rows + 1, h - rows), np.minimum(cols + 1, w - cols))
        out = d.astype(np.float32)
        out.flags.writeable = False
        return out

    # -- single poses ----------------------------------------------------------------
    def costs(self, poses: ArrayLike) -> NDArray[np.float64]:
        """Per pose ``(M, 3)``: the cost bound (0..253), or :data:`COLLISION` /
        :data:`OFF_MAP`."""
        verdict, value = self._poses(poses)
        out = np.full(verdict.shape, OFF_MAP)
        if (verdict != 2).any():
            if self.cost_model is not None:  # the compiled bound, one pose per column
                cost = self._max_bound(value.reshape(1, -1), np.arange(value.size))
            else:
                cost = np.minimum(self._bound(value), INSCRIBED_INFLATED_OBSTACLE)
            out[:] = np.where(verdict == 0, cost, COLLISION)
            out[verdict == 2] = OFF_MAP
        return out

    def collides(self, poses: ArrayLike) -> NDArray[np.bool_]:
        """Whether each pose's footprint overlaps a lethal, unknown or off-map cell
        (a pose with base_link off the map collides too): :meth:`costs` ``< 0``,
        without the cost bound."""
        return self._poses(poses)[0] != 0

    def _poses(self, poses: ArrayLike) -> tuple[NDArray[np.int8], NDArray[np.float32]]:
        """The kernel on single poses (each a trajectory of one step): per pose the
        verdict (0 free, 1 collision, 2 base_link off the map) and the kernel's value;
        :attr:`stats` updated when some pose is on the map."""
        x, y, th = self._split(poses)
        if x.size == 0:
            self._require()
            return np.zeros(0, np.int8), np.zeros(0, np.float32)
        row = (1, x.size)
        verdict, _, value, counts = self._run(
            x.reshape(row), y.reshape(row), th.reshape(row), np.ones(x.size, np.int64),
            np.ones(x.size, bool), False,
        )
        if counts[0]:
            self.stats = CheckStats(*(int(v) for v in counts))
        return verdict, value[0]

    # -- trajectories ----------------------------------------------------------------
    def evaluate_trajectories(
        self,
        poses: ArrayLike,
        lengths: ArrayLike,
        active: ArrayLike | None = None,
        sum_scores: bool = False,
    ) -> TrajectoryFootprint:
        """Footprint cost and collision along ``S`` trajectories at once.

        ``poses`` ``(S, T, 3)``; trajectory ``s`` uses its first ``lengths[s]`` poses;
        only ``active`` ones are evaluated. When every active trajectory starts at the
        same pose (DWA's rollouts all start at the robot) that pose is checked once.
        Poses after a trajectory's first rejected one are not checked.
        """
        p = np.asarray(poses, dtype=float)
        return self.evaluate_time_major(
            np.ascontiguousarray(p[..., 0].T),
            np.ascontiguousarray(p[..., 1].T),
            np.ascontiguousarray(p[..., 2].T),
            lengths,
            active,
            sum_scores,
        )

    def evaluate_time_major(
        self,
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        th: NDArray[np.float64],
        lengths: ArrayLike,
        active: ArrayLike | None = None,
        sum_scores: bool = False,
        trig: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> TrajectoryFootprint:
        """:meth:`evaluate_trajectories` for poses given as ``(T, S)`` arrays;
        ``trig``: ``(cos th, sin th)`` when the caller has them already."""
        s_n = x.shape[1]
        lengths = np.asarray(lengths, dtype=np.int64)
        act = np.ones(s_n, bool) if active is None else np.asarray(active, dtype=bool).copy()
        act &= lengths > 0
        self.stats = CheckStats()
        if not act.any():
            return TrajectoryFootprint(
                np.full(s_n, np.nan), np.full(s_n, -1, np.int64), np.zeros(s_n, bool),
                np.zeros(s_n, bool),
            )
        act_idx = np.flatnonzero(act)
        x0s, y0s, t0s = x[0, act_idx], y[0, act_idx], th[0, act_idx]
        shared = bool(
            np.all(x0s == x0s[0]) and np.all(y0s == y0s[0]) and np.all(t0s == t0s[0])
        )
        verdict, step, value, counts = self._run(x, y, th, lengths, act, shared, trig)
        self.stats = CheckStats(*(int(v) for v in counts))
        valid = act & (verdict == 0)
        off = act & (verdict == 2)
        coll = np.where(act & (verdict == 1), step, -1)
        cost = np.full(s_n, np.nan)
        if valid.any():
            # rows past a trajectory's end hold the kernel's fill, which bounds to 0
            if self.cost_model is not None and not sum_scores:
                agg = self._max_bound(value, np.flatnonzero(valid))
            else:
                capped = np.minimum(
                    self._bound(value[:, valid]), np.float32(INSCRIBED_INFLATED_OBSTACLE)
                )
                agg = capped.sum(axis=0) if sum_scores else capped.max(axis=0)
            cost[valid] = agg.astype(np.float64)
        return TrajectoryFootprint(cost, coll, off, valid)

    # -- internals -------------------------------------------------------------------
    @staticmethod
    def _split(poses: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        return p[:, 0], p[:, 1], p[:, 2]

    def _require(self) -> Costmap2D:
        if self._costmap is None:
            raise RuntimeError("FootprintChecker: call prepare(costmap) first")
        return self._costmap

    def _bound(self, value: NDArray[np.float32]) -> NDArray[np.float32]:
        """The cost bound from the kernel's per-pose value: with a cost model the
        clearance bound (metres) goes through it, else the value is the bound."""
        if self.cost_model is None:
            return value
        res = self.resolution
        return self.cost_model.cost(np.maximum(value, 0.0), res).astype(np.float32)

    def _max_bound(self, value: NDArray[np.float32], cols: NDArray[np.intp]) -> NDArray[np.float32]:
        """Per column ``cols`` of ``value`` the largest capped cost bound down it: what
        ``np.minimum(self._bound(value[:, cols]), 253).max(axis=0)`` gives, in two
        compiled passes around numpy's ``exp`` (the cost model's own arithmetic, operation
        for operation, and ``exp`` only where its result is kept), without the dozen
        whole-array temporaries."""
        model = self.cost_model
        assert model is not None
        res = self.resolution
        reach = math.ceil(model.inflation_radius / res) * res
        thr = reach + 1e-12
        ins = float(model.inscribed_radius)
        cols = kernel_array(cols, np.int64)
        arg = _bound_exponents(value, cols, ins, -model.cost_scaling_factor, thr)
        with np.errstate(over="ignore"):
            np.exp(arg, out=arg)
        return _bound_column_max(value, cols, arg, ins, thr)

    def _run(
        self,
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        th: NDArray[np.float64],
        lengths: NDArray[np.int64],
        active: NDArray[np.bool_],
        shared: bool,
        trig: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> tuple[NDArray[np.int8], NDArray[np.int64], NDArray[np.float32], NDArray[np.int64]]:
        """:func:`_footprint_kernel` on ``(T, S)`` poses: per trajectory the verdict
        (0 free, 1 collision, 2 base_link off the map) and its step, the per-pose
        values (see :meth:`_bound`), and the tier counts of :class:`CheckStats`.
        The headings' cosines and sines come from numpy (numba's could differ in the
        last bit), from ``trig`` when given."""
        self._require()
        c, s = (np.cos(th), np.sin(th)) if trig is None else trig
        return _footprint_kernel(
            kernel_array(x, np.float64), kernel_array(y, np.float64),
            kernel_array(c, np.float64), kernel_array(s, np.float64),
            kernel_array(lengths, np.int64), kernel_array(active, np.bool_),
            bool(shared), self._kmap, self._kcircle, self._e_bad, self._e_let, self._maxed,
            self._koffs, self._kverts, self._kpieces, self._sat, self._prefix,
        )


# --------------------------------------------------------------------------- the kernel


def kernel_array(a: ArrayLike, dtype: type) -> NDArray:
    """``a`` as a C-contiguous, writable array of ``dtype``, copied only if needed: the
    kernels are compiled for those, and another layout or a read-only array
    would compile them again (inside a control tick). Cheaper than ``np.require``."""
    if (
        isinstance(a, np.ndarray)
        and a.dtype == dtype
        and a.flags.c_contiguous
        and a.flags.writeable
    ):
        return a
    return np.array(a, dtype=dtype, order="C")


#: Value of an unchecked pose in the kernel's output: a clearance that bounds to 0.
_FAR = 1e30


@jit
def _footprint_kernel(  # type: ignore[no-untyped-def]
    x, y, c, s, lengths, active, shared, kmap, kcircle, e_bad, e_let, maxed, koffs, kverts,
    kpieces, sat, prefix,
):
    """The tiers of the module docstring, pose by pose along each trajectory.

    ``x, y, c, s`` ``(T, S)``: positions and the headings' cosines and sines; trajectory
    ``j`` (if ``active``) is checked from step 0 up to its first rejected pose (or its
    ``lengths[j]``); with ``shared`` the first pose is the same for all and checked
    once. ``kmap``: ``[origin x, origin y, resolution, width, height, tier-1 offset,
    tier-1 row length, ring height, ring width, cost model (1/0)]``; ``kcircle``
    ``(4, K)``: the circle centres (cells), ``r_out`` and ``r_out − r_in`` (float32);
    ``koffs``: per circle the offset of its max-filtered map in ``maxed``; ``kverts``
    ``(V, 4)``: the pieces' vertices (cells) and their edges' outward normals;
    ``kpieces`` ``(P, 3)``: each piece's first vertex, vertex count and row bands.

    Returns ``verdict`` ``(S,)`` (0 free, 1 collision, 2 base_link off the map),
    ``step`` (the rejected pose, −1), ``value`` ``(T, S)`` float32 (tier 1's
    clearance bound with a cost model, else the max-filtered cost; :data:`_FAR` or 0
    where unchecked, and meaningless on a rejected pose) and ``counts`` [poses, quick
    free, quick collision, exact, exact collision]. The arithmetic is the vectorised
    code's, operation for operation (float32 in tier 1, float64 in the exact tier), so
    are the verdicts and values.
    """
    t_n, s_n = x.shape
    ox, oy, res = kmap[0], kmap[1], kmap[2]
    width, height, offset = kmap[3], kmap[4], kmap[5]
    qw = np.int64(kmap[6])
    hr1, wr1 = kmap[7] - 1.0, kmap[8] - 1.0
    sw = np.int64(kmap[8]) + 1  # row length of the summed-area table and the prefix sums
    model = kmap[9] > 0.0
    cxs, cys = kcircle[0].copy(), kcircle[1].copy()
    r_out, gap = kcircle[2].copy(), kcircle[3].copy()
    k_n = cxs.size
    n_p = kpieces.shape[0]
    n_v = kverts.shape[0]
    fill = np.float32(_FAR) if model else np.float32(0.0)
    verdict = np.zeros(s_n, np.int8)
    step = np.full(s_n, -1, np.int64)
    value = np.full((t_n, s_n), fill, np.float32)
    counts = np.zeros(5, np.int64)
    cells = np.empty(k_n, np.int64)  # scratch of tier 1: the circles' flat cells
    # scratch of the exact tier: vertices, boxes, edge lines x = a + b·y
    vx = np.empty(n_v)
    vy = np.empty(n_v)
    box = np.empty((n_p, 6))
    e_a = np.empty(n_v)
    e_b = np.empty(n_v)
    side = np.zeros(n_v, np.int8)  # −1 left edge, 1 right edge, 0 horizontal
    eps = _EXACT_EPS
    inf = np.inf

    def cell(k, gx0, gy0, cf, sf):  # tier 1: the flat cell of circle k's centre (float32)
        gx = cxs[k] * cf
        gx = gx - cys[k] * sf
        gx = gx + gx0
        gy = cxs[k] * sf
        gy = gy + cys[k] * cf
        gy = gy + gy0
        return np.int64(np.int32(gy)) * qw + np.int64(np.int32(gx))

    def quick(xv, yv, cv, sv):  # tier 1: (kind 0 free / 1 collision / 3 undecided, value)
        gx0 = np.float32((xv - ox) / res + offset)
        gy0 = np.float32((yv - oy) / res + offset)
        cf = np.float32(cv)
        sf = np.float32(sv)
        # the circles' cells first, then the reads: two simple loops compile to faster
        # code than one (the same operations, so the same cells and values)
        for k in range(k_n):
            cells[k] = cell(k, gx0, gy0, cf, sf)
        emin = np.float32(inf)
        gmin = np.float32(inf)
        if model:
            best = np.float32(inf)
            for k in range(k_n):
                idx = cells[k]
                e = e_bad[idx] - r_out[k]
                emin = min(emin, e)
                gmin = min(gmin, e + gap[k])
                best = min(best, e_let[idx] - r_out[k])
        else:
            best = np.float32(0.0)
            for k in range(k_n):
                idx = cells[k]
                e = e_bad[idx] - r_out[k]
                emin = min(emin, e)
                gmin = min(gmin, e + gap[k])
                best = max(best, np.float32(maxed[idx + koffs[k]]))
        if emin > 0.0:
            return 0, best
        # E − r_in < 0 somewhere: a bad cell centre lies certainly inside the footprint
        return (1 if gmin < 0.0 else 3), best

    def exact(xv, yv, cv, sv):  # tier 2: does the closed polygon touch a bad cell?
        ex0 = (xv - ox) / res + 1.0
        ey0 = (yv - oy) / res + 1.0
        for v in range(n_v):
            vx[v] = ex0 + cv * kverts[v, 0] - sv * kverts[v, 1]
            vy[v] = ey0 + sv * kverts[v, 0] + cv * kverts[v, 1]
        for p in range(n_p):  # bounding boxes (floored), first: one off the ring is a hit
            a0, a1 = kpieces[p, 0], kpieces[p, 0] + kpieces[p, 1]
            xmin, xmax, ymin, ymax = vx[a0], vx[a0], vy[a0], vy[a0]
            for v in range(a0 + 1, a1):  # (no array slices: each would cost a refcount)
                xmin = min(xmin, vx[v])
                xmax = max(xmax, vx[v])
                ymin = min(ymin, vy[v])
                ymax = max(ymax, vy[v])
            box[p, 0] = np.floor(xmin - eps)
            box[p, 1] = np.floor(xmax + eps)
            box[p, 2] = np.floor(ymin - eps)
            box[p, 3] = np.floor(ymax + eps)
            box[p, 4] = ymin
            box[p, 5] = ymax
            if box[p, 0] < 0 or box[p, 2] < 0 or box[p, 1] > wr1 or box[p, 3] > hr1:
                return True
        for p in range(n_p):
            cx0 = np.int64(min(max(box[p, 0], 0.0), wr1))
            cx1 = np.int64(min(max(box[p, 1], 0.0), wr1)) + 1
            lo_r = np.int64(min(max(box[p, 2], 0.0), hr1)) * sw
            hi_r = (np.int64(min(max(box[p, 3], 0.0), hr1)) + 1) * sw
            if sat[hi_r + cx1] - sat[lo_r + cx1] - sat[hi_r + cx0] + sat[lo_r + cx0] <= 0:
                continue  # no bad cell in the box
            a0, a1 = kpieces[p, 0], kpieces[p, 0] + kpieces[p, 1]
            ymin, ymax = box[p, 4], box[p, 5]
            il = a0
            ir = a0
            for v in range(a0, a1):  # edge v: nx·X + ny·Y <= nx·vx + ny·vy
                nx = cv * kverts[v, 2] - sv * kverts[v, 3]
                ny = sv * kverts[v, 2] + cv * kverts[v, 3]
                off = nx * vx[v] + ny * vy[v]
                side[v] = -1 if nx < -_NX_TOL else (1 if nx > _NX_TOL else 0)
                safe = nx if side[v] != 0 else 1.0
                e_a[v] = off / safe
                e_b[v] = -ny / safe
                if vx[v] < vx[il]:
                    il = v
                if vx[v] > vx[ir]:
                    ir = v
            row0 = np.floor(ymin)
            for band in range(kpieces[p, 2]):
                r = row0 + band
                if not r <= ymax:
                    break
                ri = np.int64(min(max(r, 0.0), hr1)) * sw
                if prefix[ri + cx1] - prefix[ri + cx0] <= 0:
                    continue  # no bad cell of this row within the box
                lo_y = min(max(r, ymin), ymax)
                hi_y = min(max(r + 1.0, ymin), ymax)
                l_lo, l_hi, r_lo, r_hi = -inf, -inf, inf, inf
                for v in range(a0, a1):
                    if side[v] < 0:
                        l_lo = max(l_lo, e_a[v] + e_b[v] * lo_y)
                        l_hi = max(l_hi, e_a[v] + e_b[v] * hi_y)
                    elif side[v] > 0:
                        r_lo = min(r_lo, e_a[v] + e_b[v] * lo_y)
                        r_hi = min(r_hi, e_a[v] + e_b[v] * hi_y)
                lo = min(l_lo, l_hi)
                hi = max(r_lo, r_hi)
                if np.floor(vy[il]) == r:
                    lo = min(lo, vx[il])
                if np.floor(vy[ir]) == r:
                    hi = max(hi, vx[ir])
                c0 = np.int64(min(max(np.floor(lo - eps), 0.0), wr1))
                c1 = np.int64(min(max(np.floor(hi + eps), 0.0), wr1))
                if prefix[ri + c1 + 1] - prefix[ri + c0] > 0:
                    return True
        return False

    first_kind = -1  # the shared first pose's outcome, once checked
    first_val = fill
    for t in range(t_n):  # time outer: the arrays are (T, S), trajectories contiguous
        for j in range(s_n):
            if not active[j] or verdict[j] != 0 or t >= lengths[j]:
                continue
            if shared and t == 0 and first_kind >= 0:
                kind, val = first_kind, first_val
            else:
                xv, yv, cv, sv = x[t, j], y[t, j], c[t, j], s[t, j]
                kind, val = 2, fill
                gx = np.floor((xv - ox) / res)
                gy = np.floor((yv - oy) / res)
                if gx >= 0.0 and gx < width and gy >= 0.0 and gy < height:
                    counts[0] += 1
                    kind, val = quick(xv, yv, cv, sv)
                    if kind == 0:
                        counts[1] += 1
                    elif kind == 1:
                        counts[2] += 1
                    else:
                        counts[3] += 1
                        kind = 1 if exact(xv, yv, cv, sv) else 0
                        counts[4] += kind
                if shared and t == 0:
                    first_kind, first_val = kind, val
            value[t, j] = val
            if kind != 0:
                verdict[j] = kind
                step[j] = t
    return verdict, step, value, counts


@jit
def _bound_exponents(value, cols, ins, neg_k, thr):  # type: ignore[no-untyped-def]
    """Pass 1 of :meth:`FootprintChecker._max_bound`: down each column ``cols`` of the
    kernel's clearance bounds ``value`` ``(T, S)``, the exponents ``(d − ins)·(−k)`` of
    :meth:`InflationCostModel.cost` (``d = max(value, 0)`` widened to float64) at the
    entries whose cost comes from the exponential (``ins < d <= thr``), in order."""
    t_n = value.shape[0]
    out = np.empty(t_n * cols.size)
    n = 0
    zero = np.float32(0.0)
    for c in range(cols.size):
        j = cols[c]
        for t in range(t_n):
            d = np.float64(max(value[t, j], zero))
            if d > ins and d <= thr:
                out[n] = (d - ins) * neg_k
                n += 1
    return out[:n]


@jit
def _bound_column_max(value, cols, ex, ins, thr):  # type: ignore[no-untyped-def]
    """Pass 2 of :meth:`FootprintChecker._max_bound`: each entry's cost as
    :meth:`InflationCostModel.cost` finishes it (``floor(252·min(exp, 1))``, 0 beyond
    ``thr``, 253 within ``ins``, 254 at 0; ``ex``: pass 1's exponentials, in its order),
    as float32 capped at 253, and the largest of each column."""
    t_n = value.shape[0]
    out = np.empty(cols.size, np.float32)
    cap = np.float32(INSCRIBED_INFLATED_OBSTACLE)
    zero = np.float32(0.0)
    n = 0
    for c in range(cols.size):
        j = cols[c]
        top = np.float32(-np.inf)
        for t in range(t_n):
            d = np.float64(max(value[t, j], zero))
            if d <= 0.0:
                cost = np.float64(LETHAL_OBSTACLE)
            elif d <= ins:
                cost = np.float64(INSCRIBED_INFLATED_OBSTACLE)
            elif d > thr:
                cost = 0.0
            else:
                cost = np.floor(min(ex[n], 1.0) * np.float64(INSCRIBED_INFLATED_OBSTACLE - 1))
                n += 1
            top = max(top, min(np.float32(cost), cap))
        out[c] = top
    return out


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) the kernel, for both cost modes, once per
    process (:class:`FootprintChecker` calls it when constructed, so that the compile
    never lands inside a control tick)."""
    square = np.array([[0.05, 0.05], [-0.05, 0.05], [-0.05, -0.05], [0.05, -0.05]])
    data = np.zeros((8, 8), np.uint8)
    data[0, :] = LETHAL_OBSTACLE
    cm = Costmap2D(data, 0.05)
    poses = np.array([[0.2, 0.2, 0.0], [0.2, 0.1, 0.3], [-1.0, 0.2, 0.0]])
    for model in (None, InflationCostModel(0.05, 0.2, 3.0)):
        fc = FootprintChecker(square, 0.05, cost_model=model)
        fc.prepare(cm)
        fc.costs(poses)
    value = np.zeros((2, 2), np.float32)
    cols = np.arange(2, dtype=np.int64)
    _bound_column_max(value, cols, _bound_exponents(value, cols, 0.1, -1.0, 0.5), 0.1, 0.5)
