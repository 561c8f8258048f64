"""The common interface of the recovery actions and the context they run on.

A recovery is a blind move tried when navigation fails. The tree starts one, then
steps it once per control cycle until it is done; all it needs of the tree is in a
:class:`RecoveryContext`, so the actions stay pure and testable without one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from numpy.typing import NDArray

from navexec.nav_stack.geometry import Pose2D

#: A velocity command ``(v, ω)`` (m/s, rad/s).
Cmd = tuple[float, float]
STOP: Cmd = (0.0, 0.0)


@dataclass(frozen=True)
class RecoveryContext:
    """What the tree knows this cycle, and the modules a recovery may use.

    ``odometry`` is the newest odometry sample (``.pose`` and velocities, ``odom``);
    ``pose`` the localiser's estimate and ``goal`` the current goal (``map``); the
    costmaps are the grids the costmap node published (local in ``odom``, global in
    ``map``). ``checker`` is a :class:`~nav_stack.footprint_check.FootprintChecker` of
    the local costmap's footprint, ``planner`` the global planner (``make_plan``),
    ``dwa`` a :class:`~nav_stack.dwa.planner.DWAPlanner`; any may be None.
    """

    now: float
    odometry: Any = None
    pose: Pose2D | None = None
    goal: Pose2D | None = None
    local_costmap: Any = None
    global_costmap: Any = None
    planner: Any = None
    dwa: Any = None
    checker: Any = None


class RecoveryAction:
    """One recovery: :meth:`start` once, then :meth:`step` each cycle until done.

    Besides the command, an action leaves what the caller may record: ``notes``
    (events worth a line in the mission log, appended as they happen), ``skipped``
    (set when it found, after starting, that it cannot run here: nothing was moved),
    ``path`` (the poses it will drive, in ``map``, for display) and ``dwa_result``
    (the last DWA cycle it ran).
    """

    #: The recovery's name in a mission's policy.
    kind: str = ""
    #: Whether it moves the robot (then the estimate is refined at rest after it).
    moves: ClassVar[bool] = False

    def __init__(self) -> None:
        self.notes: list[str] = []
        self.skipped: str | None = None
        self.path: NDArray | None = None
        self.dwa_result: Any = None

    def start(self, ctx: RecoveryContext) -> str | None:
        """Begin here and now: None, or why it cannot be done here (then it is skipped)."""
        self.skipped, self.path, self.dwa_result = None, None, None
        return None

    def take_notes(self) -> list[str]:
        """The notes since the last call (and forget them)."""
        notes, self.notes = self.notes, []
        return notes

    def step(self, ctx: RecoveryContext) -> tuple[bool, Cmd | None]:
        """One cycle: whether it is done, and the velocity to command (None: none
        this cycle, the last one stands)."""
        raise NotImplementedError
