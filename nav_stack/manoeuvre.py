"""A manoeuvre out of a pinch: a short search over forward, reverse and turning moves.

DWA rolls out constant-(v, ω) arcs forward from where the robot is. With the long
body (the rotation axis near the front edge, the tail 0.75 m behind it) beside a wall
or at a corner, every arc that turns away swings the tail into the wall, and DWA only
creeps. A driver would back up a little, turn, and drive on: this module finds such
a sequence.

It is a hybrid A* over poses ``(x, y, θ)``: from each pose a fixed set of motion
primitives (straight and two curvatures each way, forward and reverse, and turns in
place), each checked with the footprint at poses along it; poses are merged on a grid
of ``xy_resolution`` × ``yaw_resolution``. A goal is a pose back on the global path
(within ``lateral`` of it, heading within ``heading`` of its direction) between ``ahead`` and
``ahead + 0.7`` metres of arc length past the point nearest the start, or the path's
end when that is nearer: the robot stands past the pinch, lined up with its way on.
Cost is the length driven (reverse costs ``reverse_factor`` times as much), turns in
place (``turn_cost`` per radian), direction changes (``switch_cost``) and a little for
cost-map cost along the way (clearance). Nodes are expanded in batches of the
``batch`` cheapest, all their primitives checked in one call, so the search is a few
dozen vectorised steps. :meth:`ManoeuvrePlanner.step` runs a bounded part of it, so a
caller can spread it over control cycles with the robot held still.

With a ``goal`` pose (or several, (K, 3): the nearest one reached) instead of a path
the search ends at that pose: within
``lateral`` of its position, and within ``heading`` of its heading or where the turn
in place to it is free (``turn_free``); the move set then adds fine moves (5 cm,
0.1 rad) for the last few centimetres. :class:`ManoeuvreDrive` drives a manoeuvre
found, move by move on odometry.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.geometry import angle_diff, compose_arrays
from navexec.nav_stack.kinematics import arc_pose

#: The reason of a search to a goal pose that starts where the pose is taken already.
ALREADY_THERE = "already at the goal pose, or free to turn to it"

#: ``costs(poses (K, 3)) -> (K,)``: the footprint's cost at each pose, negative in collision.
CostFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class Primitive:
    """A constant ``(v, ω)`` move for ``duration`` seconds."""

    v: float
    w: float
    duration: float

    @property
    def reverse(self) -> bool:
        return self.v < 0.0

    @property
    def length(self) -> float:
        return abs(self.v) * self.duration

    @property
    def angle(self) -> float:
        return abs(self.w) * self.duration


def fine_primitives(speed: float = 0.05, step: float = 0.05, turn: float = 0.1,
                    turn_speed: float = 0.2) -> tuple[Primitive, ...]:
    """Short straight moves forward and back and small turns in place: the last
    centimetres and degrees to a goal pose."""
    return (Primitive(speed, 0.0, step / speed), Primitive(-speed, 0.0, step / speed),
            Primitive(0.0, turn_speed, turn / turn_speed),
            Primitive(0.0, -turn_speed, turn / turn_speed))


def primitives(speed: float = 0.1, step: float = 0.15, curvatures: tuple[float, ...] = (2.0, 4.0),
               turn: float = 0.3, turn_speed: float = 0.3) -> tuple[Primitive, ...]:
    """The move set: straight and ``±curvatures`` (1/m) arcs of ``step`` metres at
    ``speed`` forward and back, and turns in place of ``±turn`` rad at ``turn_speed``."""
    t = step / speed
    out = []
    for sign in (1.0, -1.0):
        for k in (0.0, *curvatures, *(-c for c in curvatures)):
            out.append(Primitive(sign * speed, sign * speed * k, t))
    for sign in (1.0, -1.0):
        out.append(Primitive(0.0, sign * turn_speed, turn / turn_speed))
    return tuple(out)


@dataclass
class Manoeuvre:
    """A found sequence: its moves, the poses they pass (start first), its cost."""

    moves: list[Primitive]
    poses: NDArray[np.float64]
    cost: float

    def describe(self) -> str:
        fwd = sum(p.length for p in self.moves if p.v > 0)
        back = sum(p.length for p in self.moves if p.v < 0)
        turn = sum(p.angle for p in self.moves if p.v == 0)
        return (f"{len(self.moves)} moves: {fwd:.2f} m forward, {back:.2f} m back, "
                f"{math.degrees(turn):.0f}° turned in place")


@dataclass
class _Node:
    pose: NDArray[np.float64]
    g: float
    parent: int
    move: int
    reverse: bool | None


@dataclass
class ManoeuvrePlanner:
    """Search for a :class:`Manoeuvre` from ``start`` to the path ``path`` (both in the
    frame ``costs`` reads)."""

    start: ArrayLike
    path: ArrayLike
    costs: CostFn
    ahead: float = 0.8
    lateral: float = 0.10
    heading: float = 0.35
    xy_resolution: float = 0.05
    yaw_resolution: float = math.radians(7.5)
    reverse_factor: float = 1.5
    turn_cost: float = 0.15
    switch_cost: float = 0.2
    clearance_cost: float = 0.1
    max_nodes: int = 12000
    batch: int = 24
    sample: float = 0.03
    moves: tuple[Primitive, ...] = field(default_factory=primitives)
    goal: ArrayLike | None = None
    turn_free: Callable[[NDArray[np.float64], float], NDArray[np.bool_]] | None = None
    result: Manoeuvre | None = field(init=False, default=None)
    reason: str | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        start = np.asarray(self.start, dtype=float).reshape(3)
        if self.goal is not None:
            self._goals = np.asarray(self.goal, dtype=float).reshape(-1, 3)
            self.moves = (*self.moves, *fine_primitives())
        else:
            self._goals = self._goal_region(start, np.asarray(self.path, dtype=float))
        self._nodes = [_Node(start, 0.0, -1, -1, None)]
        at_goal, h0 = self._to_goals(start[None])
        self._open: list[tuple[float, int]] = [(h0[0], 0)]
        self._closed: set[tuple[int, int, int]] = set()
        self._rel = self._sample_moves()
        # per move: its cost, and its direction (None: a turn in place keeps the last)
        self._step_cost = np.array([
            p.length * (self.reverse_factor if p.reverse else 1.0)
            + self.turn_cost * p.angle * (p.v == 0.0) for p in self.moves])
        self._direction = [p.reverse if p.v != 0.0 else None for p in self.moves]
        self.done = False
        c0 = float(self.costs(start[None])[0])
        if self._goals is None:
            self._finish(None, "the path is too short to rejoin")
        elif c0 < 0.0:
            self._finish(None, "the robot's footprint already touches an obstacle")
        elif at_goal[0]:
            self._finish(None, ALREADY_THERE if self.goal is not None else "already on the path")

    @property
    def _what(self) -> str:
        return "no way to the goal pose" if self.goal is not None else "no way back onto the path"

    # -- set-up ------------------------------------------------------------------------
    def _goal_region(self, start: NDArray, path: NDArray) -> NDArray | None:
        """Path points (x, y, direction) where the manoeuvre may end."""
        if path.ndim != 2 or len(path) < 2:
            return None
        xy = path[:, :2]
        seg = np.diff(xy, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        s = np.concatenate([[0.0], np.cumsum(seg_len)])
        if s[-1] < 1e-6:
            return None
        fine = np.linspace(0.0, s[-1], math.ceil(s[-1] / 0.05) + 1)
        px = np.interp(fine, s, xy[:, 0])
        py = np.interp(fine, s, xy[:, 1])
        k = np.clip(np.searchsorted(s, fine, side="right") - 1, 0, len(seg) - 1)
        direction = np.arctan2(seg[k, 1], seg[k, 0])
        s0 = fine[int(np.argmin(np.hypot(px - start[0], py - start[1])))]
        lo, hi = s0 + self.ahead, s0 + self.ahead + 0.7
        if lo >= s[-1] - 0.05:
            if s[-1] - s0 < 0.3:
                return None
            lo = hi = fine[-1]
            if path.shape[1] >= 3:  # the goal's own heading
                direction = direction.copy()
                direction[-1] = path[-1, 2]
        pick = (fine >= lo - 1e-9) & (fine <= hi + 1e-9)
        return np.column_stack([px[pick], py[pick], direction[pick]])

    def _sample_moves(self) -> NDArray[np.float64]:
        """Each move's poses relative to its start, padded to one count ``(M, S, 3)``."""
        counts = [max(2, math.ceil(max(p.length / self.sample, p.angle / (2 * self.sample))))
                  for p in self.moves]
        n = max(counts)
        rel = np.empty((len(self.moves), n, 3))
        for i, (p, c) in enumerate(zip(self.moves, counts, strict=True)):
            t = np.linspace(p.duration / c, p.duration, c)
            t = np.concatenate([t, np.full(n - c, p.duration)])
            rel[i] = arc_pose(p.v, p.w, t)
        return rel

    # -- search ------------------------------------------------------------------------
    def _to_goals(self, poses: NDArray) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """Per pose: whether it is a goal, and the heuristic (distance plus turn cost
        to the nearest goal point)."""
        g = self._goals
        if g is None or not len(g):
            return np.zeros(len(poses), dtype=bool), np.zeros(len(poses))
        d = np.hypot(poses[:, None, 0] - g[None, :, 0], poses[:, None, 1] - g[None, :, 1])
        turn = np.abs(angle_diff(poses[:, None, 2], g[None, :, 2]))
        near = d <= self.lateral
        at = np.any(near & (turn <= self.heading), axis=1)
        if self.turn_free is not None and self.goal is not None:
            ask = near[:, 0] & ~at  # at the goal's position: may it turn from there?
            if ask.any():
                at[ask] = self.turn_free(poses[ask], float(g[0, 2]))
        return at, np.min(d + self.turn_cost * turn, axis=1)

    def _key(self, poses: NDArray) -> NDArray[np.int64]:
        return np.column_stack([
            np.floor(poses[:, 0] / self.xy_resolution),
            np.floor(poses[:, 1] / self.xy_resolution),
            np.floor(np.mod(poses[:, 2], 2 * math.pi) / self.yaw_resolution),
        ]).astype(np.int64)

    def _finish(self, node: int | None, reason: str | None = None) -> None:
        self.done = True
        self.reason = reason
        if node is None:
            return
        chain = []
        while node > 0:
            chain.append(node)
            node = self._nodes[node].parent
        chain.reverse()
        moves = [self.moves[self._nodes[i].move] for i in chain]
        poses = [self._nodes[0].pose]
        for i in chain:
            n = self._nodes[i]
            parent = self._nodes[n.parent].pose
            poses.extend(compose_arrays(parent, self._rel[n.move]))
        self.result = Manoeuvre(moves, np.asarray(poses), self._nodes[chain[-1]].g)

    def step(self, batches: int = 1) -> bool:
        """Expand up to ``batches`` batches of nodes; True when the search is over
        (then :attr:`result` is the manoeuvre, or None with :attr:`reason`)."""
        for _ in range(batches):
            if self.done:
                break
            self._expand()
        return self.done

    def solve(self) -> Manoeuvre | None:
        """Run the whole search."""
        while not self.step(16):
            pass
        return self.result

    def _expand(self) -> None:
        picked: list[int] = []
        while self._open and len(picked) < self.batch:
            _, i = heapq.heappop(self._open)
            key = tuple(self._key(self._nodes[i].pose[None])[0])
            if key in self._closed:
                continue
            self._closed.add(key)
            picked.append(i)
        if not picked:
            self._finish(None, self._what + " from here")
            return
        if len(self._nodes) > self.max_nodes:
            self._finish(None, f"{self._what} within {self.max_nodes} poses")
            return
        starts = np.stack([self._nodes[i].pose for i in picked])  # (B, 3)
        b, m, s = len(picked), len(self.moves), self._rel.shape[1]
        along = compose_arrays(starts[:, None, None, :], self._rel[None])  # (B, M, S, 3)
        cost = self.costs(along.reshape(-1, 3)).reshape(b, m, s)
        free = np.all(cost >= 0.0, axis=2)
        ends = along[:, :, -1]
        worst = np.where(free, cost.max(axis=2), 0.0) / 253.0
        goal = np.zeros((b, m), dtype=bool)
        h = np.zeros((b, m))
        if free.any():
            goal[free], h[free] = self._to_goals(ends[free])
        best: tuple[float, int] | None = None
        for bi, i in enumerate(picked):
            parent = self._nodes[i]
            for mi in np.nonzero(free[bi])[0]:
                r = self._direction[mi]
                switch = (r is not None and parent.reverse is not None and r != parent.reverse)
                g = (parent.g + self._step_cost[mi] + self.switch_cost * switch
                     + self.clearance_cost * worst[bi, mi] * self.moves[mi].duration)
                self._nodes.append(_Node(ends[bi, mi], g, i, int(mi),
                                         parent.reverse if r is None else bool(r)))
                j = len(self._nodes) - 1
                if goal[bi, mi]:
                    if best is None or g < best[0]:
                        best = (g, j)
                else:
                    heapq.heappush(self._open, (g + 1.5 * h[bi, mi], j))
        if best is not None:
            self._finish(best[1])


