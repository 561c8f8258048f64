"""ROS bags: what navexec writes reads back with plain rosbags as standard messages,
and :func:`hardware.logs.bag.read_bag` turns bags (ours or others') into DriveLogs.

Every bag is written here, in a temporary folder, with values known in advance; the
last tests record the simulator (a teleop drive, a short mission, the CLI).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import py_trees
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from navexec import missions
from navexec.executive import cli
from navexec.executive.bag_record import BagRecorder
from navexec.executive.teleop import TeleopKeys, drive_robot
from navexec.hardware.logs import log_info, read_log
from navexec.hardware.logs.bag import (
    LASER_SCAN,
    ODOMETRY,
    TF_MESSAGE,
    BagWriter,
    interpolate_poses,
    read_bag,
    scan_to_ros,
)
from navexec.hardware.logs.errors import LogError
from navexec.nav_stack.config import load_config
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.scan import LaserScan

ANGLES = np.linspace(-math.pi, math.pi, 8, endpoint=False)
RANGES = np.array([1.0, 2.0, np.nan, 3.5, 0.5, 11.0, np.nan, 4.25])


def _scan(stamp: float, frame: str = "lidar_frame") -> LaserScan:
    return LaserScan(stamp, ANGLES, RANGES, intensities=np.arange(8.0), frame_id=frame)


def _write_reference(path: Path, ros1: bool = False) -> Path:
    """A small bag with one message of every kind navexec writes."""
    with BagWriter(path, ros1=ros1) as w:
        w.write_static_tf(0.5, [("base_link", "lidar_frame",
                                 ((0.0958, 0.0, 0.0742), (0.0, 0.0, 1.0, 0.0)))])
        w.write_scan(_scan(1.25))
        w.write_odometry(1.5, Pose2D(1.0, 2.0, 2.5), (0.3, 0.0, -0.2),
                         pose_covariance=np.diag([0.1, 0.2, 0.3]))
        w.write_tf(1.5, [("odom", "base_link", Pose2D(1.0, 2.0, 2.5)),
                         ("map", "odom", Pose2D(-1.0, 0.5, 0.1))])
        w.write_cmd_vel(1.6, 0.25, -0.5)
        w.write_qr(1.7, "NAV:2;4.6;2.55")
        w.write_truth(1.8, Pose2D(3.0, -1.0, -3.0))
        w.write_pose_estimate(1.9, Pose2D(2.9, -1.1, 3.1), np.diag([0.01, 0.04, 0.09]))
    return w.path


def _plain_read(path: Path) -> dict[str, list[tuple[str, int, object]]]:
    """topic -> [(type, log time ns, message)] with nothing but rosbags."""
    out: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for conn, ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append(
                (conn.msgtype, ns, reader.deserialize(raw, conn.msgtype)))
    return out


def _check_standard_messages(msgs: dict) -> None:
    assert {t: v[0][0] for t, v in msgs.items()} == {
        "/scan": "sensor_msgs/msg/LaserScan",
        "/odom": "nav_msgs/msg/Odometry",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/cmd_vel": "geometry_msgs/msg/Twist",
        "/qr": "std_msgs/msg/String",
        "/truth": "geometry_msgs/msg/PoseStamped",
        "/amcl_pose": "geometry_msgs/msg/PoseWithCovarianceStamped",
    }
    _, ns, scan = msgs["/scan"][0]
    assert ns == 1_250_000_000
    assert (scan.header.stamp.sec, scan.header.stamp.nanosec) == (1, 250_000_000)
    assert scan.header.frame_id == "lidar_frame"
    assert scan.angle_min == pytest.approx(-math.pi)
    assert scan.angle_increment == pytest.approx(2 * math.pi / 8)
    assert scan.angle_max == pytest.approx(-math.pi + 7 * 2 * math.pi / 8)
    np.testing.assert_array_equal(scan.ranges, RANGES.astype(np.float32))
    np.testing.assert_array_equal(scan.intensities, np.arange(8.0, dtype=np.float32))
    assert (scan.range_min, scan.range_max) == (pytest.approx(0.02), pytest.approx(12.0))

    _, _, odo = msgs["/odom"][0]
    assert (odo.header.frame_id, odo.child_frame_id) == ("odom", "base_link")
    p, q = odo.pose.pose.position, odo.pose.pose.orientation
    assert (p.x, p.y, p.z) == (1.0, 2.0, 0.0)
    assert (q.x, q.y, q.z, q.w) == pytest.approx((0, 0, math.sin(1.25), math.cos(1.25)))
    cov = np.asarray(odo.pose.covariance).reshape(6, 6)
    assert cov[0, 0] == 0.1 and cov[1, 1] == 0.2 and cov[5, 5] == 0.3 and cov[2, 2] == 0.0
    assert odo.twist.twist.linear.x == 0.3 and odo.twist.twist.angular.z == -0.2

    _, _, tf = msgs["/tf"][0]
    links = {(t.header.frame_id, t.child_frame_id): t.transform for t in tf.transforms}
    m2o = links[("map", "odom")]
    assert (m2o.translation.x, m2o.translation.y) == (-1.0, 0.5)
    assert m2o.rotation.z == pytest.approx(math.sin(0.05))
    _, _, static = msgs["/tf_static"][0]
    (mount,) = static.transforms
    assert (mount.header.frame_id, mount.child_frame_id) == ("base_link", "lidar_frame")
    assert mount.transform.translation.z == pytest.approx(0.0742)
    r = mount.transform.rotation
    assert (r.x, r.y, r.z, r.w) == (0.0, 0.0, 1.0, 0.0)

    _, ns, cmd = msgs["/cmd_vel"][0]
    assert ns == 1_600_000_000 and (cmd.linear.x, cmd.angular.z) == (0.25, -0.5)
    _, ns, qr = msgs["/qr"][0]
    assert ns == 1_700_000_000 and qr.data == "NAV:2;4.6;2.55"
    _, _, truth = msgs["/truth"][0]
    assert truth.header.frame_id == "map"
    assert truth.pose.orientation.z == pytest.approx(math.sin(-1.5))
    _, _, est = msgs["/amcl_pose"][0]
    cov = np.asarray(est.pose.covariance).reshape(6, 6)
    assert (cov[0, 0], cov[1, 1], cov[5, 5]) == (0.01, 0.04, 0.09)


def test_ros2_bag_reads_back_with_plain_rosbags(tmp_path):
    bag = _write_reference(tmp_path / "ref")
    assert (bag / "ref.mcap").is_file() and (bag / "metadata.yaml").is_file()
    assert "storage_identifier: mcap" in (bag / "metadata.yaml").read_text()
    msgs = _plain_read(bag)
    _check_standard_messages(msgs)
    # The bytes are the standard ROS 2 CDR of the distribution's own definitions.
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            assert conn.digest == jazzy.hash_rihs01(conn.msgtype)
            jazzy.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/tf_static":  # latched for late subscribers (rviz)
                (qos,) = conn.ext.offered_qos_profiles
                assert qos.durability.name == "TRANSIENT_LOCAL"


def test_ros1_bag_round_trip(tmp_path):
    bag = _write_reference(tmp_path / "ref", ros1=True)
    assert bag.name == "ref.bag" and bag.is_file()
    msgs = _plain_read(bag)
    _check_standard_messages(msgs)
    with AnyReader([bag]) as reader:
        md5 = {c.msgtype: c.digest for c in reader.connections}
        latched = {c.topic: c.ext.latching for c in reader.connections}
    assert latched["/tf_static"] == 1 and not latched["/tf"]
    # The md5 sums ROS 1 nodes check when they subscribe.
    assert md5[TF_MESSAGE] == "94810edda583a504dfda3829e70d7eec"
    assert md5[LASER_SCAN] == "90c7ef2dc6895d81024acba2ac42f369"
    assert md5[ODOMETRY] == "cd5e73d190d741a2f92e81eda573aca7"
    # Both formats give the same DriveLog (one sample each: held within the tolerance).
    one = read_bag(bag, tolerance=1.0)
    two = read_bag(_write_reference(tmp_path / "ref2"), tolerance=1.0)
    assert one.odom.tolist() == [[1.0, 2.0, 2.5]] and one.truth.tolist() == [[3.0, -1.0, -3.0]]
    np.testing.assert_array_equal(one.odom, two.odom)
    np.testing.assert_array_equal(one.truth, two.truth)
    np.testing.assert_array_equal(one.scans[0].ranges, two.scans[0].ranges)
    assert one.extras["cmd_vel"][1].tolist() == [[0.25, -0.5]]
    assert one.extras["qr"] == [(1.7, "NAV:2;4.6;2.55")]


def test_sqlite3_storage_and_the_bag_file_itself(tmp_path):
    with BagWriter(tmp_path / "sq", storage="sqlite3") as w:
        w.write_scan(_scan(0.2))
        w.write_odometry(0.0, Pose2D(), (0, 0))
        w.write_odometry(0.5, Pose2D(1.0, 0, 0), (0, 0))
    assert (tmp_path / "sq" / "sq.db3").is_file()
    for p in (tmp_path / "sq", tmp_path / "sq" / "sq.db3"):
        d = read_log(p)
        assert len(d) == 1 and d.odom[0, 0] == pytest.approx(0.4)
        assert log_info(p)["storage"] == "sqlite3"


def test_a_lone_mcap_file_reads_too(tmp_path):
    bag = _write_reference(tmp_path / "ref")
    lone = tmp_path / "copied.mcap"
    shutil.copy(bag / "ref.mcap", lone)
    d = read_bag(lone, tolerance=1.0)
    assert len(d) == 1 and d.mount == Pose2D(0.0958, 0.0, math.pi)


def test_uneven_scans_go_on_an_even_grid(tmp_path):
    # An LD06-like turn: spacing not exactly even, one slot hit twice, one missed.
    angles = np.array([0.0, 0.1, 0.2004, 0.2996, 0.41, 0.6, 0.61, 0.7])
    ranges = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 2.5, 7.0])
    a0, inc, r, _ = scan_to_ros(LaserScan(0.0, angles, ranges))
    assert a0 == 0.0 and inc == pytest.approx(0.1, abs=0.006)
    grid = a0 + inc * np.arange(len(r))
    # every return sits within half a slot of where it was measured, the nearer of two
    # returns sharing a slot wins, an empty slot has no return
    for a, want in zip(angles, ranges, strict=True):
        k = int(np.argmin(np.abs(grid - a)))
        assert abs(grid[k] - a) <= inc / 2
        assert r[k] == want or (want == 6.0 and r[k] == 2.5)
    assert np.isnan(r).sum() == len(r) - 7


def test_read_bag_interpolates_odometry_and_truth_at_each_scan(tmp_path):
    t_odo = np.arange(0.0, 2.01, 0.1)
    # heading passes through +-pi: interpolation must go the short way
    with BagWriter(tmp_path / "b") as w:
        for t in t_odo:
            w.write_odometry(t, Pose2D(2.0 * t, -t, 3.0 + 0.2 * t), (2.0, 0.2))
            w.write_truth(t, Pose2D(10.0 + t, 5.0, -1.0))
        for ts in (0.05, 0.73, 1.26, 1.999, 2.05, 2.5):
            w.write_scan(_scan(ts))
    d = read_bag(tmp_path / "b")
    # 2.05 is within the 0.1 s tolerance of the last sample (held), 2.5 is not
    np.testing.assert_allclose(d.stamps, [0.05, 0.73, 1.26, 1.999, 2.05])
    assert any("1 of 6 scans" in w for w in d.extras["warnings"])
    t = np.minimum(d.stamps, 2.0)
    want_th = np.angle(np.exp(1j * (3.0 + 0.2 * t)))
    np.testing.assert_allclose(d.odom[:, 0], 2.0 * t, atol=1e-9)
    np.testing.assert_allclose(d.odom[:, 1], -t, atol=1e-9)
    np.testing.assert_allclose(d.odom[:, 2], want_th, atol=1e-9)
    np.testing.assert_allclose(d.truth[:, 0], 10.0 + t, atol=1e-9)
    assert d.extras["topics"] == {"scan": "/scan", "odometry": "/odom", "truth": "/truth"}
    # a gap in the odometry longer than max_gap leaves the scans inside it out
    assert read_bag(tmp_path / "b", max_gap=0.05).stamps.tolist() == [2.05]


def test_truth_covering_part_of_the_drive_leaves_the_rest_out(tmp_path):
    with BagWriter(tmp_path / "part") as w:
        for t in np.arange(0.0, 2.01, 0.1):
            w.write_odometry(t, Pose2D(t, 0, 0), (1, 0))
            if t > 0.95:
                w.write_truth(t, Pose2D(t, 1.0, 0))
        for ts in (0.25, 0.75, 1.25, 1.75):
            w.write_scan(_scan(ts))
    d = read_bag(tmp_path / "part")
    assert d.stamps.tolist() == [1.25, 1.75] and d.truth[:, 1].tolist() == [1.0, 1.0]
    assert any("2 more scans outside the true pose" in w for w in d.extras["warnings"])
    assert read_bag(tmp_path / "part", truth_topic="").truth is None


def test_interpolate_poses_masks_what_it_does_not_know():
    t = np.array([0.0, 1.0, 3.0])
    p = np.array([[0, 0, 3.0], [1, 0, -3.0], [3, 0, 0.0]])
    out, ok = interpolate_poses(t, p, [-0.5, -0.05, 0.5, 2.0, 3.05], max_gap=1.5,
                                tolerance=0.1)
    assert ok.tolist() == [False, True, True, False, True]
    assert out[1].tolist() == [0, 0, 3.0]  # held before the start
    assert out[2, 0] == 0.5
    assert abs(out[2, 2]) == pytest.approx(math.pi)  # 3 -> -3 the short way, via pi


def test_odometry_from_tf_alone(tmp_path):
    # odom -> base_footprint moves; base_footprint -> base_link -> laser are fixed
    with BagWriter(tmp_path / "tf") as w:
        w.write_static_tf(0.0, [("base_footprint", "base_link", ((0.0, 0.0, 0.1),
                                                                (0, 0, 0, 1))),
                                ("base_link", "laser", Pose2D(0.2, 0.0, math.pi / 2))])
        for k in range(11):
            t = 0.1 * k
            w.write_tf(t, [("odom", "base_footprint", Pose2D(t, 0.0, t))])
        w.write_scan(_scan(0.55, frame="laser"))
    d = read_bag(tmp_path / "tf")
    assert d.extras["topics"]["odometry"] == "tf" and d.truth is None
    np.testing.assert_allclose(d.odom, [[0.55, 0.0, 0.55]], atol=1e-12)
    assert d.mount.x == pytest.approx(0.2) and d.mount.theta == pytest.approx(math.pi / 2)
    with pytest.raises(LogError, match=r"does not link 'world' to 'base_link' \(frames in tf: "
                                       r"base_footprint, base_link, laser, odom\)"):
        read_bag(tmp_path / "tf", odom_frame="world")


def test_upside_down_lidar_is_mirrored_into_a_planar_mount(tmp_path):
    # rolled by pi: a ray at +a in the lidar frame is at -a in base_link
    with BagWriter(tmp_path / "flip") as w:
        w.write_static_tf(0.0, [("base_link", "laser", ((0.3, 0.0, 0.2), (1.0, 0, 0, 0)))])
        w.write_odometry(0.0, Pose2D(), (0, 0))
        w.write_odometry(1.0, Pose2D(), (0, 0))
        w.write_scan(LaserScan(0.5, [0.5], [2.0], frame_id="laser"))
    d = read_bag(tmp_path / "flip")
    (pt,) = d.scans[0].to_base_link(d.mount)
    np.testing.assert_allclose(pt, [0.3 + 2 * math.cos(0.5), -2 * math.sin(0.5)], atol=1e-6)
    assert any("upside down" in w for w in d.extras["warnings"])


def test_unknown_mount_is_identity_with_a_warning(tmp_path, caplog):
    with BagWriter(tmp_path / "nomount") as w:
        w.write_odometry(0.0, Pose2D(), (0, 0))
        w.write_odometry(1.0, Pose2D(), (0, 0))
        w.write_scan(_scan(0.5, frame="laser"))
    d = read_bag(tmp_path / "nomount")
    assert d.mount == Pose2D()
    assert "identity mount" in caplog.text


def test_topics_are_picked_by_type_or_the_error_lists_them(tmp_path):
    with BagWriter(tmp_path / "two") as w:
        w.write_odometry(0.0, Pose2D(), (0, 0))
        w.write_odometry(1.0, Pose2D(1, 0, 0), (0, 0))
        w.write_scan(_scan(0.5), topic="/front/scan")
        w.write_scan(_scan(0.6), topic="/rear/scan")
    with pytest.raises(LogError, match=r"several topics could hold the laser scans "
                                       r"\(/front/scan, /rear/scan\); choose one"):
        read_bag(tmp_path / "two")
    assert read_bag(tmp_path / "two", scan_topic="/rear/scan").stamps.tolist() == [0.6]
    with pytest.raises(LogError, match=r"no topic '/scan'.*topics: /front/scan"):
        read_bag(tmp_path / "two", scan_topic="/scan")
    with pytest.raises(LogError, match=r"/odom' is nav_msgs/msg/Odometry, but the laser"):
        read_bag(tmp_path / "two", scan_topic="/odom")
    with BagWriter(tmp_path / "noscan") as w:
        w.write_odometry(0.0, Pose2D(), (0, 0))
    with pytest.raises(LogError, match=r"no sensor_msgs/msg/LaserScan topic.*"
                                       r"topics: /odom \(nav_msgs/msg/Odometry, 1\)"):
        read_bag(tmp_path / "noscan")


def test_truncated_and_corrupt_bags_name_the_file_and_message(tmp_path):
    bag = _write_reference(tmp_path / "ref")
    mcap = bag / "ref.mcap"
    mcap.write_bytes(mcap.read_bytes()[:-300])
    with pytest.raises(LogError, match=rf"{re.escape(str(bag))}: not a readable ROS bag "
                                       r".*truncated or corrupt"):
        read_bag(bag)
    ros1 = _write_reference(tmp_path / "ref", ros1=True)
    ros1.write_bytes(ros1.read_bytes()[:2000])
    with pytest.raises(LogError, match=r"ref.bag: not a readable ROS bag.*truncated"):
        read_bag(ros1)
    # a message whose bytes are not a LaserScan: its index in the bag is named
    for ros1 in (False, True):
        with BagWriter(tmp_path / f"junk{ros1}", ros1=ros1) as w:
            for k in range(4):
                w.write_odometry(0.1 * k, Pose2D(), (0, 0))
                w.write_scan(_scan(0.1 * k + 0.01))
            w._writer.write(w._conn("/scan", LASER_SCAN), 350_000_000, b"\x00\x01\x02")
        with pytest.raises(LogError, match=r"junk\w*(\.bag)?: message 8 \(/scan, "
                                           r"sensor_msgs/msg/LaserScan, t 0.350 s\) does "
                                           r"not decode"):
            read_bag(w.path)
    with pytest.raises(LogError, match="no such file"):
        read_bag(tmp_path / "nothing")
    (tmp_path / "plain").mkdir()
    with pytest.raises(LogError, match=r"without metadata\.yaml is not a ROS 2 bag"):
        read_bag(tmp_path / "plain")
    assert issubclass(LogError, InputError) and issubclass(LogError, ValueError)


def test_bad_values_in_a_message_name_its_index(tmp_path):
    with BagWriter(tmp_path / "bad") as w:
        w.write_odometry(0.0, Pose2D(), (0, 0))
        w.write_scan(LaserScan(0.5, ANGLES, RANGES, range_min=0.0, range_max=0.1))
        msg = w.store.types[LASER_SCAN](
            header=w._header(0.6, "lidar_frame", "/scan"), angle_min=0.0, angle_max=1.0,
            angle_increment=0.5, time_increment=0.0, scan_time=0.0, range_min=5.0,
            range_max=1.0, ranges=np.ones(3, np.float32), intensities=np.ones(3, np.float32))
        w.write_message("/scan", LASER_SCAN, msg, 0.6)
    with pytest.raises(LogError, match=r"bad: message 2 \(/scan, .*t 0.600 s\) is unusable: "
                                       r".*range_min < range_max"):
        read_bag(tmp_path / "bad")


def test_writer_refuses_what_it_cannot_write(tmp_path):
    with pytest.raises(LogError, match="exists already"):
        BagWriter(tmp_path).open()
    with pytest.raises(LogError, match="is a ROS 1 bag"):
        BagWriter(tmp_path / "x.bag")
    with BagWriter(tmp_path / "ok") as w:
        with pytest.raises(ValueError, match="origin"):
            w.write_scan(_scan(1.0).transformed(Pose2D(1, 0, 0), "base_link"))
        with pytest.raises(ValueError, match="finite and >= 0"):
            w.write_cmd_vel(-1.0, 0.0, 0.0)


def test_log_info_command(tmp_path, capsys):
    bag = _write_reference(tmp_path / "ref")
    assert cli.main(["log", "info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "ROS 2 (mcap), 8 messages over 1.400 s (from 0.500 s)" in out
    assert re.search(r"/scan\s+sensor_msgs/msg/LaserScan\s+1\s+-\s+lidar_frame", out)
    assert re.search(r"base_link\s+lidar_frame\s+1\s+yes", out)
    assert "use: scan /scan, odometry /odom, truth /truth" in out
    assert cli.main(["log", "info", str(bag), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {r["topic"]: r["count"] for r in info["topics"]}["/qr"] == 1
    assert info["frames"] == ["base_link", "lidar_frame", "map", "odom"]
    assert cli.main(["log", "info", str(tmp_path / "missing")]) == 2
    assert "missing: no such file" in capsys.readouterr().err


# --------------------------------------------------------------------------- recording


@pytest.fixture(scope="module")
def profile():
    return load_config([missions.path("robots", "reference.yaml")])


def _sim(profile, seed: int = 0):
    from navexec.hardware.sim.sim_robot import SimRobot
    from navexec.hardware.sim.world import load_world

    return SimRobot(load_world(missions.path("worlds", "lab", "lab.yaml")), profile,
                    seed=seed)


def test_recording_a_teleop_drive_in_the_simulator(tmp_path, profile):
    robot = _sim(profile)
    recorder = BagRecorder(tmp_path / "drive", profile=profile)
    script = iter(["", "w", "w", "w"] + [""] * 200)
    drive_robot(robot, TeleopKeys(0.5, 1.0), lambda _t: next(script), recorder=recorder,
                duration=3.0, realtime=False)
    recorder.close()
    d = read_bag(tmp_path / "drive")
    # 20 Hz sampling catches every 10 Hz scan of the 3 s
    assert 28 <= len(d) <= 30
    assert np.all(np.diff(d.stamps) == pytest.approx(0.1, abs=0.011))
    assert d.mount == Pose2D(0.0958, 0.0, math.pi)
    assert d.truth is not None and d.extras["warnings"] == []
    # it drove forward at 0.15 m/s: odometry and the true pose agree on how far
    moved_odo = np.hypot(*(d.odom[-1, :2] - d.odom[0, :2]))
    moved_true = np.hypot(*(d.truth[-1, :2] - d.truth[0, :2]))
    assert 0.2 < moved_odo < 0.45 and moved_true == pytest.approx(moved_odo, abs=0.02)
    times, vw = d.extras["cmd_vel"]
    assert vw[-1].tolist() == [0.15, 0.0] and times[-1] == pytest.approx(3.0)
    # the scans see the lab: most rays return
    assert np.mean([s.n_valid / len(s) for s in d.scans]) > 0.5
    assert "recorded" in recorder.describe() and recorder.error is None


def test_a_mission_recorded_through_the_tick_loop(tmp_path):
    """The real runner with --record: a ROS 2 bag of the run."""
    from navexec.executive import runner

    bag = tmp_path / "mission"
    result = runner.run(runner.RunOptions(record=bag, max_sim_time=5.0, progress=False, seed=0))
    assert "recorded" in result.summary["recording"]
    py_trees.blackboard.Blackboard.clear()
    info = log_info(bag)
    counts = {r["topic"]: r["count"] for r in info["topics"]}
    assert set(counts) == {"/scan", "/odom", "/tf", "/tf_static", "/cmd_vel", "/qr",
                           "/truth", "/amcl_pose"}
    assert {(r["parent"], r["child"]) for r in info["tf"]} == {
        ("base_link", "lidar_frame"), ("odom", "base_link"), ("map", "odom")}
    d = read_bag(bag)
    assert len(d) >= 20 and d.truth is not None
    assert d.extras["qr"][0][1] == "initial_pos 1.5 1.5 0"  # the code under the robot
    # every 10 Hz lidar turn once, with its own stamp, though the tree ticks at 5 Hz
    stamps = np.asarray(d.stamps)
    assert len(np.unique(stamps)) == len(stamps) == counts["/scan"]
    assert counts["/scan"] >= 2 * counts["/cmd_vel"] - 2
    assert 9.5 <= (len(stamps) - 1) / (stamps[-1] - stamps[0]) <= 10.5
    assert np.all(np.diff(stamps) > 0.05)
    # the localiser's estimate ends near the true pose
    _, est = d.extras["amcl_pose"]
    assert np.hypot(*(est[-1, :2] - d.truth[-1, :2])) < 0.3


def test_record_command_ros1(tmp_path, capsys):
    path = tmp_path / "idle"
    assert cli.main(["record", str(path), "--duration", "1", "--format", "ros1"]) == 0
    assert "recorded" in capsys.readouterr().out
    d = read_log(tmp_path / "idle.bag")
    assert 8 <= len(d) <= 10 and np.ptp(d.truth[:, 0]) < 1e-3  # it stood still
    assert cli.main(["record", str(path), "--duration", "1", "--format", "ros1"]) == 2
    assert "exists already" in capsys.readouterr().err
    assert cli.main(["record", str(tmp_path / "x"), "--duration", "0"]) == 2


def test_teleop_record_in_a_terminal(tmp_path, read_until):
    """``navexec teleop --sim --record`` in a real pseudo-terminal, in real time."""
    bag = tmp_path / "teleop"
    master, slave = os.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "navexec.executive.cli", "teleop", "--sim", "--record", str(bag),
         "--record-format", "ros1"],
        stdin=slave, stdout=slave, stderr=slave, close_fds=True,
    )
    os.close(slave)
    try:
        out = read_until(master, r"link ready", 30.0)
        assert "link ready" in out, out
        os.write(master, b"wwww")  # 0.2 m/s forward
        out = read_until(master, r"odom x\s+\+0\.[2-9]", 15.0)
        os.write(master, b"q")
        out += read_until(master, r"ended at", 15.0)
        assert proc.wait(timeout=15) == 0, out[-500:]
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert re.search(r"recorded .*teleop.bag: \d+ messages \(\d+ scans\)", out)
    d = read_bag(tmp_path / "teleop.bag")
    assert len(d) > 10 and d.odom[-1, 0] - d.odom[0, 0] > 0.15


def test_the_recorder_writes_each_scan_the_robot_hands_over_once_in_stamp_order(tmp_path):
    """Scans handed over between two ticks (out of order, one twice, one also on the
    blackboard) are each written once, oldest first; a scan older than what is
    written already is not written again."""
    import types

    from navexec.nav_stack.clock import SimClock
    from navexec.nav_stack.scan import LaserScan

    listeners = []
    clock = SimClock()
    robot = types.SimpleNamespace(clock=clock, add_scan_listener=listeners.append)
    scan = {t: LaserScan(t, np.linspace(-1.0, 1.0, 8), np.full(8, 2.0)) for t in (0.1, 0.2, 0.3)}
    py_trees.blackboard.Blackboard.clear()
    recorder = BagRecorder(tmp_path / "handed", flush_every=0.0)
    stack = types.SimpleNamespace(robot=robot)
    recorder.tick(stack)  # the first tick finds the robot and listens
    (hand,) = listeners
    for t in (0.2, 0.1, 0.2):
        hand(scan[t])
    py_trees.blackboard.Blackboard.storage["/scan"] = scan[0.2]
    recorder.tick(stack)
    hand(scan[0.1])
    hand(scan[0.3])
    recorder.close()  # what came after the last tick is written too
    py_trees.blackboard.Blackboard.clear()
    assert recorder.counts["/scan"] == 3
    msgs = _plain_read(tmp_path / "handed")["/scan"]
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, _, m in msgs]
    assert stamps == pytest.approx([0.1, 0.2, 0.3])


def test_the_real_robot_hands_every_scan_its_lidar_reader_completes_to_listeners():
    """On the robot the scans come from the reader's thread through its on_scan."""
    from navexec.hardware.robot import HardwareRobot
    from navexec.nav_stack.clock import WallClock
    from navexec.nav_stack.config import load_config

    robot = HardwareRobot(load_config([missions.path("robots", "reference.yaml")]), WallClock())
    got: list = []
    robot.add_scan_listener(got.append)
    robot.lidar.on_scan("first")
    robot.lidar.on_scan("second")
    assert got == ["first", "second"]
