"""The web console's live session: one robot, its stack, and the operator's tree.

:class:`Console` builds the robot (the simulator, or the real devices of a profile)
and its navigation stack once, as ``navexec run`` does, and ticks a tree on a thread
of its own at the controller's rate: standing by, or the mission or goal the operator
started. Between missions the robot, its localisation and its costmaps carry on; each
mission gets a fresh blackboard (its own legs and events), carrying over only whether
the robot has localised.

The operator's commands (:meth:`Console.command`) are carried out on the tick thread
between ticks, so nothing else touches the tree or the stack:

* ``goal`` — drive to a pose in ``map`` (a one-step mission, as ``navexec goto``);
* ``pose`` — set the pose estimate, as RViz's initial pose (AMCL re-initialised
  there with its ``initial_cov_*`` spread);
* ``start`` — a mission file (a shipped one by name, or a path);
* ``pause`` / ``resume`` — hold the robot where it is (the safe stop's operator
  hold: the mission's timeouts do not run meanwhile) and let it go on;
* ``abort`` — end the mission and stand by;
* ``reset`` — reset the emergency stop (the PLC link's deliberate reset);
* ``estop`` — the simulator only: press or release the emergency button.

:meth:`Console.state` is the newest snapshot of what the robot is doing, for the page
(JSON-ready: numbers, lists, strings).

In the simulator the session runs at ``speed`` times the wall clock (1: real time, as
the operator watches the robot), on the lockstep clock, so a run is the same for a
seed whatever the machine.
"""

from __future__ import annotations

import contextlib
import logging
import math
import queue
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import py_trees

from navexec import missions
from navexec.executive.mission import (
    Mission,
    check_use,
    goto_mission,
    load_mission,
    parse_mission_text,
)
from navexec.executive.runner import RunOptions, activity, find_file, prepare, summarise
from navexec.executive.tree import build_tree
from navexec.nav_stack.bounds import DURATION_LIMIT
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D

log = logging.getLogger(__name__)

#: Scan points sent to the page per snapshot, at most (every n-th point).
SCAN_POINTS = 360

#: Log lines the snapshot keeps (the newest).
LOG_LINES = 60

#: How long a command waits for the tick thread to carry it out, s.
COMMAND_TIMEOUT = 10.0

#: The operator hold's reason (the safe stop shows it).
PAUSED = "paused by the operator"

_STANDBY_TEXT = """mission: standby
description: standing by for the operator
world: {world!r}
max_time: {limit!r}
steps:
  - wait: {{duration: {limit!r}}}
"""


class CommandError(InputError):
    """An operator's command that cannot be carried out (the reason says why)."""


@dataclass
class Outcome:
    """How the last mission ended: its name, status and summary."""

    name: str
    status: str  # "succeeded", "failed", "aborted"
    reason: str | None
    summary: dict[str, Any] | None = None