class ManoeuvreDrive:
    """Drive a found :class:`Manoeuvre` from odometry poses: each move at its
    ``(v, ω)`` until odometry shows its length (or angle) done. Before each command the
    rest of the move is checked with ``costs`` (negative: collision); the robot waits
    while it would touch something."""

    def __init__(self, manoeuvre: Manoeuvre, pose: Any, now: float) -> None:
        from navexec.nav_stack.kinematics import TurnCounter

        self.manoeuvre = manoeuvre
        self.move = 0
        self.t0 = now
        self.blocked_since: float | None = None
        self._start = pose
        self._turn = TurnCounter()
        self._turn.reset(pose.theta)

    @property
    def duration(self) -> float:
        """Seconds the moves take at their speeds."""
        return sum(p.duration for p in self.manoeuvre.moves)

    def step(self, pose: Any, now: float, costs: CostFn) -> tuple[str, tuple[float, float]]:
        """One cycle at odometry ``pose``: ``("done", stop)`` after the last move,
        ``("blocked", stop)`` while the rest of this move would touch something,
        ``("driving", (v, ω))`` otherwise."""
        man = self.manoeuvre
        left = 0.0  # seconds of the current move still to drive
        while self.move < len(man.moves):
            p = man.moves[self.move]
            if p.v != 0.0:
                left = (p.length - pose.distance_to(self._start)) / abs(p.v)
            else:
                left = (p.angle - self._turn.update(pose.theta)) / abs(p.w)
            if left > 0.05:
                break
            self.move += 1
            self._start = pose
            self._turn.reset(pose.theta)
        if self.move >= len(man.moves):
            return "done", (0.0, 0.0)
        p = man.moves[self.move]
        here = pose.as_array()
        ahead = arc_pose(p.v, p.w, np.linspace(0.0, left, 8)[1:], tuple(here))
        if (costs(ahead) < 0.0).any():
            if self.blocked_since is None:
                self.blocked_since = now
            return "blocked", (0.0, 0.0)
        self.blocked_since = None
        return "driving", (p.v, p.w)
