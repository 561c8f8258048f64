"""CARMEN log reading: angles, poses, no-return ranges, stamps and every kind of bad file."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from hardware.logs import is_carmen, log_info, read_log
from hardware.logs.carmen import read_carmen
from hardware.logs.errors import LogError

RADISH = Path(__file__).parent / "data" / "radish"
INTEL = RADISH / "intel-corrected-first150.log.gz"
CSAIL = RADISH / "csail-corrected-first40.log.gz"
FR079 = RADISH / "freiburg-079-corrected-first300.log.gz"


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
    np.testing.assert_allclose(log.truth[0], [1.0, 2.0, 0.5])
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
    assert 25.0 < info["path_length"] < 40.0
