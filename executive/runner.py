"""Run a mission: build the robot and the stack, tick the tree, write the summary.

One code path for simulation and real time: a fixed-rate loop
(:class:`nav_stack.rate.RateLoop`) ticks the tree at start + k·period of the robot's
clock, letting time pass through :meth:`hardware.robot.Robot.advance` (the simulator
steps the world in lockstep, the real robot sleeps on the wall clock only for what
is left of the period). Per-tick compute time is recorded; a tick that ends past
the next deadline is an overrun, and the summary counts the commands the PLC link
had to replace by zero because the next one came after its deadline
(``stale_commands``).

The operator ends a run with Ctrl-C (SIGINT) or a service manager with SIGTERM: with
an :class:`OperatorStop` in :attr:`RunOptions.stop` (``navexec run`` installs one with
:func:`operator_stop`) the loop ends at its next tick, the robot is stopped and the
recordings closed as at a normal end, and the summary says the run was interrupted.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import py_trees

from navexec import missions
from navexec.executive.mission import Mission, load_mission
from navexec.executive.tree import Stack, build_tree
from navexec.nav_stack.config import RobotProfile, load_config
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.outputs import write_atomic

log = logging.getLogger(__name__)

DEFAULT_MISSION = missions.path("reference.yaml")

#: Seconds of simulated time a QR decode takes in lockstep simulation: about what one
#: 640 x 480 frame costs on a Pi-class board (7 ms on a desktop core); its sightings
#: reach the tree at the next tick.
SIM_DETECT_LATENCY = 0.05

#: The signals that end a run cleanly: Ctrl-C, and what a service manager sends.
STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


class OperatorStop:
    """A request from outside (SIGINT, SIGTERM) to end a run cleanly.

    The first signal asks the tick loop to end the run before its next tick (or its
    first, when the run is still being set up): the robot is stopped, the recordings
    are closed and the summary is made as at a normal end. A second one while the loop
    runs (:attr:`ticking`: a tick that does not come back) raises
    :class:`KeyboardInterrupt` to leave that tick; the runner treats it the same way.
    Before the loop and once it has ended (:attr:`shutting_down`) signals are only
    acknowledged, so the set-up is not torn half-way and the shutdown (zero velocity,
    summary, ``--summary-json``) always completes.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.ticking = False
        self.shutting_down = False

    @property
    def requested(self) -> bool:
        """True once a stop signal came."""
        return self.signum is not None

    @property
    def signal_name(self) -> str | None:
        """The first stop signal's name (``"SIGINT"``), or None."""
        if self.signum is None:
            return None
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports a process a signal ended:
        130 for SIGINT, 143 for SIGTERM."""
        return 128 + (self.signum or signal.SIGINT)

    def handle(self, signum: int, frame: FrameType | None) -> None:
        """The signal handler (see the class docstring)."""
        if self.signum is None:
            self.signum = signum
            _say(f"\nnavexec: {self.signal_name}: stopping the robot and ending the run "
                 "(again to abandon the current tick)\n")
        elif self.ticking and not self.shutting_down:
            raise KeyboardInterrupt(f"signal {signum} again")
        elif self.shutting_down:
            _say("\nnavexec: already stopping; the summary follows\n")
        else:
            _say("\nnavexec: already stopping; the run ends at its first tick\n")


def _say(text: str) -> None:
    """Write to standard error from a signal handler (``os.write``: the handler may run
    while ``sys.stderr`` is itself being written, which a buffered write refuses)."""
    with contextlib.suppress(OSError):
        os.write(2, text.encode())


class OperatorReset:
    """The operator's resets of an emergency stop, asked from outside the run
    (``navexec reset`` sends SIGUSR1); the tick loop hands each to the PLC link."""

    def __init__(self) -> None:
        self._asked = 0
        self._taken = 0

    def ask(self, signum: int | None = None, frame: FrameType | None = None) -> None:
        """Ask for a reset (also the SIGUSR1 handler)."""
        self._asked += 1

    def take(self) -> bool:
        """Whether a reset was asked since the last call."""
        if self._asked == self._taken:
            return False
        self._taken = self._asked
        return True


def runtime_dir() -> Path:
    """Where a running ``navexec run`` leaves its process id for ``navexec reset``:
    ``$XDG_RUNTIME_DIR/navexec``, else ``/tmp/navexec-<uid>``."""
    base = os.environ.get("XDG_RUNTIME_DIR")
    return Path(base) / "navexec" if base else Path(f"/tmp/navexec-{os.getuid()}")


@contextlib.contextmanager
def operator_reset() -> Iterator[OperatorReset]:
    """An :class:`OperatorReset` that SIGUSR1 asks while the block runs, with this
    process's id in ``runtime_dir()/run.pid`` (removed after it)."""
    reset = OperatorReset()
    if threading.current_thread() is not threading.main_thread():
        yield reset
        return
    previous = signal.signal(signal.SIGUSR1, reset.ask)
    pid_file = runtime_dir() / "run.pid"
    try:
        pid_file.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        write_atomic(pid_file, f"{os.getpid()}\n")
    except OSError as exc:
        log.warning("cannot write %s (%s): navexec reset needs --pid", pid_file, exc)
    try:
        yield reset
    finally:
        signal.signal(signal.SIGUSR1, signal.SIG_DFL if previous is None else previous)
        with contextlib.suppress(OSError, ValueError):
            if pid_file.read_text().strip() == str(os.getpid()):
                pid_file.unlink()


