"""Approach poses: line the long body up before a tight passage.

The reference robot turns about an axle near its front and its body trails 0.75 m
behind, like a trailer. It follows a grid path with the axle, so where the path bends
into a passage barely wider than the body, the rear is still swinging when it reaches
the mouth and wedges against the side. An approach pose stands on the passage's axis,
some way before its mouth and facing into it: stopping there and turning first, the
robot drives in straight.

A path point is *tight* where its clearance (distance to the nearest lethal cell) is
below ``tight``; a *passage* is a run of tight points at least ``min_run`` long. The
axis is the direction of the path over its first ``axis_length`` inside. The pose is
checked with the footprint, together with the straight way from it to the mouth.

Once lined up, the robot drives the passage on its axis (:func:`follow_axis`, a
line-following law on the axle: ``ω = −v·(k_e·e + k_ψ·ψ)`` for a lateral error ``e``
and heading error ``ψ``, so that along the distance ``s`` driven
``e'' + k_ψ·e' + k_e·e = 0``, critically damped for ``k_ψ² = 4·k_e``) until its
tail is out of the straight part, ``length`` metres along the axis from the approach
pose: the body trails the axle like a trailer and settles onto the line, where a
sampling controller's four-second arcs swing the rear into the side.

:func:`find_pivot` does the same for a tight corner: the approach pose stands where
the path's straight legs meet, facing the way out, which is then driven the same way.

Driving it, :func:`centre_line` takes the line from the walls the lidar sees (the
map → odom estimate may be centimetres off in a passage with centimetres to spare),
and :func:`axis_rollout` gives the poses of the law in closed loop, to be checked
with the footprint before each command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, Costmap2D
from navexec.nav_stack.costmap.layers import lethal_distance_sq
from navexec.nav_stack.footprint import pad
from navexec.nav_stack.geometry import Pose2D, angle_diff
from navexec.nav_stack.kinematics import arc_pose
from navexec.nav_stack.planner.footprint import FootprintRaster, check_path

_RASTERS: dict[tuple[bytes, tuple[int, ...], float], FootprintRaster] = {}

#: find_pivot's default margin (m) round the body for the turn at a corner.
PIVOT_MARGIN = 0.07


def raster_of(footprint: ArrayLike | FootprintRaster, resolution: float) -> FootprintRaster:
    """The footprint's 72-heading raster at ``resolution``, made once per footprint and
    resolution (218 ms each time here: rebuilt on every approach check it was a quarter
    of a second inside a control tick)."""
    if isinstance(footprint, FootprintRaster):
        return footprint
    fp = np.ascontiguousarray(footprint, dtype=float)
    key = (fp.tobytes(), fp.shape, float(resolution))
    raster = _RASTERS.get(key)
    if raster is None:
        if len(_RASTERS) >= 16:  # a few robots and paddings; never grows without bound
            _RASTERS.pop(next(iter(_RASTERS)))
        raster = _RASTERS[key] = FootprintRaster(fp, resolution)
    return raster


def prepare_rasters(footprint: ArrayLike, resolution: float,
                    pivot_margin: float = PIVOT_MARGIN) -> None:
    """Make the rasters :func:`find_approach` and :func:`find_pivot` (with
    ``pivot_margin``) will ask for at ``resolution`` now, so the first passage or
    corner of a mission does not build them inside a control tick (17 ms here)."""
    raster_of(footprint, resolution)
    raster_of(pad(footprint, pivot_margin), resolution)


@dataclass(frozen=True)
class Approach:
    """Where to stand before a passage: ``pose`` faces along its axis; ``entry`` is
    the mouth (the first tight path point), ``index`` its index in the path."""

    pose: Pose2D
    entry: tuple[float, float]
    index: int
    length: float = 0.0  # along the axis from ``pose`` to the straight part's end (m)
    kind: str = "passage"  # or "corner" (find_pivot)

    @property
    def mouth(self) -> float:
        """How far along the axis from ``pose`` the mouth (``entry``) lies (m)."""
        h = self.pose.theta
        return (self.entry[0] - self.pose.x) * math.cos(h) + (
            self.entry[1] - self.pose.y) * math.sin(h)


def clearance(costmap: Costmap2D, points: ArrayLike) -> NDArray[np.float64]:
    """Distance (m) from each point's cell to the nearest lethal cell (inf if none)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    lethal = costmap.data == LETHAL_OBSTACLE
    if not lethal.any():
        return np.full(len(pts), np.inf)
    dist = np.sqrt(lethal_distance_sq(lethal))
    c = costmap.world_to_cell(pts)
    inside = (c[:, 0] >= 0) & (c[:, 0] < costmap.width) & (c[:, 1] >= 0) & (
        c[:, 1] < costmap.height)
    c = np.clip(c, 0, [costmap.width - 1, costmap.height - 1])
    out = dist[c[:, 1], c[:, 0]].astype(float) * costmap.resolution
    return np.where(inside, out, np.inf)


