"""Whether the map leaves the robot any way between two poses: a certain "no".

A plan search that finds no path (or none the body fits on) proves little: the
search is discretised and the body's fit is checked at a few headings. What can be
proved is a necessary condition. Let ``D`` be the largest disc inside the footprint
(centre ``c`` in ``base_link``, radius ``ρ``). Wherever the body goes, ``D`` goes with
it, inside it, so ``D`` never overlaps anything the body does not. Driving from pose
``a`` to pose ``b`` therefore moves the disc's centre, without a break, from
``a·c`` to ``b·c`` through the free space shrunk by ``ρ``. When those two points lie
in different connected parts of that shrunk space, no motion of the body whatever can
get from ``a`` to ``b``: a door narrower than ``2ρ`` (the robot's width, for a
rectangular one) closes what lies behind it.

The shrunk space is taken from the distances between cell centres
(``distance_transform_edt``), with ``ρ`` lowered by ``(√2 − 1)·res/2``. For a point
``p`` of the disc centre's true way, in cell ``c``, every blocked cell's centre ``q``
is at least ``ρ + res/2`` from ``p`` (a square's nearest point is at most ``|p − q| −
res/2`` away), and ``c``'s centre is within ``res/√2`` of ``p``, so ``c``'s centre is
at least ``ρ − (√2 − 1)·res/2`` from every blocked centre: every cell the true way
passes is kept, and consecutive ones touch. Discretisation can only join parts, never
split them: the answer "disconnected" is never wrong for this map, "connected" is
only a maybe. A disc that does not fit at ``a`` or ``b`` at all (the
robot touching something, or a goal in a wall) gives no answer (``None``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, Costmap2D
from navexec.nav_stack.footprint import as_polygon, polygon_contains, signed_distance
from navexec.nav_stack.geometry import Pose2D

#: Spacing of the points the largest inscribed disc is searched on (m).
DISC_SEARCH_STEP = 0.005


def largest_inscribed_disc(footprint: ArrayLike) -> tuple[NDArray[np.float64], float]:
    """Centre (``base_link``) and radius of the largest disc inside the footprint,
    to within :data:`DISC_SEARCH_STEP` (from below)."""
    fp = as_polygon(footprint)
    lo, hi = fp.min(axis=0), fp.max(axis=0)
    xs = np.arange(lo[0], hi[0] + DISC_SEARCH_STEP, DISC_SEARCH_STEP)
    ys = np.arange(lo[1], hi[1] + DISC_SEARCH_STEP, DISC_SEARCH_STEP)
    pts = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    pts = pts[polygon_contains(fp, pts)]
    if not len(pts):
        return fp.mean(axis=0), 0.0
    depth = -signed_distance(fp, pts)  # positive inside
    i = int(np.argmax(depth))
    return pts[i], float(max(depth[i], 0.0))


class DiscReach:
    """The connected parts of ``costmap``'s free space that the robot's largest
    inscribed disc can move through (``LETHAL_OBSTACLE`` cells block; unknown ones do
    not, so the answer stays a certain one)."""

    def __init__(self, costmap: Costmap2D, footprint: ArrayLike) -> None:
        self.costmap = costmap
        self.centre, self.radius = largest_inscribed_disc(footprint)
        res = costmap.resolution
        blocked = np.asarray(costmap.data) == LETHAL_OBSTACLE  # unknown (255) does not block
        room = ndimage.distance_transform_edt(~blocked) * res  # centre to blocked centre
        free = room >= max(self.radius - (np.sqrt(2.0) - 1.0) * res / 2.0, 0.0)
        self.labels, self.parts = ndimage.label(free, structure=np.ones((3, 3), bool))

    def part(self, pose: Pose2D) -> int:
        """The part the disc is in at ``pose`` (0: it does not fit there, or off the map)."""
        xy = pose.transform_points(self.centre[None, :])[0]
        c = self.costmap.world_to_cell(xy)
        if not bool(self.costmap.in_bounds(c)):
            return 0
        return int(self.labels[int(c[1]), int(c[0])])

    def connected(self, a: Pose2D, b: Pose2D) -> bool | None:
        """False when no motion of the body can take it from ``a`` to ``b`` on this map;
        True when the disc can (the body may or may not); None when the disc does not
        fit at one of them."""
        pa, pb = self.part(a), self.part(b)
        if pa == 0 or pb == 0:
            return None
        return pa == pb