@contextlib.contextmanager
def operator_stop(signals: tuple[signal.Signals, ...] = STOP_SIGNALS) -> Iterator[OperatorStop]:
    """An :class:`OperatorStop` that ``signals`` set while the block runs (the previous
    handlers are put back after it, unless a stop came: then they stay ignored, since
    the process is ending on the operator's word and one more Ctrl-C between the
    summary and the exit must not end it by the signal instead of its exit code). Off
    the main thread, where Python cannot take signals, the stop is returned unarmed."""
    stop = OperatorStop()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {s: signal.signal(s, stop.handle) for s in signals}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            if stop.requested:
                handler = signal.SIG_IGN
            signal.signal(s, signal.SIG_DFL if handler is None else handler)


@dataclass
class RunOptions:
    """How to run: where, with what, for how long, what to record."""

    mission: Path = DEFAULT_MISSION
    world: Path | None = None
    robot: Path | None = None
    params: tuple[Path, ...] = ()
    seed: int | None = None
    rrd: Path | None = None
    viewer: bool = False
    realtime: bool = False
    max_sim_time: float | None = None
    hardware: bool = False
    progress: bool = True
    disturbances: Any = None  # hardware.sim.sim_robot.Disturbances
    world_override: Any = None  # a World object (tests)
    robot_map: Path | None = None  # the robot's map when it is not the world's (a built one)
    record: Path | None = None  # a ROS bag of the run (executive.bag_record)
    record_format: str = "ros2"  # or "ros1"
    nice: int | None = None  # --hardware: the scheduling priority (None: HARDWARE_NICE)
    stop: OperatorStop | None = None  # ends the run cleanly when set (operator_stop)
    reset: OperatorReset | None = None  # the operator's e-stop resets (operator_reset)


@dataclass
class RunResult:
    """The outcome of a run (the summary) and what the tests look at."""

    summary: dict[str, Any]
    robot: Any = None
    tree: Any = None
    blackboard: dict[str, Any] = field(default_factory=dict)
    tick_ms: list[float] = field(default_factory=list)


def find_file(value: Path | str, kind: str, option: str) -> Path:
    """The file a command-line option names (``--world lab``, ``--robot PROFILE``):
    relative to the working directory, else shipped (:func:`missions.resolve`); an
    :class:`InputError` naming the option and the places looked at when there is none."""
    found = missions.resolve(value, kind)
    if found is None:
        raise InputError(f"{option}: {missions.not_found(value, kind)}")
    return found


