"""Ray casting through an occupancy grid (a compiled walk) and discs (numpy).

The model: blocked cells are squares of side ``resolution`` (see
:mod:`hardware.sim.world` for which cells block: occupied or unknown), and everything
off the grid is blocked too, so every ray stops at the map's border at the latest.
People are discs ``[x, y, radius]``. A ray's range is the distance from its origin to
the first blocked square or disc it enters; a ray starting inside one has range 0; a
ray that meets nothing within ``max_range`` gets ``inf``.

The walk is sphere tracing on a clearance field, finished by an exact cell walk:

* Once per grid, ``D[c]`` = the distance from cell square ``c`` to the nearest blocked
  square. Two squares whose centres are ``(di, dj)`` cells apart are
  ``res * hypot(max(|di| - 1, 0), max(|dj| - 1, 0))`` apart, which is the Euclidean
  distance transform (scipy) of the blocked cells grown by one cell (3 x 3).
* From a point in free cell ``c`` the ray can safely jump ``D[c]`` (nothing solid is
  nearer) or to where it leaves ``c`` (the cell is free), whichever is longer:
  ``t <- max(t + D[c], t_exit(c))``. Far from walls the jumps are long; next to a
  wall (``D = 0``) it walks cell by cell like Amanatides & Woo's DDA, so the first
  blocked cell is found exactly: the hit is where the ray enters it.
* Each step enters a new cell, so a ray takes at most ``(|dx| + |dy|) / res + 2``
  steps. The walk is compiled with numba (:class:`~nav_stack.planner.search.jit`), a
  ray at a time with no temporaries; its float operations are those of the numpy
  version it replaced, so the ranges are the same bit for bit.

Discs are intersected in closed form: the smallest ``t >= 0`` with
``|o + t u - c| = r`` (``t = b - sqrt(b^2 - |c - o|^2 + r^2)``, ``b = u . (c - o)``).
Rays may have their own origins (a sensor moving during a turn) and, for discs,
their own disc positions (people moving during a turn).

Cost: a 450-ray, 12 m scan takes about 0.4-0.5 ms on the lab and the depot maps on
a 2 GHz EPYC core, against 10-11 ms for the numpy walk (``navexec bench``,
sim.raycast).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import binary_dilation, distance_transform_edt

from navexec.nav_stack.maps import OccupancyGrid
from navexec.nav_stack.planner.search import jit, once

_STRUCT = np.ones((3, 3), dtype=bool)


class RayCaster:
    """Rays through one fixed set of blocked cells (the field is built once, here).

    ``blocked`` is (H, W) bool with row 0 at the bottom (map_server order);
    ``origin`` is the map pose ``(x, y, yaw)`` of the corner of cell (0, 0), as in
    :class:`~nav_stack.maps.OccupancyGrid`.
    """

    def __init__(
        self,
        blocked: ArrayLike,
        resolution: float,
        origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        b = np.asarray(blocked, dtype=bool)
        if b.ndim != 2:
            raise ValueError(f"RayCaster: blocked must be 2-D (H, W), got shape {b.shape}")
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise ValueError(f"RayCaster: resolution must be > 0, got {resolution}")
        self.resolution = float(resolution)
        self.origin = tuple(float(v) for v in origin)
        self.height, self.width = b.shape
        padded = np.pad(b, 1, constant_values=True)  # off the map is a wall
        grown = binary_dilation(padded, structure=_STRUCT, border_value=1)
        clearance = distance_transform_edt(~grown) * self.resolution
        self._stride = padded.shape[1]
        self._blocked = padded.ravel()
        self._clearance = clearance.ravel()
        self._clear_cells = self._clearance / self.resolution  # in cells, for the walk
        _warm_up()  # the walk's compile (or cache load) here, not in a running twin
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        self._rot = (c, s)

    @classmethod
    def from_grid(
        cls,
        grid: OccupancyGrid,
        blocked: ArrayLike | None = None,
        obstacles: Sequence[ArrayLike] = (),
    ) -> RayCaster:
        """A caster for ``grid``: ``blocked`` defaults to its occupied and unknown cells;
        ``obstacles`` (polygons, map frame) are drawn in as well."""
        from navexec.hardware.sim.world import blocked_cells, rasterise_polygons

        mask = blocked_cells(grid) if blocked is None else np.asarray(blocked, dtype=bool)
        if len(obstacles):
            mask = mask | rasterise_polygons(grid, obstacles)
        return cls(mask, grid.resolution, grid.origin)

    @classmethod
    def from_world(cls, world: Any, t: float = 0.0) -> RayCaster:
        """A caster for the fixed part of ``world`` at time ``t`` (its map, static and
        active timed obstacles; no people: pass them to :meth:`cast` as discs)."""
        return WorldCaster.of(world).caster(int(world.active_key(t)))

    @property
    def clearance_field(self) -> NDArray[np.float64]:
        """(H, W) distance from each cell square to the nearest blocked square (m)."""
        h, w = self.height + 2, self.width + 2
        return self._clearance.reshape(h, w)[1:-1, 1:-1]

    def cast(
        self,
        origins: ArrayLike,
        angles: ArrayLike,
        max_range: float,
        discs: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Ranges (N,) of rays from ``origins`` ((2,) or (N, 2), map frame) at map
        ``angles`` (N,); ``inf`` where nothing is met within ``max_range``.

        ``discs`` (P, 3) ``[x, y, radius]`` shared by all rays, or (N, P, 3) per ray.
        """
        ang = np.asarray(angles, dtype=float).reshape(-1)
        n = len(ang)
        org = np.broadcast_to(np.asarray(origins, dtype=float), (n, 2))
        ranges = self._cast_grid(org, ang, float(max_range))
        if discs is not None:
            d = np.asarray(discs, dtype=float)
            if d.size:
                ranges = np.minimum(ranges, ray_disc_ranges(org, ang, d, float(max_range)))
        return ranges

    def _cast_grid(
        self, org: NDArray[np.float64], ang: NDArray[np.float64], max_range: float
    ) -> NDArray[np.float64]:
        n = len(ang)
        out = np.full(n, np.inf)
        if n == 0:
            return out
        res = self.resolution
        c, s = self._rot
        # Into the grid's own axes, in cells, with the one-cell border: cell (i, j) of
        # the padded grid spans [i, i + 1) x [j, j + 1).
        dx0 = org[:, 0] - self.origin[0]
        dy0 = org[:, 1] - self.origin[1]
        ox = (c * dx0 + s * dy0) / res + 1.0
        oy = (-s * dx0 + c * dy0) / res + 1.0
        ux = np.cos(ang - self.origin[2])
        uy = np.sin(ang - self.origin[2])
        # An axis-parallel ray gets a vanishing component instead of 0: it then never
        # leaves its cell through the sides it runs along (no 0 * inf).
        ux = np.where(ux == 0.0, 1e-300, ux)
        uy = np.where(uy == 0.0, 1e-300, uy)
        ok = _walk_rays(ox, oy, ux, uy, self._blocked, self._clear_cells, self._stride,
                        self.width + 2, self.height + 2, max_range / res, res, out)
        if not ok:  # pragma: no cover - every step enters a new cell, the bound is never met
            raise RuntimeError("RayCaster: ray walk did not finish")
        return out


