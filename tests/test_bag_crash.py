"""Recordings cut short: what a killed recorder (SIGKILL, a crash) leaves is readable,
and ``navexec log repair`` makes a complete bag of it.

The first test kills a real ``navexec run --record`` and reads what is on disk; the
others make an unfinished bag in this process (the bytes in the file while the writer
is still open are what a SIGKILL leaves: the OS has them, the process's memory is
lost), cut it at random bytes and repair it.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from navexec.executive import cli
from navexec.executive.bag_record import BagRecorder
from navexec.executive.teleop import TeleopKeys, drive_robot
from navexec.hardware.logs import log_info
from navexec.hardware.logs.bag import BagWriter, read_bag, repair_bag
from navexec.hardware.logs.errors import LogError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.scan import LaserScan

ANGLES = np.linspace(-np.pi, np.pi, 90, endpoint=False)
FORMATS = [pytest.param(False, "mcap", id="mcap"), pytest.param(False, "sqlite3", id="sqlite3"),
           pytest.param(True, "mcap", id="ros1")]


def _sim_time_reached(fd: int, proc: subprocess.Popen[bytes], until: float,
                      read_until, timeout: float = 600.0) -> float:
    """Follow ``navexec run``'s progress line (``t  12.3 s | ...``) until the mission
    clock passes ``until``; returns the last time seen (less if the run ended or
    ``timeout`` s of wall time passed: a loaded machine runs the simulator slowly)."""
    buf, seen = "", 0.0
    deadline = time.monotonic() + timeout
    while seen < until and proc.poll() is None and time.monotonic() < deadline:
        buf = read_until(fd, r"t\s+\d+\.\d s", 5.0)[-4000:]
        times = re.findall(r"t\s+(\d+\.\d) s", buf)
        if times:
            seen = float(times[-1])
    return seen


@pytest.mark.slow
def test_a_killed_mission_recording_keeps_all_but_its_last_seconds(tmp_path, read_until,
                                                                   capsys):
    """SIGKILL ``navexec run --record`` once its mission clock passed 20 s.

    The kill is timed by the run's own progress line (the simulated mission time), not
    the wall clock: the simulator runs as fast as the machine goes (about 5x real time
    here), so 20 s of wall time would be anything from 20 s to minutes of recording.
    The progress line says how far the run got, independently of what reached the
    disk, so "at least 15 s of scans kept" bounds what the kill lost to 5 s.
    """
    bag = tmp_path / "run"
    master, slave = os.openpty()  # the progress line is drawn on a terminal only
    proc = subprocess.Popen([sys.executable, "-m", "navexec.executive.cli", "run", "--record",
                             str(bag)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave,
                            close_fds=True)
    os.close(slave)
    try:
        reached = _sim_time_reached(master, proc, 20.0, read_until)
        alive = proc.poll() is None
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert alive and reached >= 20.0, f"the run ended (or went silent) at t {reached} s"

    # as it is: readable, and log info says it was not closed and what to do
    assert cli.main(["log", "info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "closed: False" in out and "not closed cleanly" in out
    assert f"navexec log repair {bag}" in out
    # repaired: a complete bag, for navexec and plain rosbags alike
    assert cli.main(["log", "repair", str(bag)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"repaired {bag}: ROS 2 (mcap)") and "run.mcap.orig" in out
    assert cli.main(["log", "info", str(bag)]) == 0
    assert "closed: True" in capsys.readouterr().out
    d = read_bag(bag)
    assert d.stamps[-1] - d.stamps[0] >= 15.0, (d.stamps[0], d.stamps[-1], reached)
    assert d.extras["warnings"] == []
    with AnyReader([bag]) as r:
        scans = [c for c in r.connections if c.topic == "/scan"]
        assert sum(1 for _ in r.messages(connections=scans)) == len(d)


def _scan(t: float) -> LaserScan:
    return LaserScan(t, ANGLES, np.full(len(ANGLES), 2.0), frame_id="lidar_frame")


def _unfinished(tmp_path: Path, ros1: bool, storage: str, seconds: float = 30.0) -> Path:
    """A bag of ``seconds`` of 10 Hz scans and odometry, flushed every second as the
    recorder does, as a SIGKILL would leave it (never closed): its storage file (and
    sqlite's journal) copied while the writer is still open."""
    w = BagWriter(tmp_path / "live", ros1=ros1, storage=storage).open()
    w.write_static_tf(0.0, [("base_link", "lidar_frame", Pose2D(0.1, 0.0, 0.0))])
    for k in range(int(seconds * 10)):
        t = 0.1 * k
        w.write_odometry(t, Pose2D(0.01 * k, 0.0, 0.0), (0.1, 0.0))
        w.write_scan(_scan(t + 0.01))
        w.write_cmd_vel(t, 0.1, 0.0)
        if k % 10 == 9:
            w.flush()
    w.write_scan(_scan(seconds + 0.5))  # not flushed: lost with the process
    out = tmp_path / "killed"
    if ros1:
        out = out.with_suffix(".bag")
        shutil.copyfile(w.storage_file, out)
    else:
        out.mkdir()
        for f in w.storage_file.parent.iterdir():
            shutil.copyfile(f, out / f.name.replace("live", "killed"))
    w.close()
    return out


@pytest.mark.parametrize(("ros1", "storage"), FORMATS)
def test_an_unfinished_bag_reads_as_it_is_and_repairs(tmp_path, ros1, storage, capsys):
    bag = _unfinished(tmp_path, ros1, storage)
    info = log_info(bag)
    assert not info["closed"] and "navexec log repair" in info["warning"]
    d = read_bag(bag)
    # every flushed second is there; only the unflushed last scan is lost
    assert len(d) == 300 and d.stamps[-1] == pytest.approx(29.91)
    assert any("not closed cleanly" in w for w in d.extras["warnings"])
    live = BagWriter(tmp_path / "rec", ros1=ros1, storage=storage).open()
    live.write_scan(_scan(0.5))
    live.flush()
    with pytest.raises(LogError, match=r"rec(\.bag)?: a recorder is still writing rec\."):
        repair_bag(live.path)
    live.close()
    assert cli.main(["log", "repair", str(bag), "--no-backup"]) == 0
    assert "repaired" in capsys.readouterr().out
    assert not list(tmp_path.glob("**/*.orig"))
    info = log_info(bag)
    assert info["closed"] and info["messages"] == 901 and "warning" not in info
    assert len(read_bag(bag)) == 300
    # a complete bag is left alone
    before = {p: p.stat().st_mtime_ns for p in tmp_path.glob("killed*/**")}
    assert cli.main(["log", "repair", str(bag)]) == 0
    assert "nothing to repair" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in tmp_path.glob("killed*/**")} == before