def load_setup(opts: RunOptions) -> tuple[Mission, RobotProfile]:
    """The mission and the robot profile it runs with."""
    # a mission by path or by a shipped one's name; the loader says what is wrong
    mission = load_mission(missions.resolve(opts.mission, "mission") or opts.mission)
    robot = (find_file(opts.robot, "profile", "--robot") if opts.robot else
             mission.robot or missions.path("robots", "reference.yaml"))
    params = [find_file(p, "", "--params") for p in opts.params]
    profile = load_config([robot, *mission.params, *params])
    return mission, profile


def world_file(opts: RunOptions, mission: Mission) -> Path | None:
    """The world a run uses: ``--world`` (found as :func:`find_file` does), else the
    mission's."""
    return find_file(opts.world, "world", "--world") if opts.world else mission.world


def build_stack(robot, profile: RobotProfile, grid, seed: int) -> Stack:
    """The navigation modules for a robot on a map."""
    from navexec.nav_stack import footprint as fpt
    from navexec.nav_stack.costmap.layered import GlobalCostmap, LocalCostmap
    from navexec.nav_stack.dwa.planner import DWAPlanner
    from navexec.nav_stack.localisation import Localiser
    from navexec.nav_stack.planner.global_planner import GlobalPlanner

    localiser = Localiser.from_profile(grid, profile, seed=seed)
    local = LocalCostmap.from_params(profile.nav.local_costmap, grid)
    # navexec plans on the whole static map (a rolling 8 m global window, as on the
    # first robot, cannot hold a goal farther than 4 m away: limitation 2).
    from navexec.nav_stack.clock import SimClock
    from navexec.nav_stack.costmap.server import SIM_COSTMAP_LATENCY, CostmapServer
    from navexec.nav_stack.planner.server import SIM_PLAN_LATENCY, PlannerServer

    # plans, global costmap updates and QR decodes are made on threads of their own;
    # in lockstep simulation they come back after a modelled latency, on the robot
    # when they are done
    lockstep = isinstance(robot.clock, SimClock)
    gc = profile.nav.global_costmap
    global_ = CostmapServer(GlobalCostmap.from_params(gc, grid, rolling_window=False),
                            update_frequency=gc.update_frequency,
                            latency=SIM_COSTMAP_LATENCY if lockstep else None)
    planner = PlannerServer(GlobalPlanner.from_section(
        profile.nav.global_planner, footprint=fpt.from_params(profile.nav.global_costmap)
    ), latency=SIM_PLAN_LATENCY if lockstep else None)
    dwa = DWAPlanner.from_profile(profile)
    return Stack(robot, localiser, local, global_, planner, dwa, profile,
                 detect_latency=SIM_DETECT_LATENCY if lockstep else None)


@dataclass
class Session:
    """Everything a run ticks: the robot, the navigation stack and the tree."""

    mission: Mission
    profile: RobotProfile
    world: Any
    robot: Any
    stack: Stack
    root: Any
    bt: Any
    period: float


