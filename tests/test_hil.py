"""Hardware in the loop: the twins as processes, the real drivers, the wall clock."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from navexec import missions
from navexec.hardware.sim.hil import TruthBoard, TruthState
from navexec.nav_stack.geometry import Pose2D

NAVEXEC = [sys.executable, "-m", "navexec.executive.cli"]


def test_the_truth_board_hands_a_snapshot_to_another_reader(tmp_path):
    path = tmp_path / "truth.board"
    writer = TruthBoard(path, create=True)
    reader = TruthBoard(path)
    assert reader.read() is None  # before the world's first write
    people = np.array([[1.0, 2.0, 0.25], [3.0, 4.0, 0.3]])
    writer.write(TruthState(12.5, Pose2D(1.5, 2.5, 0.3), (0.2, -0.1), 1, 0.04,
                            ("goal 4.6 2.55 0 map", Pose2D(1.4, 2.4, 0.3), 0.06), people))
    s = reader.read()
    assert s.t == 12.5 and s.pose == Pose2D(1.5, 2.5, 0.3) and s.twist == (0.2, -0.1)
    assert s.collisions == 1 and s.min_clearance == 0.04
    assert s.held == ("goal 4.6 2.55 0 map", Pose2D(1.4, 2.4, 0.3), 0.06)
    np.testing.assert_array_equal(s.people, people)
    writer.write(TruthState(13.0, Pose2D(), (0.0, 0.0), 1, 0.04, None, np.zeros((0, 3))))
    assert reader.read().held is None and len(reader.read().people) == 0
    writer.close()
    reader.close()


def test_a_file_that_is_not_a_board_is_refused(tmp_path):
    (tmp_path / "x").write_bytes(b"short")
    with pytest.raises(ValueError, match="not a truth board"):
        TruthBoard(tmp_path / "x")


def test_run_hardware_with_nothing_connected_names_each_device_and_exits_1(tmp_path):
    doc = yaml.safe_load(missions.path("robots", "reference.yaml").read_text())
    doc["plc"].update(ip="127.0.0.29", ams_net_id="127.0.0.29.1.1")
    doc["lidar"]["port"] = str(tmp_path / "no-tty")
    doc["camera"]["device"] = str(tmp_path / "no-camera")
    profile = tmp_path / "nothing.yaml"
    profile.write_text(yaml.safe_dump(doc))
    t0 = time.monotonic()
    res = subprocess.run([*NAVEXEC, "run", "--hardware", "--robot", str(profile)],
                         capture_output=True, text=True, timeout=60)
    took = time.monotonic() - t0
    assert res.returncode == 1, res.stderr
    assert took < 10.0 + 5.0  # the wait is handshake_timeout + 1 s; the rest is start-up
    err = res.stderr
    assert "did not answer" in err and "Traceback" not in err
    assert "PLC at 127.0.0.29 (AMS Net ID 127.0.0.29.1.1" in err
    assert "nothing answered at 127.0.0.29:48898" in err
    assert f"lidar on {tmp_path / 'no-tty'}" in err
    assert f"camera '{tmp_path / 'no-camera'}'" in err
    assert "Socket(): connect failed" not in err  # pyads' C library is not asked


class SimAll:
    """``navexec sim all`` in the background, on a loopback address of its own."""

    def __init__(self, tmp: Path, ip: str) -> None:
        self.dir = tmp / "sim"
        self.profile = tmp / "sim.yaml"
        self.proc = subprocess.Popen(
            [*NAVEXEC, "sim", "all", "--profile-out", str(self.profile), "--dir",
             str(self.dir), "--ip", ip],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        end = time.monotonic() + 60
        while not self.profile.exists():
            if self.proc.poll() is not None or time.monotonic() > end:
                out = self.proc.communicate(timeout=10)[0] if self.proc.poll() is not None else ""
                self.stop()
                pytest.fail(f"sim all did not come up: {out}")
            time.sleep(0.1)

    def stop(self) -> dict | None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        truth = self.dir / "truth.json"
        return json.loads(truth.read_text()) if truth.exists() else None


def run_hardware(sim: SimAll, tmp: Path, max_time: float) -> dict:
    out = tmp / "summary.json"
    res = subprocess.run(
        [*NAVEXEC, "run", "--hardware", "--robot", str(sim.profile), "--max-sim-time",
         str(max_time), "--summary-json", str(out), "--quiet"],
        capture_output=True, text=True, timeout=max_time + 120)
    assert out.exists(), res.stdout + res.stderr
    return json.loads(out.read_text())


def hog(seconds: float) -> subprocess.Popen:
    """A process that keeps one core busy."""
    code = f"import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end: pass"
    return subprocess.Popen([sys.executable, "-c", code])


@pytest.mark.slow
@pytest.mark.xdist_group("hil")
def test_the_first_leg_through_the_real_drivers_in_real_time(tmp_path):
    """The reference mission's first leg (localise from the floor code, the goal a
    person shows, 3.3 m to it) through the real PLC link over ADS, the serial lidar
    reader on a pty and the camera driver on an MJPEG stream, on the wall clock."""
    sim = SimAll(tmp_path, "127.0.0.21")
    try:
        s = run_hardware(sim, tmp_path, 60.0)
    finally:
        truth = sim.stop()
    assert s["legs"] and s["legs"][0]["reached"], s
    assert s["legs"][0]["error_xy_m"] < 0.1
    # counted and reported (zero is the aim: see the test with a CPU hog below)
    for key in ("overruns", "missed_ticks", "stale_commands"):
        assert isinstance(s[key], int) and s[key] >= 0, key
    print(f"first leg in real time: {s['overruns']} overruns, {s['stale_commands']} stale")
    assert truth is not None and truth["collisions"] == 0
    assert truth["distance_m"] > 2.0


@pytest.mark.slow
@pytest.mark.xdist_group("hil")
@pytest.mark.skipif(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") != "1",
                    reason="needs the computer to itself but for its hog (other test "
                    "workers would be a second hog): pytest tests/test_hil.py -n 0 -k hog")
def test_the_whole_reference_mission_in_real_time_with_a_cpu_hog(tmp_path):
    """The whole tour through the real drivers while another process keeps one core
    busy: every leg reached, no collision, and not one command outlived its deadline."""
    sim = SimAll(tmp_path, "127.0.0.22")
    busy = hog(400.0)
    try:
        s = run_hardware(sim, tmp_path, 300.0)
    finally:
        busy.kill()
        truth = sim.stop()
    assert s["success"], s["reason"]
    assert s["stale_commands"] == 0, s["watchdog_events"]
    assert truth is not None and truth["collisions"] == 0
