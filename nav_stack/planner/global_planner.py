"""Global planner: ROS global_planner's costs, searched exactly, with the real footprint.

**Traversal cost** (global_planner ``getCost``). A cell with costmap value ``c`` is
passable when ``c < lethal_cost − 1``, or ``c == 255`` (NO_INFORMATION) and
``allow_unknown``; it then costs

    tc(c) = min(neutral_cost + cost_factor · c, lethal_cost − 1)

and otherwise it is impassable. With ``outline_map`` the costmap's border cells are
impassable (ROS marks them LETHAL). The start cell is where the robot is: as ROS's
``clearRobotCell`` does, it may be left whatever its cost, unless it holds
LETHAL_OBSTACLE (the robot cannot be inside an obstacle: that is reported).

**Graph** (:mod:`nav_stack.planner.graph`). One node per cell, 8-connected: a step to
one of the 4 side neighbours weighs ``tc(target)``, a diagonal step ``√2 · tc(target)``
and needs both cells beside the diagonal passable (no cutting between two blocked
cells that touch at a corner). ROS's DijkstraExpansion propagates on 4 neighbours with
a quadratic interpolation and follows the potential's gradient; here the 8-connected
grid path itself is the plan (``use_grid_path`` semantics), which keeps the cost
exact and checkable.

**Cost of a path** ``c_0 … c_n`` (cells): ``Σ_{i=1..n} len_i · tc(c_i)``, the
traversal cost of each cell entered, times the step's length in cells (1 or √2); the
start cell is not counted. On a 4-connected path this is exactly the sum of the cells'
traversal costs. ``PlanResult.cost`` is this sum, recomputed from the path.

**Search.** ``dijkstra`` and ``astar`` both return a minimum-cost path of that graph
(the same cost; ties may pick different cells), with a compiled search that stops when
it settles the goal (:mod:`nav_stack.planner.search`, numba). Dijkstra keeps its queue
in buckets as wide as the smallest step cost, so every cell of the current bucket is
final and none needs a heap. A* is the same search keyed on ``g + h``, with
``h = (1 − 1/64) · min_cost ·`` the octile distance to the goal (``min_cost`` the free
cell's cost, normally ``neutral_cost``): consistent, so exact, and 1/64 short of
``min_cost`` × octile so that every step raises the key by at least ``min_cost / 64``,
which keeps that bucket order exact for A* too (with the full ``min_cost`` × octile,
steps toward the goal on free cells leave the key unchanged and the queue would need a
heap: about twice as slow, measured). navexec's A* keeps ``cost_factor``, unlike ROS's. A
search that does not reach the goal has settled every cell the start can reach.

**Parameters' effects.** A path's cost is ``neutral_cost · L + cost_factor · F``
below the cap, with ``L`` its length in cells and ``F`` the costmap values along it.
For two exact optimal paths under ``n_a > n_b`` (same ``cost_factor``), adding the two
optimality inequalities gives ``(n_a − n_b)(L_a − L_b) <= 0``: raising
``neutral_cost`` can only shorten the path, lowering it only lengthens it (the path
keeps further into low-cost space); likewise raising ``cost_factor`` can only lower
``F``, keeping the path away from inflated cells. navigation.md's "lowering
neutral_cost gives straighter paths" describes ROS's interpolated potential; for
the length of an exact path it is the other way round (tests/test_planner.py
measures both on real maps).

**Goal.** A goal that cannot be reached (impassable cell or another connected
component) moves, with ``default_tolerance`` > 0, to the reachable cell nearest to
it within that distance (ties: the cheaper cell); otherwise there is no plan, with a
reason. A passable goal's search tells which cells are reachable when it fails; for a
blocked goal the nearest passable cell within the tolerance is searched for first, and
only if the start cannot reach it do the cells that search settled decide. Off-map
start or goal: no plan, with a reason.

**Path.** ``(N, 3)`` poses ``[x, y, θ]`` in the costmap's frame: the start position,
the centres of the cells in between and the goal position (the chosen cell's centre
when the goal was moved), ``N >= 2``. Headings follow ``orientation_mode``
(:func:`orient_path`, global_planner's ``OrientationFilter``).

**Footprint.** With a footprint, the path is checked with the real polygon at the
headings the robot drives it (:func:`nav_stack.planner.footprint.check_path`,
including the turns in place at the start and the goal). Where it does not fit and
``footprint_mode`` is ``"replan"``, the planner searches again on the same graph with
one more rule: a step in direction d is allowed only where the footprint at the
step's heading fits at both of its cells (a heading-dependent configuration space,
:func:`nav_stack.planner.footprint.fit_maps`). That second search only runs when the
first path does not fit, so ordinary plans stay fast; it works on windows of the map
that grow until the path found is provably optimal (:meth:`GlobalPlanner._fit_search`).
Remaining conflicts (for example turns in place at a tight corner, which a 2-D search
does not model) are reported in ``PlanResult.footprint_conflicts``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, Costmap2D
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D, angle_diff, wrap_angle
from navexec.nav_stack.planner import footprint as planner_footprint
from navexec.nav_stack.planner.footprint import (
    FootprintConflict,
    FootprintRaster,
    blocked_cells,
    check_path,
    fit_maps,
)
from navexec.nav_stack.planner.graph import (
    MOVE_HEADING,
    SQRT2,
    cells_of,
    cost_table,
    ellipse_window,
    node,
    octile,
    padded_grid,
)
from navexec.nav_stack.planner.search import ASTAR_SCALE, SearchSpace, search, walk, warm_up

PLANNERS: tuple[str, ...] = ("dijkstra", "astar")

#: ROS OrientationFilter modes.
NONE, FORWARD, INTERPOLATE, FORWARDTHENINTERPOLATE, BACKWARD, LEFTWARD, RIGHTWARD = range(7)
ORIENTATION_MODES: tuple[str, ...] = (
    "none",
    "forward",
    "interpolate",
    "forward_then_interpolate",
    "backward",
    "leftward",
    "rightward",
)
FOOTPRINT_MODES: tuple[str, ...] = ("off", "check", "replan")


@dataclass(frozen=True)
class PlannerParams:
    """The global_planner parameters the planner uses, under their ROS names."""

    lethal_cost: int = 253
    neutral_cost: float = 50.0
    cost_factor: float = 3.0
    allow_unknown: bool = True
    default_tolerance: float = 0.0
    orientation_mode: int = FORWARD
    orientation_window_size: int = 1
    outline_map: bool = True
    use_dijkstra: bool = True

    def __post_init__(self) -> None:
        problems = []
        if not 1 <= self.lethal_cost <= 255:
            problems.append(f"lethal_cost must be in 1..255, got {self.lethal_cost}")
        for name in ("neutral_cost", "cost_factor", "default_tolerance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                problems.append(f"{name} must be a finite number >= 0, got {v}")
        if self.orientation_mode not in range(7):
            problems.append(f"orientation_mode must be 0..6, got {self.orientation_mode}")
        if self.orientation_window_size < 1:
            problems.append(
                f"orientation_window_size must be >= 1, got {self.orientation_window_size}"
            )
        if problems:
            raise InputError("GlobalPlanner: " + "; ".join(problems))

    @classmethod
    def from_section(cls, section: Mapping[str, Any]) -> PlannerParams:
        """From a ``GlobalPlanner`` parameter section (e.g. ``profile.nav.global_planner``)."""
        names = cls.__dataclass_fields__
        return cls(**{k: section[k] for k in names if k in section})

    @property
    def min_cost(self) -> float:
        """The smallest traversal cost a cell can have (the free cell's)."""
        return float(min(self.neutral_cost, self.lethal_cost - 1))

    @property
    def max_cost(self) -> float:
        """The largest traversal cost of a passable cell."""
        return float(max(self.lethal_cost - 1, self.min_cost))


def traversal_cost(data: NDArray[np.uint8], params: PlannerParams) -> NDArray[np.float64]:
    """ROS traversal cost of every cell of a costmap array; ``inf`` where impassable."""
    tc = _table(params)[data]
    if params.outline_map:
        tc[0, :] = tc[-1, :] = np.inf
        tc[:, 0] = tc[:, -1] = np.inf
    return tc


def _table(params: PlannerParams) -> NDArray[np.float64]:
    p = params
    return cost_table(p.lethal_cost, p.neutral_cost, p.cost_factor, p.allow_unknown)


def path_cost(cells: ArrayLike, tc: NDArray[np.float64]) -> float:
    """Cost of a cell path ``(N, 2)`` of ``[row, col]``: Σ step length · tc(cell entered)."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(cells) < 2:
        return 0.0
    step = np.abs(np.diff(cells, axis=0)) > 0
    moved = step[:, 0] | step[:, 1]  # a repeated cell (start == goal) costs nothing
    length = np.where(step[:, 0] & step[:, 1], SQRT2, 1.0)[moved]
    entered = cells[1:][moved]
    return float(np.sum(length * tc[entered[:, 0], entered[:, 1]]))


# --------------------------------------------------------------------------- orientation


def _forward_headings(xy: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """ROS ``setAngleBasedOnPositionDerivative`` for every point: the direction from
    point ``i − window`` to ``i + window`` (clipped to the path)."""
    n = len(xy)
    i = np.arange(n)
    i0 = np.maximum(i - window, 0)
    i1 = np.minimum(i + window, n - 1)
    d = xy[i1] - xy[i0]
    return np.arctan2(d[:, 1], d[:, 0])


def _interpolate(theta: NDArray[np.float64], i0: int, i1: int) -> None:
    """Headings ``i0..i1`` evenly from ``theta[i0]`` to ``theta[i1]``, the short way round.

    ROS adds ``increment · i`` from the path's start instead of from ``i0``, which is
    only right for ``i0 == 0``; this counts from ``i0``.
    """
    if i1 <= i0:
        return
    diff = float(angle_diff(theta[i1], theta[i0]))
    k = np.arange(i1 - i0 + 1)
    theta[i0 : i1 + 1] = theta[i0] + diff * k / (i1 - i0)


def orient_path(
    xy: ArrayLike, start_theta: float, goal_theta: float, mode: int, window: int = 1
) -> NDArray[np.float64]:
    """Headings of a path's points ``(N, 2)`` for ROS ``orientation_mode`` 0..6.

    The last point always takes the goal's heading (ROS appends the goal pose).
    0 none: the first point takes the start heading, the rest 0 (ROS leaves its
    identity quaternion everywhere but at the goal; navexec puts the start heading on
    the first point, which is where the robot is). 1 forward: each point faces along
    the path (``window`` points back and ahead). 2 interpolate: from the start heading
    to the goal heading evenly. 3 forward then interpolate: forward, then the last
    straight stretch (headings within 0.35 rad) turns evenly to the goal heading, the
    first point keeping the start heading. 4 backward, 5 leftward, 6 rightward: the
    forward heading plus π, −π/2 (the robot's left side leads), +π/2.
    """
    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    n = len(p)
    theta = np.zeros(n)
    if n == 0:
        return theta
    if mode == NONE:
        theta[0] = start_theta
    elif mode in (FORWARD, BACKWARD, LEFTWARD, RIGHTWARD):
        shift = {FORWARD: 0.0, BACKWARD: math.pi, LEFTWARD: -math.pi / 2, RIGHTWARD: math.pi / 2}
        theta = _forward_headings(p, window) + shift[mode]
    elif mode == INTERPOLATE:
        theta[0] = start_theta
        theta[-1] = goal_theta
        _interpolate(theta, 0, n - 1)
    elif mode == FORWARDTHENINTERPOLATE:
        theta = _forward_headings(p, window)
        i = 0
        if n >= 3:
            i = n - 3
            last = theta[i]
            while i > 0 and abs(float(angle_diff(theta[i - 1], last))) <= 0.35:
                i -= 1
        theta[0] = start_theta
        theta[-1] = goal_theta
        _interpolate(theta, i, n - 1)
    else:
        raise InputError(f"orientation_mode must be 0..6, got {mode}")
    theta[-1] = goal_theta
    return np.asarray(wrap_angle(theta), dtype=float)


# --------------------------------------------------------------------------- results


@dataclass
class PlanResult:
    """The outcome of :meth:`GlobalPlanner.make_plan`.

    ``path`` is ``(N, 3)`` in the costmap's frame (empty when not found); ``cost`` the
    path's cost (module docstring); ``expansions`` the nodes settled by all search
    rounds; ``goal`` the goal planned to (moved by ``default_tolerance``, or None);
    ``footprint_conflicts`` where the footprint still does not fit.
    """

    found: bool
    path: NDArray[np.float64]
    cost: float
    length_m: float
    expansions: int
    time_ms: float
    reason: str | None = None
    footprint_conflicts: list[FootprintConflict] = field(default_factory=list)
    planner: str = "dijkstra"
    goal: Pose2D | None = None
    footprint_replanned: bool = False

    def to_json(self) -> dict[str, Any]:
        """The ``navexec plan --json`` object (``cost`` is null when there is no path)."""
        return {
            "found": self.found,
            "length_m": self.length_m,
            "cost": self.cost if math.isfinite(self.cost) else None,
            "expansions": self.expansions,
            "time_ms": self.time_ms,
            "path": [[float(v) for v in row] for row in self.path],
        }


def _no_plan(reason: str, planner: str, t0: float, expansions: int = 0) -> PlanResult:
    return PlanResult(
        found=False,
        path=np.empty((0, 3)),
        cost=math.inf,
        length_m=0.0,
        expansions=expansions,
        time_ms=(time.perf_counter() - t0) * 1e3,
        reason=reason,
        planner=planner,
    )


def _as_pose(p: Pose2D | ArrayLike, what: str) -> Pose2D:
    try:
        pose = p if isinstance(p, Pose2D) else Pose2D.from_array(p)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be (x, y, theta), got {p!r}") from exc
    if not all(math.isfinite(v) for v in pose):
        raise InputError(f"{what} must be finite, got ({pose.x}, {pose.y}, {pose.theta})")
    return pose


# --------------------------------------------------------------------------- planner


class GlobalPlanner:
    """Plans on a :class:`~nav_stack.costmap.grid.Costmap2D` (module docstring).

    ``footprint`` ((N, 2) polygon in base_link) enables the footprint test;
    ``footprint_mode``: ``"off"``, ``"check"`` (report only) or ``"replan"`` (search
    again where it does not fit; the default). ``unknown_is_obstacle``: whether the
    body may cover unknown cells (the local planner says no). Constructing a planner
    compiles the search kernels (or loads them from numba's cache,
    :func:`nav_stack.planner.search.warm_up`), once per process, so that no plan pays
    for it. The planner keeps its work arrays between plans (one copy of the costmap
    and the search's per-cell arrays); a planner is not for two threads at once.
    """

    def __init__(
        self,
        params: PlannerParams | None = None,
        *,
        footprint: ArrayLike | None = None,
        footprint_mode: str = "replan",
        n_headings: int = 72,
        unknown_is_obstacle: bool = True,
    ) -> None:
        self.params = params or PlannerParams()
        if footprint_mode not in FOOTPRINT_MODES:
            raise InputError(
                f"footprint_mode must be one of {', '.join(FOOTPRINT_MODES)}, "
                f"got {footprint_mode!r}"
            )
        self.footprint = None if footprint is None else np.asarray(footprint, dtype=float)
        self.footprint_mode = footprint_mode if footprint is not None else "off"
        self.n_headings = n_headings
        self.unknown_is_obstacle = unknown_is_obstacle
        self._lut = _table(self.params)
        self._grid: NDArray[np.uint8] | None = None
        self._space: SearchSpace | None = None
        self._raster: FootprintRaster | None = None
        warm_up()
        planner_footprint.warm_up()

    @classmethod
    def from_section(cls, section: Mapping[str, Any], **kwargs: Any) -> GlobalPlanner:
        """From a ``GlobalPlanner`` section (``profile.nav.global_planner``)."""
        return cls(PlannerParams.from_section(section), **kwargs)

    # ---------------------------------------------------------------- main entry

    def make_plan(
        self,
        costmap: Costmap2D,
        start: Pose2D | ArrayLike,
        goal: Pose2D | ArrayLike,
        planner: str | None = None,
    ) -> PlanResult:
        """A minimum-cost path from ``start`` to ``goal`` (poses in the costmap's frame).

        ``planner``: ``"dijkstra"`` or ``"astar"`` (default: ``use_dijkstra``).
        """
        t0 = time.perf_counter()
        if planner is None:
            planner = "dijkstra" if self.params.use_dijkstra else "astar"
        if planner not in PLANNERS:
            raise InputError(f"planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
        start = _as_pose(start, "start")
        goal = _as_pose(goal, "goal")

        s_cell = costmap.world_to_cell([start.x, start.y])
        g_cell = costmap.world_to_cell([goal.x, goal.y])
        if not costmap.in_bounds(s_cell):
            return _no_plan(f"start {_xy(start)} is off the costmap ({_extent(costmap)})",
                            planner, t0)
        if not costmap.in_bounds(g_cell):
            return _no_plan(f"goal {_xy(goal)} is off the costmap ({_extent(costmap)})",
                            planner, t0)
        sr, sc = int(s_cell[1]), int(s_cell[0])
        gr, gc = int(g_cell[1]), int(g_cell[0])
        if costmap.data[sr, sc] == LETHAL_OBSTACLE:
            return _no_plan(f"start in lethal cell {_xy(start)}", planner, t0)

        grid = self._grid = padded_grid(costmap.data, self.params.outline_map, self._grid)
        if self._space is None or self._space.shape != grid.shape:
            self._space = SearchSpace(*grid.shape)
        if (gr, gc) == (sr, sc):
            cells, expansions, target, moved = np.array([[sr, sc], [sr, sc]]), 0, (gr, gc), False
        else:
            if not self._can_leave(grid, sr, sc):
                return _no_plan(
                    f"start {_xy(start)} is boxed in: no passable cell next to it", planner, t0
                )
            found = self._reach(costmap, grid, (sr, sc), goal, (gr, gc), planner)
            if isinstance(found, str):
                return _no_plan(found, planner, t0)
            cells, expansions, target, moved = found
        goal_used = goal if not moved else Pose2D(
            *costmap.cell_to_world([target[1], target[0]]), goal.theta
        )
        path = self._poses(costmap, cells, start, goal_used)
        result = PlanResult(
            found=True,
            path=path,
            cost=self._cost(cells),
            length_m=_length(path),
            expansions=expansions,
            time_ms=0.0,
            planner=planner,
            goal=goal_used if moved else None,
        )
        if self.footprint_mode != "off":
            self._footprint(result, costmap, cells, start, goal_used, planner)
        result.time_ms = (time.perf_counter() - t0) * 1e3
        return result

    # ---------------------------------------------------------------- pieces

    def _passable(self, grid: NDArray[np.uint8], r: int, c: int) -> bool:
        return bool(np.isfinite(self._lut[grid[r + 1, c + 1]]))

    def _can_leave(self, grid: NDArray[np.uint8], r: int, c: int) -> bool:
        """The start cell or one of its side neighbours is passable (a diagonal step
        out needs both of its sides passable, so no other way out exists)."""
        around = grid[[r + 1, r + 1, r + 1, r, r + 2], [c + 1, c, c + 2, c + 1, c + 1]]
        return bool(np.any(np.isfinite(self._lut[around])))

    def _cost(self, cells: NDArray[np.int64]) -> float:
        """The path's cost (module docstring) from the padded grid and the cost table."""
        assert self._grid is not None
        tc = self._lut[self._grid[cells[:, 0] + 1, cells[:, 1] + 1]]
        if len(cells) < 2:
            return 0.0
        step = np.abs(np.diff(cells, axis=0)) > 0
        moved = step[:, 0] | step[:, 1]  # a repeated cell (start == goal) costs nothing
        length = np.where(step[:, 0] & step[:, 1], SQRT2, 1.0)[moved]
        return float(np.sum(length * tc[1:][moved]))

    def _hmin(self, planner: str) -> float:
        """A*'s heuristic scale (``search.ASTAR_SCALE`` × min_cost); 0 for Dijkstra."""
        return ASTAR_SCALE * self.params.min_cost if planner == "astar" else 0.0

    def _reach(
        self,
        costmap: Costmap2D,
        grid: NDArray[np.uint8],
        s: tuple[int, int],
        goal: Pose2D,
        g: tuple[int, int],
        planner: str,
    ) -> tuple[NDArray[np.int64], int, tuple[int, int], bool] | str:
        """A minimum-cost path to the goal cell, or to the cell ``default_tolerance``
        moves it to: (cells, expansions, target cell, moved), or why there is none.

        A passable goal is searched for; a search that does not reach it has settled
        every reachable cell, and the moved goal is the best of those. A blocked goal
        moves to the best passable cell within the tolerance when that one is
        reachable (one search to it), else to the best reachable one.
        """
        assert self._space is not None
        w = costmap.width
        hmin = self._hmin(planner)
        s_node = node(w, *s)
        tol = self.params.default_tolerance
        expansions = 0
        if self._passable(grid, *g):
            res = search(grid, self._lut, self._space, s_node, node(w, *g), hmin)
            if res.found:
                return cells_of(w, res.nodes), res.settled, g, False
            expansions = res.settled
            exhausted = True
        else:
            exhausted = False
        candidates = self._near_goal(costmap, grid, goal, g) if tol > 0 else None
        if candidates is not None and not exhausted:
            best = _best(*candidates, None)
            if best is not None:
                res = search(grid, self._lut, self._space, s_node, node(w, *best), hmin)
                expansions += res.settled
                if res.found:
                    return cells_of(w, res.nodes), expansions, best, True
                exhausted = True  # it settled every cell the start reaches
        if candidates is not None and exhausted:
            reached = self._space.settled().reshape(grid.shape)
            best = _best(*candidates, reached)
            if best is not None:
                nodes = walk(self._space, s_node, node(w, *best))
                if len(nodes) == 1:  # the start cell itself
                    nodes = np.repeat(nodes, 2)
                return cells_of(w, nodes), expansions, best, True
        where = f" and no reachable cell within default_tolerance {tol:g} m" if tol > 0 else ""
        if not self._passable(grid, *g):
            value = int(costmap.data[g])
            return f"goal {_xy(goal)} is in a blocked cell (cost {value}){where}"
        return f"goal {_xy(goal)} unreachable from the start{where}"

    def _near_goal(
        self, costmap: Costmap2D, grid: NDArray[np.uint8], goal: Pose2D, g: tuple[int, int]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """Passable cells whose centres lie within ``default_tolerance`` of the goal:
        rows, columns, distances to the goal and traversal costs."""
        tol = self.params.default_tolerance
        r = math.ceil(tol / costmap.resolution) + 1
        r0, r1 = max(g[0] - r, 0), min(g[0] + r + 1, costmap.height)
        c0, c1 = max(g[1] - r, 0), min(g[1] + r + 1, costmap.width)
        rows, cols = np.mgrid[r0:r1, c0:c1]
        centres = costmap.cell_to_world(np.stack([cols, rows], axis=-1))
        dist = np.hypot(centres[..., 0] - goal.x, centres[..., 1] - goal.y)
        tc = self._lut[grid[r0 + 1 : r1 + 1, c0 + 1 : c1 + 1]]
        ok = (dist <= tol) & np.isfinite(tc)
        return rows[ok], cols[ok], dist[ok], tc[ok]

    def _poses(
        self, costmap: Costmap2D, cells: NDArray[np.int64], start: Pose2D, goal: Pose2D
    ) -> NDArray[np.float64]:
        """Path poses: start, cell centres, goal; headings by orientation_mode."""
        xy = costmap.cell_to_world(cells[:, ::-1])
        xy[0] = (start.x, start.y)
        xy[-1] = (goal.x, goal.y)
        p = self.params
        th = orient_path(xy, start.theta, goal.theta, p.orientation_mode,
                         p.orientation_window_size)
        return np.column_stack([xy, th])

    def _motion(self, path: NDArray[np.float64], start: Pose2D) -> tuple[NDArray, NDArray]:
        """The poses the robot drives through to follow ``path``, for the footprint test.

        Modes that set the heading along the path (1, 4, 5, 6) are driven as given; for
        the others the robot drives forward (the heading of travel). The start pose and
        the turns in place at the start and at the goal are included. Returns the poses
        and the path index of each.
        """
        p = self.params
        n = len(path)
        if p.orientation_mode in (FORWARD, BACKWARD, LEFTWARD, RIGHTWARD):
            travel = path[:, 2].copy()
            travel[-1] = travel[-2] if n >= 2 else travel[-1]
        else:
            travel = _forward_headings(path[:, :2], max(1, p.orientation_window_size))
            if n >= 2:
                travel[-1] = travel[-2]
        poses = np.vstack([
            [start.x, start.y, start.theta],
            np.column_stack([path[:, :2], travel]),
            path[-1:],
        ])
        owner = np.concatenate([[0], np.arange(n), [n - 1]])
        return poses, owner

    def _check(
        self, costmap: Costmap2D, path: NDArray[np.float64], start: Pose2D
    ) -> list[FootprintConflict]:
        raster = self._footprint_raster(costmap.resolution)
        poses, owner = self._motion(path, start)
        found = check_path(poses, costmap, raster, unknown_is_obstacle=self.unknown_is_obstacle)
        worst: dict[int, int] = {}
        for c in found:
            i = int(owner[c.index])
            worst[i] = max(worst.get(i, 0), c.max_cost)
        return [
            FootprintConflict(i, Pose2D(*(float(v) for v in path[i])), worst[i])
            for i in sorted(worst)
        ]

    def _footprint_raster(self, resolution: float) -> FootprintRaster:
        if self._raster is None or self._raster.resolution != resolution:
            assert self.footprint is not None
            self._raster = FootprintRaster(self.footprint, resolution, self.n_headings)
        return self._raster

    def _footprint(
        self,
        result: PlanResult,
        costmap: Costmap2D,
        cells: NDArray[np.int64],
        start: Pose2D,
        goal: Pose2D,
        planner: str,
    ) -> None:
        """Check the path with the footprint; search again where it does not fit."""
        conflicts = self._check(costmap, result.path, start)
        result.footprint_conflicts = conflicts
        if not conflicts or self.footprint_mode != "replan":
            return
        s = (int(cells[0, 0]), int(cells[0, 1]))
        g = (int(cells[-1, 0]), int(cells[-1, 1]))
        fitted, expansions = self._fit_search(costmap, s, g, result.cost, planner)
        result.expansions += expansions
        result.footprint_replanned = True
        if fitted is None:
            result.reason = (
                f"footprint does not fit at {len(conflicts)} poses and no path where it "
                "fits was found"
            )
            return
        path = self._poses(costmap, fitted, start, goal)
        new_conflicts = self._check(costmap, path, start)
        if len(new_conflicts) <= len(conflicts):
            result.path = path
            result.cost = self._cost(fitted)
            result.length_m = _length(path)
            result.footprint_conflicts = new_conflicts

    def _fit_search(
        self, costmap: Costmap2D, s: tuple[int, int], g: tuple[int, int], plain: float,
        planner: str,
    ) -> tuple[NDArray[np.int64] | None, int]:
        """A minimum-cost path ``s`` → ``g`` where the footprint fits (module
        docstring), and the expansions.

        The fit maps cost a dilation per heading, so each round makes them only on
        the window holding every cell ``v`` with ``LB(s, v) + LB(v, g) <= U``
        (``LB``: ``min_cost`` × octile distance), starting from ``U`` = 1.25 × the
        plain path's cost ``plain`` (a lower bound: the footprint only takes steps
        away). A path found of cost ``C <= U`` is optimal, since every cheaper path
        lies in the window; for ``C > U`` one more round with ``U = C`` is. No path:
        ``U`` grows (its excess over ``plain`` doubles) until the window is the map.
        """
        assert self._grid is not None and self._space is not None
        w = costmap.width
        shape = (costmap.height, costmap.width)
        whole = (0, shape[0], 0, shape[1])
        min_cost = self.params.min_cost
        lower = max(plain, min_cost * octile(s, g))
        upper = 1.25 * lower + 20.0 * SQRT2 * self.params.max_cost
        expansions = 0
        while True:
            window = ellipse_window(shape, s, g, upper / min_cost) if min_cost > 0 else whole
            res = search(self._grid, self._lut, self._space, node(w, *s), node(w, *g),
                         self._hmin(planner), self.fit_bits(costmap, window, s))
            expansions += res.settled
            if res.found:
                fitted = cells_of(w, res.nodes)
                cost = self._cost(fitted)
                if cost <= upper or window == whole:
                    return fitted, expansions
                upper = cost  # the optimum lies in the window of its cost
                continue
            if window == whole:
                return None, expansions
            upper = lower + 2.0 * (upper - lower)

    def fit_bits(
        self, costmap: Costmap2D, window: tuple[int, int, int, int], start: tuple[int, int]
    ) -> NDArray[np.uint8]:
        """The footprint rule as per-cell bits on the padded grid: bit ``d`` is set
        where the footprint at move ``d``'s heading fits (a step in direction ``d``
        needs it at both of its cells; the search waives it at the start cell, where
        the robot already is). Cells outside ``window`` (rows ``r0:r1``, columns
        ``c0:c1``) get no bits, which keeps the search inside it."""
        raster = self._footprint_raster(costmap.resolution)
        blocked = blocked_cells(costmap, self.unknown_is_obstacle)
        r0, r1, c0, c1 = window
        fit = fit_maps(blocked, raster, MOVE_HEADING, window)
        bits = np.zeros((costmap.height + 2, costmap.width + 2), np.uint8)
        inner = bits[r0 + 1 : r1 + 1, c0 + 1 : c1 + 1]
        for d in range(len(MOVE_HEADING)):
            inner |= fit[d].astype(np.uint8) << d
        if not (r0 <= start[0] < r1 and c0 <= start[1] < c1):
            raise ValueError(f"start {start} outside the window {window}")
        return bits


def _best(
    rows: NDArray[np.int64],
    cols: NDArray[np.int64],
    dist: NDArray[np.float64],
    tc: NDArray[np.float64],
    reached: NDArray[np.bool_] | None,
) -> tuple[int, int] | None:
    """The candidate nearest to the goal (ties: the cheaper cell, then the first in
    row-major order), among those ``reached`` (padded grid) when given."""
    if reached is not None:
        ok = reached[rows + 1, cols + 1]
        rows, cols, dist, tc = rows[ok], cols[ok], dist[ok], tc[ok]
    if rows.size == 0:
        return None
    nearest = np.flatnonzero(dist == dist.min())
    k = nearest[int(np.argmin(tc[nearest]))]
    return int(rows[k]), int(cols[k])


def _length(path: NDArray[np.float64]) -> float:
    if len(path) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(path[:, :2], axis=0).T)))


def _xy(p: Pose2D) -> str:
    return f"({p.x:.3f}, {p.y:.3f})"


def _extent(cm: Costmap2D) -> str:
    x0, y0 = cm.origin
    w, h = cm.size_m
    return f"x {x0:g}..{x0 + w:g}, y {y0:g}..{y0 + h:g}"