def find_approach(
    path: ArrayLike,
    costmap: Costmap2D,
    footprint: ArrayLike | FootprintRaster,
    *,
    tight: float,
    distances: tuple[float, ...] = (1.0, 0.8, 0.6, 0.4),
    min_run: float = 0.5,
    axis_length: float = 0.5,
    horizon: float = 4.0,
    straight_tolerance: float = 0.05,
) -> Approach | None:
    """The approach pose of the first passage along ``path`` ``(N, 2+)`` that starts
    after the path's first point and within ``horizon`` metres of it; None if there is
    none, or no pose in ``distances`` (m before the mouth) where the body fits with a
    straight way in."""
    pts = np.asarray(path, dtype=float)
    if pts.ndim != 2 or len(pts) < 3:
        return None
    xy = pts[:, :2]
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    narrow = clearance(costmap, xy) < tight
    starts = np.flatnonzero(narrow[1:] & ~narrow[:-1]) + 1
    for i in starts:
        if arc[i] > horizon:
            return None
        end = i + int(np.argmax(~narrow[i:])) if (~narrow[i:]).any() else len(xy) - 1
        if arc[end] - arc[i] < min_run:
            continue
        j = min(int(np.searchsorted(arc, arc[i] + axis_length)), end)
        d = xy[j] - xy[i]
        if not np.any(d):
            continue
        h = math.atan2(d[1], d[0])
        u = np.array([math.cos(h), math.sin(h)])
        rel = xy[i : end + 1] - xy[i]
        off = np.abs(rel[:, 1] * u[0] - rel[:, 0] * u[1]) > straight_tolerance
        k = int(np.argmax(off)) - 1 if off.any() else len(rel) - 1
        straight = float(rel[max(k, 0)] @ u)
        for dist in distances:
            s = np.arange(0.0, dist + 1e-9, costmap.resolution)
            way = xy[i] - (dist - s)[:, None] * u
            poses = np.column_stack([way, np.full(len(way), h)])
            if not check_path(poses, costmap, raster_of(footprint, costmap.resolution),
                              sweep=False):
                p = xy[i] - dist * u
                return Approach(Pose2D(float(p[0]), float(p[1]), h),
                                (float(xy[i, 0]), float(xy[i, 1])), int(i), dist + straight)
        return None
    return None


