"""Hardware in the loop: the simulated robot as three device processes on the wall clock.

``navexec sim all`` runs the twins the way the real devices run, so that
``navexec run --hardware`` drives a mission through the real drivers in real time:

* **world** (:func:`run_world`): the simulated world and the PLC twin, served over
  real ADS (:class:`~hardware.plc.ads_server.TwinAdsServer`). Every 10 ms of the wall
  clock the twin cycles (its wheels follow the ``Vx``/``Vth`` the link wrote, its
  watchdog watches ``ros_coms``), people walk and give way, a person shows the
  mission's codes to the camera, and the true footprint is checked against the world:
  the world stepping of :class:`~hardware.sim.sim_robot.SimRobot`, paced by a
  :class:`~nav_stack.rate.RateLoop` instead of a lockstep simulation.
* **lidar** (:func:`run_lidar`): the LD06 twin writing real packets into a
  pseudo-terminal, which the serial driver opens as it would ``/dev/ttyAMA0``.
* **camera** (:func:`run_camera`): the floor-camera twin served as an MJPEG stream
  over HTTP on loopback, which the camera driver opens with ``cv2.VideoCapture``
  as it would an IP camera.

The world process publishes what the other two need to see (the true pose and
twist, the people, the code a person holds under the camera) on a **truth board**
(:class:`TruthBoard`): a small memory-mapped file with a sequence lock, written every
cycle, read by the lidar and camera processes. Time is the world's: its simulated
clock starts when the navigation computer's link has hand-shaken with the PLC twin
(so people start walking and the first code is shown when a mission can see them,
as in a lockstep run), follows the wall clock from then on, and the board carries it.
On exit the world writes what really happened (collisions, clearance, distance) to
``truth.json`` beside the board.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import mmap
import os
import signal
import struct
import sys
import threading
import time
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np

from navexec.nav_stack.clock import SimClock, WallClock
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.rate import RateLoop

MAX_PEOPLE = 32
TEXT_BYTES = 256
# seq, t, pose (3), twist (2), collisions, people count, min clearance, held code
# (flag, pose 3, size), held text, people (MAX_PEOPLE x 3)
_HEAD = struct.Struct(f"<Qd3d2dIId I4dd {TEXT_BYTES}s")
_PEOPLE = struct.Struct(f"<{3 * MAX_PEOPLE}d")
BOARD_SIZE = _HEAD.size + _PEOPLE.size


@dataclass(frozen=True)
class TruthState:
    """One snapshot of the world as the device twins see it."""

    t: float  # world time (s since the world started)
    pose: Pose2D  # true map_T_base_link
    twist: tuple[float, float]  # true (v m/s, w rad/s)
    collisions: int
    min_clearance: float
    held: tuple[str, Pose2D, float] | None  # a code held under the camera: text, pose, size
    people: np.ndarray  # (P, 3) [x, y, radius]


class TruthBoard:
    """The world's truth in shared memory: one writer (the world), many readers.

    A sequence lock keeps readers from seeing a half-written record: the writer makes
    the counter odd, writes, makes it even; a reader retries while the counter is odd
    or changed under it.
    """

    def __init__(self, path: str | Path, create: bool = False) -> None:
        self.path = Path(path)
        if create:
            with open(self.path, "wb") as fh:
                fh.write(b"\0" * BOARD_SIZE)
        fd = os.open(self.path, os.O_RDWR if create else os.O_RDONLY)
        try:
            if os.fstat(fd).st_size < BOARD_SIZE:
                raise ValueError(f"{self.path}: not a truth board ({os.fstat(fd).st_size} "
                                 f"bytes, need {BOARD_SIZE})")
            access = mmap.ACCESS_WRITE if create else mmap.ACCESS_READ
            self._mm = mmap.mmap(fd, BOARD_SIZE, access=access)
        finally:
            os.close(fd)
        self._seq = 0

    def write(self, s: TruthState) -> None:
        """Publish a snapshot (the world process only)."""
        people = np.zeros((MAX_PEOPLE, 3))
        n = min(len(s.people), MAX_PEOPLE)
        people[:n] = np.asarray(s.people, dtype=float).reshape(-1, 3)[:n]
        held = s.held
        text = (held[0] if held else "").encode("utf-8")[:TEXT_BYTES]
        hp = held[1] if held else Pose2D()
        body = _HEAD.pack(
            0, s.t, s.pose.x, s.pose.y, s.pose.theta, *s.twist, s.collisions, n,
            s.min_clearance, 1 if held else 0, hp.x, hp.y, hp.theta, 0.0,
            held[2] if held else 0.0, text,
        )[8:] + _PEOPLE.pack(*people.reshape(-1))
        self._seq += 1
        self._mm[0:8] = struct.pack("<Q", 2 * self._seq - 1)  # odd: writing
        self._mm[8:BOARD_SIZE] = body
        self._mm[0:8] = struct.pack("<Q", 2 * self._seq)

    def read(self, timeout: float = 1.0) -> TruthState | None:
        """The newest snapshot, or None before the world's first one."""
        end = time.monotonic() + timeout
        while True:
            raw = bytes(self._mm[0:BOARD_SIZE])
            seq = struct.unpack_from("<Q", raw)[0]
            again = struct.unpack("<Q", self._mm[0:8])[0]
            if seq % 2 == 0 and seq == again:
                break
            if time.monotonic() > end:
                raise TimeoutError(f"{self.path}: the world process is stuck mid-write")
        if seq == 0:
            return None
        (_, t, x, y, th, v, w, coll, n, clear, flag, hx, hy, hth, _pad, size,
         text) = _HEAD.unpack_from(raw)
        people = np.array(_PEOPLE.unpack_from(raw, _HEAD.size)).reshape(MAX_PEOPLE, 3)[:n]
        held = (text.rstrip(b"\0").decode("utf-8", "replace"), Pose2D(hx, hy, hth), size)
        return TruthState(t, Pose2D(x, y, th), (v, w), int(coll), clear,
                          held if flag else None, people)

    def close(self) -> None:
        self._mm.close()


