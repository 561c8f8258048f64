"""The grids a scan is matched against: distance field, likelihood field and its pyramid.

A :class:`MatchGrid` is built from map points (the end points of earlier scans, in the
map frame): the cells holding a point are "occupied"; ``distance`` is the Euclidean
distance transform from them (metres, between cell centres); ``likelihood`` is
``exp(−d² / 2σ²)``, the score of a scan point landing there. The likelihood pyramid
holds, at level ``ℓ``, the maximum of the likelihood over the ``2^ℓ × 2^ℓ`` cells
``[i, i + 2^ℓ) × [j, j + 2^ℓ)``: the best any translation within that block can score,
which makes it an upper bound for the branch-and-bound search in
:mod:`nav_stack.slam.matcher` (as in Olson 2009 and Hess et al. 2016).

The distance is capped at a few σ (beyond it the likelihood is nil), so it is computed
by stamping the disc of that radius around each occupied cell
(:func:`~nav_stack.slam.kernels.capped_distance`, compiled): the same values as a
Euclidean distance transform clipped at the cap, without transforming the whole grid.

For the sub-cell refinement the grid also knows the **surfaces** (:meth:`MatchGrid.
surface_at`): per occupied cell the centroid of its map points and the normal of the
points in its 3 × 3 neighbourhood (the eigenvector of their covariance with the smaller
eigenvalue; zero where fewer than three points or no clear direction), built on first
use. The surface nearest to a query point within a radius (the refinement ignores
points farther than that from the map) is found on the lattice of surface cells, by
looking at the cells within that radius. A scan point is then compared with the surface
itself rather than with a cell centre, which would put every wall up to half a cell off
(the bias of a distance transform between cell centres).

Every array has a border of one zero cell all round: a look-up clipped into that border
scores 0, so points off the grid need no mask.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.slam.kernels import capped_distance, surface_cells, surfaces_near

#: Largest grid built (cells), to fail clearly instead of exhausting memory.
MAX_CELLS = 40_000_000


@dataclass(eq=False)
class MatchGrid:
    """Distance and likelihood fields over an axis-aligned patch of the map frame.

    ``origin`` (x, y) is the lower-left corner of interior cell (0, 0); arrays are
    indexed ``[row + 1, col + 1]`` (the +1 is the zero border). ``sigma`` (m) is the
    likelihood's width. ``points`` the map points (for the surfaces), grouped in cells of
    ``surface_resolution`` (default: ``resolution``) for their centroids and normals.
    """

    origin: tuple[float, float]
    resolution: float
    sigma: float
    distance: NDArray[np.float32]
    pyramid: list[NDArray[np.float32]]
    points: NDArray[np.float64] | None = None
    surface_resolution: float | None = None

    def __post_init__(self) -> None:
        self._surfaces: NDArray[np.float64] | None = None
        self._surface_index: NDArray[np.int32] | None = None

    def surfaces(self) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
        """(K, 4) centroid (x, y) and unit normal (nx, ny; zero if none) per surface cell
        (module docstring), and the lattice of surface cells (rows, cols; from
        :attr:`origin`) holding each one's row in it (−1: none). Built on first use."""
        if self._surfaces is None:
            res = self.surface_resolution or self.resolution
            h, w = self.shape
            sh = max(1, math.ceil(h * self.resolution / res))
            sw = max(1, math.ceil(w * self.resolution / res))
            pts = self.points if self.points is not None else np.zeros((0, 2))
            rel = np.ascontiguousarray(pts - np.asarray(self.origin), dtype=float)
            surf, idx = surface_cells(rel, float(res), sh, sw)
            surf[:, 0] += self.origin[0]
            surf[:, 1] += self.origin[1]
            self._surfaces, self._surface_index = surf, idx
        assert self._surface_index is not None
        return self._surfaces, self._surface_index

    def surface_at(self, xy: ArrayLike, radius: float = 0.2) -> NDArray[np.float64]:
        """(M, 4): centroid (x, y) and unit normal (nx, ny; zero if none) of the surface
        cell nearest to each point within ``radius`` (m); NaN rows where none is."""
        q = self.surface_index_at(xy, radius)
        surf, _ = self.surfaces()
        out = np.full((len(q), 4), np.nan)
        out[q >= 0] = surf[q[q >= 0]]
        return out

    def surface_index_at(self, xy: ArrayLike, radius: float = 0.2) -> NDArray[np.int64]:
        """Row in :meth:`surfaces` of the surface nearest to each point within ``radius``
        (−1 where none is)."""
        pts = np.ascontiguousarray(np.asarray(xy, dtype=float).reshape(-1, 2))
        surf, idx = self.surfaces()
        return surfaces_near(pts, surf, idx, self.origin[0], self.origin[1],
                             float(self.surface_resolution or self.resolution), float(radius))

    @property
    def likelihood(self) -> NDArray[np.float32]:
        """Level 0 of the pyramid: the likelihood itself (with its zero border)."""
        return self.pyramid[0]

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the interior."""
        h, w = self.distance.shape
        return h - 2, w - 2

    def cells(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Continuous cell coordinates ``[col, row]`` of map points (without the border)."""
        out = np.empty_like(xy, dtype=float)
        out[..., 0] = (xy[..., 0] - self.origin[0]) / self.resolution
        out[..., 1] = (xy[..., 1] - self.origin[1]) / self.resolution
        return out

    def distance_at(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Bilinearly interpolated distance (m) at map points ``(..., 2)``; off the grid
        it is the border's value."""
        d, _, _ = self.distance_and_gradient(np.asarray(xy, dtype=float))
        return d

    def distance_and_gradient(
        self, xy: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Distance (m) and its gradient (∂/∂x, ∂/∂y, dimensionless) at map points.

        Bilinear between cell centres, so the gradient is the exact derivative of the
        interpolant. Points off the grid get the value at the nearest edge and zero
        gradient.
        """
        c = self.cells(xy) - 0.5 + 1.0  # centre of array cell k is at k (with border)
        h, w = self.distance.shape
        u = np.clip(c[..., 0], 0.0, w - 1.000001)
        v = np.clip(c[..., 1], 0.0, h - 1.000001)
        i0 = u.astype(np.intp)
        j0 = v.astype(np.intp)
        fu = u - i0
        fv = v - j0
        D = self.distance
        d00 = D[j0, i0]
        d10 = D[j0, i0 + 1]
        d01 = D[j0 + 1, i0]
        d11 = D[j0 + 1, i0 + 1]
        d = (1 - fu) * (1 - fv) * d00 + fu * (1 - fv) * d10 + (1 - fu) * fv * d01 + fu * fv * d11
        gx = ((1 - fv) * (d10 - d00) + fv * (d11 - d01)) / self.resolution
        gy = ((1 - fu) * (d01 - d00) + fu * (d11 - d10)) / self.resolution
        return d, gx, gy


def _shift_max(a: NDArray[np.float32], h: int) -> NDArray[np.float32]:
    """``max(a[i, j], a[i, j+h], a[i+h, j], a[i+h, j+h])`` with zeros past the end."""
    out = a.copy()
    out[:, :-h] = np.maximum(out[:, :-h], a[:, h:])
    out2 = out.copy()
    out2[:-h, :] = np.maximum(out2[:-h, :], out[h:, :])
    return out2


def build_match_grid(
    points: ArrayLike,
    resolution: float,
    sigma: float,
    margin: float,
    levels: int = 0,
    bounds: tuple[float, float, float, float] | None = None,
    max_distance: float | None = None,
    surface_resolution: float | None = None,
) -> MatchGrid:
    """A :class:`MatchGrid` from map points ``(M, 2)``.

    The grid covers the points (or ``bounds`` = (xmin, ymin, xmax, ymax)) plus
    ``margin`` on every side; ``levels`` extra pyramid levels are built. The distance
    is capped at ``max_distance`` (default 4 σ + one cell) — beyond it the likelihood
    is 0 anyway and the matcher's refinement ignores points that far out.
    ``surface_resolution`` the cell size of the surfaces (default ``resolution``): the
    refinement is not bound to the search's cells, so the search grid can be coarser.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if not (resolution > 0 and sigma > 0 and margin >= 0):
        raise ValueError("build_match_grid: resolution and sigma must be > 0, margin >= 0")
    if bounds is None:
        if len(pts) == 0:
            raise ValueError("build_match_grid: no points and no bounds")
        lo = pts.min(axis=0) - margin
        hi = pts.max(axis=0) + margin
    else:
        lo = np.array(bounds[:2], dtype=float) - margin
        hi = np.array(bounds[2:], dtype=float) + margin
    lo = np.floor(lo / resolution) * resolution
    w = math.ceil((hi[0] - lo[0]) / resolution) + 1
    h = math.ceil((hi[1] - lo[1]) / resolution) + 1
    if w * h > MAX_CELLS:
        raise ValueError(
            f"build_match_grid: {w} x {h} cells at {resolution} m is too large "
            f"(more than {MAX_CELLS}); the points span {hi - lo} m"
        )
    occ = np.zeros((h + 2, w + 2), dtype=bool)
    if len(pts):
        ij = np.floor((pts - lo) / resolution).astype(np.intp) + 1
        keep = (ij[:, 0] >= 1) & (ij[:, 0] <= w) & (ij[:, 1] >= 1) & (ij[:, 1] <= h)
        occ[ij[keep, 1], ij[keep, 0]] = True
        pts = pts[keep]
    cap = max_distance if max_distance is not None else 4.0 * sigma + resolution
    rows, cols = np.nonzero(occ)
    dist = capped_distance(cols.astype(np.int64), rows.astype(np.int64), h + 2, w + 2,
                           float(resolution), float(cap))
    like = np.exp(-(dist.astype(np.float32) ** 2) / np.float32(2.0 * sigma * sigma))
    like[0, :] = like[-1, :] = 0.0
    like[:, 0] = like[:, -1] = 0.0
    pyramid = [like.astype(np.float32)]
    for lev in range(1, levels + 1):
        pyramid.append(_shift_max(pyramid[-1], 1 << (lev - 1)))
    return MatchGrid((float(lo[0]), float(lo[1])), float(resolution), float(sigma), dist, pyramid,
                     pts, surface_resolution)