@once
def _warm_up() -> None:
    """Compile :func:`_walk_rays` (or load it from numba's cache), once per process."""
    one = np.ones(1)
    _walk_rays(one, one, one, one, np.ones(1, dtype=bool), np.zeros(1), 1, 1, 1, 1.0, 1.0,
               np.full(1, np.inf))
    _disc_walk(one, one, one, one, np.ones((1, 1, 3)), 1.0, np.empty(1))


@jit
def _walk_rays(ox, oy, ux, uy, blocked, clear, stride, w2, h2, t_max, res, out):
    """The walk of the module docstring, ray by ray (compiled): ``out[k]`` = ``res`` ×
    the distance in cells to the first blocked cell, left as it is (inf) past
    ``t_max``. False if a ray took more steps than the border allows (never)."""
    for k in range(len(ox)):
        x0, y0, dx, dy = ox[k], oy[k], ux[k], uy[k]
        inv_x, inv_y = 1.0 / dx, 1.0 / dy
        side_x = (1.0 if dx > 0.0 else 0.0) - x0  # x of the side it leaves by, minus x0
        side_y = (1.0 if dy > 0.0 else 0.0) - y0
        step_x = 1.0 if dx > 0.0 else -1.0
        step_y = 1.0 if dy > 0.0 else -1.0
        ci = min(max(math.floor(x0), 0.0), w2 - 1.0)
        cj = min(max(math.floor(y0), 0.0), h2 - 1.0)
        t = 0.0
        flat = np.int64(cj * stride + ci)
        finished = False
        # Every step enters a new cell and the border stops every ray.
        for _ in range(2 * (w2 + h2) + 8):
            if blocked[flat]:
                out[k] = t * res
                finished = True
                break
            tx = (ci + side_x) * inv_x  # t at which it crosses its cell's x side
            ty = (cj + side_y) * inv_y
            walk_x = tx <= ty
            t_walk = max(tx if walk_x else ty, t)
            t_jump = t + clear[flat]  # clearance: 0, or at least one cell
            jump = t_jump > t_walk
            t = t_jump if jump else t_walk
            if t > t_max:
                finished = True
                break
            # Walk into the neighbour across the side crossed first (both at a
            # corner); after a jump, into the cell of the landing point.
            if jump:
                ci = math.floor(x0 + t * dx)
                cj = math.floor(y0 + t * dy)
            else:
                if walk_x:
                    ci = ci + step_x
                if ty <= tx:
                    cj = cj + step_y
            flat = np.int64(cj * stride + ci)
        if not finished:
            return False
    return True