@pytest.mark.parametrize(("ros1", "storage"), FORMATS)
def test_a_torn_tail_is_repaired_without_a_traceback(tmp_path, ros1, storage, capsys):
    """The file cut at random bytes: every whole chunk is kept, the torn one dropped,
    or a clear message when nothing whole is left. (sqlite3 is not torn by a kill:
    its journal keeps it whole; a cut file is corrupt, said in a clear message.)"""
    bag = _unfinished(tmp_path, ros1, storage, seconds=6.0)
    data = bag if ros1 else bag / f"{bag.name}.{'mcap' if storage == 'mcap' else 'db3'}"
    blob = data.read_bytes()
    rng = random.Random(7)
    cuts = sorted({0, 5, 20, len(blob) // 2, len(blob) - 1,
                   *(rng.randrange(len(blob)) for _ in range(8))})
    kept: list[int] = []
    for k, cut in enumerate(cuts):
        case = tmp_path / f"cut{k}"
        case.mkdir()
        target = case / (data.name if ros1 else f"{bag.name}/{data.name}")
        target.parent.mkdir(exist_ok=True)
        target.write_bytes(blob[:cut])
        path = target if ros1 else target.parent
        code = cli.main(["log", "repair", str(path)])
        out, err = capsys.readouterr()
        if code == 0:
            assert "repaired" in out, out
            info = log_info(path)
            assert info["closed"] and 0 < info["messages"] <= 181
            kept.append(info["messages"])
        else:
            assert code == 2 and err.startswith(f"navexec: error: {path}"), err
            assert re.search(r"nothing to recover|not an MCAP|not a ROS 1|not a readable",
                             err), err
            kept.append(0)
    if storage == "mcap":  # the more of the file there is, the more it keeps
        assert kept == sorted(kept) and kept[-1] >= 5 * 30, list(zip(cuts, kept, strict=True))


def test_a_closed_bag_cut_short_is_repaired(tmp_path, capsys):
    """A finished bag whose end went missing (a copy cut short): log info says to
    repair it, and repair keeps every chunk."""
    bag = _unfinished(tmp_path, False, "mcap", seconds=4.0)
    repair_bag(bag, backup=False)
    mcap = bag / "killed.mcap"
    mcap.write_bytes(mcap.read_bytes()[:-300])  # the summary is gone
    assert cli.main(["log", "info", str(bag)]) == 2
    assert f"`navexec log repair {bag}` recovers" in capsys.readouterr().err
    report = repair_bag(bag)
    assert report["status"] == "repaired" and report["messages"] == 121
    assert len(read_bag(bag)) == 40 and (bag / "killed.mcap.orig").is_file()
    assert (bag / "metadata.yaml.orig").is_file()


@pytest.mark.parametrize(("ros1", "storage"), FORMATS)
def test_the_recorder_flushes_every_second(tmp_path, ros1, storage):
    """Through the recorder's own tick: what is in the file while it still records
    (what a kill would leave) reaches to within about a second of the last sample."""
    from navexec import missions
    from navexec.hardware.sim.sim_robot import SimRobot
    from navexec.hardware.sim.world import load_world
    from navexec.nav_stack.config import load_config

    profile = load_config([missions.path("robots", "reference.yaml")])
    robot = SimRobot(load_world(missions.path("worlds", "lab", "lab.yaml")), profile, seed=0)
    recorder = BagRecorder(tmp_path / "drive", ros1=ros1, storage=storage, profile=profile)
    drive_robot(robot, TeleopKeys(0.0, 0.0), lambda _t: "", recorder=recorder, duration=3.0,
                realtime=False)
    assert recorder.writer.is_open  # drive_robot leaves closing to its caller
    snap = tmp_path / ("snap.bag" if ros1 else "snap")
    if ros1:
        shutil.copyfile(recorder.writer.storage_file, snap)
    else:
        snap.mkdir()
        for f in recorder.writer.storage_file.parent.iterdir():
            shutil.copyfile(f, snap / f.name.replace("drive", "snap"))
    last = recorder.writer.last_stamp
    recorder.close()
    d = read_bag(snap, tolerance=1.0)
    assert last is not None and last - d.stamps[-1] <= 1.3, (last, d.stamps[-1])
    assert len(read_bag(tmp_path / ("drive.bag" if ros1 else "drive"))) >= len(d)
