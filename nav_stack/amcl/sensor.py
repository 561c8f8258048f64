"""AMCL's likelihood-field laser model (ROS amcl ``LikelihoodFieldModel``), vectorised.

For a particle at pose ``x`` and a beam that returned range ``r``, the beam's end point
``e = x ∘ mount ∘ (r cos a, r sin a)`` is looked up in a distance field: ``z`` is the
distance from ``e`` to the nearest occupied cell of the map, capped at
``laser_likelihood_max_dist`` (an end point off the map counts as that cap). Then

    pz = z_hit · exp(−z² / (2 σ_hit²)) + z_rand / range_max
    p  = 1 + Σ_beams pz³

and the particle's weight is multiplied by ``p``. The sum of cubes is ROS's ad-hoc
combination (``p += pz*pz*pz`` from 1.0): not a probability, but robust to outliers.

Which beams are used (:func:`select_beams`), as ``amcl_node.cpp`` and
``amcl_laser.cpp`` do: of the ``range_count`` rays, every ``step``-th from the first,
with ``step = (range_count − 1) // (laser_max_beams − 1)`` (integer division, at least
1); a range ≤ ``range_min`` is turned into ``range_max``, and rays at ``range_max`` or
beyond (no return) and NaN are skipped. ``range_min``/``range_max`` are the scan's,
narrowed by ``laser_min_range``/``laser_max_range`` when those are > 0.

The distance field is the Euclidean distance transform
(``scipy.ndimage.distance_transform_edt``) of the occupied cells (exactly 100, as
amcl's map conversion), in metres between cell centres: with ``field_from="occupied"``
the same values as amcl's ``map_update_cspace``. With ``field_from="surface"`` (the
default) only the occupied cells that touch a non-occupied cell count, so inside a
solid block the distance grows with depth instead of being 0 (identical on maps whose
walls are at most two cells thick). With ``subdivision`` f > 1 the field is computed
on cells f times finer (distances to the cells' faces within ``resolution / f``). It is
computed once per map; because ``pz`` depends on ``z`` only, the field of ``pz³`` is
tabulated per cell too (once per distinct ``range_max``), so an update is two small
matrix products, one gather per end point and a row sum.

Differences from ROS, on purpose: an end point falls in the cell that contains it
(``floor``; ROS's ``MAP_GXWX`` rounds, a half-cell shift), and a rotated map origin is
honoured (ROS ignores its yaw).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import OCCUPIED, OccupancyGrid
from navexec.nav_stack.scan import LaserScan

#: Largest distance field built (cells; float32, so 4 bytes each).
MAX_FIELD_CELLS = 64_000_000

#: Which occupied cells the distance field is measured from (see the module docstring).
FIELD_SOURCES: tuple[str, ...] = ("surface", "occupied")


@dataclass(frozen=True)
class BeamSet:
    """The beams of one scan that the model uses, as end points in ``base_link``.

    ``points`` (M, 2) float64 metres; ``range_max`` the effective maximum range (for
    the ``z_rand`` term); ``indices`` (M,) the rays of the scan they came from;
    ``origin`` where the rays start, in ``base_link``.
    """

    points: NDArray[np.float64]
    range_max: float
    indices: NDArray[np.intp]
    origin: tuple[float, float] = (0.0, 0.0)

    def __len__(self) -> int:
        return int(self.points.shape[0])


def beam_step(range_count: int, max_beams: int) -> int:
    """ROS's stride through the scan: ``(range_count − 1) // (max_beams − 1)``, at least 1."""
    if max_beams < 2:
        return 1
    return max(1, (range_count - 1) // (max_beams - 1))


def select_beams(
    scan: LaserScan,
    max_beams: int,
    mount: Pose2D,
    laser_min_range: float = -1.0,
    laser_max_range: float = -1.0,
) -> BeamSet:
    """Pick the beams ROS amcl would use and return their end points in ``base_link``.

    ``mount`` is ``base_link_T_<scan frame>``. The ray origin of the scan
    (:attr:`LaserScan.origin`) is honoured.
    """
    range_max = scan.range_max
    if laser_max_range > 0.0:
        range_max = min(range_max, laser_max_range)
    range_min = scan.range_min
    if laser_min_range > 0.0:
        range_min = max(range_min, laser_min_range)
    step = beam_step(len(scan), max_beams)
    r = scan.ranges[::step]
    with np.errstate(invalid="ignore"):
        # amcl turns a range <= range_min into range_max, and skips range_max and NaN.
        keep = (r > range_min) & (r < range_max)
    idx = np.flatnonzero(keep)
    r = r[idx]
    a = scan.angles[::step][idx]
    idx *= step
    # local = origin + r (cos a, sin a), then mount ∘ local, with Pose2D's arithmetic
    local = np.empty((2, len(r)))
    np.cos(a, out=local[0])
    np.sin(a, out=local[1])
    local *= r
    local += np.array(scan.origin)[:, None]
    c, s = math.cos(mount.theta), math.sin(mount.theta)
    cl, sl = c * local, s * local
    points = np.empty((len(r), 2))
    cl[0] += mount.x
    np.subtract(cl[0], sl[1], out=points[:, 0])
    sl[0] += mount.y
    np.add(sl[0], cl[1], out=points[:, 1])
    ox, oy = scan.origin
    origin = (mount.x + c * ox - s * oy, mount.y + s * ox + c * oy)
    return BeamSet(points, float(range_max), idx, origin)


class LikelihoodField:
    """The distance field of a map and the per-cell ``pz³`` table for the laser model.

    Built once per map: ``distance`` (H, W) float32 metres, capped at ``max_dist``.
    :meth:`weights` evaluates ``1 + Σ pz³`` for all particles and beams at once, in work
    arrays kept from one call to the next (not to be called from two threads at once).
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        max_dist: float = 2.0,
        z_hit: float = 0.95,
        z_rand: float = 0.05,
        sigma_hit: float = 0.2,
        field_from: str = "surface",
        subdivision: int = 1,
    ) -> None:
        if not (math.isfinite(max_dist) and max_dist > 0.0):
            raise ValueError(f"LikelihoodField: max_dist must be > 0, got {max_dist}")
        if not (math.isfinite(sigma_hit) and sigma_hit > 0.0):
            raise ValueError(f"LikelihoodField: sigma_hit must be > 0, got {sigma_hit}")
        self.grid = grid
        self.max_dist = float(max_dist)
        self.z_hit = float(z_hit)
        self.z_rand = float(z_rand)
        self.sigma_hit = float(sigma_hit)
        if field_from not in FIELD_SOURCES:
            raise ValueError(
                f"LikelihoodField: field_from must be one of {FIELD_SOURCES}, got {field_from!r}"
            )
        self.field_from = field_from
        occupied = grid.data == OCCUPIED
        if field_from == "surface":
            # Occupied cells with a non-occupied 8-neighbour (inside a solid block the
            # distance then grows with depth, as it does inside a SLAM map's walls).
            inner = ndimage.binary_erosion(occupied, np.ones((3, 3), bool), border_value=1)
            occupied = occupied & ~inner
        f = int(subdivision)
        if f < 1:
            raise ValueError(f"LikelihoodField: subdivision must be >= 1, got {subdivision}")
        cells = grid.width * grid.height * f * f
        if cells > MAX_FIELD_CELLS:
            raise InputError(
                f"likelihood field: subdivision {f} of the {grid.width} x {grid.height} map "
                f"{grid.source or ''} needs {cells / 1e6:.0f} M cells (at most "
                f"{MAX_FIELD_CELLS / 1e6:.0f} M): use a smaller likelihood_field_subdivision"
            )
        self.subdivision = f
        self.cell = grid.resolution / f
        if f > 1:
            occupied = np.kron(occupied, np.ones((f, f), dtype=bool))
        if occupied.any():
            d = ndimage.distance_transform_edt(~occupied) * self.cell
        else:
            d = np.full(occupied.shape, np.inf)
        self.distance: NDArray[np.float32] = np.minimum(d, self.max_dist).astype(np.float32)
        # Grid-local frame: particles are moved into it once per update so end points
        # come out directly in cell units.
        ox, oy, oyaw = grid.origin
        self._origin_inv = Pose2D(ox, oy, oyaw).inverse()
        self._inv_res = 1.0 / self.cell
        self._tables: dict[float, NDArray[np.float32]] = {}
        self._buffers: tuple[NDArray[np.float32], NDArray[np.int32]] | None = None

    def pz(self, z: NDArray[np.floating] | float, range_max: float) -> NDArray[np.float64]:
        """``z_hit·exp(−z²/2σ²) + z_rand/range_max`` for distances ``z`` (metres)."""
        z = np.asarray(z, dtype=float)
        return self.z_hit * np.exp(-(z * z) / (2.0 * self.sigma_hit**2)) + self.z_rand / range_max

    def _table(self, range_max: float) -> NDArray[np.float32]:
        """Flat ``pz³`` per cell, padded by one cell of 'off the map' all round."""
        table = self._tables.get(range_max)
        if table is None:
            pz3 = self.pz(self.distance, range_max) ** 3
            off = float(self.pz(self.max_dist, range_max)) ** 3
            padded = np.pad(pz3, 1, constant_values=off).astype(np.float32)
            table = padded.ravel()
            if len(self._tables) > 8:
                self._tables.clear()
            self._tables[range_max] = table
        return table

    def distance_at(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """``z`` at map-frame points ``(..., 2)`` (``max_dist`` off the map)."""
        p = np.asarray(points, dtype=float)
        o = self._origin_inv
        co, so = math.cos(o.theta), math.sin(o.theta)
        u = np.floor((o.x + co * p[..., 0] - so * p[..., 1]) * self._inv_res).astype(np.int64)
        v = np.floor((o.y + so * p[..., 0] + co * p[..., 1]) * self._inv_res).astype(np.int64)
        h, w = self.distance.shape
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        d = self.distance[np.clip(v, 0, h - 1), np.clip(u, 0, w - 1)]
        return np.where(inside, d, self.max_dist).astype(float)

    def weights(
        self,
        particles: NDArray[np.float64],
        beams: BeamSet,
        heading_cos_sin: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """``1 + Σ pz³`` per particle ``(N, 3)`` for the beams' end points (``(N,)``).

        The end points of all particles are computed at once in the grid's cell units
        (float32; one matrix product per axis), turned into flat indices of the padded
        ``pz³`` table and gathered. ``heading_cos_sin``: ``(2, N)``, ``cos θ`` and ``sin θ``
        of the particles' headings if the caller has them (used when the map's origin
        has no yaw, as they are then the same numbers).
        """
        n = particles.shape[0]
        if len(beams) == 0 or n == 0:
            return np.ones(n)
        table = self._table(beams.range_max)
        h_pad, w_pad = self.distance.shape[0] + 2, self.distance.shape[1] + 2
        # Particle poses in the grid frame, then in cells (+1 for the padding).
        o = self._origin_inv
        co, so = math.cos(o.theta), math.sin(o.theta)
        px, py = particles[:, 0], particles[:, 1]
        k = self._inv_res
        if o.theta != 0.0:
            th = particles[:, 2] + o.theta
            c, s = np.cos(th), np.sin(th)
        elif heading_cos_sin is not None:
            c, s = heading_cos_sin
        else:
            c, s = np.cos(particles[:, 2]), np.sin(particles[:, 2])
        b = np.empty((3, len(beams)), dtype=np.float32)
        b[:2] = beams.points.T * k
        b[2] = 1.0
        size = n * len(beams)
        cells, flat = (w[:size].reshape(n, len(beams)) for w in self._work(size))
        # End points' rows (v) then columns (u) in cells, each clipped onto the padding
        # ring (every off-map end point reads the 'off' value), into flat = v·w_pad + u.
        # The float -> int32 casts (floor, as >= 0) are done inside the ufuncs: the same
        # numbers as .astype(np.int32), in fewer passes over fewer arrays.
        a = np.empty((n, 3), dtype=np.float32)
        a[:, 0] = s
        a[:, 1] = c
        a[:, 2] = (o.y + so * px + co * py) * k + 1.0
        np.matmul(a, b, out=cells)  # v
        np.clip(cells, 0.0, h_pad - 1, out=flat, casting="unsafe")
        flat *= w_pad
        a[:, 0] = c
        np.negative(s, out=a[:, 1])
        a[:, 2] = (o.x + co * px - so * py) * k + 1.0
        np.matmul(a, b, out=cells)  # u
        np.clip(cells, 0.0, w_pad - 1, out=cells)
        np.add(flat, cells, out=flat, dtype=np.int32, casting="unsafe")
        # Every index of a finite pose is in the table, so mode="clip" changes nothing; it
        # lets np.take (the gather of table[flat], several times faster) write in place.
        pz3 = np.take(table, flat, out=cells, mode="clip")
        return 1.0 + pz3.sum(axis=1, dtype=np.float64)

    def _work(self, size: int) -> tuple[NDArray[np.float32], NDArray[np.int32]]:
        """Flat work arrays (float32, int32) of at least ``size`` elements.

        Kept between calls of :meth:`weights` (so one field must not be used from two
        threads at once): arrays this big allocated afresh on every call come from
        ``mmap`` and cost more in page faults than the arithmetic done in them.
        """
        work = self._buffers
        if work is None or work[0].size < size:
            cap = max(size, 2 * work[0].size if work is not None else 0)
            work = (np.empty(cap, np.float32), np.empty(cap, np.int32))
            self._buffers = work
        return work