# --------------------------------------------------------------------------- world


class _ServedPlc:
    """The PLC twin behind real ADS, cycled by the world's loop (not its own thread)."""

    def __init__(self, twin, clock: SimClock, ip: str) -> None:
        from navexec.hardware.plc.ads_server import TwinAdsServer

        self.clock = clock
        self.server = TwinAdsServer(twin, ip=ip)
        self.transport = self  # SimRobot sets ``online`` on it (link drops): served or not
        self.link = _NoLink()

    @property
    def online(self) -> bool:
        return self.server.serving

    @online.setter
    def online(self, value: bool) -> None:
        if value and not self.server.serving:
            self.server.serve()
        elif not value and self.server.serving:
            self.server.unserve()

    def tick(self) -> None:
        self.server.cycle()
        self.clock.advance(self.server.twin.cycle_time)


class _NoLink:
    """The world has no link of its own: the navigation computer's link is remote."""

    def begin(self) -> None: ...

    def halt(self) -> None: ...

    def stop(self) -> None: ...


def _truth(robot, t: float) -> TruthState:
    held = robot.held_code
    people = robot.world.people_at(t) if robot.world.people else np.zeros((0, 3))
    return TruthState(
        t=t, pose=robot.true_pose, twist=robot.true_twist,
        collisions=robot.truth.collisions,
        min_clearance=robot.truth.min_clearance if math.isfinite(robot.truth.min_clearance)
        else -1.0,
        held=(held.text, held.pose, held.size) if held is not None else None,
        people=people,
    )


