"""CARMEN log reading: angles, poses, no-return ranges, stamps and every kind of bad file."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from navexec.hardware.logs import is_carmen, log_info, read_log
from navexec.hardware.logs.carmen import read_carmen
from navexec.hardware.logs.errors import LogError
from navexec.nav_stack.geometry import Pose2D

RADISH = Path(__file__).parent / "data" / "radish"
INTEL = RADISH / "intel-corrected-first150.log.gz"
CSAIL = RADISH / "csail-corrected-first40.log.gz"
FR079 = RADISH / "freiburg-079-corrected-first300.log.gz"
FR079_RAW = Path(__file__).parent / "data" / "freiburg" / "fr079-raw-first300.log.gz"


def raw_lines(path: Path) -> list[str]:
    with gzip.open(path, "rt") as fh:
        return fh.read().splitlines()


def flaser_fields(path: Path) -> list[list[str]]:
    return [line.split() for line in raw_lines(path) if line.startswith("FLASER")]


def write_plain(tmp_path: Path, lines: list[str], name: str = "log.log") -> Path:
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def test_intel_scans_poses_and_angles():
    log = read_log(INTEL)
    rows = flaser_fields(INTEL)
    assert len(log) == len(rows) == 150
    first = rows[0]
    n = int(first[1])
    assert n == 180
    np.testing.assert_allclose(log.scans[0].ranges, [float(v) for v in first[2 : 2 + n]])
    np.testing.assert_allclose(log.truth[0], [float(v) for v in first[2 + n : 5 + n]])
    np.testing.assert_allclose(log.odom[0], [float(v) for v in first[5 + n : 8 + n]])
    # 180 beams: from -90 deg in 1 deg steps, the last at +89 deg.
    a = log.scans[0].angles
    assert a[0] == pytest.approx(-math.pi / 2)
    assert a[-1] == pytest.approx(math.radians(89.0))
    np.testing.assert_allclose(np.diff(a), math.radians(1.0))
    assert log.mount.x == log.mount.y == log.mount.theta == 0.0
    assert log.extras["format"] == "carmen"
    assert len(log.extras["odom_lines"][1]) == sum(
        1 for line in raw_lines(INTEL) if line.startswith("ODOM"))


def test_odd_beam_count_covers_both_ends():
    log = read_log(CSAIL)
    a = log.scans[0].angles
    assert len(a) == 361
    # csail's PARAM laser_front_laser_fov 3.14159 sets the fan (5 digits of pi).
    assert a[0] == pytest.approx(-3.14159 / 2, abs=1e-9)
    assert a[-1] == pytest.approx(3.14159 / 2, abs=1e-9)
    np.testing.assert_allclose(np.diff(a), 3.14159 / 360)


def test_largest_reading_is_no_return():
    # intel's SICK reports nothing as 81.83 m: those beams are not returns.
    log = read_log(INTEL)
    r = np.concatenate([s.ranges for s in log.scans])
    v = np.concatenate([s.valid for s in log.scans])
    assert r.max() == pytest.approx(81.83)
    assert not v[r >= 81.0].any()
    assert v[r < 30.0].all()
    explicit = read_carmen(INTEL, range_max=5.0)
    assert explicit.scans[0].range_max == 5.0


def test_plain_text_equals_gzip(tmp_path):
    plain = write_plain(tmp_path, raw_lines(CSAIL), "csail.log")
    a, b = read_log(plain), read_log(CSAIL)
    assert is_carmen(plain)
    assert len(a) == len(b)
    np.testing.assert_array_equal(a.truth, b.truth)
    np.testing.assert_array_equal(a.scans[5].ranges, b.scans[5].ranges)


def test_first_param_wins_and_offsets_optional(tmp_path):
    lines = [
        "PARAM robot_frontlaser_offset 0.0 nohost 0",
        "PARAM robot_frontlaser_offset -0.25 nohost 0",
        "FLASER 3 1 2 3 0.5 0.0 0.1 0.5 0.0 0.1 10.0 host 10.0",
    ]
    p = write_plain(tmp_path, lines)
    assert read_carmen(p).mount.x == 0.0
    assert read_carmen(p, mount_from_params=True).mount.x == 0.0
    p2 = write_plain(tmp_path, lines[1:], "b.log")
    assert read_carmen(p2, mount_from_params=True).mount.x == -0.25


def test_robotlaser_line_has_its_own_angles_and_mount(tmp_path):
    # type start fov res max acc rem n r.. m lx ly lth rx ry rth tv rv fs ss ta ts host lts
    line = ("ROBOTLASER1 0 -1.0 2.0 0.5 20.0 0.01 0 5 1 2 3 4 5 0 "
            "1.1755165 2.0958851 0.5 1.0 2.0 0.5 0 0 0 0 0 7.0 host 7.5")
    p = write_plain(tmp_path, [line, line.replace("7.5", "8.5")])
    log = read_carmen(p)
    np.testing.assert_allclose(log.scans[0].angles, [-1.0, -0.5, 0.0, 0.5, 1.0])
    assert log.scans[0].range_max == 20.0
    # No ODOM lines re-anchor it: a raw log, whose robot poses are odometry.
    assert log.truth is None
    np.testing.assert_allclose(log.odom[0], [1.0, 2.0, 0.5])
    np.testing.assert_allclose(read_carmen(p, kind="corrected").truth[0], [1.0, 2.0, 0.5])
    # The laser pose is 0.2 m ahead of the robot pose along its heading: mount (0.2, 0, 0).
    assert log.mount.x == pytest.approx(0.2, abs=1e-6)
    assert log.mount.y == pytest.approx(0.0, abs=1e-6)
    assert log.mount.theta == pytest.approx(0.0, abs=1e-9)
    assert log.stamps.tolist() == [7.5, 8.5]


def test_stamps_going_backwards(tmp_path):
    base = "FLASER 3 1 2 3 0 0 0 0 0 0 {t} host {t}"
    p = write_plain(tmp_path, [base.format(t=5), base.format(t=4), base.format(t=6)])
    auto = read_carmen(p)
    assert auto.stamps.tolist() == [0.0, 1.0, 2.0]
    assert "backwards" in auto.extras["stamps"]
    with pytest.raises(LogError, match=r"line 2: .*before the previous"):
        read_carmen(p, stamps="log")
    # Stamps printed with too few digits all look the same: numbered too.
    p = write_plain(tmp_path, [base.format(t="1.01893e+09")] * 4, "same.log")
    same = read_carmen(p)
    assert same.stamps.tolist() == [0.0, 1.0, 2.0, 3.0]
    assert "3 of 3 logged stamps repeat" in same.extras["stamps"]
    assert read_carmen(p, stamps="log").stamps.tolist() == [1.01893e9] * 4


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("FLASER 180 1.0 2.0", r"line 2: FLASER: 4 fields, need 191 .*truncated"),
        ("FLASER 3 1 x 3 0 0 0 0 0 0 1 host 1", r"line 2: ranges: 'x' is not a number"),
        ("FLASER many 1 2 3", r"line 2: beam count 'many' is not a whole number"),
        ("FLASER 3 1 2 nan 0 0 0 0 0 0 1 host 1", r"line 2: ranges: values must be finite"),
        ("ODOM 1 2", r"line 2: ODOM: 3 fields, need 10"),
        ("PARAM lonely", r"line 2: PARAM needs a name and a value"),
    ],
)
def test_bad_lines_name_the_line(tmp_path, line, message):
    good = "FLASER 3 1 2 3 0 0 0 0 0 0 1 host 1"
    p = write_plain(tmp_path, [good, line, good])
    with pytest.raises(LogError, match=message):
        read_carmen(p)


def test_truncated_gzip_names_the_line(tmp_path):
    blob = INTEL.read_bytes()
    cut = tmp_path / "cut.log.gz"
    cut.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(LogError, match=r"cut.log.gz: line \d+: the gzip stream is broken or"):
        read_carmen(cut)


def test_truncated_last_line_is_an_error(tmp_path):
    lines = raw_lines(CSAIL)
    last = max(i for i, line in enumerate(lines) if line.startswith("FLASER"))
    lines = lines[: last + 1]
    lines[-1] = lines[-1][: len(lines[-1]) // 2]
    p = write_plain(tmp_path, lines)
    with pytest.raises(LogError, match=rf"line {last + 1}: FLASER: .*truncated"):
        read_carmen(p)


def test_no_scans_and_missing_file(tmp_path):
    p = write_plain(tmp_path, ["# nothing", "ODOM 0 0 0 0 0 0 1 host 1"])
    with pytest.raises(LogError, match=r"no FLASER or ROBOTLASER1 messages in 2 lines"):
        read_carmen(p)
    with pytest.raises(LogError, match="cannot read"):
        read_carmen(tmp_path / "missing.log")
    with pytest.raises(LogError, match="laser must be one of"):
        read_carmen(p, laser="side")


def test_max_scans_and_info():
    log = read_carmen(FR079, max_scans=20)
    assert len(log) == 20
    assert len(log.scans[0]) == 360
    info = log_info(FR079)
    assert info["scans"] == 300
    assert info["messages"]["FLASER"] == 300
    assert info["beams"] == {"360": 300}
    assert info["stamps_monotonic"] is True
    assert 25.0 < info["truth_path_m"] < 40.0
    assert info["kind"] == "corrected" and info["odometry"].startswith("rebuilt")
    raw = log_info(FR079_RAW)
    assert raw["kind"] == "raw" and "truth_path_m" not in raw
    assert raw["timestamp_first_s"] == pytest.approx(1211.520329)


# --------------------------------------------------------------------------- log kinds

def test_a_corrected_log_is_found_and_its_raw_odometry_rebuilt():
    corrected = read_log(FR079)
    assert corrected.extras["kind"] == "corrected"
    assert corrected.extras["odometry"].startswith("rebuilt from the ODOM lines")
    np.testing.assert_array_equal(corrected.truth[:, :2], np.array(
        [[float(v) for v in f[2 + int(f[1]):4 + int(f[1])]] for f in flaser_fields(FR079)]))
    assert not np.allclose(corrected.odom, corrected.truth, atol=0.01)
    # The same scans in the raw log (the corrected log's stamps are the raw logger ones):
    # the odometry steps of its laser equal the rebuilt ones (the corrected poses are the
    # laser's).
    raw = read_log(FR079_RAW)
    t_raw, t_cor = raw.extras["logger_stamps"], corrected.extras["logger_stamps"]
    near = np.abs(t_cor[:, None] - t_raw[None, :])
    j = np.flatnonzero(near.min(axis=1) < 1e-5 * np.maximum(1.0, t_cor))
    k = near[j].argmin(axis=1)
    assert len(j) >= 280  # the raw excerpt ends a few scans sooner
    from navexec.nav_stack.slam.noise import relative_motions

    rebuilt = relative_motions(corrected.odom[j])
    from navexec.nav_stack.geometry import compose_arrays

    logged = relative_motions(compose_arrays(raw.odom[k], raw.mount.as_array()))
    assert np.abs(rebuilt - logged).max() < 1e-3


def test_a_raw_log_has_no_truth_and_keeps_its_ipc_stamps():
    raw = read_log(FR079_RAW)
    rows = flaser_fields(FR079_RAW)
    assert raw.extras["kind"] == "raw" and raw.truth is None
    n = int(rows[0][1])
    # Odometry: the robot's fields; the laser sits where the lines put it, 4 cm behind
    # the robot's centre (the log's robot_frontlaser_offset).
    np.testing.assert_allclose(raw.odom[0], [float(v) for v in rows[0][5 + n:8 + n]])
    assert (raw.mount.x, raw.mount.y, raw.mount.theta) == (-0.04, 0.0, 0.0)
    laser = [Pose2D(*o).compose(raw.mount).as_array() for o in raw.odom[:20]]
    np.testing.assert_allclose(laser, [[float(v) for v in r[2 + n:5 + n]] for r in rows[:20]],
                               atol=2e-6)
    np.testing.assert_allclose(raw.log_stamps[:3], [float(r[-3]) for r in rows[:3]])
    np.testing.assert_allclose(raw.extras["logger_stamps"][:3], [float(r[-1]) for r in rows[:3]])
    part = raw.subset(slice(10, 20))
    np.testing.assert_array_equal(part.log_stamps, raw.log_stamps[10:20])
    assert len(part.extras["logger_stamps"]) == 10
    robot = read_carmen(FR079_RAW, mount_from_params=True)
    np.testing.assert_allclose(robot.odom[0], [float(v) for v in rows[0][5 + n:8 + n]])
    assert robot.mount.x == pytest.approx(-0.04)


def test_declared_kinds_and_odometry_sources():
    assert read_carmen(FR079, kind="raw").truth is None
    circular = read_carmen(FR079, odometry="fields")
    np.testing.assert_array_equal(circular.odom, circular.truth)
    assert "circular" in circular.extras["odometry"]
    assert read_carmen(FR079_RAW, kind="corrected").truth is not None
    with pytest.raises(LogError, match="kind must be one of"):
        read_carmen(FR079, kind="gmapping")
    with pytest.raises(LogError, match="cannot be rebuilt"):
        read_carmen(FR079_RAW, odometry="rebuilt")


def test_corrected_log_without_odom_between_scans_falls_back_and_says_so(tmp_path):
    # As orebro: every scan re-anchored, but no ODOM line between the anchors.
    scan = "FLASER 3 1 2 3 {x} 0 0 {x} 0 0 {t} host {t}"
    lines = []
    for k in range(5):
        lines += [scan.format(x=0.1 * k, t=k), f"ODOM {0.1 * k} 0 0 0 0 0 0 host 0"]
    log = read_carmen(write_plain(tmp_path, lines))
    assert log.extras["kind"] == "corrected"
    assert "cannot rebuild the raw odometry" in log.extras["odometry"]
    assert "0 of 4 steps have an ODOM line" in log.extras["kind_evidence"]
    # With one ODOM line per step it is rebuilt: here the raw odometry drove 0.2 m a step.
    lines = []
    for k in range(5):
        lines += [f"ODOM {0.1 * (k - 1) + 0.2} 0 0 0 0 0 {k} host {k}" if k else "",
                  scan.format(x=0.1 * k, t=k), f"ODOM {0.1 * k} 0 0 0 0 0 0 host 0"]
    log = read_carmen(write_plain(tmp_path, [x for x in lines if x], "b.log"))
    assert log.extras["odometry"].startswith("rebuilt")
    np.testing.assert_allclose(log.odom[:, 0], [0.0, 0.2, 0.4, 0.6, 0.8], atol=1e-9)
    np.testing.assert_allclose(log.truth[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4])


def test_log_stamps_that_go_backwards_are_kept_as_written(tmp_path):
    base = "FLASER 3 1 2 3 0 0 0 0 0 0 {t} host {t}"
    p = write_plain(tmp_path, [base.format(t=5), base.format(t=4), base.format(t=6)])
    log = read_carmen(p)
    assert log.stamps.tolist() == [0.0, 1.0, 2.0]
    assert log.log_stamps.tolist() == [5.0, 4.0, 6.0]


def test_log_info_prints_the_shipped_log_as_quantities_with_units(capsys) -> None:
    """``navexec log info`` on a CARMEN log: one row a quantity, each with its unit,
    the numbers those of the file's own FLASER lines."""
    from navexec.executive import cli

    path = Path(__file__).resolve().parents[1] / "missions/logs/fr079-raw-first500.log.gz"
    with gzip.open(path, "rt") as fh:
        lasers = [line.split() for line in fh if line.startswith("FLASER ")]
    stamps = [float(f[-3]) for f in lasers]
    beams = {int(f[1]) for f in lasers}
    assert beams == {360}
    assert cli.main(["log", "info", str(path)]) == 0
    rows = {line[:12].strip(): line[13:] for line in capsys.readouterr().out.splitlines()[1:]}
    span = stamps[-1] - stamps[0]
    assert rows["duration"].startswith(f"{span:.1f} s (")
    assert rows["scans"].startswith(f"{len(lasers)}, {(len(lasers) - 1) / span:.2f} Hz")
    assert rows["beams"].startswith("360 per scan over 179.5°, 0.50° apart")
    assert rows["range"].startswith("returns to 81.091 m")
    assert rows["laser mount"] == "x -0.04 m, y 0 m, yaw 0 rad"
    odo = np.array([[float(v) for v in f[2 + 360 + 3:2 + 360 + 5]] for f in lasers])
    driven = float(np.hypot(*np.diff(odo, axis=0).T).sum())
    assert rows["odometry"].startswith(f"{driven:.1f} m driven, over ")
