"""Getting out of the way of someone who will not go round the robot.

In a hallway two people facing each other do not both wait: one steps to the side.
A person who walks their line (a firm person, a trolley pushed straight) and finds
the robot on it stops in front of it, and a robot that only waits for the way to
clear waits with them. This module sees who is walking and where a robot can stand
off their line.

:class:`WayTrack` follows the clusters of unmapped scan points from scan to scan; a
:class:`Walker` is one whose points move (a box seen from a moving robot only seems
to). Its lane is where it will be if it walks on; :meth:`WayTrack.oncoming` is the
walker coming head on whose lane reaches the body.

:func:`aside_spots` scores candidate poses, on a grid within ``reach`` of base_link at
the robot's heading or along the walker's line either way, by the body's room beside
that line (the least lateral distance of the footprint's corners from it, all on one
side; 0 when the line crosses the body), capped at ``room`` (more is not needed),
less ``travel_cost`` per metre from where the robot stands and a little for the cost
map's cost there (away from walls). A spot must be free on the cost map, keep ``gap``
from every point in the way and lie on the robot's side of the line; only spots with
at least ``gap`` more room than the robot has now are worth the drive.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.footprint import signed_distance

#: ``costs(poses (K, 3)) -> (K,)``: the footprint's cost at each pose, negative in collision.
CostFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]


def room_beside(poses: ArrayLike, footprint: ArrayLike, origin: ArrayLike,
                u: ArrayLike) -> NDArray[np.float64]:
    """Per pose (K, 3): the body's least lateral distance from the line through
    ``origin`` along the unit vector ``u`` (m), positive on its left, negative on its
    right, 0 where the line crosses the body."""
    p = np.atleast_2d(np.asarray(poses, dtype=float))
    fp = np.asarray(footprint, dtype=float)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    x = p[:, None, 0] + c[:, None] * fp[None, :, 0] - s[:, None] * fp[None, :, 1]
    y = p[:, None, 1] + s[:, None] * fp[None, :, 0] + c[:, None] * fp[None, :, 1]
    o, d = np.asarray(origin, dtype=float), np.asarray(u, dtype=float)
    lat = d[0] * (y - o[1]) - d[1] * (x - o[0])  # (K, N), signed
    left, right = (lat > 0).all(axis=1), (lat < 0).all(axis=1)
    return np.where(left, lat.min(axis=1), np.where(right, lat.max(axis=1), 0.0))


@dataclass
class Walker:
    """One track of :class:`WayTrack` (map frame)."""

    seen: list[tuple[float, NDArray[np.float64]]]  # (time, centroid) over the span
    points: NDArray[np.float64]  # the last scan's points of it
    before: list[tuple[float, NDArray[np.float64]]]  # (time, points) over the span
    velocity: NDArray[np.float64]  # m/s over the span (zero until it spans half of it)
    heading: NDArray[np.float64] | None = None  # the way it last walked

    @property
    def where(self) -> NDArray[np.float64]:
        """The last centroid."""
        return self.seen[-1][1]

    def lane(self, horizon: float, step: float = 0.1) -> NDArray[np.float64]:
        """Its last points moved along its velocity every ``step`` m over the next
        ``horizon`` s (M, 2; none while it stands)."""
        speed = float(np.hypot(*self.velocity))
        n = int(speed * horizon / step)
        if n < 1:
            return np.empty((0, 2))
        shifts = np.arange(1, n + 1) * step
        d = self.velocity / speed
        return (self.points[None, :, :] + shifts[:, None, None] * d).reshape(-1, 2)


class WayTrack:
    """Who is walking near the robot, and where to: tracks of the unmapped scan points.

    Each scan's unmapped points within ``near`` (m) of the body are split into clusters
    where neighbours in scan order are more than ``split`` m apart; each cluster's
    centroid joins the track whose last centroid is nearest, within ``jump`` m (else it
    starts one); a track not seen for ``span`` s is dropped. A track's velocity is its
    centroid's displacement over the last ``span`` s, once it spans half of that; one
    faster than ``min_speed`` m/s is someone walking (a box the map does not have seems
    to creep only as the robot sees more of it). Their line runs along the way they
    last walked (so a person who has stopped keeps it).
    """

    def __init__(self, span: float = 2.0, split: float = 0.3, jump: float = 0.5,
                 min_speed: float = 0.2, near: float = 4.0) -> None:
        self.span, self.split, self.jump = span, split, jump
        self.min_speed, self.near = min_speed, near
        self.tracks: list[Walker] = []

    def add(self, now: float, points: ArrayLike, body_gap: ArrayLike) -> None:
        """One scan's unmapped points (M, 2; in scan order) and their distances from
        the body (M,)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        gap = np.asarray(body_gap, dtype=float).reshape(-1)
        pts = pts[gap <= self.near]
        self.tracks = [t for t in self.tracks if t.seen[-1][0] >= now - self.span]
        if not len(pts):
            return
        cut = np.flatnonzero(np.hypot(*np.diff(pts, axis=0).T) > self.split) + 1
        clusters = np.split(pts, cut)
        cents = np.array([c.mean(axis=0) for c in clusters])
        free = list(range(len(self.tracks)))
        for k in np.argsort([c.shape[0] for c in clusters])[::-1]:  # big clusters first
            c = cents[k]
            best = min(free, key=lambda i: np.hypot(*(self.tracks[i].where - c)), default=None)
            if best is None or np.hypot(*(self.tracks[best].where - c)) > self.jump:
                self.tracks.append(Walker([(now, c)], clusters[k], [(now, clusters[k])],
                                          np.zeros(2)))
                continue
            free.remove(best)
            self._update(self.tracks[best], now, c, clusters[k])

    def _update(self, t: Walker, now: float, c: NDArray[np.float64],
                points: NDArray[np.float64]) -> None:
        t.seen.append((now, c))
        t.before.append((now, points))
        t.points = points
        while t.seen[0][0] < now - self.span:
            t.seen.pop(0)
            t.before.pop(0)
        t0, c0 = t.seen[0]
        if now - t0 < 0.5 * self.span:
            return
        t.velocity = (c - c0) / (now - t0)
        # a box's centroid creeps as more of it comes into view, but its points stay
        # where they were: the points' own move (each to the nearest of those seen
        # then) bounds the speed
        old = t.before[0][1]
        d = np.hypot(points[:, None, 0] - old[None, :, 0], points[:, None, 1] - old[None, :, 1])
        moved = min(float(np.median(d.min(axis=1))), float(np.median(d.min(axis=0))))
        if moved / (now - t0) < self.min_speed:
            t.velocity = np.zeros(2)
        speed = float(np.hypot(*t.velocity))
        if speed >= self.min_speed:
            t.heading = t.velocity / speed

    def walking(self) -> list[Walker]:
        """The tracks of those walking now."""
        return [t for t in self.tracks if np.hypot(*t.velocity) >= self.min_speed]

    def lane(self, horizon: float, step: float = 0.1) -> NDArray[np.float64]:
        """Where those walking will be (M, 2) over the next ``horizon`` s walking on
        as they came (:meth:`Walker.lane`)."""
        out = [t.lane(horizon, step) for t in self.walking()]
        return np.concatenate(out) if out else np.empty((0, 2))

    def oncoming(self, pose: Any, footprint: ArrayLike, horizon: float, gap: float,
                 head_on: float) -> Walker | None:
        """The nearest of those walking head on toward the robot (their way within
        ``head_on`` rad of the reverse of its heading: one crossing its way passes in
        front or behind it) whose walk over the next
        ``horizon`` s comes within ``gap`` (m) of the body at ``pose`` (map;
        ``footprint`` in base_link): the robot stands in their way."""
        ahead = np.array([math.cos(pose.theta), math.sin(pose.theta)])
        here = np.array([pose.x, pose.y])
        best, best_d = None, math.inf
        for t in self.walking():
            v = t.velocity / np.hypot(*t.velocity)
            if float(v @ ahead) > -math.cos(head_on) or float(v @ (here - t.where)) <= 0.0:
                continue
            lane = np.vstack([t.points, t.lane(horizon)])
            d = float(signed_distance(footprint, pose.inverse().transform_points(lane)).min())
            if d <= gap and np.hypot(*(t.where - here)) < best_d:
                best, best_d = t, float(np.hypot(*(t.where - here)))
        return best

    def line(self, toward: ArrayLike,
             points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """(origin, unit direction) of the line of whoever ``points`` (in the way) are
        of: the track nearest them that has walked, along the way it walked; None when
        none has (``toward``: base_link, unused)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        walked = [t for t in self.tracks if t.heading is not None]
        if not walked or not len(pts):
            return None
        centre = pts.mean(axis=0)
        t = min(walked, key=lambda t: np.hypot(*(t.where - centre)))
        if np.hypot(*(t.where - centre)) > self.jump + self.split:
            return None
        assert t.heading is not None
        return t.where, t.heading


def aside_spots(pose: ArrayLike, points: ArrayLike, footprint: ArrayLike, costs: CostFn, *,
                reach: float, room: float, gap: float,
                line: tuple[ArrayLike, ArrayLike] | None = None, step: float = 0.1,
                travel_cost: float = 0.25, keep: int = 6) -> NDArray[np.float64]:
    """Up to ``keep`` poses (K, 3) to step aside to, best first, from ``pose`` (3,)
    for what is in the way (``points`` (M, 2)), all in the frame ``costs`` reads;
    none (0, 3) when no spot gives ``gap`` more room than the robot has now.
    ``line``: their line (origin, unit direction; :meth:`WayTrack.line`), or None
    for the one through the point in the way nearest the body toward base_link. A robot off the
    line stays on its side of it (stepping across would cross their way)."""
    here = np.asarray(pose, dtype=float).reshape(3)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    fp = np.asarray(footprint, dtype=float)
    if len(pts) == 0 or reach <= 0.0:
        return np.empty((0, 3))
    if line is None:
        near = pts[np.argmin(signed_distance(fp, _local(here[None], pts)[0]))]
        u = here[:2] - near
        if np.hypot(*u) < 1e-6:
            return np.empty((0, 3))
        line = (near, u / np.hypot(*u))
    origin, u = np.asarray(line[0], dtype=float), np.asarray(line[1], dtype=float)
    side = float(np.sign(u[0] * (here[1] - origin[1]) - u[1] * (here[0] - origin[0])))
    n = math.floor(reach / step)
    g = np.arange(-n, n + 1) * step
    gx, gy = np.meshgrid(g, g)
    ok = np.hypot(gx, gy) <= reach + 1e-9
    xy = np.column_stack([gx[ok], gy[ok]]) + here[:2]
    along = math.atan2(u[1], u[0])
    headings = np.array([here[2], along, along + math.pi])
    cand = np.column_stack([np.repeat(xy, len(headings), axis=0),
                            np.tile(headings, len(xy))])
    now_room = abs(float(room_beside(here[None], fp, origin, u)[0]))
    lat = room_beside(cand, fp, origin, u)
    beside = lat * side if side != 0.0 else np.abs(lat)
    better = beside >= now_room + gap
    cand, beside = cand[better], beside[better]
    if not len(cand):
        return np.empty((0, 3))
    cost = costs(cand)
    free = cost >= 0.0
    cand, beside, cost = cand[free], beside[free], cost[free]
    if not len(cand):
        return np.empty((0, 3))
    clear = _clearance(cand, pts, fp)
    keep_ok = clear >= gap
    cand, beside, cost = cand[keep_ok], beside[keep_ok], cost[keep_ok]
    if not len(cand):
        return np.empty((0, 3))
    score = (np.minimum(beside, room) - travel_cost * np.hypot(*(cand[:, :2] - here[:2]).T)
             - 0.1 * cost / 253.0)
    return cand[np.argsort(-score, kind="stable")[:keep]]


def _local(poses: NDArray[np.float64], pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """``pts`` (M, 2) in the frame of each pose (K, 3): (K, M, 2)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    dx = pts[None, :, 0] - poses[:, None, 0]
    dy = pts[None, :, 1] - poses[:, None, 1]
    return np.stack([c[:, None] * dx + s[:, None] * dy,
                     -s[:, None] * dx + c[:, None] * dy], axis=-1)


def _clearance(cand: NDArray[np.float64], pts: NDArray[np.float64],
               fp: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per candidate pose (K, 3): the least distance from its body to ``pts`` (M, 2)."""
    return signed_distance(fp, _local(cand, pts)).min(axis=1)