def run_world(world_path: str, profile_path: str, board_path: str, ip: str = "127.0.0.1",
              seed: int | None = None, duration: float | None = None,
              ready_file: str | None = None) -> int:
    """The world and the PLC twin over ADS, stepped every 10 ms of the wall clock."""
    from navexec.hardware.sim.sim_robot import SimRobot
    from navexec.hardware.sim.world import load_world
    from navexec.nav_stack.config import load_config

    world = load_world(world_path)
    profile = load_config([profile_path])
    clock = SimClock()
    served: list[_ServedPlc] = []

    def plc(twin, clk):
        p = _ServedPlc(twin, clk, ip)
        served.append(p)
        return p

    robot = SimRobot(world, profile, seed=world.seed if seed is None else seed,
                     clock=clock, plc=plc, lidar=False)
    server = served[0].server
    board = TruthBoard(board_path, create=True)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        server.serve()
    except OSError as exc:
        print(f"world: cannot serve ADS on {ip}:{server.tcp_port}: {exc.strerror or exc} "
              "(another PLC twin or ADS router there? give sim all another --ip, "
              "e.g. 127.0.0.2)", file=sys.stderr)
        return 1
    board.write(_truth(robot, 0.0))
    if ready_file:
        Path(ready_file).write_text("ready\n")
    wall = WallClock()
    cycle = server.twin.cycle_time
    loop = RateLoop(wall, cycle)
    started = False
    try:
        while not stop.is_set() and (duration is None or clock.now() < duration):
            loop.wait()
            if started:
                robot.step_world()
                board.write(_truth(robot, clock.now()))
            else:  # the world's time (people, shown codes) starts with the hand-shake
                server.cycle()
                started = bool(server.twin.read("GVL.ros_ready"))
            loop.ticked()
    finally:
        server.stop()
        truth = robot.truth
        out = {
            "world": world.name, "time_s": clock.now(), "collisions": truth.collisions,
            "min_clearance_m": truth.min_clearance if math.isfinite(truth.min_clearance)
            else None,
            "distance_m": truth.distance, "final_pose": list(robot.true_pose.as_array()),
            "overruns": loop.stats.overruns, "missed_cycles": loop.stats.missed,
        }
        Path(board_path).with_name("truth.json").write_text(json.dumps(out, indent=2) + "\n")
        board.close()
    return 0


# --------------------------------------------------------------------------- lidar


def run_lidar(world_path: str, profile_path: str, board_path: str, link: str,
              seed: int | None = None) -> int:
    """The LD06 twin on a pty, cast from the board's pose and people."""
    from navexec.hardware.sim.lidar_twin import LidarTwin, PtyLidar
    from navexec.hardware.sim.world import Person, load_world
    from navexec.nav_stack.config import load_config

    world = load_world(world_path)
    profile = load_config([profile_path])
    board = TruthBoard(board_path)
    twin = LidarTwin.from_profile(world, profile, seed=world.seed if seed is None else seed)
    radii = [p.radius for p in world.people]

    class BoardLidar(PtyLidar):
        """Packets since the last write, each cast at the board's pose; people where
        the board says they are."""

        def _sim_time(self) -> float:
            s = board.read()
            return 0.0 if s is None else s.t

        def _run(self) -> None:
            t_last = self._sim_time()
            while not self._stop.is_set():
                self._stop.wait(self.period)
                s = board.read()
                if s is None or s.t <= t_last:
                    continue
                world.people[:] = [
                    Person(f"p{i}", float(r if r > 0 else radii[i]), 0.0,
                           np.array([[x, y], [x, y + 1e-6]]))
                    for i, (x, y, r) in enumerate(s.people)
                ]
                p0, p1 = twin.packet_range(t_last, s.t)
                t_last = s.t
                if p1 <= p0:
                    continue
                poses = np.repeat(s.pose.as_array()[None, :], p1 - p0, axis=0)
                self._write(twin.simulate(p0, p1, poses).to_bytes())

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    server = BoardLidar(twin, WallClock(), Pose2D(), period=0.01).start()
    path = Path(link)
    try:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        os.symlink(server.port, path)
        while not stop.is_set():
            stop.wait(0.1)
    finally:
        server.stop()
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        board.close()
    return 0