def ray_disc_ranges(
    origins: ArrayLike, angles: ArrayLike, discs: ArrayLike, max_range: float = math.inf
) -> NDArray[np.float64]:
    """(N,) distance along each ray to the nearest disc it meets (``inf``: none).

    ``discs`` (P, 3) shared, or (N, P, 3) one set per ray; 0 for a ray starting inside.
    """
    ang = np.asarray(angles, dtype=float).reshape(-1)
    n = len(ang)
    org = np.broadcast_to(np.asarray(origins, dtype=float), (n, 2))
    d = np.asarray(discs, dtype=float)
    if d.ndim == 2:
        d = d[None, :, :]
    if d.shape[-1] != 3:
        raise ValueError(f"discs must be (P, 3) or (N, P, 3) [x, y, radius], got {d.shape}")
    if d.shape[0] not in (1, n):
        raise ValueError(f"per-ray discs must be ({n}, P, 3), got {d.shape}")
    _warm_up()
    out = np.empty(n)
    _disc_walk(np.ascontiguousarray(org[:, 0]), np.ascontiguousarray(org[:, 1]),
               np.cos(ang), np.sin(ang), np.ascontiguousarray(d), float(max_range), out)
    return out


@jit
def _disc_walk(ox, oy, ux, uy, discs, max_range, out):
    """Per ray, the nearest disc it meets: ``t = b - sqrt(b² - c2)`` with
    ``b = c·u``, ``c2 = |c|² - r²`` (``c`` from the origin to the centre), taken when
    ``b² - c2 >= 0`` and ``b > 0``; 0 when it starts inside (``c2 <= 0``); inf past
    ``max_range``. The float operations of the numpy expression this replaced."""
    shared = discs.shape[0] == 1
    for k in range(ox.shape[0]):
        row = 0 if shared else k
        best = math.inf
        for p in range(discs.shape[1]):
            cx = discs[row, p, 0] - ox[k]
            cy = discs[row, p, 1] - oy[k]
            r = discs[row, p, 2]
            b = cx * ux[k] + cy * uy[k]
            c2 = cx * cx + cy * cy - r * r
            disc = b * b - c2
            t = math.inf
            if c2 <= 0.0:
                t = 0.0
            elif disc >= 0.0 and b > 0.0:
                t = b - math.sqrt(disc)
            if t < best:
                best = t
        out[k] = best if best <= max_range else math.inf


