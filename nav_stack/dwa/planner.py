"""The DWA local planner of ROS's dwa_local_planner, over every sample and step at once.

One call of :meth:`DWAPlanner.compute` is one control cycle (``1/controller_frequency``)
of ``DWAPlannerROS::computeVelocityCommands`` (with move_base's goal check first):

1. **Local plan.** The global plan (already in the costmap's frame) from its first
   point within ``max(width, height)/2`` of the robot up to the next point beyond
   (``transformGlobalPlan``); with ``prune_plan`` the points before the first one
   within 1 m are dropped for good (``prunePlan``). A new plan (different points)
   clears the oscillation flags and the goal latch, as ``setPlan`` does.
2. **Goal.** Reached when within ``xy_goal_tolerance`` (or latched there with
   ``latch_xy_goal_tolerance``), within ``yaw_goal_tolerance`` of the goal heading and
   stopped (``|vθ| <= theta_stopped_vel``, ``|v| <= trans_stopped_vel``): command zero.
   Within the position tolerance but not reached, ``LatchedStopRotateController``
   takes over: it first decelerates at the acceleration limits over one period until
   stopped, then turns in place with ``vθ = clamp(|Δθ|)`` within the limits, the
   acceleration window and ``sqrt(2·acc_lim_th·|Δθ|)`` (so it can stop on the goal
   heading); each of those commands is rolled out and scored like a sample and sent
   only if valid.
3. **Sampling and rollout** (:mod:`nav_stack.dwa.trajectories`): the dynamic window,
   ``vx_samples × vy_samples × vth_samples`` samples, one trajectory per sample,
   ``(S, T, 3)`` poses at once.
4. **Critics**, ROS's set and scales (``DWAPlanner::reconfigure``):

   - oscillation: a sample reversing a direction locked by the flags is rejected;
   - obstacle: the footprint at every trajectory pose
     (:class:`~nav_stack.footprint_check.FootprintChecker`): rejected if it touches a
     lethal, unknown or off-map cell, else ``occdist_scale ×`` the largest (or with
     ``sum_scores`` the summed) footprint cost along it;
   - goal_front: ``goal_distance_bias·res ×`` the local-goal grid distance at the
     point ``forward_point_distance`` ahead of the last pose, toward the plan's end
     pushed out by that distance along the robot→goal direction;
   - alignment: ``path_distance_bias·res ×`` the path grid distance at that forward
     point, switched off within ``forward_point_distance·sqrt(cheat_factor)`` of the
     plan's end;
   - path / goal: ``path_distance_bias·res`` / ``goal_distance_bias·res ×`` the path /
     local-goal grid distance (:mod:`nav_stack.dwa.mapgrid`) at the last pose; a
     trajectory with any pose off the map, on a blocked cell or cut off from the
     targets is rejected (the forward-point critics reject only for off-map points);
   - twirling: ``twirling_scale × |vθ|``.

   A critic whose scale is 0 is skipped, rejections included — except the obstacle
   critic: ROS also skips collision checking when ``occdist_scale`` is 0, navexec never
   does. The lowest total wins; ties go to the first sample in ROS's order.
5. **Result.** The winner's velocity, or zero with a reason when every sample was
   rejected; the oscillation flags are updated from the winner
   (``updateOscillationFlags``).

Oscillation suppression (``OscillationCostFunction``): when the chosen ``vx`` changes
sign (and, while ``|vx| <= min_vel_trans``, ``vy`` or ``vθ``), the new sign is locked
in until the robot has moved ``oscillation_reset_dist`` or turned
``oscillation_reset_angle`` from where a lock was last set (here the turn is measured
wrapped; ROS subtracts raw headings).

``short_horizon_retries`` (navexec, 0 by default): when every sample collides within
``sim_time``, score them again over ``sim_time / 2``, then ``/ 4``, ...: constant
velocities for four seconds swing the long robot's rear through a wall where a short
correcting turn is free (a robot wedged at a slight angle in a tight passage).

``escape_margin`` (navexec, 0 by default): when the footprint check (which may
overhang the footprint by ``footprint_bulge``) finds the robot's own pose in
collision, every trajectory collides and ROS's DWA stops for good; with a margin, the
lethal cells within it of the footprint count as inscribed for that cycle, so moving
away or along becomes possible (a person who stopped a few centimetres from the body);
no rollout may bring one of those cells nearer the body than it is, or than half a
cell's diagonal (:mod:`nav_stack.dwa.escape`): out, never deeper.

``tail_point_distance`` (navexec, 0 by default): a point that far behind base_link at
each rollout's end is scored against the plan, as ``alignment`` scores the forward
point (weight ``path_distance_bias``). The long robot pivots at its front, so the
forward point alone lets the body hang off the plan at an angle; entering a tight
passage so, it wedges.

``judged_xy_goal_tolerance`` (navexec, 0 = off; :meth:`DWAPlanner.from_profile` aims
inside the profile's tolerances by ``goal_aim`` and sets this to the profile's
``xy_goal_tolerance``): a robot that stays ``SETTLE_TIME`` within it but short of the
aimed ``xy_goal_tolerance`` takes its position as reached (for as long as it stays
within the judged tolerance), and turns to the goal heading.

Where navexec differs from ROS besides the above: the footprint check covers the
whole footprint area exactly instead of its Bresenham outline (so unknown cells under
the body reject a pose, not only on its outline), and its cost is an upper bound of
the outline's largest cost (see :mod:`nav_stack.footprint_check`); the pose at
``sim_time`` must be free too (ROS keeps only the poses before each step, so a slow
sample's single pose is the robot's own and its motion goes unchecked); rejected samples
are reported with the first failing test in navexec's order (limits, oscillation,
off-map, blocked, unreachable, collision), cheapest first, where ROS stops at the
first failing critic in its own order; ``DWAResult.state`` adds ``"stopping"`` for the
stop-rotate controller's deceleration.

``plan_relative_obstacle_cost`` (navexec, off by default). With ROS's absolute cost a
passage narrower than the footprint plus twice the inscribed radius costs
``occdist_scale · 253`` wherever the robot is in it (every outline cell is within the
inscribed radius of a wall), so entering loses to stopping short whenever the goal
critics gain less than that within one window: the reference robot (occdist 0.01,
biases 0.6 / 0.8) slows to a stop before a 0.95 m corridor and creeps there. With the
option, a trajectory pays only the footprint cost *beyond* the largest cost the plan
itself meets between the robot and the plan point nearest the trajectory's end (the
plan sampled every 5 cm, heading along it, and never less than the cost at the
robot's pose): a passage the plan must go through is no longer a penalty, drifting
toward its walls still is.

Speed: the per-pose loops (the grid and forward-point tests, the end points' cells,
the footprint check, the rollout's assembly, the distance fields) are compiled with
numba and written to give the vectorised formulas' results bit for bit; the kernels
are compiled (or loaded from numba's cache) when a planner is constructed
(:func:`warm_up`), never inside a cycle.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.costmap.grid import INSCRIBED_INFLATED_OBSTACLE, Costmap2D
from navexec.nav_stack.dwa.escape import EscapeGuard, escape_costmap
from navexec.nav_stack.dwa.escape import warm_up as escape_warm_up
from navexec.nav_stack.dwa.mapgrid import DistanceField, MapGrid
from navexec.nav_stack.dwa.mapgrid import warm_up as mapgrid_warm_up
from navexec.nav_stack.dwa.params import DWAParams
from navexec.nav_stack.dwa.trajectories import dynamic_window, rollout, sample_grid
from navexec.nav_stack.dwa.trajectories import warm_up as trajectories_warm_up
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.footprint_check import (
    FootprintChecker,
    InflationCostModel,
    footprint_radii,
    kernel_array,
)
from navexec.nav_stack.geometry import Pose2D, angle_diff
from navexec.nav_stack.planner.search import jit, once

__all__ = [
    "REASONS",
    "STATES",
    "DWAParams",
    "DWAPlanner",
    "DWAResult",
]

#: Values of :attr:`DWAResult.state`.
STATES = ("driving", "stopping", "rotating_to_goal", "goal_reached", "no_valid_trajectory")

#: Rejection codes of :attr:`DWAResult.rejections` (0: scored).
SCORED = 0
NOT_GENERATED = 1  # below the minimum / above the maximum velocity, or no motion
OSCILLATION = 2  # reverses a direction the oscillation flags lock
OFF_MAP = 3  # a pose (or its forward point) leaves the local costmap
BLOCKED_CELL = 4  # a pose on a blocked (inscribed / lethal / unknown) cell of the grid
UNREACHED = 5  # a pose on a cell cut off from the path or the local goal
COLLISION = 6  # the footprint touches a lethal, unknown or off-map cell
REASONS = {
    SCORED: "scored",
    NOT_GENERATED: "outside the velocity limits",
    OSCILLATION: "locked by oscillation suppression",
    OFF_MAP: "leaves the local costmap",
    BLOCKED_CELL: "crosses an inscribed or lethal cell",
    UNREACHED: "cut off from the path or the local goal",
    COLLISION: "footprint in collision",
}


@dataclass
class DWAResult:
    """One control cycle's outcome.

    ``cmd`` is ``(v, ω)`` to send (``cmd_vy``: the sideways part, 0 unless the limits
    allow ``vy``). ``trajectory`` ``(T, 3)``: the chosen (or checked stop/rotate)
    trajectory, None when nothing was valid. ``samples`` ``(S, 3)`` as ``(vx, vy, vθ)``,
    ``trajectories`` ``(S, T, 3)`` (trajectory ``s`` is its first ``lengths[s]`` poses),
    ``scores`` ``(S,)`` with ``inf`` where rejected, ``rejections`` the codes of
    :data:`REASONS`, ``costs`` each critic's scaled cost per sample. ``reason`` says why
    nothing valid was found (None otherwise). Headings are continuous.
    """

    cmd: tuple[float, float]
    state: str
    goal_reached: bool = False
    reason: str | None = None
    cmd_vy: float = 0.0
    trajectory: NDArray[np.float64] | None = None
    samples: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    trajectories: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 1, 3)))
    lengths: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    scores: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    rejections: NDArray[np.int8] = field(default_factory=lambda: np.zeros(0, np.int8))
    costs: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    best: int | None = None
    local_plan: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    local_goal: NDArray[np.float64] | None = None

    @property
    def valid(self) -> bool:
        """A command was found (or the goal is reached)."""
        return self.state != "no_valid_trajectory"


class _Oscillation:
    """base_local_planner's OscillationCostFunction flags."""

    def __init__(self) -> None:
        self.reset()
        self.prev = np.zeros(3)

    def reset(self) -> None:
        self.pos_only = [False, False, False]  # per axis x, y, th: only positive allowed
        self.neg_only = [False, False, False]
        self.moving_pos = [False, False, False]
        self.moving_neg = [False, False, False]

    def forbidden(self, vel: NDArray[np.float64]) -> NDArray[np.bool_]:
        out = np.zeros(len(vel), dtype=bool)
        for axis in range(3):
            if self.pos_only[axis]:
                out |= vel[:, axis] < 0.0
            if self.neg_only[axis]:
                out |= vel[:, axis] > 0.0
        return out

    def update(self, pos: NDArray[np.float64], cmd: NDArray[np.float64], p: DWAParams) -> None:
        """``updateOscillationFlags`` after a valid trajectory was chosen."""
        axes = [0] if abs(cmd[0]) > p.min_vel_trans else [0, 1, 2]
        flag_set = False
        for axis in axes:
            v = cmd[axis]
            if v < 0.0:
                if self.moving_pos[axis]:
                    self.neg_only[axis] = True
                    flag_set = True
                self.moving_pos[axis] = False
                self.moving_neg[axis] = True
            elif v > 0.0:
                if self.moving_neg[axis]:
                    self.pos_only[axis] = True
                    flag_set = True
                self.moving_neg[axis] = False
                self.moving_pos[axis] = True
        if flag_set:
            self.prev = np.array(pos, dtype=float)
        if any(self.pos_only) or any(self.neg_only):
            dist = math.hypot(pos[0] - self.prev[0], pos[1] - self.prev[1])
            turn = abs(float(angle_diff(pos[2], self.prev[2])))
            if dist > p.oscillation_reset_dist or turn > p.oscillation_reset_angle:
                self.reset()

    @property
    def locked(self) -> bool:
        return any(self.pos_only) or any(self.neg_only)


