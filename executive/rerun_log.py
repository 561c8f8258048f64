"""Rerun logging of a mission run: ``navexec run --rrd PATH`` and ``--viewer``.

The runner calls, on one :class:`RerunLogger`::

    recorder = RerunLogger(path, viewer=..., world=world, profile=profile)
    recorder.static(stack, root)                # once, before the first tick
    recorder.tick(stack, root, tick_count)      # after every tick
    recorder.finish(summary)                    # at the end

Each logger has its own :class:`rerun.RecordingStream`, so several runs in one
process (the tests) never mix. Two timelines: ``sim_time`` (duration, the
executive clock: blackboard ``now``) and ``tick`` (sequence).

What is logged where (see :mod:`executive.blueprint` for the layout):

* ``world/map`` the static map, ``world/global_costmap`` and ``world/local_costmap``
  (the local one lives in ``odom`` and is placed with the localiser's map → odom) as
  :class:`rerun.GridMap`; costs are shown in ROS ``OccupancyGrid`` values, as
  costmap_2d publishes them (0 free, 1..98 cost, 99 inscribed, 100 lethal, -1 unknown).
  Costmaps are logged at most every ``costmap_period`` and only when they changed.
* The frame tree (REP-105) is the entity tree, each frame's entity holding its
  :class:`rerun.Transform3D` from its parent (2-D poses, rotation about z):
  ``world/map`` (the map frame) → ``world/map/odom`` (the localiser's map → odom,
  from its first scan on) → ``world/map/odom/base_link`` (its newest odometry: map →
  base_link is the pose estimate) → ``…/base_link/lidar_frame`` (the mount) and
  ``…/base_link/camera`` (the middle of the floor patch the camera sees, outlined in
  ``…/camera/view``). ``…/base_link/footprint`` is the body in its own frame.
* ``world/robot/uncertainty`` the 2σ position ellipse at the estimate,
  ``world/robot/true_footprint`` in simulation, ``world/goal``.
* ``world/particles`` (at most ``max_particles``), ``world/scan`` (in map, at the
  pose of the scan's time), ``world/path``, ``world/dwa/candidates`` and
  ``world/dwa/chosen`` (odom → map), ``world/people`` (simulation).
* ``camera/image`` (grey JPEG, at most ``camera_fps``) and ``camera/corners``.
* ``tree/graph`` nodes (ids are positions in the tree, "0", "0/3", "0/3/1": py_trees'
  ids are random) coloured by status, logged when a status changed; edges static.
  ``tree/status/<position>`` one :class:`rerun.StateChange` lane per node.
* ``plots/…`` time series (:data:`SERIES`), a sample every tick, sent in batches
  every ``plot_period`` (a viewer shows them up to that late): ``plots/velocity/{v,w}/…``
  wanted (``cmd_vel``), sent after the collision monitor (``cmd_out``) and measured
  (the PLC's odometry); ``plots/clearance/true`` (simulation: the simulator's own
  collision check, up to :data:`CLEARANCE_CAP`) and ``plots/clearance/local_costmap``
  (body at the odometry to the nearest lethal cell); ``plots/localisation/xy``
  (sqrt(cov xx + yy) of the estimate), ``/heading`` (its σ), ``/xy_all`` (the whole
  particle set's, as the watchdog judges it); ``plots/time/tick`` (the tree tick,
  when the runner passes it) and ``plots/time/rerun`` (this logger's own cost).
* ``blackboard`` a text snapshot every ``blackboard_period``; ``log`` mission and
  safety events as they appear and navexec's WARNING+ log records; ``summary``.

Logging must not slow the mission: every part is throttled or logged on change,
and :attr:`RerunLogger.tick_seconds` keeps the cost of each :meth:`RerunLogger.tick`.
A part that fails is reported once (as a warning) and skipped from then on; the run
goes on.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import py_trees
import rerun as rr
from numpy.typing import NDArray

from navexec.executive.blueprint import APPLICATION_ID, make_blueprint
from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.footprint import circumscribed_radius, signed_distance
from navexec.nav_stack.frames import BASE_LINK, CAMERA, LIDAR, MAP, ODOM
from navexec.nav_stack.geometry import Pose2D

log = logging.getLogger(__name__)

#: Behaviour status → colour of its node and lane.
STATUS_COLOURS: dict[str, tuple[int, int, int]] = {
    "RUNNING": (66, 133, 244),
    "SUCCESS": (52, 168, 83),
    "FAILURE": (234, 67, 53),
    "INVALID": (150, 150, 150),
}

#: Loggers whose WARNING+ records go to the ``log`` entity.
FORWARDED_LOGGERS: tuple[str, ...] = ("navexec",)

# Heights (m) that keep the layers of the map view apart when seen from above.
Z_GLOBAL, Z_LOCAL, Z_PATH, Z_DWA, Z_PARTICLES, Z_SCAN, Z_ROBOT = (
    0.01, 0.02, 0.04, 0.05, 0.06, 0.07, 0.08)

#: The frame tree as the entity tree (REP-105): a frame's entity is its parent's
#: entity plus its name, and holds the transform ``parent_T_frame``.
MAP_FRAME = f"world/{MAP}"
ODOM_FRAME = f"{MAP_FRAME}/{ODOM}"
BASE_FRAME = f"{ODOM_FRAME}/{BASE_LINK}"
LIDAR_FRAME = f"{BASE_FRAME}/{LIDAR}"
CAMERA_FRAME = f"{BASE_FRAME}/{CAMERA}"

#: Time series: entity -> (legend name, colour). Their views: :data:`executive.blueprint.PLOTS`.
SERIES: dict[str, tuple[str, tuple[int, int, int]]] = {
    "plots/velocity/v/cmd_vel": ("v wanted (cmd_vel)", (66, 133, 244)),
    "plots/velocity/v/cmd_out": ("v sent (cmd_out)", (52, 168, 83)),
    "plots/velocity/v/odometry": ("v measured (odometry)", (255, 140, 0)),
    "plots/velocity/w/cmd_vel": ("w wanted (cmd_vel)", (150, 180, 255)),
    "plots/velocity/w/cmd_out": ("w sent (cmd_out)", (140, 220, 150)),
    "plots/velocity/w/odometry": ("w measured (odometry)", (255, 200, 120)),
    "plots/clearance/true": ("true clearance (simulator)", (235, 235, 235)),
    "plots/clearance/local_costmap": ("to the nearest lethal cell (local costmap)",
                                      (234, 67, 53)),
    "plots/localisation/xy": ("xy σ = sqrt(cov xx + yy) (m)", (80, 200, 255)),
    "plots/localisation/heading": ("heading σ (rad)", (255, 0, 200)),
    "plots/localisation/xy_all": ("xy σ of all particles, largest axis (m)", (150, 150, 150)),
    "plots/time/tick": ("tree tick (ms)", (66, 133, 244)),
    "plots/time/rerun": ("rerun logging (ms)", (150, 150, 150)),
}

#: The simulator's clearance is computed up to this distance (m), as its own collision
#: check does: nearer is what matters, and farther costs five times as much.
CLEARANCE_CAP = 1.0

_LEVELS = {logging.CRITICAL: "CRITICAL", logging.ERROR: "ERROR", logging.WARNING: "WARN"}


# --------------------------------------------------------------------------- helpers


def _cost_table() -> NDArray[np.uint8]:
    """costmap_2d cost → ROS OccupancyGrid value (Costmap2DPublisher's table), as bytes."""
    i = np.arange(256)
    t = 1 + (97 * (i - 1)) // 251
    t[0], t[253], t[254], t[255] = 0, 99, 100, -1
    return t.astype(np.int8).view(np.uint8)


COST_TO_OCCUPANCY = _cost_table()


def costmap_to_occupancy(data: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Costs (0..255) as ROS ``OccupancyGrid`` values in bytes (-1 unknown → 255)."""
    return COST_TO_OCCUPANCY[np.asarray(data, dtype=np.uint8)]


def _grid_map(rows_up: NDArray[Any], resolution: float, origin: Pose2D, z: float,
              colormap: rr.components.Colormap, draw_order: float,
              opacity: float | None = None) -> rr.GridMap:
    """A grid with row 0 at the bottom (ROS convention) as a GridMap whose lower-left
    corner is at ``origin`` (the image's first row is its top, so rows are flipped)."""
    img = np.ascontiguousarray(np.flipud(rows_up)).view(np.uint8)
    h, w = img.shape
    return rr.GridMap(
        data=img.tobytes(),
        format=rr.components.ImageFormat(width=w, height=h, color_model="L",
                                         channel_datatype="U8"),
        cell_size=float(resolution),
        translation=[origin.x, origin.y, z],
        rotation_axis_angle=rr.RotationAxisAngle(axis=[0.0, 0.0, 1.0], radians=origin.theta),
        colormap=colormap,
        draw_order=draw_order,
        opacity=opacity,
    )


def _xyz(xy: NDArray[np.float64], z: float) -> NDArray[np.float32]:
    """(..., 2) points lifted to (..., 3) at height ``z``."""
    xy = np.asarray(xy, dtype=np.float32)
    return np.concatenate([xy[..., :2], np.full((*xy.shape[:-1], 1), z, np.float32)], axis=-1)


def _closed(poly: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.vstack([poly, poly[:1]])


def _ellipse(cov_xy: NDArray[np.float64], centre: Pose2D, sigmas: float = 2.0,
             n: int = 32) -> NDArray[np.float64]:
    """The ``sigmas``-σ ellipse of a 2x2 position covariance, as a closed (n+1, 2) strip."""
    vals, vecs = np.linalg.eigh(0.5 * (cov_xy + cov_xy.T))
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    unit = np.stack([np.cos(a), np.sin(a)], axis=1)
    pts = (unit * (sigmas * np.sqrt(np.maximum(vals, 0.0)))) @ vecs.T
    return pts + np.array([centre.x, centre.y])


def pose_transform(p: Pose2D, z: float = 0.0) -> rr.Transform3D:
    """A 2-D pose as a 3-D transform: ``(x, y, z)``, a rotation of ``theta`` about z
    (as a quaternion ``xyzw``: built in a fifth of the time of an axis and angle)."""
    half = 0.5 * p.theta
    return rr.Transform3D(translation=[p.x, p.y, z],
                          quaternion=[0.0, 0.0, math.sin(half), math.cos(half)])


def body_speed(odom: Any) -> tuple[float, float]:
    """``(v, w)`` of an odometry sample: its odom-frame velocity along the heading
    (signed: negative when reversing) and its turn rate."""
    th = odom.pose.theta
    return (float(odom.vx * math.cos(th) + odom.vy * math.sin(th)), float(odom.vth))


def _bb(key: str, default: Any = None) -> Any:
    """A blackboard value (root namespace), or ``default`` before it is written."""
    return py_trees.blackboard.Blackboard.storage.get("/" + key, default)


def _first_attr(obj: Any, names: Iterable[str]) -> Any:
    for n in names:
        v = getattr(obj, n, None)
        if v is not None:
            return v
    return None


def _has_display() -> bool:
    """Whether a viewer window can open here."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _port_in_use(port: int) -> bool:
    """Whether something (a running viewer) listens on localhost:``port``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _rerun_executable() -> str | None:
    """The ``rerun`` viewer: on PATH, or next to this Python (a virtualenv's bin)."""
    found = shutil.which("rerun")
    if found:
        return found
    sibling = Path(sys.executable).with_name("rerun")
    return str(sibling) if sibling.exists() else None


def viewer_plan(has_display: bool, executable: str | None, port_busy: bool) -> str:
    """How ``--viewer`` shows the run: ``"connect"`` to a viewer already listening on
    the port, ``"spawn"`` a viewer that connects to our gRPC server, or ``"serve"``
    only (print the address: no display, or no viewer executable)."""
    if port_busy:
        return "connect"
    if has_display and executable:
        return "spawn"
    return "serve"


def check_rrd_path(path: Path) -> Path:
    """``path`` if a recording can be written there, else an :class:`InputError`."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"--rrd {path}: is a folder, give a file name (e.g. {path}/run.rrd)")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"--rrd {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"--rrd {path}: folder {parent} is not writable")
    return path


# --------------------------------------------------------------------------- the tree


@dataclass(frozen=True)
class TreeNode:
    """One behaviour and its place: ``path`` "0/3/1" = child 1 of child 3 of the root."""

    path: str
    parent: str | None
    depth: int
    behaviour: py_trees.behaviour.Behaviour


def tree_nodes(root: py_trees.behaviour.Behaviour) -> list[TreeNode]:
    """Every behaviour under ``root`` (included), depth first, named by position."""
    out: list[TreeNode] = []
    stack: list[tuple[py_trees.behaviour.Behaviour, str, str | None, int]] = [
        (root, "0", None, 0)]
    while stack:
        node, path, parent, depth = stack.pop()
        out.append(TreeNode(path, parent, depth, node))
        children = list(getattr(node, "children", None) or [])
        for i in reversed(range(len(children))):
            stack.append((children[i], f"{path}/{i}", path, depth + 1))
    return out


def tree_layout(nodes: list[TreeNode], dx: float = 150.0,
                dy: float = 90.0) -> dict[str, tuple[float, float]]:
    """A layered drawing: leaves side by side in order, a parent above the middle of
    its children, one row per depth (y grows downwards, as in the graph view)."""
    children: dict[str, list[str]] = {n.path: [] for n in nodes}
    depth = {n.path: n.depth for n in nodes}
    for n in nodes:
        if n.parent is not None:
            children[n.parent].append(n.path)
    x: dict[str, float] = {}
    next_leaf = 0.0
    for n in _post_order(nodes[0].path, children):  # children before their parent
        kids = children[n]
        if kids:
            x[n] = 0.5 * (x[kids[0]] + x[kids[-1]])
        else:
            x[n] = next_leaf
            next_leaf += dx
    return {p: (x[p], depth[p] * dy) for p in x}


def _post_order(root: str, children: dict[str, list[str]]) -> list[str]:
    out: list[str] = []
    stack: list[tuple[str, bool]] = [(root, False)]
    while stack:
        p, done = stack.pop()
        if done:
            out.append(p)
            continue
        stack.append((p, True))
        for c in reversed(children[p]):
            stack.append((c, False))
    return out


# --------------------------------------------------------------------------- log records


class _ForwardHandler(logging.Handler):
    """Sends log records to the recording's ``log`` entity (with the run's times)."""

    def __init__(self, owner: RerunLogger) -> None:
        super().__init__(level=logging.WARNING)
        self.owner = owner
        self._busy = threading.local()

    def emit(self, record: logging.LogRecord) -> None:
        if getattr(self._busy, "on", False):
            return  # a warning raised while logging one: do not loop
        self._busy.on = True
        try:
            level = _LEVELS.get(record.levelno, "WARN")
            self.owner._log_text(f"{record.name}: {record.getMessage()}", level)
        except Exception:  # a log handler must never raise
            self.handleError(record)
        finally:
            self._busy.on = False


# --------------------------------------------------------------------------- the logger


class RerunLogger:
    """Records a mission run to an ``.rrd`` file and/or a viewer (module docstring).

    ``path`` the recording to write (None: none); ``viewer`` also show it live;
    ``world`` the simulated world or the map's world (for the map; may be None);
    ``profile`` the robot profile (footprint). Keyword settings: ``port`` of the
    gRPC server/viewer; ``spawn`` force (True) or forbid (False) starting a viewer
    (None: when a display exists); ``camera_fps``, ``costmap_period``,
    ``blackboard_period``, ``particle_period`` (s) throttle those parts, and the
    time series are sent every ``plot_period`` (s);
    ``max_particles`` and ``max_candidates`` subsample; ``out`` where the viewer's
    address is printed (standard error by default).
    """

    def __init__(
        self,
        path: Path | None,
        viewer: bool = False,
        world: Any = None,
        profile: Any = None,
        *,
        port: int = 9876,
        spawn: bool | None = None,
        camera_fps: float = 2.0,
        costmap_period: float = 1.0,
        blackboard_period: float = 1.0,
        plot_period: float = 1.0,
        particle_period: float = 0.2,
        max_particles: int = 1000,
        max_candidates: int = 60,
        out: TextIO | None = None,
    ) -> None:
        self.path = check_rrd_path(path) if path is not None else None
        self.world = world
        self.profile = profile
        self.camera_fps = float(camera_fps)
        self.costmap_period = float(costmap_period)
        self.blackboard_period = float(blackboard_period)
        self.plot_period = float(plot_period)
        self.particle_period = float(particle_period)
        self.max_particles = int(max_particles)
        self.max_candidates = int(max_candidates)
        self.out = out if out is not None else sys.stderr
        self.viewer_mode: str | None = None
        self.viewer_uri: str | None = None
        self.tick_seconds: list[float] = []
        self.errors: dict[str, str] = {}
        self._closed = False
        self._static_done = False
        self._now = 0.0
        self._tick = 0
        self._lock = threading.RLock()
        self._main_thread = threading.current_thread()
        self._nodes: list[TreeNode] = []
        self._root_id: int | None = None
        self._status: dict[str, str] = {}
        self._positions: dict[str, tuple[float, float]] = {}
        self._last: dict[str, Any] = {}  # part -> last object / time logged
        self._counts: dict[str, int] = {}  # event list -> entries already logged
        self._samples: dict[str, tuple[list[int], list[float], list[float]]] = {}
        self._camera = None
        self._viewer_proc: subprocess.Popen | None = None

        self.stream = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        sinks: list[Any] = []
        if self.path is not None:
            try:
                sinks.append(rr.FileSink(str(self.path)))
            except Exception as e:  # the bindings raise their own error types
                raise InputError(f"--rrd {self.path}: cannot write the recording: {e}") from e
        if viewer:
            sinks.append(self._viewer_sink(port, spawn))
        if sinks:
            self.stream.set_sinks(*sinks)
        self.stream.send_blueprint(make_blueprint(self._map_bounds()))
        self._handler = _ForwardHandler(self)
        for name in FORWARDED_LOGGERS:
            logging.getLogger(name).addHandler(self._handler)
        if self._viewer_proc is not None:  # the viewer connects to a server we host
            self._report(f"rerun: viewer started on {self.viewer_uri}")

    # -- sinks -------------------------------------------------------------------------
    def _viewer_sink(self, port: int, spawn: bool | None) -> Any:
        busy = _port_in_use(port)
        exe = _rerun_executable()
        mode = viewer_plan(_has_display() if spawn is None else spawn, exe, busy)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        self.viewer_mode = mode
        if mode == "connect":
            self.viewer_uri = url
            self._report(f"rerun: streaming to the viewer listening at {url}")
            return rr.GrpcSink(url)
        try:
            server = rr.GrpcServerSink(port=port)
        except Exception as e:  # the bindings raise their own error types
            raise InputError(f"--viewer: cannot serve the run on port {port}: {e}") from e
        # The server listens on every interface; locally it is reached on 127.0.0.1.
        self.viewer_uri = server.uri.replace("0.0.0.0", "127.0.0.1")
        if mode == "spawn":
            try:  # the viewer's own server takes any free port: ours holds `port`
                self._viewer_proc = subprocess.Popen(
                    [exe, self.viewer_uri, "--port", "auto"],
                    stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL, start_new_session=True,
                    env={**os.environ, "RERUN_APP_ONLY": "true"},
                )
                return server
            except OSError as e:
                self.viewer_mode = "serve"
                self._report(f"rerun: could not start the viewer {exe}: {e}")
        self._report(f"rerun: serving this run at {self.viewer_uri} (from another machine: "
                     f"this host's address, port {port}); watch it with: rerun "
                     f"{self.viewer_uri} </dev/null. The server stops when the run ends: "
                     f"add --rrd to keep the recording.")
        return server

    def _report(self, msg: str) -> None:
        print(msg, file=self.out, flush=True)

    # -- times -------------------------------------------------------------------------
    def _set_time(self, now: float, tick: int) -> None:
        self._now, self._tick = float(now), int(tick)
        self.stream.set_time("tick", sequence=self._tick)
        self.stream.set_time("sim_time", duration=self._now)

    def _log_text(self, text: str, level: str) -> None:
        # The time of a stream is per thread: records from other threads get the
        # run's latest time here.
        with self._lock:
            if self._closed:
                return
            if threading.current_thread() is not self._main_thread:
                self.stream.set_time("tick", sequence=self._tick)
                self.stream.set_time("sim_time", duration=self._now)
            self.stream.log("log", rr.TextLog(text, level=level))

    def _guard(self, part: str, fn: Callable[..., None], *args: Any) -> None:
        """Run one part; on an error report it once and skip the part from then on."""
        if part in self.errors:
            return
        try:
            fn(*args)
        except Exception as e:  # the recording must not stop the mission
            self.errors[part] = f"{type(e).__name__}: {e}"
            log.warning("rerun: stopped logging %s after an error: %s", part, self.errors[part])

    # -- the interface -----------------------------------------------------------------
    def static(self, stack: Any, root: py_trees.behaviour.Behaviour) -> None:
        """Everything that does not change: the map, the world's fixed parts, the
        tree's shape; then the state before the first tick."""
        self._static_done = True
        clock = getattr(getattr(stack, "robot", None), "clock", None)
        now = _bb("now")
        if now is None:
            now = clock.now() if clock is not None else 0.0
        self._set_time(now, 0)
        s = self.stream
        s.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._guard("map", self._log_map, stack)
        self._guard("world", self._log_world_static)
        self._guard("tree", self._log_tree_static, root)
        self._guard("tree", self._log_tree, root)
        self._guard("frames", self._log_frames_static, stack)
        self._guard("plots", self._log_series_static)

    def tick(self, stack: Any, root: py_trees.behaviour.Behaviour, tick_count: int,
             tick_ms: float | None = None) -> None:
        """What changed in this tick (throttled: see the module docstring).
        ``tick_ms`` is the tree tick's own time (the runner's ``loop.stats.tick_ms[-1]``):
        plotted when given; the logger cannot time the tick itself."""
        if self._closed:
            return
        if not self._static_done:
            self.static(stack, root)
        t0 = time.perf_counter()
        now = _bb("now")
        if now is None:
            clock = getattr(getattr(stack, "robot", None), "clock", None)
            now = clock.now() if clock is not None else self._now
        self._set_time(now, tick_count)
        if id(root) != self._root_id:
            self._guard("tree", self._log_tree_static, root)
        self._guard("tree", self._log_tree, root)
        self._guard("frames", self._log_frames, stack)
        self._guard("plots", self._log_plots, stack, tick_ms)
        self._guard("clearance", self._log_clearance, stack)
        if self._due("plots", self.plot_period):
            self._guard("plots", self._send_samples)
        self._guard("robot", self._log_robot, stack)
        self._guard("goal", self._log_goal)
        self._guard("scan", self._log_scan, stack)
        self._guard("particles", self._log_particles, stack)
        self._guard("path", self._log_path)
        self._guard("dwa", self._log_dwa, stack)
        self._guard("people", self._log_people, stack)
        self._guard("costmaps", self._log_costmaps, stack)
        self._guard("camera", self._log_camera)
        self._guard("blackboard", self._log_blackboard)
        self._guard("events", self._log_events)
        self.tick_seconds.append(time.perf_counter() - t0)

    def finish(self, summary: dict[str, Any]) -> None:
        """The summary, then the recording is closed (the file complete)."""
        if self._closed:
            return
        self._guard("events", self._log_events)
        self._guard("plots", self._send_samples)
        ok = bool(summary.get("success"))
        head = f"mission {summary.get('mission', '')}: {'SUCCESS' if ok else 'FAILED'}"
        if not ok and summary.get("reason"):
            head += f" ({summary['reason']})"
        if self.tick_seconds:
            ms = 1e3 * np.asarray(self.tick_seconds)
            summary_note = (f"\n\nrerun logging: {ms.mean():.2f} ms per tick on average, "
                            f"{ms.max():.1f} ms at most")
        else:
            summary_note = ""
        text = (f"# {head}\n\n```json\n{json.dumps(summary, indent=2, default=str)}\n```"
                f"{summary_note}")
        self.stream.log("summary", rr.TextDocument(text, media_type="text/markdown"))
        self._log_text(head, "INFO" if ok else "ERROR")
        self.close()

    def close(self) -> None:
        """Detach from the loggers and close the sinks (idempotent; :meth:`finish`
        calls it; call it yourself when a run stops before its summary)."""
        if self._closed:
            return
        for name in FORWARDED_LOGGERS:
            logging.getLogger(name).removeHandler(self._handler)
        self._guard("plots", self._send_samples)  # a run stopped before its summary
        with self._lock:
            self._closed = True
        try:
            self.stream.flush(timeout_sec=10.0)
        finally:
            self.stream.disconnect()
        code = self._viewer_proc.poll() if self._viewer_proc is not None else None
        if code:  # None: still running (it keeps what it received); 0: closed by the user
            self._report(f"rerun: the viewer exited with code {code} (no usable display or "
                         f"GPU?); run `{self._viewer_proc.args[0]} --help` to check it")

    @property
    def mean_tick_ms(self) -> float:
        """Average cost of :meth:`tick` so far (ms)."""
        return 1e3 * float(np.mean(self.tick_seconds)) if self.tick_seconds else 0.0

    # -- static parts ------------------------------------------------------------------
    def _grid(self, stack: Any) -> Any:
        grid = getattr(self.world, "grid", None)
        if grid is None:
            loc = getattr(stack, "localiser", None)
            grid = getattr(getattr(loc, "filter", None), "grid", None)
        return grid

    def _map_bounds(self) -> tuple[float, float, float, float] | None:
        grid = getattr(self.world, "grid", None)
        if grid is None:
            return None
        corners = grid.cell_to_world(np.array([[0, 0], [grid.width - 1, grid.height - 1]]))
        (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
        return float(x0), float(y0), float(x1), float(y1)

    def _log_map(self, stack: Any) -> None:
        grid = self._grid(stack)
        if grid is None:
            return
        origin = Pose2D(*grid.origin)
        self.stream.log("world/map", _grid_map(grid.data, grid.resolution, origin, 0.0,
                                               rr.components.Colormap.RvizMap, 0.0),
                        static=True)

    def _log_world_static(self) -> None:
        w = self.world
        if w is None:
            return
        polys = [_xyz(_closed(np.asarray(p, dtype=float)), Z_PATH)
                 for p in getattr(w, "obstacles", [])]
        if polys:
            self.stream.log("world/obstacles", rr.LineStrips3D(
                polys, radii=0.01, colors=[200, 120, 60]), static=True)
        codes = list(getattr(w, "codes", []))
        if codes:
            self.stream.log("world/codes", rr.LineStrips3D(
                [_xyz(_closed(c.corners()), Z_PATH) for c in codes],
                radii=0.005, colors=[230, 230, 230], labels=[c.text for c in codes],
                show_labels=False), static=True)

    def _log_tree_static(self, root: py_trees.behaviour.Behaviour) -> None:
        self._root_id = id(root)
        self._nodes = tree_nodes(root)
        self._positions = tree_layout(self._nodes)
        self._status = {}
        edges = [(n.parent, n.path) for n in self._nodes if n.parent is not None]
        self.stream.log("tree/graph", rr.GraphEdges(edges, graph_type="directed"),
                        static=True)
        for n in self._nodes:  # a lane's label names its behaviour: paths are opaque
            self.stream.log(f"tree/status/{n.path}", rr.StateConfiguration(
                values=list(STATUS_COLOURS),
                labels=[f"{n.behaviour.name}: {v}" for v in STATUS_COLOURS],
                colors=list(STATUS_COLOURS.values())), static=True)
        names = "\n".join(f"| `{n.path}` | {'  ' * n.depth}{n.behaviour.name} |"
                          for n in self._nodes)
        self.stream.log("tree/legend", rr.TextDocument(
            f"| position | behaviour |\n|---|---|\n{names}", media_type="text/markdown"),
            static=True)

    # -- per tick ----------------------------------------------------------------------
    def _log_tree(self, root: py_trees.behaviour.Behaviour) -> None:
        changed = False
        for n in self._nodes:
            st = n.behaviour.status.name
            if self._status.get(n.path) != st:
                self._status[n.path] = st
                self.stream.log(f"tree/status/{n.path}", rr.StateChange(state=st))
                changed = True
        if changed:
            ids = [n.path for n in self._nodes]
            self.stream.log("tree/graph", rr.GraphNodes(
                ids,
                positions=[self._positions[p] for p in ids],
                labels=[n.behaviour.name for n in self._nodes],
                colors=[STATUS_COLOURS.get(self._status[p], (150, 150, 150)) for p in ids],
            ))

    def _footprint(self, stack: Any) -> NDArray[np.float64] | None:
        prof = self.profile if self.profile is not None else getattr(stack, "profile", None)
        fp = getattr(prof, "footprint", None)
        return None if fp is None else np.asarray(fp, dtype=float).reshape(-1, 2)

    def _robot_strips(self, fp: NDArray[np.float64], pose: Pose2D) -> list[NDArray]:
        nose = float(fp[:, 0].max()) if len(fp) else 0.2
        body = pose.transform_points(_closed(fp))
        heading = pose.transform_points(np.array([[0.0, 0.0], [nose, 0.0]]))
        return [_xyz(body, Z_ROBOT), _xyz(heading, Z_ROBOT)]

    def _log_robot(self, stack: Any) -> None:
        fp = self._footprint(stack)
        if fp is None:
            return
        est = _bb("pose")
        if est is not None:
            cov = np.asarray(getattr(est, "cov", np.zeros((3, 3))), dtype=float)
            if cov.shape == (3, 3) and np.all(np.isfinite(cov)):
                self.stream.log("world/robot/uncertainty", rr.LineStrips3D(
                    [_xyz(_ellipse(cov[:2, :2], est.pose), Z_ROBOT)], radii=0.005,
                    colors=[255, 200, 120]))
        true_pose = getattr(getattr(stack, "robot", None), "true_pose", None)
        if isinstance(true_pose, Pose2D):
            self.stream.log("world/robot/true_footprint", rr.LineStrips3D(
                self._robot_strips(fp, true_pose), radii=0.006, colors=[235, 235, 235]))

    def _log_frames_static(self, stack: Any) -> None:
        """The sensors' mounts (base_link → lidar_frame, base_link → camera), the
        frames' axes and the body's outline in base_link."""
        s = self.stream
        s.log(ODOM_FRAME, rr.TransformAxes3D(0.5), static=True)
        s.log(BASE_FRAME, rr.TransformAxes3D(0.3), static=True)
        fp = self._footprint(stack)
        if fp is not None:
            s.log(f"{BASE_FRAME}/footprint", rr.LineStrips3D(
                self._robot_strips(fp, Pose2D()), radii=0.012, colors=[255, 140, 0]),
                static=True)
        robot = getattr(stack, "robot", None)
        mount = getattr(robot, "lidar_mount", None)
        if isinstance(mount, Pose2D):
            s.log(LIDAR_FRAME, pose_transform(mount, self._lidar_height(stack)), static=True)
            s.log(LIDAR_FRAME, rr.TransformAxes3D(0.1), static=True)
        cam = getattr(robot, "camera_model", None)
        if cam is not None:
            # The floor camera looks straight down: its frame sits at the middle of the
            # floor patch it sees, axes as base_link's (the image is a reflection of
            # the floor, which no rotation gives); the patch's outline is drawn.
            w, h = cam.size
            corners = cam.pixel_to_base(np.array([[0, 0], [w, 0], [w, h], [0, h]], float))
            centre = corners.mean(axis=0)
            s.log(CAMERA_FRAME, pose_transform(Pose2D(*centre, 0.0)), static=True)
            s.log(f"{CAMERA_FRAME}/view", rr.LineStrips3D(
                [_xyz(_closed(corners - centre), Z_ROBOT)], radii=0.004,
                colors=[230, 230, 230]), static=True)

    def _lidar_height(self, stack: Any) -> float:
        """The lidar's height above base_link from the profile's mount (0 if absent)."""
        prof = self.profile if self.profile is not None else getattr(stack, "profile", None)
        try:
            return float(prof.lidar.mount["translation"][2])
        except (AttributeError, KeyError, IndexError, TypeError, ValueError):
            return 0.0

    def _log_frames(self, stack: Any) -> None:
        """map → odom (the localiser's) and odom → base_link (its newest odometry, of
        which the pose estimate is made), each when it changed."""
        loc = getattr(stack, "localiser", None)
        for entity, pose in ((ODOM_FRAME, self._map_to_odom(stack)),
                             (BASE_FRAME, getattr(loc, "last_odometry", None))):
            if isinstance(pose, Pose2D) and pose != self._last.get(entity):
                self._last[entity] = pose
                self.stream.log(entity, pose_transform(pose))

    def _log_series_static(self) -> None:
        for entity, (name, colour) in SERIES.items():
            self.stream.log(entity, rr.SeriesLines(names=name, colors=colour, widths=1.5),
                            static=True)

    def _scalar(self, entity: str, value: float) -> None:
        """One sample of a time series at this tick, kept for :meth:`_send_samples`."""
        if math.isfinite(value):
            ticks, times, values = self._samples.setdefault(entity, ([], [], []))
            ticks.append(self._tick)
            times.append(self._now)
            values.append(float(value))

    def _send_samples(self) -> None:
        """The time series' samples kept so far, one column batch per series: a call
        to the recording costs as much as a dozen samples in it (measured)."""
        samples, self._samples = self._samples, {}
        for entity, (ticks, times, values) in samples.items():
            self.stream.send_columns(
                entity,
                indexes=[rr.TimeColumn("tick", sequence=ticks),
                         rr.TimeColumn("sim_time", duration=times)],
                columns=rr.Scalars.columns(scalars=values))

    def _log_plots(self, stack: Any, tick_ms: float | None) -> None:
        """Velocities wanted, sent and measured; the localisation's spread; times."""
        for key in ("cmd_vel", "cmd_out"):
            cmd = _bb(key)
            if cmd is not None:
                self._scalar(f"plots/velocity/v/{key}", cmd[0])
                self._scalar(f"plots/velocity/w/{key}", cmd[1])
        # The PLC's newest sample, as the tick read it (the link is not read again
        # between a tick and its logging in simulation).
        odom = getattr(getattr(getattr(stack, "robot", None), "link", None), "odometry", None)
        if odom is not None:
            v, w = body_speed(odom)
            self._scalar("plots/velocity/v/odometry", v)
            self._scalar("plots/velocity/w/odometry", w)
        est = _bb("pose")
        cov = None if est is None else np.asarray(est.cov, dtype=float)
        if cov is not None and cov.shape == (3, 3):
            self._scalar("plots/localisation/xy", math.sqrt(max(cov[0, 0] + cov[1, 1], 0.0)))
            self._scalar("plots/localisation/heading", math.sqrt(max(cov[2, 2], 0.0)))
        q = _bb("loc_quality")
        if q is not None:
            self._scalar("plots/localisation/xy_all", q.cov_xy_max_std)
        if tick_ms is not None:
            self._scalar("plots/time/tick", tick_ms)
        if self.tick_seconds:  # the previous tick's logging: this one is not done yet
            self._scalar("plots/time/rerun", 1e3 * self.tick_seconds[-1])

    def _log_clearance(self, stack: Any) -> None:
        """In simulation the body's true clearance (the simulator's collision check,
        people included); on any robot the distance from the body at the newest
        odometry to the nearest lethal cell centre of the local costmap (what the
        controller avoids). Both up to :data:`CLEARANCE_CAP`."""
        fp = self._footprint(stack)
        if fp is None:
            return
        robot = getattr(stack, "robot", None)
        world, true_pose = getattr(robot, "world", None), getattr(robot, "true_pose", None)
        if world is not None and isinstance(true_pose, Pose2D):
            self._scalar("plots/clearance/true", world.clearance(
                fp, true_pose, self._now, max_distance=CLEARANCE_CAP))
        local = _bb("local_costmap")
        odom = getattr(getattr(stack, "localiser", None), "last_odometry", None)
        if local is None or not isinstance(odom, Pose2D):
            return
        self._scalar("plots/clearance/local_costmap", nearest_lethal(local, fp, odom))

    def _log_goal(self) -> None:
        goal = _bb("current_goal")
        if goal is self._last.get("goal"):
            return
        self._last["goal"] = goal
        if goal is None:
            self.stream.log("world/goal", rr.Clear(recursive=False))
            return
        p = goal.pose
        self.stream.log("world/goal", rr.Arrows3D(
            origins=[[p.x, p.y, Z_ROBOT]],
            vectors=[[0.3 * math.cos(p.theta), 0.3 * math.sin(p.theta), 0.0]],
            radii=0.02, colors=[255, 0, 200],
            labels=[f"{goal.source} {goal.text}".strip()]))

    def _map_to_odom(self, stack: Any) -> Pose2D | None:
        loc = getattr(stack, "localiser", None)
        fn = getattr(loc, "map_to_odom", None)
        return fn() if fn is not None else None

    def _log_scan(self, stack: Any) -> None:
        scan = _bb("scan")
        if scan is None or scan is self._last.get("scan"):
            return
        robot = getattr(stack, "robot", None)
        mount = getattr(robot, "lidar_mount", None) or Pose2D()
        base = None  # map_T_base_link when the scan was taken
        m2o = self._map_to_odom(stack)
        odometry_at = getattr(getattr(stack, "localiser", None), "odometry_at", None)
        if m2o is not None and odometry_at is not None:
            odom = odometry_at(scan.stamp)
            base = None if odom is None else m2o.compose(odom)
        if base is None:
            est = _bb("pose")
            if est is None:
                return
            base = est.pose
        self._last["scan"] = scan
        pts = scan.points_in(base.compose(mount))
        self.stream.log("world/scan", rr.Points3D(_xyz(pts, Z_SCAN), radii=0.025,
                                                  colors=[255, 60, 60]))

    def _due(self, part: str, period: float) -> bool:
        """True (and the clock reset) when ``period`` has passed since ``part`` logged."""
        last = self._last.get(f"{part}@")
        if last is not None and self._now - last < period - 1e-6:
            return False
        self._last[f"{part}@"] = self._now
        return True

    def _log_particles(self, stack: Any) -> None:
        f = getattr(getattr(stack, "localiser", None), "filter", None)
        poses = getattr(f, "poses", None)
        if poses is None or not self._due("particles", self.particle_period):
            return
        poses = np.asarray(poses)
        step = max(1, math.ceil(len(poses) / self.max_particles))
        sub = poses[::step]
        self.stream.log("world/particles", rr.Points3D(_xyz(sub[:, :2], Z_PARTICLES),
                                                       radii=0.015, colors=[80, 200, 255]))

    def _log_path(self) -> None:
        path = _bb("path")
        if path is self._last.get("path"):
            return
        self._last["path"] = path
        if path is None or len(path) == 0:
            self.stream.log("world/path", rr.Clear(recursive=False))
            return
        xy = np.asarray(path, dtype=float)[:, :2]
        self.stream.log("world/path", rr.LineStrips3D([_xyz(xy, Z_PATH)], radii=0.015,
                                                      colors=[60, 220, 90]))

    def _log_dwa(self, stack: Any) -> None:
        res = _bb("dwa")
        if res is self._last.get("dwa"):
            return
        self._last["dwa"] = res
        if res is None:
            self.stream.log("world/dwa", rr.Clear(recursive=True))
            return
        m2o = self._map_to_odom(stack) or Pose2D()
        trajs = getattr(res, "trajectories", None)
        if trajs is not None and len(trajs):
            trajs = np.asarray(trajs, dtype=float)
            scores = getattr(res, "scores", None)
            scores = (np.full(len(trajs), np.nan) if scores is None
                      else np.asarray(scores, dtype=float).reshape(-1))
            lengths = getattr(res, "lengths", None)
            lengths = (np.full(len(trajs), trajs.shape[1]) if lengths is None
                       else np.asarray(lengths).reshape(-1))
            idx = np.unique(np.linspace(0, len(trajs) - 1,
                                        min(len(trajs), self.max_candidates)).astype(int))
            idx = idx[lengths[idx] > 0]
            # Past its length a trajectory holds its last pose: one (k, T, 3) array
            # converts far faster than k strips of their own lengths.
            steps = np.minimum(np.arange(trajs.shape[1])[None, :], lengths[idx, None] - 1)
            xy = np.take_along_axis(trajs[idx, :, :2], steps[..., None], axis=1)
            self.stream.log("world/dwa/candidates", rr.LineStrips3D(
                _xyz(m2o.transform_points(xy), Z_DWA), radii=0.004,
                colors=_score_colours(scores[idx])))
        plan = getattr(res, "local_plan", None)
        if plan is not None and len(plan):
            xy = m2o.transform_points(np.asarray(plan, dtype=float)[:, :2])
            self.stream.log("world/dwa/local_plan", rr.LineStrips3D(
                [_xyz(xy, Z_DWA)], radii=0.008, colors=[120, 255, 160]))
        chosen = _first_attr(res, ("trajectory", "best_trajectory", "chosen"))
        if chosen is not None and len(chosen):
            xy = m2o.transform_points(np.asarray(chosen, dtype=float)[:, :2])
            self.stream.log("world/dwa/chosen", rr.LineStrips3D(
                [_xyz(xy, Z_DWA + 0.005)], radii=0.012, colors=[255, 0, 200]))
        else:
            self.stream.log("world/dwa/chosen", rr.Clear(recursive=False))

    def _log_people(self, stack: Any) -> None:
        from navexec.hardware.sim.world import GONE

        world = getattr(getattr(stack, "robot", None), "world", None)  # simulation only
        if world is None or not getattr(world, "people", None):
            return
        ppl = np.asarray(world.people_at(self._now), dtype=float).reshape(-1, 3)
        here = np.abs(ppl[:, 0]) < 0.5 * GONE[0]  # who has left is not drawn
        self.stream.log("world/people", rr.Points3D(
            _xyz(ppl[here, :2], 0.0), radii=ppl[here, 2], colors=[250, 210, 60],
            labels=[p.name for p, h in zip(world.people, here, strict=True) if h],
            show_labels=False))

    def _log_costmaps(self, stack: Any) -> None:
        if not self._due("costmaps", self.costmap_period):
            return
        glob = _bb("global_costmap")
        if glob is None:
            glob = getattr(getattr(stack, "global_costmap", None), "costmap", None)
        if glob is not None and self._changed("global_costmap", glob):
            self.stream.log("world/global_costmap", _grid_map(
                costmap_to_occupancy(glob.data), glob.resolution, Pose2D(*glob.origin),
                Z_GLOBAL, rr.components.Colormap.Costmap, 1.0, opacity=0.7))
        local = _bb("local_costmap")
        if local is None:
            local = getattr(getattr(stack, "local_costmap", None), "costmap", None)
        m2o = self._map_to_odom(stack)
        if local is not None and m2o is not None and self._changed("local_costmap", local,
                                                                   m2o):
            origin = m2o.compose(Pose2D(*local.origin))
            self.stream.log("world/local_costmap", _grid_map(
                costmap_to_occupancy(local.data), local.resolution, origin, Z_LOCAL,
                rr.components.Colormap.Costmap, 2.0, opacity=0.8))

    def _changed(self, key: str, costmap: Any, *extra: Any) -> bool:
        """Whether the costmap's cells, origin (or ``extra``) differ from the last logged."""
        sig = (tuple(costmap.origin), *extra)
        prev = self._last.get(key)
        if prev is not None and prev[0] == sig and np.array_equal(prev[1], costmap.data):
            return False
        self._last[key] = (sig, np.array(costmap.data, copy=True))
        return True

    def _camera_node(self) -> Any:
        if self._camera is None:
            from navexec.behaviours.gather import CameraToBlackboard

            for n in self._nodes:
                if isinstance(n.behaviour, CameraToBlackboard):
                    self._camera = n.behaviour
                    break
            else:
                self._camera = False
        return self._camera or None

    def _log_camera(self) -> None:
        cam = self._camera_node()
        frame = getattr(cam, "frame", None)
        if frame is None:
            return
        if frame is not self._last.get("frame_seen"):  # detections belong to this frame
            self._last["frame_seen"] = frame
            self._last["frame_dets"] = list(_bb("detections") or [])
        if frame is self._last.get("frame_logged"):
            return
        if self.camera_fps <= 0 or not self._due("camera", 1.0 / self.camera_fps):
            return
        import cv2

        self._last["frame_logged"] = frame
        img = np.asarray(frame.image)
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
        if not ok:
            raise RuntimeError("JPEG encoding of the camera frame failed")
        self.stream.log("camera/image", rr.EncodedImage(contents=jpg.tobytes(),
                                                        media_type="image/jpeg"))
        strips, labels, colours = [], [], []
        for s in self._last["frame_dets"]:
            reading = getattr(s, "reading", None)
            corners = getattr(reading, "corners", None)
            if corners is None:
                continue
            strips.append(_closed(np.asarray(corners, dtype=float).reshape(4, 2)))
            labels.append(reading.text)
            colours.append((60, 220, 90) if reading.ok else (234, 67, 53))
        self.stream.log("camera/corners", rr.LineStrips2D(strips, labels=labels or None,
                                                          colors=colours or None, radii=2.0))

    def _log_blackboard(self) -> None:
        if not self._due("blackboard", self.blackboard_period):
            return
        self.stream.log("blackboard", rr.TextDocument(blackboard_markdown(self._now),
                                                      media_type="text/markdown"))

    def _log_events(self) -> None:
        mission = _bb("mission")
        safety = _bb("safety")
        for key, owner, attr, level, what_kind in (
            ("mission.events", mission, "events", "INFO", "mission"),
            ("mission.recoveries", mission, "recoveries", "WARN", "recovery"),
            ("safety.events", safety, "events", "WARN", "safety"),
        ):
            items = getattr(owner, attr, None)
            if items is None:
                continue
            ident = (key, id(owner))
            start = self._counts.get(ident, 0)
            if start > len(items):
                start = 0
            for t, what in items[start:]:
                self._log_text(f"[{t:8.2f} s] {what_kind}: {what}", level)
            self._counts[ident] = len(items)
        warnings = getattr(mission, "warnings", None)
        if warnings is not None:
            ident = ("mission.warnings", id(mission))
            for w in warnings[self._counts.get(ident, 0):]:
                self._log_text(f"mission warning: {w}", "WARN")
            self._counts[ident] = len(warnings)


def nearest_lethal(costmap: Any, footprint: NDArray[np.float64], pose: Pose2D,
                   cap: float = CLEARANCE_CAP) -> float:
    """Distance (m, 0..``cap``) from ``footprint`` at ``pose`` (both in the costmap's
    frame) to the centre of its nearest lethal cell; ``cap`` when none is nearer.

    Only the cells that can be nearest are measured: the body lies within its
    circumscribed radius R of base_link (inside it), so a cell r from base_link is at
    least r - R from the body and the cell nearest base_link (r0) at most r0."""
    cells = np.argwhere(costmap.data == LETHAL_OBSTACLE)[:, ::-1]  # (row, col) → (col, row)
    if not len(cells):
        return cap
    xy = costmap.cell_to_world(cells)
    r = np.hypot(xy[:, 0] - pose.x, xy[:, 1] - pose.y)
    reach = circumscribed_radius(footprint)
    near = r <= min(float(r.min()), cap) + reach
    if not near.any():
        return cap
    d = signed_distance(pose.transform_points(footprint), xy[near])
    return min(max(float(d.min()), 0.0), cap)


def _score_colours(scores: NDArray[np.float64]) -> NDArray[np.uint8]:
    """Colours of DWA candidates: valid ones (finite score >= 0, lower is better as in
    ROS) from green (best) to yellow (worst); rejected ones (inf, < 0, NaN) dim red."""
    out = np.empty((len(scores), 4), np.uint8)
    out[:] = (180, 60, 60, 90)
    ok = np.isfinite(scores) & (scores >= 0)
    if ok.any():
        s = scores[ok]
        span = float(s.max() - s.min())
        u = (s - s.min()) / span if span > 0 else np.zeros_like(s)
        out[ok, 0] = (60 + 195 * u).astype(np.uint8)
        out[ok, 1] = 220
        out[ok, 2] = 60
        out[ok, 3] = 200
    return out


def _pose_text(p: Pose2D | None) -> str:
    if p is None:
        return "-"
    return f"({p.x:.2f}, {p.y:.2f}, {math.degrees(p.theta):.0f}°)"


def blackboard_markdown(now: float) -> str:
    """The main blackboard keys as a short markdown page."""
    m = _bb("mission")
    safety = _bb("safety")
    goal = _bb("current_goal")
    est = _bb("pose")
    lines = [f"## t = {now:.1f} s"]
    if m is not None:
        reached = sum(1 for leg in m.legs if leg.reached)
        lines.append(f"- **phase** {m.phase}; legs {reached}/{len(m.legs)} reached"
                     + ("; done" if m.done else "")
                     + (f"; reason: {m.reason}" if m.reason else ""))
    lines.append(f"- **localised** {'yes' if _bb('localised') else 'no'}; "
                 f"pose {_pose_text(est.pose if est is not None else None)}")
    q = _bb("loc_quality")
    if q is not None:
        lines.append(f"- **localisation** {'ok' if q.ok else 'POOR'}: xy σ "
                     f"{q.cov_xy_max_std:.3f} m, θ σ {math.degrees(q.cov_th_std):.1f}°"
                     + (f" ({'; '.join(q.reasons)})" if q.reasons else ""))
    if goal is not None:
        lines.append(f"- **goal** {_pose_text(goal.pose)} from {goal.source}"
                     + (f" `{goal.text}`" if goal.text else "") + f", leg {goal.leg}")
    else:
        lines.append("- **goal** none")
    cmd, out = _bb("cmd_vel"), _bb("cmd_out")
    if cmd is not None or out is not None:
        def fmt(c):
            return "-" if c is None else f"v {c[0]:+.2f} m/s, w {c[1]:+.2f} rad/s"
        lines.append(f"- **command** wanted {fmt(cmd)}; sent {fmt(out)}")
    if safety is not None:
        if safety.stopped:
            since = f" since {safety.since:.1f} s" if safety.since is not None else ""
            lines.append(f"- **safety** STOPPED{since}: {'; '.join(safety.reasons)}")
        else:
            lines.append("- **safety** ok" + (f" ({'; '.join(safety.reasons)})"
                                              if safety.reasons else ""))
    health = _bb("health") or {}
    if health:
        lines += ["", "| device | ok | state | message |", "|---|---|---|---|"]
        for name, h in health.items():
            lines.append(f"| {name} | {'yes' if h.ok else 'NO'} | {h.state} | "
                         f"{h.message or ''} |")
    return "\n".join(lines)
