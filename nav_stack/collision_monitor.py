"""The collision monitor's rules: the last check of a command against the raw scan.

As Nav2's collision monitor: on the scan points in ``base_link``, stop when a point
is inside the stop polygon (the footprint grown by ``stop_margin``), slow to
``slow_ratio`` when one is inside the slow-down polygon (grown by ``slow_margin``),
and scale the command by the predicted time to collision when the footprint, driven
at the command for ``time_horizon`` seconds, would bring points into the stop
polygon (Nav2's approach model with ``time_before_collision = time_horizon``: the
command is scaled by ``t_collision / time_horizon``). A rule acts only when at least
``min_points`` points are inside (one noisy return does not stop the robot in a
tight passage). With no scan points at all (no scan yet, or none valid) it stops and
says so, as Nav2 stops for a source without data (here an empty scan too: a lidar
that sees nothing in range is more likely blind than in open space); a scan gone
stale is the lidar guard's (:class:`behaviours.watch.SafeStop`, ``scan_max_age``, as
Nav2's ``source_timeout``), whose safe stop the caller obeys.

Unlike Nav2's, a stop lets through (slowed to ``slow_ratio``) a command that takes
the body away from the points in the stop zone (``escape``: along the whole horizon
none of them comes nearer the body than it is now, and some are out of the zone at
its end), so a person or a wall that came close cannot pin the robot, and one that
keeps its distance (``along``: along the whole horizon no point comes nearer the
body than the nearest of the points around it is now, within the farthest the body
moves plus ``obstacle_gap``: driving on beside a wall, never closing on it or on
anything ahead; a near point on one side, or a noisy one, gives no licence to close
on the other, as when the tail swings toward one jamb of a door). Neither skips the
time to collision: the points are grouped into obstacles (points closer than
``obstacle_gap`` to each other are one), and an excepted command is also scaled by
the time to collision with each obstacle its arc brings nearer the body than that
obstacle is now, counted from when its points enter the stop zone, as without the
exception (``escape+approach``, ``along+approach`` when that is the lower limit). A
wall beside the robot slides through the zone without coming nearer, so driving
along it is not slowed further; a wall the turn swings the body toward is, whatever
else is in the zone. It only ever lowers a command.

The arc is sampled at ``steps`` times or more, so that no point of the stop polygon
moves more than ``sample_spacing`` (by default ``stop_margin``) between two samples:
a point the body would touch crosses the margin band first, which is no narrower
than a step, so it cannot fall between samples, whatever the speed and the turn.

A stop holds for ``stop_hold`` seconds against the same motion (one that reverses
neither the speed nor the turn it stopped): the scan's noise moves points in and out
of the zone from one scan to the next, and a rule that let the next tick's command
through would let the body creep, a little each tick, onto what stopped it (a tail
turning slowly into a door's jamb). Backing off or turning the other way is judged
as ever.

People walk toward the robot: the rules above take every point as standing still.
For the points that may move (``movable``: what the map does not have, a person),
a command whose arc brings the body nearer one of them is also held to the speed
from which the body can still stop short of them (``braking``, m/s², the body's
deceleration) while they walk on toward it at ``people_speed`` for the stop and
the ``latency`` before it begins, and for the ``sighting_lag`` by which the points
show a walking person late (a scan median over several scans): the fastest point of
the body, at ``u = |v| + |ω|·reach``, must satisfy ``u²/(2·braking) +
people_speed·(u/braking + latency + sighting_lag) <= d − stop_margin`` for the
nearest such point's distance ``d`` (``+people``). It is
never held below the creep from which the body stops within the stop margin,
``u²/(2·braking) + u·latency = stop_margin``: someone standing close by is passed
slowly, not waited behind for good; the stop rule still keeps the body off them.

Only points within reach are carried along the arc: in ``time_horizon`` base_link
moves at most ``|v|·time_horizon`` (an arc is never shorter than its chord) and the
stop polygon reaches its farthest vertex from it, so a point farther than the two
together can never be inside it, whatever the turn (nor nearer the body than a
point in the stop zone is now).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from navexec.nav_stack.footprint import (
    as_polygon,
    circumscribed_radius,
    inscribed_radius,
    pad,
    polygon_contains,
    warm_up,
)
from navexec.nav_stack.geometry import inverse_arrays, transform_points_arrays
from navexec.nav_stack.kinematics import arc_pose
from navexec.nav_stack.planner.search import jit, once

#: The reasons :meth:`CollisionRules.clamp` gives when it stops for want of points.
NO_SCAN = "no scan: stopping"
NO_POINTS = "no scan points: stopping"
BAD_COMMAND = "invalid command: stopping"


class CollisionRules:
    """The stop, slow-down and approach rules for a footprint (see the module docstring).

    ``stop_margin``, ``slow_margin`` (m): how far the stop and slow-down polygons reach
    beyond the footprint; ``slow_ratio``: the speed factor in the slow-down zone and
    for an excepted command; ``time_horizon`` (s): how far ahead the arc is checked,
    for the time to collision and for the exceptions; ``steps``: the fewest samples
    along it; ``min_points``: the points a rule needs (at least 1);
    ``sample_spacing`` (m): the most any point of the stop polygon moves between two
    samples (None: the stop margin, or a tenth of the footprint's inscribed radius
    without one); ``obstacle_gap`` (m): scan points nearer each other than this are
    one obstacle (more than the scan's point spacing on a surface within reach, less
    than a gap worth telling apart from the surface); ``braking`` (m/s²),
    ``latency`` (s): the body's deceleration and the delay before it begins;
    ``sighting_lag`` (s): how late the points show a walking person.
    """

    #: How much nearer (m) a point may come along the arc and the move still "keeps
    #: its distance": float rounding only, so a converging wall stops the robot.
    KEEP_TOL = 0.001

    def __init__(self, footprint: ArrayLike, stop_margin: float = 0.03,
                 slow_margin: float = 0.05, slow_ratio: float = 0.5,
                 time_horizon: float = 1.0, steps: int = 10, min_points: int = 2,
                 sample_spacing: float | None = None, obstacle_gap: float = 0.05,
                 people_speed: float = 0.5, stop_hold: float = 1.0,
                 braking: float = 0.0, latency: float = 0.0,
                 sighting_lag: float = 0.0) -> None:
        self.min_points = max(1, int(min_points))
        if not (math.isfinite(stop_hold) and stop_hold >= 0.0):
            raise ValueError(f"stop_hold: must be a number >= 0 (s), got {stop_hold}")
        self.stop_hold = float(stop_hold)
        self._stopped: tuple[float, float, float] | None = None  # when, sign v, sign w
        for name, value in (("people_speed", people_speed), ("braking", braking),
                            ("latency", latency), ("sighting_lag", sighting_lag)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name}: must be a number >= 0, got {value}")
        self.people_speed, self.braking = float(people_speed), float(braking)
        self.latency = float(latency)
        self.sighting_lag = float(sighting_lag)
        fp = np.ascontiguousarray(as_polygon(footprint))
        self.footprint = fp
        self._edges = _edges(fp)
        _warm_up()
        self.stop_margin, self.slow_margin = float(stop_margin), float(slow_margin)
        self.stop_poly = pad(fp, stop_margin)
        self.slow_poly = pad(fp, slow_margin)
        self.slow_ratio = slow_ratio
        self.time_horizon = float(time_horizon)
        self.steps = max(1, int(steps))
        if sample_spacing is None:
            sample_spacing = stop_margin if stop_margin > 0.0 else 0.1 * inscribed_radius(fp)
        if not (math.isfinite(sample_spacing) and sample_spacing > 0.0):
            raise ValueError(f"sample_spacing: must be a number > 0 (m), got {sample_spacing}")
        self.sample_spacing = float(sample_spacing)
        self.obstacle_gap = float(obstacle_gap)
        self._stop_reach = float(np.max(np.hypot(*self.stop_poly.T)))
        # Within this of base_link lie every point in the stop zone and every point as
        # near the body as one of them (the zone's vertices are its farthest points).
        depth = float(np.max(self._distance(self.stop_poly)))
        self._reach0 = max(self._stop_reach, circumscribed_radius(fp) + max(depth, 0.0))
        warm_up()  # the point-in-polygon kernel, before the first tick

    def sample_times(self, v: float, w: float) -> np.ndarray:
        """The times (s) along ``(0, time_horizon]`` the arc is checked at: ``steps`` or
        more, equally spaced, so that no point of the stop polygon moves more than
        ``sample_spacing`` between two (it moves at most ``|v| + |w|·reach``)."""
        travel = (abs(v) + abs(w) * self._stop_reach) * self.time_horizon
        n = max(self.steps, math.ceil(travel / self.sample_spacing - 1e-9))
        return np.arange(1, n + 1) * (self.time_horizon / n)

    def clamp(self, cmd: tuple[float, float], pts: ArrayLike | None,
              movable: ArrayLike | None = None, now: float | None = None
              ) -> tuple[tuple[float, float], str]:
        """The command allowed by the points ``(M, 2)`` in base_link, and which rule
        acted (``none``, ``stop``, ``escape``, ``along``, ``approach``, ``slow``,
        ``escape+approach``, ``along+approach``, any of them ``+people``, ``held``)
        or why it stopped (:data:`NO_SCAN`, :data:`NO_POINTS`, :data:`BAD_COMMAND`).
        ``movable`` (M,): which points may walk toward the robot; ``now`` (s): the
        clock, for ``stop_hold`` (None: no hold) (see the module docstring)."""
        out, action = self._clamp(cmd, pts)
        if now is not None and self.stop_hold > 0.0:
            out, action = self._hold(cmd, out, action, float(now))
        if (movable is None or pts is None or not (out[0] or out[1])
                or self.people_speed <= 0.0 or self.braking <= 0.0):
            return out, action
        p = np.asarray(pts, float).reshape(-1, 2)
        mv = np.asarray(movable, bool).reshape(-1) & np.isfinite(p).all(axis=1)
        scale = self._people_scale(out[0], out[1], p[mv])
        if scale >= 1.0:
            return out, action
        return (out[0] * scale, out[1] * scale), (
            "people" if action == "none" else action + "+people")

    def _hold(self, cmd: tuple[float, float], out: tuple[float, float], action: str,
              now: float) -> tuple[tuple[float, float], str]:
        """Keep a stop for ``stop_hold`` s against a command that reverses neither
        component of the one stopped."""
        sv, sw = (math.copysign(1.0, c) if abs(c) > 1e-6 else 0.0 for c in cmd)
        if action == "stop":
            self._stopped = (now, sv, sw)
            return out, action
        if self._stopped is None or action.startswith("escape") or not (out[0] or out[1]):
            return out, action
        t, v0, w0 = self._stopped
        if not 0.0 <= now - t < self.stop_hold:
            self._stopped = None
            return out, action
        if sv * v0 < 0.0 or sw * w0 < 0.0:  # backing off or turning the other way
            return out, action
        return (0.0, 0.0), "held"

    def stopping_speed(self, d: float) -> float:
        """The fastest the body may move (m/s) with a person ``d`` m from it (the stop
        margin off) walking toward it: see the module docstring."""
        vp, b = self.people_speed, self.braking
        disc = vp * vp + 2.0 * b * (d - vp * (self.latency + self.sighting_lag))
        return max(0.0, -vp + math.sqrt(disc)) if disc > 0.0 else 0.0

    def _people_scale(self, v: float, w: float, pts: np.ndarray) -> float:
        """The factor (<= 1) on ``(v, w)`` that keeps the body able to stop short of the
        movable points ``pts`` its arc brings it nearer (1 when there are none)."""
        u = abs(v) + abs(w) * self._stop_reach
        if len(pts) == 0 or u <= 0.0:
            return 1.0
        # farther than the body can cover while it stops from u, plus their walk, they
        # cannot limit u
        reach = self._reach0 + u * u / (2.0 * self.braking) + self.people_speed * (
            u / self.braking + self.latency + self.sighting_lag) + self.stop_margin
        pts = pts[np.einsum("ij,ij->i", pts, pts) <= reach * reach]
        if len(pts) == 0:
            return 1.0
        times = self.sample_times(v, w)
        local = transform_points_arrays(inverse_arrays(arc_pose(v, w, times)), pts)
        d_now = self._distance(pts)
        nearer = self._distance(local).min(axis=0) < d_now - self.KEEP_TOL
        if not nearer.any():
            return 1.0
        u_max = max(self.stopping_speed(float(d_now[nearer].min()) - self.stop_margin),
                    self.creep_speed())
        return min(1.0, u_max / u)

    def creep_speed(self) -> float:
        """The speed (m/s) from which the body stops within the stop margin, after the
        latency."""
        b, lat = self.braking, self.latency
        return b * (-lat + math.sqrt(lat * lat + 2.0 * self.stop_margin / b))

    def _clamp(self, cmd: tuple[float, float], pts: ArrayLike | None
               ) -> tuple[tuple[float, float], str]:
        """:meth:`clamp` on standing points alone."""
        v, w = float(cmd[0]), float(cmd[1])
        if not (math.isfinite(v) and math.isfinite(w)):
            return (0.0, 0.0), BAD_COMMAND
        if pts is None:
            return (0.0, 0.0), NO_SCAN
        pts = np.asarray(pts, float).reshape(-1, 2)
        finite = np.isfinite(pts).all(axis=1)
        if not finite.all():
            pts = pts[finite]
        if len(pts) == 0:
            return (0.0, 0.0), NO_POINTS
        if v == 0.0 and w == 0.0:
            return (v, w), "none"
        k = self.min_points
        # The footprint along the commanded arc, the points within reach in its frame.
        times = self.sample_times(v, w)
        reach = self._reach0 + abs(v) * self.time_horizon + 1e-6
        near = pts[np.einsum("ij,ij->i", pts, pts) <= reach * reach]
        inside = polygon_contains(self.stop_poly, near)
        poses = arc_pose(v, w, times)
        local = transform_points_arrays(inverse_arrays(poses), near)  # (T, m, 2)
        hit = polygon_contains(self.stop_poly, local)  # (T, m)
        if np.count_nonzero(inside) >= k:
            return self._excepted((v, w), near, inside, local, hit, times)
        action = "none"
        # Approach: when the arc brings the footprint onto points, slow in proportion.
        scale = self._approach_scale(np.count_nonzero(hit, axis=1) >= k, times)
        if scale < 1.0:
            action = "approach"
        slow = np.count_nonzero(polygon_contains(self.slow_poly, pts)) >= k
        if slow and scale > self.slow_ratio:
            scale, action = self.slow_ratio, "slow"
        return (v * scale, w * scale), action

    def _approach_scale(self, hit_at: np.ndarray, times: np.ndarray) -> float:
        """Nav2's approach ratio ``t_collision / time_horizon`` (1 without a collision
        in the horizon); ``t_collision`` is the last sample before the first one with
        a hit, so a hit at the first sample stops."""
        first = np.flatnonzero(hit_at)
        if not first.size:
            return 1.0
        t_c = times[first[0]] - times[0]
        return max(0.0, float(t_c) / self.time_horizon)

    def _excepted(self, cmd: tuple[float, float], pts: np.ndarray, inside: np.ndarray,
                  local: np.ndarray, hit: np.ndarray, times: np.ndarray
                  ) -> tuple[tuple[float, float], str]:
        """The stop zone is occupied: stop, unless the command leaves or keeps its
        distance (then slowly, so the robot is never pinned), and then no faster than
        the time to collision with the obstacles it approaches. ``pts`` (m, 2) within
        reach, ``inside`` the stop zone now; ``local`` (T, m, 2) and ``hit`` (T, m)
        them in the footprint's frame and in the stop zone at each of ``times``."""
        v, w = cmd
        tol = self.KEEP_TOL
        d_now = self._distance(pts)
        d_arc = self._distance(local)  # (T, m)
        # Leaving: no point in the zone comes nearer than it is now, some go out.
        leaving = (np.count_nonzero(hit[-1, inside]) < np.count_nonzero(inside)
                   and bool(np.all(d_arc[:, inside] >= d_now[inside] - tol)))
        if leaving:
            action = "escape"
        elif self._keeps_distance(pts, d_now, d_arc, inside, v, w):
            action = "along"
        else:
            return (0.0, 0.0), "stop"
        # The time to collision with each obstacle the arc brings nearer the body than
        # the obstacle's nearest point is now, from when its points (not those in the
        # zone now) enter the zone, as without the exception.
        labels = self._obstacles(pts)
        floor = np.full(len(pts), np.inf)
        np.minimum.at(floor, labels, d_now)
        approached = (d_arc < floor[labels] - tol).any(axis=0) & ~inside
        scale = self._approach_scale(
            np.count_nonzero(hit[:, approached], axis=1) >= self.min_points, times)
        if scale < self.slow_ratio:
            action += "+approach"
        scale = min(scale, self.slow_ratio)
        return (v * scale, w * scale), action

    def _keeps_distance(self, pts: np.ndarray, d_now: np.ndarray, d_arc: np.ndarray,
                        inside: np.ndarray, v: float, w: float) -> bool:
        """Whether along the arc no point near the stop zone comes nearer the body than
        the nearest of the points around it is now. Around: within the farthest any
        point of the body moves along the horizon, plus ``obstacle_gap``; near the
        zone: with a point in the zone around it (the rest is the time to collision's).
        A wall sliding past comes no nearer than its nearest point is now; a point on
        one side (or a noisy one) gives no licence to close on the other."""
        r = (abs(v) + abs(w) * self._stop_reach) * self.time_horizon + self.obstacle_gap
        diff = pts[:, None, :] - pts[None, :, :]
        close = np.einsum("ijk,ijk->ij", diff, diff) <= r * r
        near_zone = (close & inside[None, :]).any(axis=1)
        floor = np.where(close[near_zone], d_now[None, :], np.inf).min(axis=1)
        return bool(np.all(d_arc[:, near_zone].min(axis=0) >= floor - self.KEEP_TOL))

    def _distance(self, pts: np.ndarray) -> np.ndarray:
        """Signed distance (m, negative inside) from the footprint's outline of the
        points ``(..., 2)``: :func:`nav_stack.footprint.signed_distance`, compiled."""
        p = np.ascontiguousarray(pts, dtype=float)
        out = np.empty(p.shape[:-1])
        _signed_distance_kernel(self._edges, p.reshape(-1, 2), out.reshape(-1))
        return out

    def _obstacles(self, pts: np.ndarray) -> np.ndarray:
        """The obstacle (connected group: neighbours nearer than ``obstacle_gap``) each
        point ``(m, 2)`` belongs to, as a label per point (a point's index)."""
        labels = np.empty(len(pts), np.int64)
        _obstacle_kernel(np.ascontiguousarray(pts, dtype=float), self.obstacle_gap ** 2, labels)
        return labels