@dataclass
class _Cycle:
    """What one control cycle prepares once: maps, fields, plan, critic scales."""

    costmap: Costmap2D
    grid: MapGrid
    local_plan: NDArray[np.float64]
    path: DistanceField
    goal: DistanceField
    front: DistanceField
    local_goal: NDArray[np.float64] | None
    scales: dict[str, float]
    failure_lut: NDArray[np.uint8]  # per label: bit 1 blocked, 2 / 4 cut off from path / goal
    plan_ref: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None  # points, cost
    escape: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None  # cells, limits


class DWAPlanner:
    """ROS's DWA local planner: ``compute()`` once per control period.

    ``params``: :class:`DWAParams` (``DWAParams.from_section(profile.nav.dwa)``);
    ``footprint``: the padded footprint polygon ``(N, 2)`` in base_link, as the costmap
    uses it; ``cost_model``: the local costmap's inflation, which makes the footprint
    cost bound cheap and tight (see :class:`~nav_stack.footprint_check.FootprintChecker`).
    """

    def __init__(
        self,
        params: DWAParams,
        footprint: ArrayLike,
        *,
        cost_model: InflationCostModel | None = None,
        resolution: float = 0.025,
    ) -> None:
        if not isinstance(params, DWAParams):
            raise TypeError(f"DWAPlanner needs DWAParams, got {type(params).__name__}")
        self.params = params
        self.checker = FootprintChecker(
            footprint, resolution, bulge=params.footprint_bulge, cost_model=cost_model
        )
        self.footprint = self.checker.footprint
        warm_up()
        self._guard: EscapeGuard | None = None  # built on the first escape
        # the last costmaps' MapGrids: (origin and resolution, cells, grid), newest last
        self._grids: list[tuple[tuple[float, float, float], NDArray[np.uint8], MapGrid]] = []
        self._osc = _Oscillation()
        self._latched = False
        self._rotating = False
        self._near = 0  # cycles in a row within the judged tolerance but not the aimed one
        self._settled = False
        self._plan: NDArray[np.float64] | None = None
        self._pruned = 0

    @classmethod
    def from_profile(cls, profile: Any, **overrides: Any) -> DWAPlanner:
        """From a robot profile: ``nav.dwa`` (goal tolerances times ``goal_aim``), and the
        local costmap's padded footprint (costmap_2d ``padFootprint``) and inflation
        layer as the cost model."""
        section = profile.nav.dwa
        # navexec's goal_aim: the controller stops inside the tolerances it is judged at
        aim = float(section["goal_aim"])
        overrides.setdefault("judged_xy_goal_tolerance", float(section["xy_goal_tolerance"]))
        for key in ("xy_goal_tolerance", "yaw_goal_tolerance"):
            overrides.setdefault(key, aim * float(section[key]))
        params = DWAParams.from_section(section, **overrides)
        lc = profile.nav.local_costmap
        fp = lc.footprint_array()
        if fp is None:
            r = float(lc.robot_radius)
            a = np.arange(16) * (2.0 * math.pi / 16)
            fp = np.stack([np.cos(a) * r, np.sin(a) * r], axis=1)
        fp = np.asarray(fp, dtype=float)
        fp = fp + np.sign(fp) * float(lc.footprint_padding)
        model = None
        for name, layer in lc.layers().items():
            if lc.layer_type(name) != "costmap_2d::InflationLayer":
                continue
            if layer["enabled"] and layer["inflation_radius"] > 0:
                model = InflationCostModel(
                    footprint_radii(fp)[0],
                    float(layer["inflation_radius"]),
                    float(layer["cost_scaling_factor"]),
                )
        return cls(params, fp, cost_model=model, resolution=float(lc.resolution))

    # -- state ---------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the goal latch, the stop/rotate phase and the oscillation flags (a new goal)."""
        self._latched = False
        self._rotating = False
        self._near, self._settled = 0, False
        self._osc.reset()
        self._plan = None
        self._pruned = 0

    @property
    def oscillation_locked(self) -> bool:
        """Whether an oscillation flag currently forbids a direction."""
        return self._osc.locked

    def is_goal_reached(
        self, pose: Pose2D | Sequence[float], goal: Pose2D | Sequence[float],
        velocity: Sequence[float] = (0.0, 0.0),
    ) -> bool:
        """``isGoalReached``: position within tolerance (or latched), heading within
        tolerance and stopped. Latches the position like ROS does."""
        return self._goal_reached(_pose(pose, "pose"), _pose(goal, "goal"), _velocity(velocity))

    def _goal_reached(self, pose: NDArray, goal: NDArray, vel: NDArray) -> bool:
        """:meth:`is_goal_reached` on checked arrays."""
        if not self._position_reached(pose, goal):
            return False
        yaw_err = float(angle_diff(goal[2], pose[2]))
        return abs(yaw_err) <= self.params.yaw_goal_tolerance and self._stopped(vel)

    def _position_reached(self, pose: NDArray, goal: NDArray) -> bool:
        p = self.params
        dist = math.hypot(goal[0] - pose[0], goal[1] - pose[1])
        # settled counts only while still within the judged tolerance: an estimate
        # refined at rest may move the robot out of it, and then it drives on
        settled = self._settled and dist <= p.judged_xy_goal_tolerance
        if settled or (p.latch_xy_goal_tolerance and self._latched) or (
            dist <= p.xy_goal_tolerance
        ):
            self._latched = True
            return True
        return False

    def _stopped(self, vel: NDArray) -> bool:
        p = self.params
        return (
            abs(vel[2]) <= p.theta_stopped_vel
            and abs(vel[0]) <= p.trans_stopped_vel
            and abs(vel[1]) <= p.trans_stopped_vel
        )

    # -- the cycle -------------------------------------------------------------------
    def compute(
        self,
        pose: Pose2D | Sequence[float],
        velocity: Sequence[float],
        global_plan: ArrayLike,
        costmap: Costmap2D,
        goal: Pose2D | Sequence[float],
    ) -> DWAResult:
        """One control cycle.

        ``pose``: base_link in the costmap's frame; ``velocity``: the measured body
        velocity ``(v, ω)`` or ``(vx, vy, ω)``; ``global_plan``: ``(N, 2)`` or ``(N, 3)``
        in the costmap's frame; ``goal``: the goal pose (position and heading to reach).
        """
        pose_a = _pose(pose, "pose")
        goal_a = _pose(goal, "goal")
        vel = _velocity(velocity)
        plan = _plan(global_plan)
        if not isinstance(costmap, Costmap2D):
            raise InputError(f"DWA: costmap must be a Costmap2D, got {type(costmap).__name__}")
        self._take_plan(plan)
        # move_base asks isGoalReached() before computeVelocityCommands().
        self._count_near(pose_a, goal_a)
        if self._goal_reached(pose_a, goal_a, vel):
            return DWAResult((0.0, 0.0), "goal_reached", goal_reached=True)
        if len(plan) == 0:
            return self._fail("the global plan is empty")
        local = self._local_plan(pose_a, plan, costmap)
        if len(local) == 0:
            return self._fail(
                "no point of the global plan lies within "
                f"{max(costmap.size_m) / 2:.2f} m of the robot"
            )
        cyc = self._prepare(pose_a, local, costmap)
        base = {"local_plan": local, "local_goal": cyc.local_goal}
        if self._position_reached(pose_a, goal_a):
            return self._stop_rotate(pose_a, vel, goal_a, cyc, base)
        return self._dwa(pose_a, vel, cyc, base)

    SETTLE_TIME = 5.0  # s within the judged tolerance, short of the aimed one

    def _count_near(self, pose: NDArray, goal: NDArray) -> None:
        """A robot that stays ``SETTLE_TIME`` within ``judged_xy_goal_tolerance`` without
        reaching the aimed ``xy_goal_tolerance`` takes its position as reached (a few
        centimetres sideways are a whole manoeuvre for a differential drive, and DWA's
        arcs may never find it)."""
        p = self.params
        dist = math.hypot(goal[0] - pose[0], goal[1] - pose[1])
        if p.xy_goal_tolerance < dist <= p.judged_xy_goal_tolerance:
            self._near += 1
            if self._near >= self.SETTLE_TIME * p.controller_frequency:
                self._settled = True
        else:
            self._near = 0

    def _fail(self, reason: str, **kw: Any) -> DWAResult:
        return DWAResult((0.0, 0.0), "no_valid_trajectory", reason=reason, **kw)

    def new_plan(self) -> None:
        """``setPlan``: move_base hands the controller every plan its planner makes (at
        ``planner_frequency``), the same path or not, and each resets the oscillation
        flags and the latch. Call it on each replan: with only changed plans resetting
        them, a robot standing still (an unchanged plan) keeps a locked direction for
        good and can crawl for ever."""
        self._plan = None

    def _take_plan(self, plan: NDArray[np.float64]) -> None:
        """``setPlan`` on a new plan: reset the oscillation flags and the latch."""
        if self._plan is None or self._plan.shape != plan.shape or not np.array_equal(
            self._plan, plan
        ):
            self._plan = plan.copy()
            self._pruned = 0
            self._latched = False
            self._osc.reset()

    def _local_plan(
        self, pose: NDArray, plan: NDArray[np.float64], costmap: Costmap2D
    ) -> NDArray[np.float64]:
        """``transformGlobalPlan`` (+ ``prunePlan``): the part of the plan near the robot."""
        pts = plan[self._pruned :]
        thr = max(costmap.width, costmap.height) * costmap.resolution / 2.0
        d2 = (pts[:, 0] - pose[0]) ** 2 + (pts[:, 1] - pose[1]) ** 2
        near = d2 <= thr * thr
        if not near.any():
            return np.zeros((0, 3))
        i0 = int(np.argmax(near))
        beyond = np.flatnonzero(~near[i0:])
        i1 = i0 + int(beyond[0]) if beyond.size else len(pts)
        local = pts[i0:i1]
        if self.params.prune_plan:
            close = ((local[:, 0] - pose[0]) ** 2 + (local[:, 1] - pose[1]) ** 2) < 1.0
            k = int(np.argmax(close)) if close.any() else len(local)
            self._pruned += k
            local = local[k:]
        return local

    def _prepare(self, pose: NDArray, local: NDArray[np.float64], costmap: Costmap2D) -> _Cycle:
        p = self.params
        res = costmap.resolution
        self.checker.prepare(costmap)
        escape = None
        if p.escape_margin > 0.0 and bool(self.checker.collides(pose[None, :])[0]):
            costmap, escape = self._escape_costmap(pose, costmap)
            self.checker.prepare(costmap)
        grid = self._map_grid(costmap)
        targets = grid.plan_run(local[:, :2])
        path = grid.field(targets)
        goal = grid.field(targets[-1:])
        local_goal = costmap.cell_to_world(targets[-1]) if len(targets) else None
        end = local[-1, :2]
        ang = math.atan2(end[1] - pose[1], end[0] - pose[0])
        front_plan = local[:, :2].copy()
        front_plan[-1] += p.forward_point_distance * np.array([math.cos(ang), math.sin(ang)])
        front_targets = grid.plan_run(front_plan)
        if len(front_targets) and len(targets) and np.array_equal(front_targets[-1], targets[-1]):
            front = goal
        else:
            front = grid.field(front_targets[-1:])
        sq = float((pose[0] - end[0]) ** 2 + (pose[1] - end[1]) ** 2)
        align_on = sq > p.forward_point_distance**2 * p.cheat_factor
        scales = {
            "path": p.path_distance_bias * res,
            "goal": p.goal_distance_bias * res,
            "goal_front": p.goal_distance_bias * res,
            "alignment": p.path_distance_bias * res if align_on else 0.0,
            "tail": p.path_distance_bias * res if align_on and p.tail_point_distance else 0.0,
            "obstacle": p.occdist_scale,
            "twirling": p.twirling_scale,
        }
        lut = np.zeros(len(path.unreached_labels()), dtype=np.uint8)
        lut[0] = 1  # label 0: blocked
        if scales["path"]:
            lut |= path.unreached_labels().astype(np.uint8) << 1
        if scales["goal"]:
            lut |= goal.unreached_labels().astype(np.uint8) << 2
        ref = self._plan_reference(pose, local) if p.plan_relative_obstacle_cost else None
        return _Cycle(
            costmap, grid, local, path, goal, front, local_goal, scales, lut, ref, escape
        )

    #: Costmaps whose :class:`MapGrid` is kept (the escape rule alternates two a cycle).
    KEEP_GRIDS = 2

    def _map_grid(self, costmap: Costmap2D) -> MapGrid:
        """The costmap's :class:`MapGrid`: that of one of the last :attr:`KEEP_GRIDS`
        costmaps when it has the same cells, origin and resolution (compared by value,
        so a costmap changed in place gets a new one), as the footprint checker keeps
        its arrays."""
        data = costmap.data
        key = (float(costmap.origin[0]), float(costmap.origin[1]), float(costmap.resolution))
        for k, (old_key, old_data, grid) in enumerate(self._grids):
            if old_key == key and old_data.shape == data.shape and np.array_equal(old_data, data):
                self._grids.append(self._grids.pop(k))
                grid.costmap = costmap
                return grid
        grid = MapGrid(costmap)
        self._grids.append((key, data.copy(), grid))
        del self._grids[: max(0, len(self._grids) - self.KEEP_GRIDS)]
        return grid

    def _escape_costmap(
        self, pose: NDArray, costmap: Costmap2D
    ) -> tuple[Costmap2D, tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """``escape_margin``: the robot's own pose collides under the footprint check,
        so every trajectory would. For this cycle, lethal cells within the margin of the
        footprint count as inscribed, so the ways out become valid; returned with them
        are those cells' centres and how near each may come (:class:`EscapeGuard`)."""
        m = self.params.escape_margin
        if self._guard is None:
            self._guard = EscapeGuard(self.footprint, m + costmap.resolution)
        return escape_costmap(costmap, self._guard, pose, m)

    def _plan_reference(
        self, pose: NDArray, local: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """For ``plan_relative_obstacle_cost``: points along the local plan (about every
        5 cm, heading along the plan) and, per point, the largest footprint cost met
        between the robot's nearest plan point and it — and at the robot's own pose,
        which every trajectory starts from."""
        pts = local[:, :2]
        if len(pts) > 1:
            seg = np.hypot(*np.diff(pts, axis=0).T)
            arc = np.concatenate([[0.0], np.cumsum(seg)])
            keep = np.searchsorted(arc, np.arange(0.0, arc[-1], 0.05))  # sorted, <= N - 1
            if keep.size:
                keep = keep[np.concatenate([[True], keep[1:] != keep[:-1]])]  # unique
            if not keep.size or keep[-1] != len(pts) - 1:
                keep = np.append(keep, len(pts) - 1)
            pts = pts[keep]
        if len(pts) > 1:
            # np.gradient along the plan (unit spacing): central differences / 2 inside,
            # one-sided at the ends
            d = np.empty_like(pts)
            np.subtract(pts[2:], pts[:-2], out=d[1:-1])
            d[1:-1] /= 2.0
            d[0] = pts[1] - pts[0]
            d[-1] = pts[-1] - pts[-2]
            heading = np.arctan2(d[:, 1], d[:, 0])
        else:
            heading = np.array([pose[2]])
        cost = self.checker.costs(np.vstack([np.column_stack([pts, heading]), pose[None, :]]))
        cost = np.where(cost < 0.0, float(INSCRIBED_INFLATED_OBSTACLE), cost)
        here, cost = cost[-1], cost[:-1]  # every trajectory starts at the robot's pose
        i0 = int(np.argmin(np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1])))
        ref = np.empty_like(cost)
        ref[i0:] = np.maximum.accumulate(cost[i0:])
        ref[: i0 + 1] = np.maximum.accumulate(cost[: i0 + 1][::-1])[::-1]
        return pts, np.maximum(ref, here)

    # -- scoring -------------------------------------------------------------------
    def _score(
        self, pose: NDArray, vel: NDArray, samples: NDArray, cyc: _Cycle, oscillation: bool,
        params: DWAParams | None = None,
    ) -> dict[str, Any]:
        """Roll out and score ``samples`` ``(S, 3)``: every critic, vectorised over all
        samples and steps (arrays are time-major, ``(T, S)``); ``params`` overrides the
        planner's own for this call (a shorter ``sim_time``)."""
        p = self.params if params is None else params
        cm = cyc.costmap
        res = cm.resolution
        ox, oy = cm.origin
        ro = rollout(p, pose, vel, samples)
        t_n, s_n = ro.x.shape
        rej = np.where(ro.generated, SCORED, NOT_GENERATED).astype(np.int8)
        if oscillation:
            rej[(rej == SCORED) & self._osc.forbidden(ro.velocity)] = OSCILLATION
        sc = cyc.scales
        last = np.maximum(ro.lengths - 1, 0)
        costs: dict[str, NDArray[np.float64]] = {}

        def reject(mask: NDArray, code: int) -> None:
            rej[(rej == SCORED) & mask] = code

        fpd = p.forward_point_distance
        grid_on = bool(sc["path"] or sc["goal"])
        front_on = bool(sc["goal_front"] or sc["alignment"])
        if grid_on or front_on:
            cos_th, sin_th = ro.trig
            off, bits, front_off = _grid_checks(
                *(kernel_array(a, np.float64) for a in (ro.x, ro.y, cos_th, sin_th)),
                kernel_array(ro.lengths, np.int64), cyc.failure_lut,
                cyc.grid.labels.reshape(-1), np.array([ox, oy, res, cm.width, cm.height, fpd]),
                grid_on, front_on,
            )
            if grid_on:
                reject(off, OFF_MAP)
                reject((bits & 1).astype(bool), BLOCKED_CELL)
                reject((bits & 6).astype(bool), UNREACHED)
            if front_on:
                reject(front_off, OFF_MAP)
        total = np.zeros(s_n)
        idx = np.flatnonzero(rej == SCORED)
        if idx.size:
            ex, ey = ro.x[last[idx], idx], ro.y[last[idx], idx]
            # the cells of the last pose, its forward point and its tail point
            cos_th, sin_th = ro.trig
            pc, pr = _end_cells(
                ex, ey, cos_th[last[idx], idx], sin_th[last[idx], idx],
                np.array([ox, oy, res, cm.width, cm.height]),
                np.array([0.0, fpd, -p.tail_point_distance]),
            )
            at = {"path": 0, "goal": 0, "goal_front": 1, "alignment": 1, "tail": 2}
            fields = {"path": cyc.path, "goal": cyc.goal, "goal_front": cyc.front,
                      "alignment": cyc.path, "tail": cyc.path}
            # one lookup per distinct field, then each critic's part in ROS's order
            wanted = [name for name in at if sc[name]]
            asked: dict[int, list[str]] = {}
            for name in wanted:
                asked.setdefault(id(fields[name]), []).append(name)
            got: dict[str, NDArray[np.float64]] = {}
            n_i = idx.size
            for names in asked.values():
                rows = [at[name] for name in names]
                vals = fields[names[0]].values(pc[rows].ravel(), pr[rows].ravel())
                for k, name in enumerate(names):
                    got[name] = vals[k * n_i : (k + 1) * n_i]
            for name in wanted:
                v = np.zeros(s_n)
                v[idx] = sc[name] * got[name]
                costs[name] = v
            alive = rej == SCORED
            fp = self.checker.evaluate_time_major(
                ro.x, ro.y, ro.theta, ro.lengths, alive, sum_scores=p.sum_scores, trig=ro.trig
            )
            reject(alive & fp.off_map, OFF_MAP)
            reject(alive & ~fp.valid, COLLISION)
            # navexec: the pose at sim_time too (ROS never checks it). A slow sample has
            # a single step, its one pose the robot's own, so its motion went unchecked
            # and a robot at a wall could creep into it a few millimetres a cycle.
            ends = np.flatnonzero(rej == SCORED)
            if ends.size:
                bad = np.zeros(s_n, dtype=bool)
                bad[ends] = self.checker.collides(ro.end[ends])
                reject(bad, COLLISION)
            if cyc.escape is not None and len(cyc.escape[0]):
                used = np.arange(t_n)[:, None] < ro.lengths[None, :]
                reject(self._goes_deeper(ro, used, rej == SCORED, cyc.escape), COLLISION)
            occ = np.where(np.isfinite(fp.cost), fp.cost, 0.0)
            if cyc.plan_ref is not None:
                pts, ref = cyc.plan_ref
                near = ref[_nearest_point(ex, ey, pts[:, 0].copy(), pts[:, 1].copy())]
                occ[idx] = np.maximum(0.0, occ[idx] - near)
            costs["obstacle"] = sc["obstacle"] * occ
            if sc["twirling"]:
                costs["twirling"] = sc["twirling"] * np.abs(ro.velocity[:, 2])
            for v in costs.values():
                total += v
        scores = np.where(rej == SCORED, total, np.inf)
        return {"rollout": ro, "rejections": rej, "scores": scores, "costs": costs}

    def _goes_deeper(
        self, ro: Any, used: NDArray[np.bool_], alive: NDArray[np.bool_],
        escape: tuple[NDArray[np.float64], NDArray[np.float64]],
    ) -> NDArray[np.bool_]:
        """``(S,)`` rollouts that bring a suppressed cell nearer than its limit."""
        assert self._guard is not None
        out = np.zeros(alive.shape, dtype=bool)
        steps, owner = np.nonzero(used & alive[None, :])
        if owner.size:
            poses = np.stack([ro.x[steps, owner], ro.y[steps, owner], ro.theta[steps, owner]], 1)
            tail = np.flatnonzero(alive)  # and each pose at sim_time
            poses = np.concatenate([poses, ro.end[tail]])
            owner = np.concatenate([owner, tail])
            bad = self._guard.violates(poses, *escape)
            out[owner[bad]] = True
        return out

    # -- the two controllers -----------------------------------------------------------
    def _dwa(self, pose: NDArray, vel: NDArray, cyc: _Cycle, base: dict) -> DWAResult:
        p = self.params
        gd = None
        if not p.use_dwa:
            end = cyc.local_plan[-1]
            gd = math.hypot(end[0] - pose[0], end[1] - pose[1])
        samples = sample_grid(p, dynamic_window(p, vel, gd))
        out = self._score(pose, vel, samples, cyc, oscillation=True)
        # navexec: when every sample collides over sim_time, look at shorter horizons
        # (halved, short_horizon_retries times): a robot wedged in a passage may have a
        # turn that is free for one second but not for four.
        for k in range(p.short_horizon_retries):
            if np.isfinite(out["scores"]).any() or not np.any(out["rejections"] == COLLISION):
                break
            short = dataclasses.replace(p, sim_time=p.sim_time / 2 ** (k + 1))
            out = self._score(pose, vel, samples, cyc, oscillation=True, params=short)
        ro = out["rollout"]
        scores = out["scores"]
        fields_ = {
            "samples": samples,
            "trajectories": ro.poses,
            "lengths": ro.lengths,
            "scores": scores,
            "rejections": out["rejections"],
            "costs": out["costs"],
            **base,
        }
        if not np.isfinite(scores).any():
            return self._fail(_summary(out["rejections"], cyc), **fields_)
        best = int(np.argmin(scores))
        cmd = ro.velocity[best]
        self._osc.update(pose, cmd, p)
        traj = ro.trajectory(best)
        return DWAResult(
            (float(cmd[0]), float(cmd[2])),
            "driving",
            cmd_vy=float(cmd[1]),
            trajectory=traj,
            best=best,
            **fields_,
        )

    def _check(self, pose: NDArray, vel: NDArray, sample: NDArray, cyc: _Cycle,
               params: DWAParams | None = None) -> tuple[bool, Any]:
        """``checkTrajectory``: roll out and score one command with every critic
        (``params``: the planner's own, or a shorter ``sim_time``)."""
        self._osc.reset()
        out = self._score(pose, vel, sample[None, :], cyc, oscillation=False, params=params)
        ro = out["rollout"]
        if not ro.generated[0]:
            return True, pose[None, :].copy()  # ROS scores the empty trajectory as legal
        ok = bool(out["rejections"][0] == SCORED)
        return ok, ro.trajectory(0)

    def _stop_rotate(
        self, pose: NDArray, vel: NDArray, goal: NDArray, cyc: _Cycle, base: dict
    ) -> DWAResult:
        """``LatchedStopRotateController::computeVelocityCommandsStopRotate``."""
        p = self.params
        dt = p.sim_period
        yaw_err = float(angle_diff(goal[2], pose[2]))
        if abs(yaw_err) <= p.yaw_goal_tolerance:
            self._rotating = False
            return DWAResult((0.0, 0.0), "stopping", **base)
        if not self._rotating and not self._stopped(vel):
            acc = np.array([p.acc_lim_x, p.acc_lim_y, p.acc_lim_th])
            cmd = np.sign(vel) * np.maximum(0.0, np.abs(vel) - acc * dt)
            ok, traj = self._check(pose, vel, cmd, cyc)
            if not ok:
                return self._fail("decelerating toward the goal would collide", **base)
            return DWAResult(
                (float(cmd[0]), float(cmd[2])), "stopping", cmd_vy=float(cmd[1]),
                trajectory=traj, **base,
            )
        self._rotating = True
        w = min(p.max_vel_theta, max(p.min_vel_theta, abs(yaw_err)))
        w = min(max(w, abs(vel[2]) - p.acc_lim_th * dt), abs(vel[2]) + p.acc_lim_th * dt)
        w = min(math.sqrt(2.0 * p.acc_lim_th * abs(yaw_err)), w)
        w = min(p.max_vel_theta, max(p.min_vel_theta, w))
        if yaw_err < 0:
            w = -w
        cmd = np.array([0.0, 0.0, w])
        check = None
        if p.goal_rotation_check == "heading_error":
            # navexec: only as far as the turn goes, the error plus stopping's overshoot
            sweep = abs(yaw_err) + w * w / (2.0 * max(p.acc_lim_th, 1e-9))
            check = dataclasses.replace(p, sim_time=min(p.sim_time, sweep / abs(w) + dt))
        ok, traj = self._check(pose, vel, cmd, cyc, check)
        if not ok:
            return self._fail(ROTATE_BLOCKED, **base)
        return DWAResult((0.0, w), "rotating_to_goal", trajectory=traj, **base)