def prepare(opts: RunOptions) -> Session:
    """Load the mission, build the robot (simulated or real), the stack and the tree."""
    mission, profile = load_setup(opts)
    py_trees.blackboard.Blackboard.clear()  # one mission per blackboard
    seed = mission.seed if opts.seed is None else opts.seed
    if opts.hardware:
        from navexec.hardware.robot import HardwareRobot
        from navexec.nav_stack.clock import WallClock
        from navexec.nav_stack.maps import load_map

        world_path = world_file(opts, mission)
        if world_path is None:
            raise ValueError("--hardware needs a map: give the mission a world or --world")
        from navexec.hardware.sim.world import load_world

        world = load_world(world_path)
        robot = HardwareRobot(profile, WallClock())
        from navexec.hardware.robot import HARDWARE_NICE, raise_priority

        robot.priority_warning = raise_priority(HARDWARE_NICE if opts.nice is None
                                                else opts.nice)
        grid = world.grid if world else load_map(world_path)
    else:
        from navexec.hardware.sim.sim_robot import SimRobot
        from navexec.hardware.sim.world import load_world

        world = opts.world_override or load_world(world_file(opts, mission)
                                                  or missions.path("worlds", "lab", "lab.yaml"))
        robot = SimRobot(world, profile, seed=seed, disturbances=opts.disturbances)
        grid = world.grid
    # The control thread gets the interpreter lock back this soon from the device
    # readers, the decode and the servers (a tick's wall time, not CPU): in simulation
    # too, so the ticks' wall times there are the robot's.
    sys.setswitchinterval(profile.executive["thread_switch_interval"])
    if opts.robot_map is not None:
        from navexec.nav_stack.maps import load_map

        grid = load_map(opts.robot_map)  # the simulator keeps the world; the robot uses this
    stack = build_stack(robot, profile, grid, seed)
    root = build_tree(mission, stack)
    bt = py_trees.trees.BehaviourTree(root)
    period = 1.0 / float(profile.nav.dwa.controller_frequency)
    return Session(mission, profile, world, robot, stack, root, bt, period)


def run(opts: RunOptions) -> RunResult:
    """Run the mission to its end (or the time limit) and summarise it."""
    ses = prepare(opts)
    mission, profile, world, robot = ses.mission, ses.profile, ses.world, ses.robot
    stack, root, bt, period = ses.stack, ses.root, ses.bt, ses.period
    max_time = opts.max_sim_time or mission.max_time
    bag = None
    if opts.record:
        from navexec.executive.bag_record import BagRecorder

        bag = BagRecorder(opts.record, ros1=opts.record_format == "ros1", profile=profile)
    recorder = None
    if opts.rrd or opts.viewer:
        from navexec.executive.rerun_log import RerunLogger

        recorder = RerunLogger(opts.rrd, viewer=opts.viewer, world=world, profile=profile)
        recorder.static(stack, root)
    from navexec.nav_stack.rate import RateLoop

    wall0 = time.perf_counter()
    next_progress = 0.0
    robot.start()
    loop = RateLoop(robot.clock, period, _advance(robot, opts, period))
    tick_ms = loop.stats.tick_ms
    t_start = robot.clock.now()
    stop = opts.stop
    try:
        try:
            if stop is not None:
                stop.ticking = True
            while True:
                if stop is not None and stop.requested:
                    break
                loop.wait()
                if opts.reset is not None and opts.reset.take():
                    robot.link.request_reset("operator (navexec reset)")
                bt.tick()
                loop.ticked()
                if recorder is not None:
                    recorder.tick(stack, root, bt.count, tick_ms[-1])
                if bag is not None:
                    bag.tick(stack, root, bt.count)
                now = robot.clock.now() - t_start
                if opts.progress and time.perf_counter() - wall0 >= next_progress:
                    next_progress += 1.0
                    _progress(now, bt, root)
                if root.status in (py_trees.common.Status.SUCCESS,
                                   py_trees.common.Status.FAILURE):
                    break
                if now >= max_time:
                    _mission().reason = f"mission time limit of {max_time:.0f} s reached"
                    break
        except KeyboardInterrupt:
            if stop is None or not stop.requested:
                raise  # not ours (no OperatorStop): unwind as before
        finally:
            if stop is not None:
                stop.shutting_down = True
        if stop is not None and stop.requested:
            # zero velocity at once: the summary and the recordings' ends come first, the
            # full stop sequence (robot.stop) after them
            robot.link.halt()
            _mission().reason = (f"interrupted by the operator ({stop.signal_name}) at "
                                 f"{robot.clock.now() - t_start:.1f} s")
        summary = summarise(root, robot, stack, tick_ms, loop.stats.overruns,
                            robot.clock.now() - t_start, time.perf_counter() - wall0, mission)
        if stop is not None and stop.requested:
            summary["success"] = False
            summary["reason"] = _mission().reason
            summary["interrupted"] = stop.signal_name
        summary["missed_ticks"] = loop.stats.missed
        if getattr(robot, "priority_warning", None):
            summary["warnings"].append(robot.priority_warning)
        summary["stale_commands"] = robot.link.status.stale_commands
        if recorder is not None:
            recorder.finish(summary)
        if bag is not None:
            bag.close()
            summary["recording"] = bag.describe()
    finally:
        robot.stop()
        stack.planner.close()
        stack.global_costmap.close()
        if recorder is not None:
            recorder.close()  # after finish() a no-op; on an exception it seals the file
        if bag is not None:
            bag.close()  # idempotent; on an exception it still finishes the bag
        if opts.progress:
            sys.stderr.write("\n")
    return RunResult(summary, robot, root, _snapshot(), tick_ms)


