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

How, in three tiers, each vectorised over all poses:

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
   a prefix sum. Conservative by ``1e-6`` cell, exact otherwise. Undecided poses after
   a trajectory's first collision are skipped (early steps are checked first).
3. **Cost bound.** With an :class:`InflationCostModel` (the costmap is the
   costmap_2d inflation of its lethal cells), the lethal-distance transform at the
   circle centres gives a lower bound of the footprint's distance to the nearest
   lethal cell, ``minᵢ(E_lethal(qᵢ) − rᵢ − res·√2)``, and the model turns it into an
   upper bound of the cost. Without a model, each circle reads a max-filtered copy
   of the costmap (grey dilation by its grown disk), slower but good for any
   costmap. Either way the bound is loose by at most ``bulge + res·√2`` of distance.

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

from nav_stack import footprint as fpt
from nav_stack.costmap.grid import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Costmap2D,
)
from nav_stack.errors import InputError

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
    # |c - z| + h <= r  <=>  |c - z|² <= (r - h)² with r >= h (squares, no root)
    reach = np.maximum(radius - half_diag, 0.0)
    dx = cand[:, None, 0] - z[None, :, 0]
    dx *= dx
    dy = cand[:, None, 1] - z[None, :, 1]
    dy *= dy
    dx += dy
    covers = (dx <= (reach * reach)[:, None]) & (radius >= half_diag)[:, None]
    uncovered = np.ones(len(z), dtype=bool)
    chosen: list[int] = []
    gain = covers.sum(axis=1)  # squares each candidate would newly cover
    while uncovered.any():
        best = int(np.argmax(gain + 1e-3 * radius))
        if gain[best] == 0:
            raise InputError(
                f"circle cover: cannot cover the footprint with bulge {bulge} m; "
                "use a larger bulge or a finer spacing"
            )
        chosen.append(best)
        newly = covers[best] & uncovered
        gain -= covers[:, newly].sum(axis=1)
        uncovered &= ~newly
    c = cand[chosen]
    return CircleCover(c, radius[chosen], inner[chosen], bulge)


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
        with np.errstate(over="ignore"):
            factor = np.exp(-self.cost_scaling_factor * (d - self.inscribed_radius))
        out = np.floor((INSCRIBED_INFLATED_OBSTACLE - 1) * np.minimum(factor, 1.0))
        out = np.where(d > reach + 1e-12, 0.0, out)
        out = np.where(d <= self.inscribed_radius, float(INSCRIBED_INFLATED_OBSTACLE), out)
        return np.where(d <= 0.0, float(LETHAL_OBSTACLE), out)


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
        self._setup_resolution(self.resolution)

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
        self._all_verts = np.concatenate(self.pieces) / res
        self._piece_sizes = np.array([len(p) for p in self.pieces])
        self._piece_starts = np.concatenate([[0], np.cumsum(self._piece_sizes)[:-1]])

    def prepare(self, costmap: Costmap2D) -> None:
        """Precompute the distance transforms and prefix sums of one costmap."""
        if not isinstance(costmap, Costmap2D):
            raise TypeError(f"prepare() needs a Costmap2D, got {type(costmap).__name__}")
        if abs(costmap.resolution - self.resolution) > 1e-12:
            self._setup_resolution(float(costmap.resolution))
        res = self.resolution
        data = costmap.data
        h, w = data.shape
        bad = np.ones((h + 2, w + 2), dtype=bool)  # a ring of off-map cells counts as bad
        bad[1:-1, 1:-1] = data >= LETHAL_OBSTACLE
        p = self._pad
        e_bad = cv2.distanceTransform(
            np.where(bad, np.uint8(0), np.uint8(1)), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
        )
        e_bad *= np.float32(res)
        self._e_bad = np.pad(e_bad, p, constant_values=0.0).ravel()
        self._width = w + 2 + 2 * p
        self._offset = 1 + p
        if self.cost_model is not None:
            lethal = data == LETHAL_OBSTACLE
            if lethal.any():
                e_let = cv2.distanceTransform(
                    np.where(lethal, np.uint8(0), np.uint8(1)),
                    cv2.DIST_L2,
                    cv2.DIST_MASK_PRECISE,
                )
                e_let *= np.float32(res)
            else:
                e_let = np.full((h, w), np.float32(1e6))
            self._e_let = np.pad(e_let, p + 1, constant_values=0.0).ravel()
        else:
            padded = np.pad(data, p + 1, constant_values=NO_INFORMATION)
            maps = [
                cv2.dilate(padded, k, borderType=cv2.BORDER_CONSTANT, borderValue=NO_INFORMATION)
                for k in self._kernels
            ]
            self._maxed = np.stack(maps).ravel()
            self._map_size = padded.size
        prefix = np.zeros((h + 2, w + 3), dtype=np.int32)
        np.cumsum(bad, axis=1, dtype=np.int32, out=prefix[:, 1:])
        self._prefix = prefix.ravel()
        self._sat = cv2.integral(bad.view(np.uint8)).ravel()
        self._ring_shape = (h + 2, w + 2)
        self._costmap = costmap

    # -- single poses ----------------------------------------------------------------
    def costs(self, poses: ArrayLike) -> NDArray[np.float64]:
        """Per pose ``(M, 3)``: the cost bound (0..253), or :data:`COLLISION` /
        :data:`OFF_MAP`."""
        x, y, th = self._split(poses)
        out = np.full(x.shape, OFF_MAP)
        on = self._on_map(x, y)
        if on.any():
            cost, free, certain = self._quick(x[on], y[on], th[on])
            hit = certain.copy()
            undecided = ~free & ~certain
            if undecided.any():
                hit[undecided] = self._exact(
                    x[on][undecided], y[on][undecided], th[on][undecided]
                )
            out[on] = np.where(hit, COLLISION, np.minimum(cost, INSCRIBED_INFLATED_OBSTACLE))
            self.stats = CheckStats(
                int(on.sum()),
                int(free.sum()),
                int(certain.sum()),
                int(undecided.sum()),
                int(hit[undecided].sum()) if undecided.any() else 0,
            )
        return out

    def collides(self, poses: ArrayLike) -> NDArray[np.bool_]:
        """Whether each pose's footprint overlaps a lethal, unknown or off-map cell
        (a pose with base_link off the map collides too)."""
        return self.costs(poses) < 0.0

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
        Undecided poses after a trajectory's first certain collision are not checked.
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
    ) -> TrajectoryFootprint:
        """:meth:`evaluate_trajectories` for poses given as ``(T, S)`` arrays."""
        t_n, s_n = x.shape
        lengths = np.asarray(lengths, dtype=np.int64)
        act = np.ones(s_n, bool) if active is None else np.asarray(active, dtype=bool).copy()
        act &= lengths > 0
        cost = np.full(s_n, np.nan)
        coll = np.full(s_n, -1, dtype=np.int64)
        off = np.zeros(s_n, dtype=bool)
        valid = np.zeros(s_n, dtype=bool)
        stats = CheckStats()
        self.stats = stats
        if not act.any():
            return TrajectoryFootprint(cost, coll, off, valid)
        use = act[None, :] & (np.arange(t_n)[:, None] < lengths[None, :])
        act_idx = np.flatnonzero(act)
        x0s, y0s, t0s = x[0, act_idx], y[0, act_idx], th[0, act_idx]
        shared = bool(
            np.all(x0s == x0s[0]) and np.all(y0s == y0s[0]) and np.all(t0s == t0s[0])
        )
        if shared:
            use[0] = False
        sel = np.flatnonzero(use)
        xs, ys, ts = x.ravel()[sel], y.ravel()[sel], th.ravel()[sel]
        step, owner = np.divmod(sel, s_n)
        if shared:
            xs = np.concatenate([x0s[:1], xs])
            ys = np.concatenate([y0s[:1], ys])
            ts = np.concatenate([t0s[:1], ts])
        m = xs.size
        stats.poses = m
        # Per pose: 0 free, 1 collision, 2 undecided, 3 base_link off the map.
        status = np.full(m, 3, dtype=np.int8)
        bound = np.zeros(m, dtype=np.float32)
        on = self._on_map(xs, ys)
        on_idx = np.flatnonzero(on)
        if on_idx.size:
            c_on, free, certain = self._quick(xs[on_idx], ys[on_idx], ts[on_idx])
            status[on_idx] = np.where(free, 0, np.where(certain, 1, 2))
            bound[on_idx] = c_on
            stats.quick_free = int(free.sum())
            stats.quick_collision = int(certain.sum())
        if shared:
            if status[0] == 2:  # the shared first pose: one exact check for all
                status[0] = 1 if self._exact(xs[:1], ys[:1], ts[:1])[0] else 0
                stats.exact += 1
            k = act_idx.size
            owner = np.concatenate([act_idx, owner])
            step = np.concatenate([np.zeros(k, np.int64), step])
            status = np.concatenate([np.full(k, status[0]), status[1:]])
            bound = np.concatenate([np.full(k, bound[0]), bound[1:]])
            xs = np.concatenate([np.full(k, xs[0]), xs[1:]])
            ys = np.concatenate([np.full(k, ys[0]), ys[1:]])
            ts = np.concatenate([np.full(k, ts[0]), ts[1:]])
        # Exact tier: undecided poses before their trajectory's first certain rejection.
        grid = np.zeros((t_n, s_n), dtype=np.int8)
        blocking = (status == 1) | (status == 3)
        first_block = np.full(s_n, t_n, dtype=np.int64)
        if blocking.any():
            grid[step[blocking], owner[blocking]] = 1
            hits = grid.any(axis=0)
            first_block[hits] = grid[:, hits].argmax(axis=0)
        need = np.flatnonzero((status == 2) & (step < first_block[owner]))
        if need.size:
            hit = self._exact(xs[need], ys[need], ts[need])
            status[need] = np.where(hit, 1, 0)
            stats.exact += int(need.size)
            stats.exact_collision += int(hit.sum())
        # A remaining 2 lies after a certain rejection and cannot change the verdict.
        bad = status != 0
        grid[:] = 0
        grid[step[bad], owner[bad]] = status[bad]
        any_bad = grid.any(axis=0)
        first_bad = np.where(any_bad, (grid != 0).argmax(axis=0), 0)
        kind = grid[first_bad, np.arange(s_n)]
        off = act & any_bad & (kind == 3)
        coll = np.where(act & any_bad & (kind != 3), first_bad, -1)
        valid = act & ~any_bad
        capped = np.zeros((t_n, s_n), dtype=np.float32)
        capped[step, owner] = np.minimum(bound, np.float32(INSCRIBED_INFLATED_OBSTACLE))
        agg = capped.sum(axis=0) if sum_scores else capped.max(axis=0)
        cost = np.where(valid, agg.astype(np.float64), np.nan)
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

    def _on_map(self, x: NDArray, y: NDArray) -> NDArray[np.bool_]:
        cm = self._require()
        gx = np.floor((x - cm.origin[0]) / cm.resolution)
        gy = np.floor((y - cm.origin[1]) / cm.resolution)
        return (gx >= 0) & (gx < cm.width) & (gy >= 0) & (gy < cm.height)

    def _quick(
        self, x: NDArray, y: NDArray, th: NDArray
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_], NDArray[np.bool_]]:
        """Tier 1 for on-map poses: (cost bound, certainly free, certainly colliding)."""
        cm = self._require()
        res = cm.resolution
        gx0 = ((x - cm.origin[0]) / res + self._offset).astype(np.float32)
        gy0 = ((y - cm.origin[1]) / res + self._offset).astype(np.float32)
        c = np.cos(th).astype(np.float32)
        s = np.sin(th).astype(np.float32)
        cx = self._cx[:, None]
        cy = self._cy[:, None]
        tmp = np.multiply(cy, s)
        gx = np.multiply(cx, c)
        gx -= tmp
        gx += gx0
        np.multiply(cy, c, out=tmp)
        gy = np.multiply(cx, s)
        gy += tmp
        gy += gy0
        # Grid coordinates are positive (padding), so truncation is floor. int32 and
        # np.take are several times faster than intp conversion and fancy indexing.
        idx = gy.astype(np.int32)
        idx *= np.int32(self._width)
        idx += gx.astype(np.int32)
        e = np.take(self._e_bad, idx)
        e -= self._r_out[:, None]
        free = e.min(axis=0) > 0.0
        certain = np.zeros(free.shape, dtype=bool)
        maybe = np.flatnonzero(~free)
        if maybe.size:
            # E − r_in < 0  <=>  (E − r_out) + (r_out − r_in) < 0
            gap = (self._r_out - self._r_in)[:, None]
            certain[maybe] = (e[:, maybe] + gap).min(axis=0) < 0.0
        if self.cost_model is not None:
            lt = np.take(self._e_let, idx)
            lt -= self._r_out[:, None]
            clear = lt.min(axis=0)
            cost = self.cost_model.cost(np.maximum(clear, 0.0), res).astype(np.float32)
        else:
            offs = (np.asarray(self._kernel_of, dtype=np.int32) * self._map_size)[:, None]
            cost = np.take(self._maxed, idx + offs).max(axis=0).astype(np.float32)
        return cost, free, certain

    def _exact(self, x: NDArray, y: NDArray, th: NDArray) -> NDArray[np.bool_]:
        """Tier 2: exact overlap of the closed polygon with a bad (or off-map) cell.

        Per convex piece: a piece whose bounding box holds no bad cell (summed-area
        lookup) is clear; otherwise only the rows of the box that hold a bad cell within
        the box's columns (row prefix sums) get the exact x-extent of the piece.
        Arrays are laid out ``(vertex, pose)``; all pieces' boxes are found at once.
        """
        cm = self._require()
        res = cm.resolution
        hr, wr = self._ring_shape
        verts, starts, sizes = self._all_verts, self._piece_starts, self._piece_sizes
        gx0 = ((x - cm.origin[0]) / res + 1.0)[None, :]
        gy0 = ((y - cm.origin[1]) / res + 1.0)[None, :]
        c = np.cos(th)[None, :]
        s = np.sin(th)[None, :]
        px, py = verts[:, 0:1], verts[:, 1:2]
        vx = gx0 + c * px - s * py  # (all vertices, n)
        vy = gy0 + s * px + c * py
        n_p = len(starts)
        ymin = np.empty((n_p, x.size))
        ymax = np.empty((n_p, x.size))
        xmin = np.empty((n_p, x.size))
        xmax = np.empty((n_p, x.size))
        for k in range(n_p):  # per-piece reductions over the short (outer) axis
            rows = slice(starts[k], starts[k] + sizes[k])
            vy[rows].min(axis=0, out=ymin[k])
            vy[rows].max(axis=0, out=ymax[k])
            vx[rows].min(axis=0, out=xmin[k])
            vx[rows].max(axis=0, out=xmax[k])
        bx0 = np.floor(xmin - _EXACT_EPS)
        bx1 = np.floor(xmax + _EXACT_EPS)
        by0 = np.floor(ymin - _EXACT_EPS)
        by1 = np.floor(ymax + _EXACT_EPS)
        outside = (bx0 < 0) | (by0 < 0) | (bx1 > wr - 1) | (by1 > hr - 1)
        hit = outside.any(axis=0)
        cx0 = np.clip(bx0, 0, wr - 1).astype(np.int32)
        cx1 = np.clip(bx1, 0, wr - 1).astype(np.int32) + 1
        sw = wr + 1  # the summed-area table is (hr + 1, wr + 1), flattened
        lo_r = np.clip(by0, 0, hr - 1).astype(np.int32) * sw
        hi_r = (np.clip(by1, 0, hr - 1).astype(np.int32) + 1) * sw
        sat = self._sat
        near = (
            np.take(sat, hi_r + cx1)
            - np.take(sat, lo_r + cx1)
            - np.take(sat, hi_r + cx0)
            + np.take(sat, lo_r + cx0)
        ) > 0
        for k, (normals, bands) in enumerate(self._piece_geo):
            todo = np.flatnonzero(near[k] & ~hit)
            if todo.size:
                rows = slice(starts[k], starts[k] + sizes[k])
                hit[todo] = self._scanline(
                    vx[rows, todo], vy[rows, todo], c[0, todo], s[0, todo], ymin[k, todo],
                    ymax[k, todo], cx0[k, todo], cx1[k, todo], normals, bands,
                )
        return hit

    def _scanline(
        self,
        vx: NDArray,
        vy: NDArray,
        c: NDArray,
        s: NDArray,
        ymin: NDArray,
        ymax: NDArray,
        cx0: NDArray,
        cx1: NDArray,
        normals: NDArray,
        bands: int,
    ) -> NDArray[np.bool_]:
        """Whether one convex piece (vertices ``vx, vy`` ``(m, n)`` in ring-grid units)
        overlaps a bad cell, row by row: the piece's x-extent within the row's band
        ``[r, r + 1]`` from its edge half-planes ``n·p <= n·v``, then a prefix-sum count
        of the row's bad cells. Only rows with a bad cell in the bounding box's columns
        ``[cx0, cx1)`` are looked at."""
        hr, wr = self._ring_shape
        n = vx.shape[1]
        stride = wr + 1
        prefix = self._prefix
        row0 = np.floor(ymin)
        rows = row0[None, :] + np.arange(bands)[:, None]  # (bands, n)
        valid = rows <= ymax[None, :]
        r_idx = np.clip(rows, 0, hr - 1).astype(np.intp) * stride
        in_box = np.take(prefix, r_idx + cx1[None, :]) - np.take(prefix, r_idx + cx0[None, :]) > 0
        band_i, pose_i = np.nonzero(valid & in_box)
        if pose_i.size == 0:
            return np.zeros(n, dtype=bool)
        r = rows[band_i, pose_i]
        lo_y = np.clip(r, ymin[pose_i], ymax[pose_i])[None, :]
        hi_y = np.clip(r + 1.0, ymin[pose_i], ymax[pose_i])[None, :]
        cc, ss = c[None, pose_i], s[None, pose_i]
        nxl, nyl = normals[:, 0:1], normals[:, 1:2]
        nx = cc * nxl - ss * nyl  # (m, pairs)
        ny = ss * nxl + cc * nyl
        pvx, pvy = vx[:, pose_i], vy[:, pose_i]
        off = nx * pvx + ny * pvy  # edge k: nx·X + ny·Y <= off
        left = nx < -_NX_TOL
        right = nx > _NX_TOL
        safe = np.where(left | right, nx, 1.0)
        a = off / safe
        b = -ny / safe
        x_lo = a + b * lo_y  # each edge line's x at the band's bottom and top
        x_hi = a + b * hi_y
        # x_L(y) = max of the left lines, x_R(y) = min of the right lines; over the band
        # x_L is smallest at an end or at the leftmost vertex (x_L is convex in y).
        lo = np.minimum(
            np.where(left, x_lo, -np.inf).max(axis=0), np.where(left, x_hi, -np.inf).max(axis=0)
        )
        hi = np.maximum(
            np.where(right, x_lo, np.inf).min(axis=0), np.where(right, x_hi, np.inf).min(axis=0)
        )
        ar = np.arange(pose_i.size)
        il = pvx.argmin(axis=0)
        ir = pvx.argmax(axis=0)
        lo = np.where(np.floor(pvy[il, ar]) == r, np.minimum(lo, pvx[il, ar]), lo)
        hi = np.where(np.floor(pvy[ir, ar]) == r, np.maximum(hi, pvx[ir, ar]), hi)
        c0 = np.clip(np.floor(lo - _EXACT_EPS), 0, wr - 1).astype(np.intp)
        c1 = np.clip(np.floor(hi + _EXACT_EPS), 0, wr - 1).astype(np.intp)
        rr = np.clip(r, 0, hr - 1).astype(np.intp) * stride
        cnt = np.take(prefix, rr + c1 + 1) - np.take(prefix, rr + c0)
        out = np.zeros(n, dtype=bool)
        out[pose_i[cnt > 0]] = True
        return out