class Console:
    """The live session (module docstring)."""

    def __init__(self, world: str | Path | None = None, robot: str | Path | None = None,
                 params: tuple[str | Path, ...] = (), seed: int | None = None,
                 hardware: bool = False, speed: float = 1.0) -> None:
        if not (math.isfinite(speed) and speed > 0.0):
            raise InputError(f"--speed must be > 0, got {speed}")
        self.hardware = hardware
        self.speed = speed
        if world is not None:
            self.world_path = find_file(world, "world", "--world" if hardware else "--sim")
        elif hardware:
            raise InputError("serve --robot: the robot's map is needed: give --world WORLD")
        else:
            self.world_path = missions.path("worlds", "lab", "lab.yaml")
        self._tmp = tempfile.TemporaryDirectory(prefix="navexec-serve-")
        standby = Path(self._tmp.name) / "standby.yaml"
        standby.write_text(_STANDBY_TEXT.format(world=str(self.world_path),
                                                limit=DURATION_LIMIT))
        self._standby_path = standby
        self.ses = prepare(RunOptions(mission=standby, robot=robot, params=tuple(params),
                                      seed=seed, hardware=hardware, progress=False))
        self.ses.stack.operator_hold = self._hold
        self.grid = self.ses.stack.localiser.grid
        self._commands: queue.Queue[tuple[Callable[[], Any], Future]] = queue.Queue()
        self._lock = threading.Lock()
        self._state: dict[str, Any] = {}
        self._paused = False
        self._kind = "standby"  # or "goal", "mission"
        self._name = "standby"
        self._outcome: Outcome | None = None
        self._log: list[tuple[float, str]] = []
        self._seen_events = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0
        self._started_wall = 0.0
        self._tick_ms: list[float] = []
        self.error: BaseException | None = None
        self._switch(self.ses.mission, "standby")
        self._publish()  # a snapshot before the first tick

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        """Start the robot and the tick thread."""
        if self._thread is not None:
            return
        self.ses.robot.start()
        self._t0 = self.ses.robot.clock.now()
        self._thread = threading.Thread(target=self._run, name="navexec-console",
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the tick thread and the robot (zero velocity first)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
        try:
            self.ses.robot.stop()
        finally:
            self.ses.stack.planner.close()
            self.ses.stack.global_costmap.close()
            self._tmp.cleanup()

    def __enter__(self) -> Console:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ commands

    def command(self, name: str, **args: Any) -> dict[str, Any]:
        """Carry out the operator's command ``name`` on the tick thread (module
        docstring); returns what it did. Raises :class:`CommandError` when it cannot."""
        handlers: dict[str, Callable[..., dict[str, Any]]] = {
            "goal": self._goal, "pose": self._pose, "start": self._start,
            "pause": self._pause, "resume": self._resume, "abort": self._abort,
            "reset": self._reset, "estop": self._estop,
        }
        if name not in handlers:
            raise CommandError(f"unknown command {name!r} (known: {', '.join(handlers)})")
        fn = handlers[name]
        fut: Future = Future()
        if self._thread is None or not self._thread.is_alive():
            raise CommandError("the console's robot is not running"
                               + (f" ({self.error})" if self.error else ""))
        self._commands.put((lambda: fn(**args), fut))
        return fut.result(timeout=COMMAND_TIMEOUT)

    def _goal(self, x: float, y: float, th: float) -> dict[str, Any]:
        self._need_localised("a goal")
        text = goto_mission(x, y, th, localise=False, world=self.world_path, name="goal",
                            description="the operator's goal")
        self._switch(self._parse(text), "goal")
        return {"goal": [x, y, th]}

    def _pose(self, x: float, y: float, th: float) -> dict[str, Any]:
        from navexec.nav_stack.bounds import outside_map

        off = outside_map(x, y, self.grid, "the pose")
        if off:
            raise CommandError(off)
        loc = self.ses.stack.localiser
        p = loc.filter.params
        cov = np.diag([p.initial_cov_xx, p.initial_cov_yy, p.initial_cov_aa])
        loc.filter.initialise(Pose2D(x, y, th), cov, odom_pose=loc.last_odometry)
        py_trees.blackboard.Blackboard.storage["/localised"] = True
        self._note(f"pose set by the operator: {x:.2f} {y:.2f} {math.degrees(th):.0f} deg")
        return {"pose": [x, y, th]}

    def _start(self, mission: str) -> dict[str, Any]:
        path = missions.resolve(mission, "mission")
        if path is None:
            raise CommandError(missions.not_found(mission, "mission"))
        m = load_mission(path)
        if m.world is not None and m.world.resolve() != self.world_path.resolve():
            raise CommandError(f"mission {m.name!r} is for the world {m.world}, not this "
                               f"robot's {self.world_path}")
        self._switch(m, "mission")
        return {"mission": m.name}

    def _pause(self) -> dict[str, Any]:
        if self._kind == "standby":
            raise CommandError("nothing to pause: no mission or goal is running")
        if not self._paused:
            self._paused = True
            self._note("paused by the operator")
        return {"paused": True}

    def _resume(self) -> dict[str, Any]:
        if not self._paused:
            raise CommandError("not paused")
        self._paused = False
        self._note("resumed by the operator")
        return {"paused": False}

    def _abort(self) -> dict[str, Any]:
        if self._kind == "standby":
            raise CommandError("nothing to abort: no mission or goal is running")
        self._finish("aborted", "aborted by the operator")
        return {"aborted": self._outcome.name if self._outcome else None}

    def _reset(self) -> dict[str, Any]:
        self.ses.robot.link.request_reset("operator (web console)")
        self._note("emergency stop reset asked by the operator")
        return {"reset": True}

    def _estop(self, pressed: bool) -> dict[str, Any]:
        twin = getattr(self.ses.robot, "twin", None)
        if self.hardware or twin is None:
            raise CommandError("the emergency button is pressed on the robot, not here")
        (twin.press_estop if pressed else twin.release_estop)()
        self._note(f"simulated emergency button {'pressed' if pressed else 'released'}")
        return {"pressed": bool(pressed)}

    def _need_localised(self, what: str) -> None:
        if not py_trees.blackboard.Blackboard.storage.get("/localised", False):
            raise CommandError(f"{what} needs the robot localised: set its pose first, "
                               "or start a mission that localises from a code")

    def _parse(self, text: str) -> Mission:
        return parse_mission_text(text, "<console>", base=self.world_path.parent)

    # ------------------------------------------------------------------ the tree

    def _hold(self) -> str | None:
        return PAUSED if self._paused else None

    def _switch(self, mission: Mission, kind: str) -> None:
        """Replace the tree by ``mission``'s: a fresh blackboard, but for ``localised``."""
        storage = py_trees.blackboard.Blackboard.storage
        localised = storage.get("/localised", False)
        if kind != "standby" and self._kind != "standby":
            self._finish("aborted", f"replaced by the operator's {kind}", standby=False)
        check_use(mission, self.grid, self.ses.profile)  # a goal off the map: refused
        old = getattr(self, "_root", None)
        if old is not None:
            old.stop(py_trees.common.Status.INVALID)
        py_trees.blackboard.Blackboard.clear()  # before the tree's clients register
        storage["/localised"] = localised
        self._root = build_tree(mission, self.ses.stack)
        self._bt = py_trees.trees.BehaviourTree(self._root)
        self._mission = mission
        self._kind, self._name = kind, mission.name
        self._paused = False
        self._seen_events = 0
        self._mission_t0 = self.ses.robot.clock.now()
        if kind != "standby":
            self._outcome = None
            self._note(f"{kind} {mission.name!r} started" + (
                f": {mission.description}" if mission.description else ""))

    def _finish(self, status: str, reason: str | None, standby: bool = True) -> None:
        m = storage_mission()
        summary = None
        try:
            now = self.ses.robot.clock.now()
            summary = summarise(self._root, self.ses.robot, self.ses.stack, self._tick_ms, 0,
                                now - self._mission_t0, time.perf_counter() - self._started_wall,
                                self._mission)
        except Exception as exc:  # a summary is for the page; never stop the robot for it
            log.warning("no summary of %s: %s", self._name, exc)
        self._outcome = Outcome(self._name, status, reason or (m.reason if m else None),
                                summary)
        self._note(f"{self._kind} {self._name!r} {status}" + (f": {reason}" if reason else ""))
        if standby:
            self._switch(self._standby(), "standby")

    def _standby(self) -> Mission:
        return load_mission(self._standby_path)

    # ------------------------------------------------------------------ the loop

    def _run(self) -> None:
        from navexec.nav_stack.rate import RateLoop
        from navexec.nav_stack.worker import settle_due

        robot, period = self.ses.robot, self.ses.period
        if self.hardware:
            advance = robot.advance
        else:
            def advance(dt: float) -> None:
                robot.advance(dt)
                settle_due(robot.clock.now())
        loop = RateLoop(robot.clock, period, advance)
        self._tick_ms = loop.stats.tick_ms
        self._started_wall = wall0 = time.perf_counter()
        sim0 = robot.clock.now()
        try:
            while not self._stop.is_set():
                loop.wait()
                self._take_commands()
                self._bt.tick()
                loop.ticked()
                self._after_tick()
                if not self.hardware:  # pace the simulator: speed x the wall clock
                    due = wall0 + (robot.clock.now() - sim0) / self.speed
                    lag = due - time.perf_counter()
                    if lag > 0:
                        self._stop.wait(lag)
        except Exception as exc:  # the page must say so; the robot is stopped below
            log.exception("the console's tick loop stopped")
            self.error = exc
            self._note(f"stopped: {type(exc).__name__}: {exc}")
            self._publish()
        finally:
            with contextlib.suppress(Exception):  # a link already gone
                robot.link.halt()
            while True:  # nobody waits on the commands any more
                try:
                    _, fut = self._commands.get_nowait()
                except queue.Empty:
                    break
                fut.set_exception(CommandError("the console stopped"))

    def _take_commands(self) -> None:
        while True:
            try:
                fn, fut = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                fut.set_result(fn())
            except Exception as exc:  # the caller gets it; the loop goes on
                fut.set_exception(exc if isinstance(exc, InputError) else
                                  CommandError(f"{type(exc).__name__}: {exc}"))

    def _after_tick(self) -> None:
        m = storage_mission()
        if m is not None and len(m.events) > self._seen_events:
            for t, text in m.events[self._seen_events:]:
                self._log.append((t - self._t0, text))
            self._seen_events = len(m.events)
        status = self._root.status
        if self._kind != "standby" and status in (py_trees.common.Status.SUCCESS,
                                                  py_trees.common.Status.FAILURE):
            ok = status == py_trees.common.Status.SUCCESS and (m is None or m.success
                                                              or m.reason is None)
            self._finish("succeeded" if ok else "failed",
                         None if ok else (m.reason if m else "failed"))
        self._publish()

    def _note(self, text: str) -> None:
        self._log.append((self.ses.robot.clock.now() - self._t0, text))
        del self._log[:-LOG_LINES]

    # ------------------------------------------------------------------ the snapshot

    def state(self) -> dict[str, Any]:
        """The newest snapshot (module docstring)."""
        with self._lock:
            return dict(self._state)

    def info(self) -> dict[str, Any]:
        """What does not change while the console runs: the map, the robot's outline,
        the missions it can start."""
        g = self.grid
        return {
            "mode": "robot" if self.hardware else "simulator",
            "world": str(self.world_path),
            "map": {"width": g.width, "height": g.height, "resolution": g.resolution,
                    "origin": [float(g.origin[0]), float(g.origin[1])]},
            "footprint": np.asarray(self.ses.profile.footprint, float).round(4).tolist(),
            "missions": self.mission_names(),
            "speed": self.speed,
        }

    def mission_names(self) -> list[str]:
        """The shipped missions for this robot's world."""
        out = []
        for s in missions.catalogue():
            if s.kind != "mission":
                continue
            try:
                m = load_mission(s.path)
            except InputError:
                continue
            if m.world is not None and m.world.resolve() == self.world_path.resolve():
                out.append(s.name)
        return out

    def map_png(self) -> bytes:
        """The robot's map as a PNG, north up (free white, occupied black, unknown grey)."""
        import cv2

        d = self.grid.data
        img = np.full(d.shape, 205, np.uint8)
        img[(d >= 0) & (d < 50)] = 254
        img[d >= 50] = 0
        ok, buf = cv2.imencode(".png", img[::-1])
        if not ok:
            raise RuntimeError("cannot encode the map as PNG")
        return buf.tobytes()

    def _publish(self) -> None:
        st = py_trees.blackboard.Blackboard.storage
        robot = self.ses.robot
        now = robot.clock.now()
        est = st.get("/pose")
        pose = scan = None
        spread = None
        if est is not None:
            p = est.pose
            pose = [p.x, p.y, p.theta]
            cov = np.asarray(est.cov)
            spread = [float(math.sqrt(max(cov[0, 0] + cov[1, 1], 0.0))),
                      float(math.sqrt(max(cov[2, 2], 0.0)))]
            pts = st.get("/scan_base")
            if pts is not None and len(pts):
                pts = np.asarray(pts)[:: max(1, -(-len(pts) // SCAN_POINTS))]  # ceil
                scan = p.transform_points(pts).round(3).tolist()
        path = st.get("/path")
        plan = st.get("/global_plan")
        plan_xy = None
        if plan is not None and len(plan.path):
            pts = np.asarray(plan.path)[:, :2]
            plan_xy = pts[:: max(1, len(pts) // 400)].round(3).tolist()
        goal = st.get("/current_goal")
        m = storage_mission()
        safety = st.get("/safety")
        link = robot.link.status
        twin = getattr(robot, "twin", None)
        truth = people = None
        if twin is not None and not self.hardware:
            tp = twin.true_pose
            truth = [tp.x, tp.y, tp.theta]
            world = getattr(robot, "world", None)
            if world is not None:
                people = [[*map(float, q.position_at(now)), float(q.radius)]
                          for q in world.people]
        status = ("paused" if self._paused else "running") if self._kind != "standby" else (
            self._outcome.status if self._outcome else "idle")
        node = next((b for b in self._root.iterate() if b.name == "Mission"), self._root)
        tree = [[depth, b.name, b.status.value] for depth, b in _walk(node)]
        cmd = st.get("/cmd_out") or (0.0, 0.0)
        state = {
            "t": now - self._t0,
            "status": status,
            "kind": self._kind,
            "name": self._name,
            "activity": activity(self._root),
            "localised": bool(st.get("/localised", False)),
            "pose": pose, "spread": spread, "truth": truth, "people": people,
            "scan": scan,
            "path": None if path is None else np.asarray(path)[:, :2].round(3).tolist(),
            "plan": plan_xy,
            "goal": None if goal is None else [goal.pose.x, goal.pose.y, goal.pose.theta],
            "cmd": [float(cmd[0]), float(cmd[1])],
            "mission": None if m is None else {
                "phase": m.phase, "reason": m.reason, "held_s": m.held_s,
                "legs": [{"goal": [leg.goal.x, leg.goal.y, leg.goal.theta],
                          "reached": leg.reached, "reason": leg.reason} for leg in m.legs]},
            "outcome": None if self._outcome is None else {
                "name": self._outcome.name, "status": self._outcome.status,
                "reason": self._outcome.reason,
                "legs": (self._outcome.summary or {}).get("legs")},
            "safety": {"stopped": bool(getattr(safety, "stopped", False)),
                       "reasons": list(getattr(safety, "reasons", []) or [])},
            "estop": {"pressed": bool(twin.estop_pressed) if twin is not None
                      and not self.hardware else None,
                      "held": link.health.value == "estop",
                      "awaiting_reset": bool(robot.link.awaiting_reset)},
            "link": link.health.value,
            "tree": tree,
            "log": [[round(t, 1), text] for t, text in self._log[-LOG_LINES:]],
            "error": None if self.error is None else str(self.error),
        }
        with self._lock:
            self._state = state


def storage_mission():
    """The running tree's MissionState, or None."""
    return py_trees.blackboard.Blackboard.storage.get("/mission")


def _walk(node, depth: int = 0):
    yield depth, node
    for child in getattr(node, "children", []):
        yield from _walk(child, depth + 1)