def find_pivot(
    path: ArrayLike,
    costmap: Costmap2D,
    footprint: ArrayLike | FootprintRaster,
    *,
    near: float,
    turn: float = 0.9,
    tolerance: float = 0.08,
    min_leg: float = 0.3,
    max_bend: float = 0.8,
    out_limit: float = 1.5,
    horizon: float = 4.0,
    margin: float = PIVOT_MARGIN,
) -> Approach | None:
    """The first corner along ``path`` within ``horizon`` m, as an :class:`Approach`
    standing on it facing the way out, where the path turns by more than ``turn``
    rad and rounds it within ``near`` of an obstacle.

    The grid path rounds a corner on a diagonal, which a sampling controller cuts
    further and parks the front against the obstacle. The long robot drives a corner
    as a forklift does: up the incoming line to where it meets the outgoing one, a
    turn in place, and out along it. The path is reduced to straight legs (Douglas–
    Peucker, ``tolerance``); a corner is where a leg of at least ``min_leg`` m meets
    the next one that long after legs shorter than ``max_bend`` (the rounding). None
    if there is no such corner, or it has no room for the body grown by ``margin``
    (the controller's way to the corner is not the straight one checked, the estimate
    is a centimetre or two off and the cells are 5 cm) for the turn in place or the
    straight ways in and out (the way out checked up to ``out_limit`` m).
    """
    pts = np.asarray(path, dtype=float)
    if pts.ndim != 2 or len(pts) < 3:
        return None
    xy = pts[:, :2]
    keep = cv2.approxPolyDP(xy.astype(np.float32).reshape(-1, 1, 2), tolerance, False)
    v = keep.reshape(-1, 2).astype(float)
    if len(v) < 3:
        return None
    seg = np.diff(v, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    head = np.arctan2(seg[:, 1], seg[:, 0])
    start = np.concatenate([[0.0], np.cumsum(length)])
    for k in range(len(seg) - 1):
        if start[k + 1] > horizon:
            return None
        if length[k] < min_leg or abs(float(angle_diff(head[k + 1], head[k]))) < 0.3:
            continue
        j = k + 1
        while j < len(seg) and length[j] < max_bend and j < len(seg) - 1:
            j += 1
        if length[j] < min_leg or abs(float(angle_diff(head[j], head[k]))) < turn:
            continue
        u_in = np.array([math.cos(head[k]), math.sin(head[k])])
        u_out = np.array([math.cos(head[j]), math.sin(head[j])])
        denom = float(u_in[0] * u_out[1] - u_in[1] * u_out[0])
        if abs(denom) < 1e-3:  # legs nearly parallel (a U-turn): no corner where they meet
            return None
        d = v[j] - v[k]
        t = float(d[0] * u_out[1] - d[1] * u_out[0]) / denom
        corner = v[k] + t * u_in
        out_len = min(float((v[j + 1] - corner) @ u_out), out_limit)
        ik, ij = (int(np.argmin(np.hypot(*(xy - v[m]).T))) for m in (k + 1, j))
        if t <= 0 or out_len <= 0 or clearance(costmap, xy[ik : ij + 1]).min() >= near:
            return None
        step = costmap.resolution
        w_in = corner[None] - np.arange(0.0, t + 1e-9, step)[::-1, None] * u_in
        w_out = corner[None] + np.arange(0.0, out_len + 1e-9, step)[:, None] * u_out
        poses = np.vstack([
            np.column_stack([w_in, np.full(len(w_in), head[k])]),
            np.column_stack([w_out, np.full(len(w_out), head[j])]),
        ])
        body = footprint if isinstance(footprint, FootprintRaster) else pad(footprint, margin)
        # the turn in place at the corner too
        if check_path(poses, costmap, raster_of(body, costmap.resolution)):
            return None
        return Approach(Pose2D(float(corner[0]), float(corner[1]), float(head[j])),
                        (float(corner[0]), float(corner[1])), ik, out_len, "corner")
    return None


def lined_up(pose: Pose2D, approach: Approach, *, lateral: float = 0.03,
             heading: float = 0.05) -> bool:
    """Whether ``pose`` is already on the passage's axis, before its mouth and facing
    into it (within ``lateral`` m and ``heading`` rad): no need to stop and turn."""
    along, across, psi = axis_offsets(pose, approach)
    return along <= approach.mouth and abs(across) <= lateral and abs(psi) <= heading


def axis_offsets(pose: Pose2D, approach: Approach) -> tuple[float, float, float]:
    """``pose`` against the passage's axis: how far along it from the approach pose,
    how far to its left (m), and the heading error (rad)."""
    h = approach.pose.theta
    dx, dy = pose.x - approach.pose.x, pose.y - approach.pose.y
    along = dx * math.cos(h) + dy * math.sin(h)
    across = -dx * math.sin(h) + dy * math.cos(h)
    return along, across, float(angle_diff(pose.theta, h))


def follow_axis(pose: Pose2D, approach: Approach, speed: float, *, k_across: float = 44.0,
                k_heading: float = 13.3, max_turn: float = 0.2) -> tuple[float, float]:
    """``(v, ω)`` that keep the axle on the axis at ``speed`` (the law in the module
    docstring; the gains here, per m² and per m, settle an error within 3 % in
    0.6 m driven, without overshoot)."""
    _, e, psi = axis_offsets(pose, approach)
    w = -speed * (k_across * e + k_heading * psi)
    return speed, float(np.clip(w, -max_turn, max_turn))


def axis_rollout(pose: Pose2D, approach: Approach, speed: float, horizon: float,
                 dt: float = 0.1) -> NDArray[np.float64]:
    """The poses ``(N, 3)`` at ``dt``, ``2·dt`` … ``horizon`` s of :func:`follow_axis`
    driven in closed loop from ``pose`` (each step an exact arc). This, not the first
    command held as a constant arc, is what to check with the footprint: the law
    turns only until the heading is right, so a held turn overstates the tail's swing."""
    steps = max(1, round(horizon / dt))
    out = np.empty((steps, 3))
    p = pose
    for i in range(steps):  # a short horizon: 15 steps, each depends on the last
        v, w = follow_axis(p, approach, speed)
        out[i] = arc_pose(v, w, dt, (p.x, p.y, p.theta))
        p = Pose2D(*out[i])
    return out


def centre_line(costmap: Costmap2D, pose: Pose2D, heading: float, *, behind: float = 0.85,
                ahead: float = 1.2, max_half_width: float = 0.9, min_span: float = 0.4,
                max_angle: float = 0.15) -> Approach | None:
    """The passage's centre line as the sensors see it, in the costmap's frame.

    Inside a passage the walls are the truth: a map → odom estimate a few centimetres
    or degrees off (after a turn with wheel-base error, say) would have the body follow
    an axis that is not the passage's. Here the lethal cells of ``costmap`` from
    ``behind`` m behind to ``ahead`` m ahead of ``pose``, across the expected axis
    direction ``heading``, give each wall's inner face (the nearest cell per slice of
    one cell along), a straight line is fitted to each (least squares), and the line
    half way between is returned as an :class:`Approach` standing beside ``pose``
    (kind ``"measured"``). None unless both walls are seen over ``min_span`` m, within
    ``max_half_width`` of the robot, and nearly parallel to ``heading`` (a person, an
    open side, a flared mouth: then the map's axis is all there is)."""
    # Only the cells within reach of the slab can be in it: search that window alone
    # (the same cells, in the same order, as a search of the whole grid).
    res = costmap.resolution
    reach = math.hypot(max(behind, ahead), max_half_width) + 2.0 * res
    ox, oy = costmap.origin[0], costmap.origin[1]
    c0, c1 = (min(max(math.floor((v - ox) / res), 0), costmap.width)
              for v in (pose.x - reach, pose.x + reach + res))
    r0, r1 = (min(max(math.floor((v - oy) / res), 0), costmap.height)
              for v in (pose.y - reach, pose.y + reach + res))
    cells = np.argwhere(costmap.data[r0:r1, c0:c1] == LETHAL_OBSTACLE)[:, ::-1]
    if len(cells) == 0:
        return None
    cells += (c0, r0)
    frame = Pose2D(pose.x, pose.y, heading)
    along, across = frame.inverse().transform_points(costmap.cell_to_world(cells)).T
    near = (along >= -behind) & (along <= ahead) & (np.abs(across) <= max_half_width)
    along, across = along[near], across[near]
    lines = []
    for side in (1.0, -1.0):  # the left wall, then the right
        mine = side * across > 0
        a, d = along[mine], side * across[mine]
        if len(a) == 0:
            return None
        slot = np.floor((a + behind) / res).astype(int)
        inner = np.full(slot.max() + 1, np.inf)
        np.minimum.at(inner, slot, d)  # the wall's inner face in each slice
        ok = np.isfinite(inner)
        if ok.sum() * res < min_span:
            return None
        a_s = (np.nonzero(ok)[0] + 0.5) * res - behind
        slope, offset = np.polyfit(a_s, side * inner[ok], 1)
        lines.append((offset, slope))
    (off_l, sl_l), (off_r, sl_r) = lines
    if abs(math.atan(sl_l - sl_r)) > max_angle:  # the walls are not parallel
        return None
    slope = 0.5 * (sl_l + sl_r)
    if abs(math.atan(slope)) > max_angle:
        return None
    mid = 0.5 * (off_l + off_r)  # the centre line crosses along = 0 this far left
    x, y = (float(v) for v in frame.transform_points([0.0, mid]))
    return Approach(Pose2D(x, y, heading + math.atan(slope)), (x, y), -1, kind="measured")
