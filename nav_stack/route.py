"""Route keeping: wait a while on a blocked route before taking a long detour.

Replanning at ``planner_frequency`` over a costmap that marks people makes the plan
flip between routes: a person on the short way sends the plan the long way round,
they step on, the short way comes back, the next person sends it round again, and
the robot drives back and forth between the two (a livelock no recovery sees, since
it keeps moving). People clear a corridor within seconds, so, like a driver behind a
pedestrian, the robot keeps its route and waits (DWA stops it short of what blocks
the way) and takes a detour only once one has been offered for ``patience`` s on
end.

A new plan is a *detour* when its length ``L_new`` exceeds the rest of the current
route ``L_rest`` (from the path's point nearest the robot, plus the distance to it):

    L_new > ratio · L_rest + margin

Any other plan (ordinary replanning, a sidestep round a person) is taken at once and
ends the wait; so is a detour after ``patience`` s of detours. The rule needs only
lengths and time, so it holds for every reason the planner goes round: a person, a
dropped box, an obstacle the scan has not cleared yet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


def rest_of_path(path: ArrayLike, xy: ArrayLike) -> float:
    """Length (m) of ``path`` ((N, 2+) in the same frame as ``xy``) from its point
    nearest ``xy`` to its end, plus the distance from ``xy`` to that point."""
    p = np.asarray(path, dtype=float)[:, :2]
    if len(p) == 0:
        return math.inf
    q = np.asarray(xy, dtype=float)[:2]
    d = np.hypot(p[:, 0] - q[0], p[:, 1] - q[1])
    i = int(np.argmin(d))
    steps = np.hypot(*np.diff(p[i:], axis=0).T) if len(p) - i > 1 else np.zeros(0)
    return float(d[i] + steps.sum())


def is_detour(new_length: float, rest: float, ratio: float, margin: float) -> bool:
    """Whether a plan of ``new_length`` m is a detour from a route with ``rest`` m left."""
    return new_length > ratio * rest + margin


@dataclass
class RouteKeeper:
    """Decides, at each replan, whether the new plan replaces the current route.

    ``patience`` (s): how long detours must be offered on end before one is taken;
    ``ratio`` and ``margin`` (m): what counts as a detour (module docstring).
    ``waiting_since`` is when the current wait began (None: not waiting).
    """

    patience: float = 10.0
    ratio: float = 1.25
    margin: float = 1.0
    waiting_since: float | None = None

    @classmethod
    def from_section(cls, section: Any) -> RouteKeeper:
        """From the profile's ``navexec.route`` (``patience``, ``detour_ratio``,
        ``detour_margin``)."""
        return cls(float(section["patience"]), float(section["detour_ratio"]),
                   float(section["detour_margin"]))

    def __post_init__(self) -> None:
        if not (self.patience >= 0 and self.ratio >= 1 and self.margin >= 0):
            raise ValueError(f"RouteKeeper needs patience >= 0, ratio >= 1, margin >= 0; got "
                             f"{self.patience}, {self.ratio}, {self.margin}")

    def reset(self) -> None:
        """Forget the wait (a new leg, or a retry after recovery)."""
        self.waiting_since = None

    def take(self, current: ArrayLike | None, new_length: float, xy: ArrayLike,
             now: float) -> bool:
        """Whether to follow the new plan (``new_length`` m) instead of ``current``
        (the route followed, None if there is none) with the robot at ``xy``."""
        if current is None or len(current) == 0:
            self.waiting_since = None
            return True
        if not is_detour(new_length, rest_of_path(current, xy), self.ratio, self.margin):
            self.waiting_since = None
            return True
        if self.waiting_since is None:
            self.waiting_since = now
        if now - self.waiting_since >= self.patience:
            self.waiting_since = None
            return True
        return False

    def waited(self, now: float) -> float:
        """Seconds waited so far on the current route (0 when not waiting)."""
        return 0.0 if self.waiting_since is None else now - self.waiting_since
