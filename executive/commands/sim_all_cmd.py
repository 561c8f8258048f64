"""``navexec sim all``: the whole simulated robot as device processes, for ``--hardware``.

Starts the world with the PLC twin (served over ADS), the LD06 twin (a pty) and the
floor-camera twin (an MJPEG stream on loopback) as three processes
(:mod:`hardware.sim.hil`), writes a robot profile that points the real drivers at
them, and runs until Ctrl-C, SIGTERM or ``--duration``. Then::

    navexec sim all --profile-out /tmp/sim.yaml &
    navexec run --hardware --robot /tmp/sim.yaml

drives the reference mission through the real PLC link, serial lidar reader and
camera driver in real time. On exit the world's truth (collisions, clearance,
distance) is printed and kept in ``truth.json`` in the run folder.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from navexec import missions
from navexec.executive.profile_args import DEFAULT_PROFILE, host_arg
from navexec.nav_stack.errors import InputError

START_TIMEOUT = 30.0  # s for the three processes to come up (map loading, imports)


def register_sim(sim_sub: Any) -> None:
    """Add ``all`` under ``navexec sim``."""
    p = sim_sub.add_parser(
        "all",
        help="run the PLC, lidar and camera twins as processes for run --hardware",
        description="Start the simulated world with the PLC twin (ADS), the LD06 twin (pty) "
        "and the camera twin (MJPEG over HTTP) as separate processes on the wall clock, and "
        "write a robot profile that points the real drivers at them: then "
        "`navexec run --hardware --robot PROFILE.yaml` drives a mission in real time.",
    )
    p.add_argument("--world", metavar="W", help="world YAML (default: the reference mission's)")
    p.add_argument("--robot", metavar="PROFILE", default=str(DEFAULT_PROFILE),
                   help="robot profile the twins are made from (default: the reference robot)")
    p.add_argument("--profile-out", required=True, metavar="PROFILE.yaml",
                   help="where to write the profile that points at the twins")
    p.add_argument("--ip", type=host_arg, default="127.0.0.1",
                   help="loopback address of the PLC twin's ADS server (127.0.0.1)")
    p.add_argument("--seed", type=int, help="seed of the twins (default: the world's)")
    p.add_argument("--dir", metavar="DIR", help="run folder (default: a new temporary one)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.set_defaults(func=_run)


def _world(args: argparse.Namespace) -> Path:
    if args.world:
        return Path(args.world)
    from navexec.executive.mission import load_mission

    mission = load_mission(missions.path("reference.yaml"))
    return Path(mission.world or missions.path("worlds", "lab", "lab.yaml"))


def write_profile(src: Path, out: Path, ip: str, lidar_port: str, camera_url: str) -> None:
    """``src`` with its PLC, lidar and camera pointed at the twins, written to ``out``."""
    from navexec.nav_stack.config.yamlio import read_yaml  # bounded (nav_stack.inputs)
    doc = read_yaml(src)[0] or {}
    if not isinstance(doc, dict):
        raise InputError(f"{src}: a robot profile is a mapping")
    plc = doc.setdefault("plc", {})
    plc["ip"], plc["ams_net_id"] = ip, f"{ip}.1.1"
    doc.setdefault("lidar", {})["port"] = lidar_port
    doc.setdefault("camera", {})["device"] = camera_url
    files = doc.get("ros_params")
    if isinstance(files, list):  # relative to the profile's folder, not to the copy's
        doc["ros_params"] = [str((src.parent / f).resolve()) if isinstance(f, str) else f
                             for f in files]
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text("# written by navexec sim all: the robot's devices are its twins\n"
                   + yaml.safe_dump(doc, sort_keys=False))
    os.replace(tmp, out)


def _wait_for(what: str, ok, procs: list[subprocess.Popen], timeout: float) -> None:
    end = time.monotonic() + timeout
    while not ok():
        for p in procs:
            if p.poll() is not None:
                raise RuntimeError(f"the {what} process ended (exit {p.returncode}) before it "
                                   "was ready")
        if time.monotonic() > end:
            raise RuntimeError(f"the {what} was not ready within {timeout:.0f} s")
        time.sleep(0.05)


def _run(args: argparse.Namespace) -> int:
    world = _world(args)
    robot = Path(args.robot)
    for f, what in ((world, "--world"), (robot, "--robot")):
        if not f.is_file():
            raise InputError(f"{what}: no such file: {f}")
    from navexec.nav_stack.outputs import check_output_path

    out = check_output_path(args.profile_out, "--profile-out")
    run_dir = Path(args.dir) if args.dir else Path(tempfile.mkdtemp(prefix="navexec-sim-"))
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--dir {run_dir}: cannot create it: {exc.strerror or exc}") from None
    board = run_dir / "truth.board"
    ready = run_dir / "world.ready"
    link = run_dir / "lidar.pty"
    port_file = run_dir / "camera.port"
    for f in (ready, port_file, run_dir / "truth.json"):
        with contextlib.suppress(FileNotFoundError):
            f.unlink()
    common = ["--world", str(world), "--robot", str(robot), "--board", str(board)]
    if args.seed is not None:
        common += ["--seed", str(args.seed)]
    py = [sys.executable, "-m", "navexec.hardware.sim.hil"]
    procs: list[subprocess.Popen] = []
    stop = {"now": False}

    def on_signal(*_: object) -> None:
        stop["now"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    # the twins run at an ordinary priority: on the robot they are devices with
    # computers of their own, here they are other work on the executive's computer
    try:
        procs.append(subprocess.Popen([*py, "world", *common, "--ip", args.ip,
                                       "--ready-file", str(ready)]))
        _wait_for("world (PLC twin)", ready.exists, procs, START_TIMEOUT)
        procs.append(subprocess.Popen([*py, "lidar", *common, "--link", str(link)]))
        procs.append(subprocess.Popen([*py, "camera", *common, "--port-file", str(port_file)]))
        _wait_for("lidar twin", link.exists, procs, START_TIMEOUT)
        _wait_for("camera twin", lambda: port_file.exists() and port_file.read_text().strip(),
                  procs, START_TIMEOUT)
        url = f"http://127.0.0.1:{int(port_file.read_text())}/stream.mjpg"
        write_profile(robot, out, args.ip, str(link), url)
        print(f"PLC twin on ADS {args.ip} (AMS Net ID {args.ip}.1.1, port 851); lidar twin on "
              f"{link}; camera twin at {url}", flush=True)
        print(f"profile {out}: try navexec run --hardware --robot {out}", flush=True)
        end = None if args.duration is None else time.monotonic() + args.duration
        while not stop["now"] and (end is None or time.monotonic() < end):
            if any(p.poll() is not None for p in procs):
                dead = [p.args[3] for p in procs if p.poll() is not None]
                print(f"navexec: sim all: the {', '.join(dead)} process ended", file=sys.stderr)
                return 1
            time.sleep(0.1)
    except RuntimeError as exc:
        print(f"navexec: sim all: {exc}", file=sys.stderr)
        return 1
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                p.kill()
        for s, h in old.items():
            signal.signal(s, h)
    truth = run_dir / "truth.json"
    if truth.exists():
        t = json.loads(truth.read_text())
        mc = t["min_clearance_m"]
        print(f"world ran {t['time_s']:.1f} s: collisions {t['collisions']}, min clearance "
              f"{'-' if mc is None else f'{mc:.3f} m'}, distance {t['distance_m']:.2f} m "
              f"({truth})")
    return 0