@once
def _warm_up() -> None:
    """Compile the kernels below (or load them from numba's cache) once, ahead of a
    control tick."""
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    _signed_distance_kernel(_edges(tri), np.zeros((1, 2)), np.zeros(1))
    _obstacle_kernel(tri, 1.0, np.zeros(3, np.int64))


def _edges(poly: np.ndarray) -> np.ndarray:
    """The polygon's edges for :func:`_signed_distance_kernel`, one row each, from the
    previous vertex j to vertex i: xj, yj, xi - xj, yi - yj, 1/length² (0 for a point),
    xi, yi."""
    a = np.roll(poly, 1, axis=0)
    d = poly - a
    ll = np.einsum("ij,ij->i", d, d)
    inv = np.divide(1.0, ll, out=np.zeros_like(ll), where=ll > 0.0)
    return np.ascontiguousarray(np.column_stack([a, d, inv, poly]))


@jit
def _signed_distance_kernel(edges, p, out):
    # Per point: the least distance to an edge segment (the projection clipped to the
    # segment) and, for the sign, the even-odd crossing test of polygon_contains.
    n = edges.shape[0]
    for m in range(p.shape[0]):
        x, y = p[m, 0], p[m, 1]
        best = np.inf
        inside = False
        for k in range(n):
            xj, yj, dx, dy = edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3]
            rx, ry = x - xj, y - yj
            t = min(max((rx * dx + ry * dy) * edges[k, 4], 0.0), 1.0)
            ex, ey = rx - t * dx, ry - t * dy
            best = min(best, ex * ex + ey * ey)
            xi, yi = edges[k, 5], edges[k, 6]
            if (yi > y) != (yj > y) and x < xi + (y - yi) * ((xj - xi) / (yj - yi)):
                inside = not inside
        d = np.sqrt(best)
        out[m] = -d if inside else d


@jit
def _obstacle_kernel(p, gap2, labels):
    # Union-find over every pair nearer than the gap (squared: gap2), the smaller root
    # kept; the pairs found by a sweep in x (a pair more than the gap apart in x is not
    # one); then each point's root is its label.
    m = p.shape[0]
    parent = np.arange(m)
    order = np.argsort(p[:, 0])
    gap = np.sqrt(gap2)
    for a in range(m):
        i = order[a]
        for b in range(a + 1, m):
            j = order[b]
            dx, dy = p[j, 0] - p[i, 0], p[j, 1] - p[i, 1]
            if dx >= gap:
                break
            if dx * dx + dy * dy < gap2:
                ri = i
                while parent[ri] != ri:
                    parent[ri] = parent[parent[ri]]
                    ri = parent[ri]
                rj = j
                while parent[rj] != rj:
                    parent[rj] = parent[parent[rj]]
                    rj = parent[rj]
                if ri < rj:
                    parent[rj] = ri
                elif rj < ri:
                    parent[ri] = rj
    for i in range(m):
        r = i
        while parent[r] != r:
            r = parent[r]
        labels[i] = r
