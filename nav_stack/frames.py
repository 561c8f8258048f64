"""A tree of coordinate frames with timestamped transforms (a small 2-D ``tf``).

Frames form a tree as in REP-105: ``map`` → ``odom`` → ``base_link`` →
``lidar_frame`` / ``camera``. Each edge holds either one static transform or a
short history of stamped ones; :meth:`FrameTree.lookup` chains the edges between
any two frames, interpolating each in time, and raises :class:`FrameError` naming
the frame or the edge when a frame is unknown, the frames are not connected, or a
transform is too old for the time asked.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.clock import Clock
from navexec.nav_stack.errors import FrameError
from navexec.nav_stack.geometry import IDENTITY, Pose2D, interpolate

MAP = "map"
ODOM = "odom"
BASE_LINK = "base_link"
LIDAR = "lidar_frame"
CAMERA = "camera"


@dataclass
class _Edge:
    """The transform ``parent_T_child``: static, or a time-ordered history."""

    parent: str
    static: Pose2D | None = None
    stamps: deque[float] = field(default_factory=deque)
    poses: deque[Pose2D] = field(default_factory=deque)

    def at(self, child: str, stamp: float | None, tolerance: float) -> Pose2D:
        if self.static is not None:
            return self.static
        if not self.stamps:
            raise FrameError(f"no transform {self.parent} -> {child} received yet")
        if stamp is None:
            return self.poses[-1]
        newest, oldest = self.stamps[-1], self.stamps[0]
        if stamp > newest:
            if stamp - newest <= tolerance:
                return self.poses[-1]
            raise FrameError(
                f"transform {self.parent} -> {child} is stale: newest at {newest:.3f} s, "
                f"asked for {stamp:.3f} s (tolerance {tolerance:.3f} s)"
            )
        if stamp < oldest:
            if oldest - stamp <= tolerance:
                return self.poses[0]
            raise FrameError(
                f"transform {self.parent} -> {child} at {stamp:.3f} s is older than the "
                f"buffer (oldest {oldest:.3f} s)"
            )
        i = bisect.bisect_left(self.stamps, stamp)
        if self.stamps[i] == stamp:
            return self.poses[i]
        t0, t1 = self.stamps[i - 1], self.stamps[i]
        return interpolate(self.poses[i - 1], self.poses[i], (stamp - t0) / (t1 - t0))


class FrameTree:
    """Frames connected by static or stamped SE(2) transforms.

    ``buffer_duration`` is how much history each stamped edge keeps; ``tolerance``
    is how far past its newest (or before its oldest) stamp an edge may be used, in
    the spirit of ROS's ``transform_tolerance``. With a ``clock``, :meth:`lookup`
    can also reject transforms older than ``max_age`` seconds.
    """

    def __init__(
        self, clock: Clock | None = None, buffer_duration: float = 10.0, tolerance: float = 0.0
    ) -> None:
        self._edges: dict[str, _Edge] = {}  # keyed by child frame
        self._clock = clock
        self.buffer_duration = float(buffer_duration)
        self.tolerance = float(tolerance)

    # -- building -----------------------------------------------------------------
    def set_static(self, parent: str, child: str, pose: Pose2D) -> None:
        """Fix ``parent_T_child`` for all time (a sensor mount)."""
        edge = self._edge(parent, child)
        edge.static = pose
        edge.stamps.clear()
        edge.poses.clear()

    def set(self, parent: str, child: str, pose: Pose2D, stamp: float) -> None:
        """Record ``parent_T_child`` at time ``stamp`` (seconds)."""
        edge = self._edge(parent, child)
        if edge.static is not None:
            raise FrameError(f"transform {parent} -> {child} is static and cannot be stamped")
        if edge.stamps and stamp < edge.stamps[-1]:
            # Out of order: insert in place (rare; keeps lookups correct).
            i = bisect.bisect_left(edge.stamps, stamp)
            edge.stamps.insert(i, stamp)
            edge.poses.insert(i, pose)
        elif edge.stamps and stamp == edge.stamps[-1]:
            edge.poses[-1] = pose
        else:
            edge.stamps.append(stamp)
            edge.poses.append(pose)
        horizon = edge.stamps[-1] - self.buffer_duration
        while len(edge.stamps) > 2 and edge.stamps[1] <= horizon:
            edge.stamps.popleft()
            edge.poses.popleft()

    def _edge(self, parent: str, child: str) -> _Edge:
        if not parent or not child:
            raise FrameError("frame names must not be empty")
        if parent == child:
            raise FrameError(f"a frame cannot be its own parent ({child!r})")
        edge = self._edges.get(child)
        if edge is None:
            if child in self._ancestors(parent):
                raise FrameError(f"{parent} -> {child} would close a loop in the frame tree")
            edge = self._edges[child] = _Edge(parent)
        elif edge.parent != parent:
            raise FrameError(
                f"frame {child!r} already has parent {edge.parent!r}; cannot also hang it "
                f"under {parent!r}"
            )
        return edge

    # -- queries ------------------------------------------------------------------
    @property
    def frames(self) -> set[str]:
        """Every frame named so far."""
        return set(self._edges) | {e.parent for e in self._edges.values()}

    def parent(self, frame: str) -> str | None:
        """The frame's parent, or ``None`` for a root."""
        edge = self._edges.get(frame)
        return edge.parent if edge else None

    def latest_stamp(self, parent: str, child: str) -> float | None:
        """Stamp of the newest ``parent -> child`` transform (None if static or none)."""
        edge = self._edges.get(child)
        if edge is None or edge.parent != parent or not edge.stamps:
            return None
        return edge.stamps[-1]

    def _ancestors(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self._edges:
            chain.append(self._edges[chain[-1]].parent)
        return chain

    def lookup(
        self,
        target: str,
        source: str,
        stamp: float | None = None,
        max_age: float | None = None,
    ) -> Pose2D:
        """``target_T_source``: the pose of frame ``source`` in frame ``target``.

        ``stamp`` None uses each edge's newest transform. ``max_age`` (needs a clock)
        rejects any stamped edge on the way whose newest transform is older.
        """
        known = self.frames
        for f in (target, source):
            if f not in known:
                raise FrameError(f"unknown frame {f!r} (known: {', '.join(sorted(known))})")
        up_s = self._ancestors(source)
        up_t = self._ancestors(target)
        common = next((f for f in up_s if f in set(up_t)), None)
        if common is None:
            raise FrameError(f"frames {target!r} and {source!r} are not connected")
        tol = self.tolerance
        now = self._clock.now() if (max_age is not None and self._clock is not None) else None

        def chain_to(frames: list[str]) -> Pose2D:
            """common_T_frames[0], composing edges upward from frames[0]."""
            pose = IDENTITY
            for child in frames:
                if child == common:
                    break
                edge = self._edges[child]
                if now is not None and edge.static is None and edge.stamps:
                    age = now - edge.stamps[-1]
                    if age > max_age:
                        raise FrameError(
                            f"transform {edge.parent} -> {child} is stale: {age:.3f} s old "
                            f"(max {max_age:.3f} s)"
                        )
                pose = edge.at(child, stamp, tol).compose(pose)
            return pose

        common_T_source = chain_to(up_s)
        common_T_target = chain_to(up_t)
        return common_T_target.inverse().compose(common_T_source)

    def can_transform(self, target: str, source: str, stamp: float | None = None) -> bool:
        """Whether :meth:`lookup` would succeed."""
        try:
            self.lookup(target, source, stamp)
        except FrameError:
            return False
        return True

    def transform_points(
        self, target: str, source: str, pts: ArrayLike, stamp: float | None = None
    ) -> NDArray[np.float64]:
        """Points ``(..., 2)`` given in ``source`` expressed in ``target``."""
        return self.lookup(target, source, stamp).transform_points(pts)