class WorldCaster:
    """Rays through a :class:`~hardware.sim.world.World` at given times: its map, its
    static and timed obstacles, and its people where they are at each ray's time.

    One :class:`RayCaster` is built (and cached) per set of timed obstacles present.
    """

    def __init__(self, world: Any) -> None:
        self.world = world
        self._casters: dict[int, RayCaster] = {}

    @classmethod
    def of(cls, world: Any) -> WorldCaster:
        """The caster of ``world``, made once and kept with the world."""
        caster = world._cache.get("world_caster")
        if caster is None:
            caster = world._cache["world_caster"] = cls(world)
        return caster

    def caster(self, key: int = 0) -> RayCaster:
        """The caster for the timed obstacles in bit mask ``key``."""
        key = int(key)
        if key not in self._casters:
            grid = self.world.grid
            blocked = self.world.blocked_for_key(key)
            self._casters[key] = RayCaster(blocked, grid.resolution, grid.origin)
        return self._casters[key]

    def cast(
        self,
        origins: ArrayLike,
        angles: ArrayLike,
        max_range: float,
        t: ArrayLike = 0.0,
        people: bool = True,
    ) -> NDArray[np.float64]:
        """Ranges (N,) from ``origins`` at map ``angles``, each ray at its time ``t``
        (scalar or (N,)); ``inf`` where nothing is met within ``max_range``."""
        ang = np.asarray(angles, dtype=float).reshape(-1)
        n = len(ang)
        org = np.broadcast_to(np.asarray(origins, dtype=float), (n, 2))
        times = np.broadcast_to(np.asarray(t, dtype=float), (n,))
        out = np.empty(n)
        if n == 0:
            return out
        keys = self.world.active_key(times)
        if not self.world.timed_obstacles or (keys == keys[0]).all():
            out = self.caster(int(keys[0]))._cast_grid(org, ang, float(max_range))  # one set
        else:
            for key in np.unique(keys):
                sel = keys == key
                out[sel] = self.caster(int(key))._cast_grid(org[sel], ang[sel], float(max_range))
        if people and self.world.people:
            if np.all(times == times[0]):
                discs = self.world.people_at(float(times[0]))
            else:
                discs = self.world.people_at(times)
            out = np.minimum(out, ray_disc_ranges(org, ang, discs, float(max_range)))
        return out


def raycast(
    target: Any,
    origin: ArrayLike,
    angles: ArrayLike,
    max_range: float = 12.0,
    people: ArrayLike | None = None,
    *,
    t: ArrayLike = 0.0,
    resolution: float | None = None,
    map_origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """Ranges (N,) of rays from ``origin`` ((2,) or (N, 2)) at map ``angles`` (N,).

    ``target`` is a prepared :class:`RayCaster` or :class:`WorldCaster`, a
    :class:`~hardware.sim.world.World` (at time ``t``, with its people unless
    ``people`` is given), an :class:`~nav_stack.maps.OccupancyGrid`, or an (H, W)
    bool array of blocked cells (then ``resolution`` and ``map_origin`` place it).
    ``people`` (P, 3) ``[x, y, radius]`` discs. ``inf`` where nothing is within
    ``max_range``. Preparing a caster costs a distance transform: reuse one.
    """
    from navexec.hardware.sim.world import World

    if isinstance(target, World):
        target = WorldCaster.of(target)
    if isinstance(target, WorldCaster):
        ranges = target.cast(origin, angles, max_range, t, people=people is None)
        if people is not None and np.asarray(people).size:
            ranges = np.minimum(ranges, ray_disc_ranges(origin, angles, people, max_range))
        return ranges
    if isinstance(target, OccupancyGrid):
        target = RayCaster.from_grid(target)
    elif not isinstance(target, RayCaster):
        if resolution is None:
            raise ValueError("raycast: a bare bool array needs resolution=")
        target = RayCaster(target, resolution, map_origin)
    return target.cast(origin, angles, max_range, people)
