"""One 2-D laser scan: the type every module that reads the lidar uses.

A :class:`LaserScan` is a fan of rays from one origin in frame ``frame_id``: ray ``i``
leaves the origin at angle ``angles[i]`` (REP-103, counter-clockwise positive, in
[-pi, pi)) and hit something ``ranges[i]`` metres away. ``NaN`` means no return; a
range outside ``[range_min, range_max]`` is not a return either (:attr:`valid`).
The rays are kept sorted by angle: the constructor sorts them (angles, ranges and
intensities together) when they are not.

Seen as a point cloud, the valid returns are
``p_i = origin + r_i (cos a_i, sin a_i)`` (:meth:`LaserScan.points`). A scan moves to
another frame in two ways:

* :meth:`LaserScan.points_in` ``(pose)`` gives the points in the frame ``pose`` is
  expressed in (``pose`` = ``target_T_frame``), as an ``(M, 2)`` array;
* :meth:`LaserScan.transformed` ``(pose, frame_id)`` gives a new scan in that frame:
  the angles turn by ``pose.theta`` and the origin moves to where the sensor sits in
  the new frame; the ranges stay the same. So
  ``scan.transformed(pose, f).points() == scan.points_in(pose)``, and the scan is
  still a fan of rays (ray casting and clearing still work on it).

:meth:`LaserScan.to_base_link` ``(mount)`` is ``points_in`` with the sensor mount
``base_link_T_lidar_frame``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.geometry import Pose2D, wrap_angle
from navexec.nav_stack.planner.search import jit

LIDAR_FRAME = "lidar_frame"


@jit
def _median_kernel(stack: NDArray[np.float64], range_min: float, range_max: float, window: int,
                   min_valid: int, gate: float, out: NDArray[np.float64]) -> None:
    """:meth:`LaserScan.median_filtered` in one pass. ``stack`` (K, N): row 0 the scan's
    own ranges, the rest other scans' returns on the same rays (NaN: none). Per ray,
    the valid ranges of its window (rays ``i - window // 2`` onward, wrapping round)
    in every row within ``gate`` of the ray's own, sorted by insertion, then the
    middle one or the mean of the middle two, as numpy's median takes them."""
    rows, n = stack.shape
    half = window // 2
    buf = np.empty(window * rows)
    for i in range(n):
        r = stack[0, i]
        if not (np.isfinite(r) and r >= range_min and r <= range_max):
            out[i] = r
            continue
        count = 0
        for row in range(rows):
            for k in range(window):
                j = i - half + k
                if j < 0:
                    j += n
                elif j >= n:
                    j -= n
                v = stack[row, j]
                if not (np.isfinite(v) and v >= range_min and v <= range_max):
                    continue
                if abs(v - r) > gate:
                    continue
                m = count
                while m > 0 and buf[m - 1] > v:
                    buf[m] = buf[m - 1]
                    m -= 1
                buf[m] = v
                count += 1
        if count < min_valid:
            out[i] = r
            continue
        out[i] = (buf[(count - 1) // 2] + buf[count // 2]) / 2.0


@jit
def _points_kernel(ranges: NDArray[np.float64], cos_a: NDArray[np.float64],
                   sin_a: NDArray[np.float64], range_min: float, range_max: float, ox: float,
                   oy: float, moved: bool, tx: float, ty: float, c: float,
                   s: float) -> NDArray[np.float64]:
    """(M, 2) valid returns ``origin + r (cos a, sin a)`` (``cos_a``, ``sin_a``: numpy's,
    per ray), then with ``moved`` put through the pose ``(tx, ty)``, ``(c, s)`` as
    :meth:`Pose2D.transform_points` computes it (same operations, same order)."""
    n = ranges.size
    m = 0
    for i in range(n):
        r = ranges[i]
        m += np.isfinite(r) and r >= range_min and r <= range_max
    out = np.empty((m, 2))
    k = 0
    for i in range(n):
        r = ranges[i]
        if not (np.isfinite(r) and r >= range_min and r <= range_max):
            continue
        px = ox + r * cos_a[i]
        py = oy + r * sin_a[i]
        if moved:
            out[k, 0] = tx + c * px - s * py
            out[k, 1] = ty + s * px + c * py
        else:
            out[k, 0] = px
            out[k, 1] = py
        k += 1
    return out


@jit
def _rays_kernel(p: NDArray[np.float64], angles: NDArray[np.float64], ox: float, oy: float,
                 tol: float, out: NDArray[np.float64]) -> None:
    """:meth:`LaserScan.rays_of` in one pass: per point its bearing and range from the
    origin, the nearer of the two rays round the bearing (by binary search in the
    sorted angles, wrapping round), kept within ``tol`` of it, the nearest range per
    ray."""
    n = angles.size
    two_pi = 2.0 * np.pi
    for m in range(p.shape[0]):
        dx, dy = p[m, 0] - ox, p[m, 1] - oy
        r = np.hypot(dx, dy)
        if not np.isfinite(r):
            continue
        b = np.arctan2(dy, dx)
        hi = np.searchsorted(angles, b)
        best, ray = np.inf, -1
        for j in (hi - 1, hi):
            j = j % n
            d = abs(angles[j] - b) % two_pi
            d = min(d, two_pi - d)
            if d < best:
                best, ray = d, j
        if best <= tol and not r >= out[ray]:
            out[ray] = r


def surface_gate(range_noise: float) -> float:
    """The range gap (m) between two neighbouring returns beyond which they are not one
    surface, for :meth:`LaserScan.median_filtered`: three standard deviations of the
    difference of two returns that each carry the lidar's range error ``range_noise``
    (σ, m), ``3·√2·σ``."""
    if not (math.isfinite(range_noise) and range_noise >= 0.0):
        raise ValueError(f"range_noise: must be a number >= 0 (m), got {range_noise}")
    return 3.0 * math.sqrt(2.0) * float(range_noise)


def warm_up() -> None:
    """Compile (or load from numba's cache) the scan's kernels ahead of use."""
    r = np.array([1.0, np.nan, 2.0, 1.5, 3.0, 2.5])
    _median_kernel(r[None, :], 0.02, 12.0, 5, 3, 0.2, np.empty(6))
    _median_kernel(np.stack([r, r]), 0.02, 12.0, 5, 3, 0.2, np.empty(6))
    _rays_kernel(np.zeros((1, 2)) + 1.0, np.array([0.0, 1.0]), 0.0, 0.0, 0.5, np.empty(2))
    for moved in (False, True):
        _points_kernel(r, r, r, 0.02, 12.0, 0.0, 0.0, moved, 0.0, 0.0, 1.0, 0.0)


def _frozen_array(values: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.array(values, dtype=float)  # always a copy: the caller keeps its own array
    if arr.ndim != 1:
        raise ValueError(f"LaserScan.{name} must be one-dimensional, got shape {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class LaserScan:
    """One revolution of a 2-D lidar, as rays from ``origin`` in ``frame_id``.

    ``stamp`` is seconds on the robot's :class:`~nav_stack.clock.Clock`; ``angles``
    (N,) radians; ``ranges`` (N,) metres, NaN = no return; ``intensities`` (N,) in
    the sensor's own units (None gives zeros). The arrays are copied and read-only.
    """

    stamp: float
    angles: NDArray[np.float64]
    ranges: NDArray[np.float64]
    intensities: NDArray[np.float64] | None = None
    frame_id: str = LIDAR_FRAME
    range_min: float = 0.02
    range_max: float = 12.0
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        angles = _frozen_array(self.angles, "angles")
        ranges = _frozen_array(self.ranges, "ranges")
        if self.intensities is None:
            intensities = np.zeros_like(ranges)
        else:
            intensities = _frozen_array(self.intensities, "intensities")
        if not (len(angles) == len(ranges) == len(intensities)):
            raise ValueError(
                f"LaserScan: angles, ranges and intensities differ in length "
                f"({len(angles)}, {len(ranges)}, {len(intensities)})"
            )
        if not np.all(np.isfinite(angles)):
            raise ValueError("LaserScan: every angle must be finite (NaN marks a range only)")
        if not (0.0 <= self.range_min < self.range_max):
            raise ValueError(
                f"LaserScan: need 0 <= range_min < range_max, got "
                f"{self.range_min} and {self.range_max}"
            )
        if len(angles) > 1 and np.any(angles[1:] < angles[:-1]):
            order = np.argsort(angles, kind="stable")
            angles, ranges, intensities = angles[order], ranges[order], intensities[order]
        for arr in (angles, ranges, intensities):
            arr.flags.writeable = False
        ox, oy = (float(v) for v in self.origin)
        object.__setattr__(self, "angles", angles)
        object.__setattr__(self, "ranges", ranges)
        object.__setattr__(self, "intensities", intensities)
        object.__setattr__(self, "stamp", float(self.stamp))
        object.__setattr__(self, "range_min", float(self.range_min))
        object.__setattr__(self, "range_max", float(self.range_max))
        object.__setattr__(self, "origin", (ox, oy))

    # -- views --------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.ranges)

    @property
    def valid(self) -> NDArray[np.bool_]:
        """(N,) True where the ray has a return within ``[range_min, range_max]``."""
        r = self.ranges
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max)

    @property
    def n_valid(self) -> int:
        """How many rays have a return."""
        return int(np.count_nonzero(self.valid))

    def points(self) -> NDArray[np.float64]:
        """(M, 2) positions of the valid returns in ``frame_id``, in angle order."""
        cos_a, sin_a = self._unit()
        ox, oy = self.origin
        return _points_kernel(self.ranges, cos_a, sin_a, self.range_min, self.range_max,
                              ox, oy, False, 0.0, 0.0, 1.0, 0.0)

    def points_in(self, pose: Pose2D) -> NDArray[np.float64]:
        """(M, 2) valid returns in the frame ``pose`` lives in (``pose`` = target_T_frame)."""
        cos_a, sin_a = self._unit()
        ox, oy = self.origin
        theta = float(pose.theta)
        # pose.transform_points(self.points()), in one pass: the same products and sums
        return _points_kernel(self.ranges, cos_a, sin_a, self.range_min, self.range_max,
                              ox, oy, True, float(pose.x), float(pose.y), math.cos(theta),
                              math.sin(theta))

    def _unit(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``cos`` and ``sin`` of every angle (numpy's), made once per scan and shared with
        the scans made from it with the same angles (:meth:`median_filtered`)."""
        unit = self.__dict__.get("_cos_sin")
        if unit is None:
            unit = (np.cos(self.angles), np.sin(self.angles))
            for arr in unit:
                arr.flags.writeable = False
            object.__setattr__(self, "_cos_sin", unit)
        return unit

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without the cached ``cos`` / ``sin`` (made again when needed)."""
        state = dict(self.__dict__)
        state.pop("_cos_sin", None)
        return state

    def to_base_link(self, mount: Pose2D) -> NDArray[np.float64]:
        """(M, 2) valid returns in ``base_link``; ``mount`` = base_link_T_lidar_frame."""
        return self.points_in(mount)

    def transformed(self, pose: Pose2D, frame_id: str) -> LaserScan:
        """The same rays expressed in ``frame_id`` (``pose`` = frame_id_T_self.frame_id).

        Angles turn by ``pose.theta`` (wrapped, re-sorted), the origin moves to
        ``pose * origin``, ranges and intensities are unchanged.
        """
        ox, oy = pose.transform_points(np.array(self.origin))
        return dataclasses.replace(
            self,
            angles=wrap_angle(self.angles + pose.theta),
            frame_id=frame_id,
            origin=(float(ox), float(oy)),
        )

    def masked(self, keep: ArrayLike) -> LaserScan:
        """A copy with ``NaN`` ranges where ``keep`` (N,) is False (a filter's output)."""
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != self.ranges.shape:
            raise ValueError(f"LaserScan.masked: mask shape {keep.shape} != {self.ranges.shape}")
        return dataclasses.replace(self, ranges=np.where(keep, self.ranges, np.nan))

    def median_filtered(self, window: int = 5, min_valid: int = 3,
                        gate: float = math.inf,
                        history: Sequence[ArrayLike] = ()) -> LaserScan:
        """A copy with each valid range replaced by the median of the valid ranges of
        the ``window`` rays around it (in angle order, wrapping round a full turn; an
        even window has one ray more before the ray than after it) that lie within
        ``gate`` (m) of its own; with ``history``, other scans' returns on this scan's
        rays (each (N,), NaN where none: :meth:`rays_of`), theirs in the same window
        too.

        Against range noise on surfaces several rays wide (walls, people): a median of
        five cuts a Gaussian error's σ to about 0.54 σ, and of five rays in each of
        three scans to about 0.32 σ. Without a gate it drops lone outliers, but an
        object's outermost ray or two each side take the range behind it, and with
        noise the edge ray takes the largest of its three neighbours on the object: a
        door jamb's corner reads centimetres farther than it is, where a turning tail
        meets it. With a gate wider than the noise spreads two returns from one surface
        (three standard deviations of their difference, ``3·√2·σ``), a ray is the
        median of its own surface only, so an edge keeps its place; a return with no
        neighbour within the gate is alone on its surface and keeps its range. Rays
        with fewer than ``min_valid`` such neighbours (themselves included) keep theirs.
        """
        n = len(self)
        if window < 2 or n < window:
            return self
        if not gate >= 0.0:
            raise ValueError(f"median_filtered: gate must be >= 0 (m), got {gate}")
        rows = [self.ranges]
        for k, h in enumerate(history):
            h = np.asarray(h, dtype=float)
            if h.shape != (n,):
                raise ValueError(f"median_filtered: history[{k}] has shape {h.shape}, "
                                 f"the scan has {n} rays")
            rows.append(h)
        out = np.empty(n)
        _median_kernel(np.ascontiguousarray(np.stack(rows)), float(self.range_min),
                       float(self.range_max), int(window), int(min_valid), float(gate), out)
        out.flags.writeable = False
        return self._with_ranges(out)

    def rays_of(self, points: ArrayLike) -> NDArray[np.float64]:
        """(N,) the points ``(M, 2)`` (in ``frame_id``) as returns on this scan's rays:
        each point goes to the ray nearest its bearing from the origin, if within half
        the scan's mean ray spacing of it, and a ray keeps the nearest of its points
        (what it would see first); NaN for a ray without one. For another scan's points
        moved to this one's frame, so that its returns join this scan's median
        (:meth:`median_filtered`'s ``history``)."""
        n = len(self)
        out = np.full(n, np.nan)
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        if n < 2 or len(p) == 0:
            return out
        spacing = (float(self.angles[-1]) - float(self.angles[0])) / (n - 1)
        _rays_kernel(np.ascontiguousarray(p), self.angles, self.origin[0], self.origin[1],
                     0.5 * spacing, out)
        return out

    def _with_ranges(self, ranges: NDArray[np.float64]) -> LaserScan:
        """This scan with ``ranges`` (read-only, same length) in place of its own, made
        without the constructor's copies and checks: the angles and intensities are
        already checked, sorted and read-only, so the two scans share them."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        object.__setattr__(new, "ranges", ranges)
        return new

    def replace(self, **changes: Any) -> LaserScan:
        """``dataclasses.replace`` (the arrays are checked and copied again)."""
        return dataclasses.replace(self, **changes)

    def summary(self) -> dict[str, Any]:
        """Counts and range extremes, JSON-ready (None when nothing returned)."""
        r = self.ranges[self.valid]
        return {
            "stamp": self.stamp,
            "frame_id": self.frame_id,
            "points": len(self),
            "valid": len(r),
            "min_range": float(r.min()) if len(r) else None,
            "max_range": float(r.max()) if len(r) else None,
        }

    def __repr__(self) -> str:
        return (
            f"LaserScan(stamp={self.stamp:.3f}, frame_id={self.frame_id!r}, "
            f"points={len(self)}, valid={self.n_valid}, origin={self.origin})"
        )