# --------------------------------------------------------------------------- camera


def run_camera(world_path: str, profile_path: str, board_path: str, port_file: str,
               host: str = "127.0.0.1", seed: int | None = None, quality: int = 95) -> int:
    """The floor-camera twin as an MJPEG stream over HTTP (``/stream.mjpg``)."""
    import cv2

    from navexec.hardware.sim.camera_twin import CameraTwin
    from navexec.hardware.sim.world import FloorCode, load_world
    from navexec.nav_stack.config import load_config
    from navexec.nav_stack.qr import CameraModel

    world = load_world(world_path)
    profile = load_config([profile_path])
    board = TruthBoard(board_path)
    fps = float(profile.camera["fps"])
    floor = list(world.codes)
    twin = CameraTwin(floor, CameraModel.from_profile(profile),
                      seed=world.seed if seed is None else seed, fps=fps)
    frame: dict[str, Any] = {"jpeg": None, "seq": 0}
    cond = threading.Condition()
    stop = threading.Event()

    class Stream(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            if self.path.split("?")[0] != "/stream.mjpg":
                self.send_error(404, "the camera twin serves /stream.mjpg")
                return
            self.send_response(200)
            self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
            self.send_header("Cache-Control", "no-cache")
            self.end_headers()
            seen = 0
            while not stop.is_set():
                with cond:
                    last = seen
                    cond.wait_for(lambda last=last: frame["seq"] != last or stop.is_set(),
                                  timeout=1.0)
                    jpeg, seen = frame["jpeg"], frame["seq"]
                if jpeg is None:
                    continue
                try:
                    self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\n"
                                     b"Content-Length: %d\r\n\r\n" % len(jpeg) + jpeg + b"\r\n")
                except OSError:
                    return

        def log_message(self, *args: Any) -> None:
            pass

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    httpd = ThreadingHTTPServer((host, 0), Stream)
    httpd.daemon_threads = True
    threading.Thread(target=httpd.serve_forever, name="camera-http", daemon=True).start()
    Path(port_file).write_text(f"{httpd.server_address[1]}\n")
    loop = RateLoop(WallClock(), 1.0 / fps)
    try:
        while not stop.is_set():
            loop.wait()
            s = board.read()
            if s is None:
                continue
            twin.codes = floor + ([FloorCode(s.held[0], s.held[1], size=s.held[2])]
                                  if s.held else [])
            image = twin.render(s.pose, s.twist)
            ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
            if ok:
                with cond:
                    frame["jpeg"], frame["seq"] = buf.tobytes(), frame["seq"] + 1
                    cond.notify_all()
            loop.ticked()
    finally:
        with cond:
            cond.notify_all()
        httpd.shutdown()
        board.close()
    return 0


# --------------------------------------------------------------------------- entry


def main(argv: list[str] | None = None) -> int:
    """``python -m hardware.sim.hil ROLE ...``: one device process of ``navexec sim all``."""
    p = argparse.ArgumentParser(prog="python -m hardware.sim.hil")
    p.add_argument("role", choices=("world", "lidar", "camera"))
    p.add_argument("--world", required=True)
    p.add_argument("--robot", required=True)
    p.add_argument("--board", required=True)
    p.add_argument("--seed", type=int)
    p.add_argument("--ip", default="127.0.0.1")
    p.add_argument("--duration", type=float)
    p.add_argument("--ready-file")
    p.add_argument("--link")
    p.add_argument("--port-file")
    a = p.parse_args(argv)
    import logging

    logging.basicConfig(level=logging.WARNING, format=f"{a.role}: %(message)s")
    if a.role == "world":
        return run_world(a.world, a.robot, a.board, a.ip, a.seed, a.duration, a.ready_file)
    if a.role == "lidar":
        return run_lidar(a.world, a.robot, a.board, a.link, a.seed)
    return run_camera(a.world, a.robot, a.board, a.port_file, seed=a.seed)


if __name__ == "__main__":
    sys.exit(main())