def _advance(robot, opts: RunOptions, period: float):
    """How the loop lets time pass: the robot's own ``advance`` (the simulator steps
    its world in lockstep; the real robot sleeps on the wall clock), and with
    ``--realtime`` in simulation a wall-clock wait for the rest of the period too.

    In simulation the step ends by waiting for the servers' jobs that the modelled
    latency says are done by now (:func:`nav_stack.worker.settle_due`): that wait is
    the simulator's, so the tick's polls hand results over without blocking, as on
    the robot."""
    if opts.hardware:
        return robot.advance
    from navexec.nav_stack.worker import settle_due

    if not opts.realtime:
        def step(dt: float) -> None:
            robot.advance(dt)
            settle_due(robot.clock.now())

        return step
    pace = {"next": None}

    def advance(dt: float) -> None:
        robot.advance(dt)
        settle_due(robot.clock.now())
        now = time.perf_counter()
        due = now if pace["next"] is None else pace["next"]
        if due > now:
            time.sleep(due - now)
        pace["next"] = max(due, now - period) + period

    return advance


def _mission():
    from navexec.behaviours.blackboard import MissionState

    m = py_trees.blackboard.Blackboard.storage.get("/mission")
    if m is None:
        m = MissionState()
        py_trees.blackboard.Blackboard.storage["/mission"] = m
    return m


def _snapshot() -> dict[str, Any]:
    return {k.lstrip("/"): v for k, v in py_trees.blackboard.Blackboard.storage.items()}


def activity(root) -> str:
    """What the mission is doing this tick, for the progress line: the running leaf
    of the ``Mission`` subtree (the tree's own tip is the command stage, every tick)
    and its feedback message."""
    node = next((b for b in root.iterate() if b.name == "Mission"), root)
    tip = node.tip()
    if tip is None or tip.status != py_trees.common.Status.RUNNING:
        return "-"
    msg = tip.feedback_message.strip()
    return f"{tip.name}: {msg[:60]}" if msg else tip.name


def _progress(now: float, bt, root) -> None:
    m = _mission()
    legs = sum(1 for leg in m.legs if leg.reached)
    sys.stderr.write(f"\r\x1b[K t {now:6.1f} s | legs {legs} | {m.phase} | {activity(root)}")
    sys.stderr.flush()