#: The reason of a turn in place to the goal's heading that would touch something.
ROTATE_BLOCKED = "rotating in place toward the goal heading would collide"


def _summary(rej: NDArray[np.int8], cyc: _Cycle) -> str:
    if cyc.path.empty:
        return "no point of the local plan lies on the local costmap"
    counts = np.bincount(rej.astype(np.int64), minlength=len(REASONS))
    parts = [f"{counts[k]} {REASONS[k]}" for k in sorted(REASONS) if k and counts[k]]
    return f"no valid trajectory among {len(rej)} samples: " + ", ".join(parts)


def _pose(value: Pose2D | Sequence[float], what: str) -> NDArray[np.float64]:
    if isinstance(value, Pose2D):
        arr = value.as_array()
    else:
        try:
            arr = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"DWA: {what} must be (x, y, theta), got {value!r:.60}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"DWA: {what} must be 3 finite numbers (x, y, theta), got {arr.tolist()}")
    return arr


def _velocity(value: Sequence[float]) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(
            f"DWA: velocity must be (v, w) or (vx, vy, w), got {value!r:.60}"
        ) from None
    if arr.shape == (2,):
        arr = np.array([arr[0], 0.0, arr[1]])
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(
            f"DWA: velocity must be 2 or 3 finite numbers (v, w) / (vx, vy, w), got {arr.tolist()}"
        )
    return arr


def _plan(value: ArrayLike) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError("DWA: global_plan must be an (N, 2) or (N, 3) array of numbers") from None
    if arr.size == 0:
        return np.zeros((0, 3))
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise InputError(f"DWA: global_plan must be (N, 2) or (N, 3), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        row = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise InputError(f"DWA: global_plan point {row} is not finite: {arr[row].tolist()}")
    if arr.shape[1] == 2:
        arr = np.concatenate([arr, np.zeros((len(arr), 1))], axis=1)
    return arr


@jit
def _grid_checks(x, y, c, s, lengths, lut, labels, geo, grid_on, front_on):  # type: ignore[no-untyped-def]
    """The per-pose tests of the path / goal and forward-point critics, per trajectory:
    ``(off, bits, front_off)``, some pose off the map, the OR of the failure codes
    of its on-map cells (``lut`` of the cell's component in ``labels``, flat: no
    per-cell code map is built), some forward point (``geo[5]`` ahead of a
    pose along ``c, s``) off the map. ``x, y, c, s`` ``(T, S)``; trajectory ``j`` is its
    first ``lengths[j]`` rows; ``geo``: origin x, y, resolution, width, height, forward
    distance. Cells as the vectorised code finds them: ``floor((x − origin) / res)``."""
    t_n, s_n = x.shape
    ox, oy, res, width, height, fpd = geo[0], geo[1], geo[2], geo[3], geo[4], geo[5]
    w = np.int64(width)
    off = np.zeros(s_n, np.bool_)
    bits = np.zeros(s_n, np.uint8)
    front_off = np.zeros(s_n, np.bool_)
    for t in range(t_n):
        for j in range(s_n):
            if t >= lengths[j]:
                continue
            if grid_on:
                cx = np.floor((x[t, j] - ox) / res)
                cy = np.floor((y[t, j] - oy) / res)
                if cx >= 0.0 and cx < width and cy >= 0.0 and cy < height:
                    bits[j] |= lut[labels[np.int64(cy) * w + np.int64(cx)]]
                else:
                    off[j] = True
            if front_on:
                cx = np.floor((x[t, j] + fpd * c[t, j] - ox) / res)
                cy = np.floor((y[t, j] + fpd * s[t, j] - oy) / res)
                if not (cx >= 0.0 and cx < width and cy >= 0.0 and cy < height):
                    front_off[j] = True
    return off, bits, front_off


@jit
def _nearest_point(x, y, px, py):  # type: ignore[no-untyped-def]
    """Per point ``(x, y)`` the index of the nearest of ``(px, py)`` (the first of
    equals), by ``(x − px)² + (y − py)²`` as the vectorised code squares and adds."""
    out = np.zeros(x.size, np.int64)
    for i in range(x.size):
        best = np.inf
        for k in range(px.size):
            dx = x[i] - px[k]
            dy = y[i] - py[k]
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
                out[i] = k
    return out


@jit
def _end_cells(x, y, c, s, geo, ahead):  # type: ignore[no-untyped-def]
    """The cells (clipped to the map) ``(3, N)`` of the points ``ahead[i]`` along the
    headings ``c, s`` from the poses ``x, y``: the pose itself (0), the forward point,
    the tail point (negative). ``geo``: origin x, y, resolution, width, height. The
    vectorised arithmetic: ``floor((x + d·cos θ − origin) / res)``."""
    ox, oy, res, width, height = geo[0], geo[1], geo[2], geo[3], geo[4]
    n = x.size
    cols = np.empty((3, n), np.int64)
    rows = np.empty((3, n), np.int64)
    for i in range(3):
        d = ahead[i]
        for j in range(n):
            px = x[j] if i == 0 else x[j] + d * c[j]
            py = y[j] if i == 0 else y[j] + d * s[j]
            cx = np.floor((px - ox) / res)
            cy = np.floor((py - oy) / res)
            cols[i, j] = np.int64(min(max(cx, 0.0), width - 1.0))
            rows[i, j] = np.int64(min(max(cy, 0.0), height - 1.0))
    return cols, rows


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) this module's kernels once per process
    (:class:`DWAPlanner` calls it when constructed, so no control tick pays for it)."""
    mapgrid_warm_up()
    escape_warm_up()
    trajectories_warm_up()
    z = np.zeros((1, 1))
    _grid_checks(z, z, z, z, np.ones(1, np.int64), np.zeros(1, np.uint8),
                 np.zeros(1, np.int32), np.array([-1.0, -1.0, 1.0, 2.0, 2.0, 0.5]), True, True)
    _end_cells(z[0], z[0], z[0], z[0], np.array([-1.0, -1.0, 1.0, 2.0, 2.0]),
               np.array([0.0, 0.5, -0.5]))
    _nearest_point(z[0], z[0], z[0], z[0])