def summarise(root, robot, stack, tick_ms, overruns, sim_time, wall_time, mission) -> dict:
    """The run's summary (the ``--summary-json`` object)."""
    import numpy as np

    m = _mission()
    truth = getattr(robot, "truth", None)
    legs = []
    for leg in m.legs:
        d = leg.distance
        true_err = None
        if truth is not None:
            end = leg.end_time if leg.end_time is not None else math.inf
            seg = [p for t, p in truth.poses if leg.start_time <= t <= end]
            d = sum(a.distance_to(b) for a, b in itertools.pairwise(seg))
            if leg.reached and seg:
                e = seg[-1].between(leg.goal)
                true_err = [math.hypot(e.x, e.y), abs(math.atan2(math.sin(e.theta),
                                                                 math.cos(e.theta)))]
        legs.append({
            "index": leg.index,
            "goal": [leg.goal.x, leg.goal.y, leg.goal.theta],
            "source": leg.source,
            "reached": leg.reached,
            "time_s": None if leg.end_time is None else leg.end_time - leg.start_time,
            "distance_m": d,
            "error_xy_m": leg.error_xy,
            "error_yaw_rad": leg.error_yaw,
            "true_error": true_err,
            "recoveries": list(leg.recoveries),
            "reason": leg.reason,
        })
    status = root.status
    success = status == py_trees.common.Status.SUCCESS and all(x["reached"] for x in legs)
    safety = py_trees.blackboard.Blackboard.storage.get("/safety")
    events = [{"t": t, "event": e} for t, e in (safety.events if safety else [])]
    ticks = np.asarray(tick_ms) if tick_ms else np.zeros(1)
    return {
        "mission": mission.name,
        "success": bool(success),
        "reason": None if success else (m.reason or f"tree ended {status.value}"),
        "legs": legs,
        "collisions": truth.collisions if truth else None,
        "min_clearance_m": (truth.min_clearance if truth and math.isfinite(truth.min_clearance)
                            else None),
        "min_clearance_at": (None if not truth or truth.min_clearance_at is None else
                             {"t": truth.min_clearance_at[0],
                              "pose": list(truth.min_clearance_at[1].as_array())}),
        "recoveries": [{"t": t, "kind": k} for t, k in m.recoveries],
        "watchdog_events": events,
        "warnings": list(m.warnings),
        "events": [{"t": t, "event": e} for t, e in m.events],
        "sim_time_s": sim_time,
        "wall_time_s": wall_time,
        "ticks": len(tick_ms),
        "tick_ms": {"median": float(np.median(ticks)), "p99": float(np.percentile(ticks, 99)),
                    "max": float(ticks.max())},
        "overruns": overruns,
        "distance_m": truth.distance if truth else None,
    }


def format_summary(s: dict) -> str:
    """The summary for the terminal."""
    if s.get("interrupted"):
        lines = [f"mission {s['mission']}: INTERRUPTED ({s['reason']})"]
    else:
        lines = [f"mission {s['mission']}: {'SUCCESS' if s['success'] else 'FAILED'}"
                 + ("" if s["success"] else f" ({s['reason']})")]
    for leg in s["legs"]:
        err = leg["true_error"] or [leg["error_xy_m"], leg["error_yaw_rad"]]
        e = (f"error {err[0] * 100:.1f} cm {math.degrees(err[1]):.1f} deg"
             if err and err[0] is not None else "")
        t = f"{leg['time_s']:.1f} s" if leg["time_s"] is not None else "-"
        lines.append(
            f"  leg {leg['index'] + 1}: {'reached' if leg['reached'] else 'NOT reached'} "
            f"({leg['source']}) {t}, {leg['distance_m']:.2f} m {e}"
            + (f", recoveries {', '.join(leg['recoveries'])}" if leg["recoveries"] else "")
        )
    mc = s["min_clearance_m"]
    lines.append(f"  collisions {s['collisions']}, min clearance "
                 f"{'-' if mc is None else f'{mc:.3f} m'}, recoveries {len(s['recoveries'])}, "
                 f"watchdog events {len(s['watchdog_events'])}")
    lines.append(f"  sim time {s['sim_time_s']:.1f} s in {s['wall_time_s']:.1f} s wall; tick "
                 f"median {s['tick_ms']['median']:.1f} ms, p99 {s['tick_ms']['p99']:.1f} ms")
    if "stale_commands" in s:
        lines.append(f"  real time: {s['overruns']} overruns, {s.get('missed_ticks', 0)} ticks "
                     f"skipped, {s['stale_commands']} stale commands zeroed by the PLC link")
    for w in s["warnings"]:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)


def write_summary(path: Path, summary: dict) -> None:
    """Write the ``--summary-json`` file through a temporary file and a rename, so a
    crash or a signal never leaves half of one (:func:`nav_stack.outputs.write_atomic`)."""
    write_atomic(path, json.dumps(summary, indent=2, default=str) + "\n")
