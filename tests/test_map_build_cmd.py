"""``navexec map build / clean / eval`` and ``navexec localise``, run through the CLI."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

import navexec.executive.cli as cli
from navexec.hardware.logs import read_log
from navexec.nav_stack.maps import FREE, OCCUPIED, UNKNOWN, OccupancyGrid, load_map, save_map
from navexec.nav_stack.slam.trajectory import read_trajectory

RADISH = Path(__file__).parent / "data" / "radish"
INTEL = RADISH / "intel-corrected-first150.log.gz"
FR079 = RADISH / "freiburg-079-corrected-first300.log.gz"


@pytest.fixture(autouse=True)
def only_these_commands(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.map_cmd",
                                                 "navexec.executive.commands.localise_cmd"))


def run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


# --------------------------------------------------------------------------- build


def test_build_from_true_poses(tmp_path, capsys):
    out = tmp_path / "intel.yaml"
    rc, stdout, stderr = run(["map", "build", INTEL, "--out", out, "--poses", "truth",
                              "--json"], capsys)
    assert rc == 0, stderr
    report = json.loads(stdout)
    grid = load_map(out)
    assert (out.parent / "intel.pgm").exists()
    assert grid.resolution == 0.05
    assert report["occupied"] == grid.counts()["occupied"] > 2000
    assert report["free"] > 10 * report["occupied"]
    assert "rpe" not in report  # the true poses themselves: nothing to compare
    assert "150 scans; poses from truth" in stderr


def test_build_writes_a_png_when_asked(tmp_path, capsys):
    from navexec.nav_stack.maps import read_map_yaml, read_png

    pgm, png = tmp_path / "a.yaml", tmp_path / "b.yaml"
    for out, extra in ((pgm, []), (png, ["--image", "png"])):
        rc, stdout, stderr = run(["map", "build", INTEL, "--out", out, "--poses", "truth",
                                  "--limit", "40", "--json", *extra], capsys)
        assert rc == 0, stderr
    assert json.loads(stdout)["image"] == str(tmp_path / "b.png")
    assert read_map_yaml(png).image == tmp_path / "b.png"
    assert not (tmp_path / "b.pgm").exists() and (tmp_path / "a.pgm").exists()
    assert read_png(tmp_path / "b.png").shape == (load_map(png).height, load_map(png).width)
    a, b = load_map(pgm), load_map(png)
    assert np.array_equal(a.data, b.data) and a.origin == b.origin  # the same cells
    assert (tmp_path / "b.png").stat().st_size * 5 < (tmp_path / "a.pgm").stat().st_size
    rc, _, stderr = run(["map", "build", INTEL, "--out", png, "--image", "jpg"], capsys)
    assert rc == 2 and "invalid choice" in stderr


def test_build_with_slam_writes_trajectory_and_recording(tmp_path, capsys):
    out, traj, rrd = tmp_path / "m.yaml", tmp_path / "t.txt", tmp_path / "b.rrd"
    rc, stdout, stderr = run(["map", "build", INTEL, "--out", out, "--noisy-odometry", "1",
                              "--limit", "60", "--trajectory", traj, "--rrd", rrd], capsys)
    assert rc == 0, stderr
    assert "slam: scan 60/60" in stderr
    assert "relative pose error of the slam poses" in stdout
    t, p = read_trajectory(traj)
    log = read_log(INTEL)
    assert len(p) == 60
    np.testing.assert_allclose(t, log.stamps[:60])
    rows = Counter()
    for chunk in RrdReader(rrd).stream().to_chunks():
        rows[chunk.entity_path.lstrip("/")] += chunk.to_record_batch().num_rows
    assert rows["world/scan"] == 60 and rows["world/robot"] == 60
    for entity in ("world/map", "world/trajectory/slam", "world/trajectory/truth",
                   "world/trajectory/odometry", "summary"):
        assert rows[entity] == 1, entity


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--resolution", "0"], "--resolution: must be in [0.001, 10]"),
        (["--limit", "1"], "--limit must be at least 2"),
    ],
)
def test_build_bad_arguments(tmp_path, capsys, args, message):
    rc, _, err = run(["map", "build", INTEL, "--out", tmp_path / "m.yaml", *args], capsys)
    assert rc == 2
    assert message in err


def test_build_bad_recordings(tmp_path, capsys):
    rc, _, err = run(["map", "build", tmp_path / "none.log", "--out", tmp_path / "m.yaml"],
                     capsys)
    assert rc == 2 and "none.log: no such file" in err
    cut = tmp_path / "cut.log.gz"
    cut.write_bytes(INTEL.read_bytes()[:20000])
    rc, _, err = run(["map", "build", cut, "--out", tmp_path / "m.yaml"], capsys)
    assert rc == 2 and "cut.log.gz: line" in err and "truncated" in err
    rc, _, err = run(["map", "build", INTEL, "--out", tmp_path / "no" / "m.yaml"], capsys)
    assert rc == 2 and "does not exist" in err


# --------------------------------------------------------------------------- clean


def test_clean_removes_specks_and_erases(tmp_path, capsys):
    data = np.full((60, 80), FREE, dtype=np.int8)
    data[0, :] = OCCUPIED
    data[30, 40] = OCCUPIED
    data[10:12, 10:12] = OCCUPIED
    data[50:55, 60:70] = UNKNOWN
    save_map(OccupancyGrid(data, 0.1, (-2.0, -1.0, 0.0)), tmp_path / "m.yaml")
    polys = tmp_path / "erase.yaml"
    # The square covers cells 20..29 x 20..29: world x, y in [0, 1) from origin (-2, -1).
    polys.write_text("erase:\n  - [[0.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]]\n")
    data[20:30, 20:30] = OCCUPIED
    save_map(OccupancyGrid(data, 0.1, (-2.0, -1.0, 0.0)), tmp_path / "m.yaml")
    rc, stdout, err = run(["map", "clean", tmp_path / "m.yaml", "--out", tmp_path / "c.yaml",
                           "--min-speck", "5", "--erase", polys, "--json"], capsys)
    assert rc == 0, err
    report = json.loads(stdout)
    assert report["specks_removed"] == 2 and report["speck_cells"] == 5
    assert report["cells_erased"] == 100
    out = load_map(tmp_path / "c.yaml").data
    assert out[30, 40] == FREE and out[10, 10] == FREE
    assert (out[0, :] == OCCUPIED).all()
    assert (out[20:30, 20:30] == FREE).all()
    assert (out[50:55, 60:70] == UNKNOWN).all()
    assert load_map(tmp_path / "m.yaml").data[30, 40] == OCCUPIED  # --out: input kept
    # In place by default.
    rc, _, _ = run(["map", "clean", tmp_path / "m.yaml"], capsys)
    assert rc == 0 and load_map(tmp_path / "m.yaml").data[30, 40] == FREE
    polys.write_text("erase:\n  - [[0, 0], [1, 1]]\n")
    rc, _, err = run(["map", "clean", tmp_path / "m.yaml", "--erase", polys], capsys)
    assert rc == 2 and "polygon 0 (line 2): need at least 3 points" in err


# --------------------------------------------------------------------------- eval


def test_eval_trajectory_against_recording(tmp_path, capsys):
    log = read_log(INTEL)
    est = log.truth.copy()
    est[50:, 0] += 0.2  # one 0.2 m jump
    f = tmp_path / "est.txt"
    f.write_text("# t x y theta\n" + "\n".join(
        f"{t} {x} {y} {th}" for t, (x, y, th) in zip(log.stamps, est, strict=True)))
    rc, stdout, err = run(["map", "eval", f, INTEL, "--separations", "1", "10", "--json"],
                          capsys)
    assert rc == 0, err
    rep = json.loads(stdout)
    assert rep["pairing"] == "by index" and rep["poses"] == 150
    k1, k10 = rep["relative_error"]
    assert k1["pairs"] == 149 and k1["trans_max"] == pytest.approx(0.2, abs=1e-9)
    assert k10["trans_mean"] == pytest.approx(10 * 0.2 / 140, abs=1e-9)
    # A recording as the estimate: its odometry, here made noisy.
    rc, stdout, _ = run(["map", "eval", INTEL, INTEL, "--noisy-odometry", "3", "--by",
                         "distance", "--separations", "5"], capsys)
    assert rc == 0 and "noisy odometry (seed 3)" in stdout and "5 m" in stdout
    f.write_text("0 1 2 3\n1 2 3\n")
    rc, _, err = run(["map", "eval", f, INTEL], capsys)
    assert rc == 2 and "est.txt: line 2: expected 4 numbers" in err


# --------------------------------------------------------------------------- localise


def test_localise_on_the_map_of_the_corrected_poses(tmp_path, capsys):
    # freiburg-079 has scans every 0.1 m, as a robot records them: AMCL with the
    # reference robot's parameters tracks the noisy odometry to a few centimetres.
    m = tmp_path / "fr079.yaml"
    rc, _, err = run(["map", "build", FR079, "--out", m, "--poses", "truth"], capsys)
    assert rc == 0, err
    traj = tmp_path / "loc.txt"
    rc, stdout, err = run(["localise", "--map", m, "--log", FR079, "--noisy-odometry", "1",
                           "--trajectory", traj, "--json"], capsys)
    assert rc == 0, err
    rep = json.loads(stdout)
    assert rep["scans"] == 300 and len(rep["trajectory"]) == 300
    assert rep["converged_at_scan"] is not None and rep["converged_at_scan"] < 50
    after = rep["error_after_convergence"]
    assert after["trans_rms"] <= 0.1
    assert after["rot_rms"] <= np.radians(3.0)
    assert len(read_trajectory(traj)[1]) == 300
    # The same run, its odometry left alone and the start given by hand.
    log = read_log(FR079)
    x, y, th = log.truth[0]
    rc, stdout, _ = run(["localise", "--map", m, "--log", FR079, "--initial", x, y, th],
                        capsys)
    assert rc == 0 and "converged at scan" in stdout and "position RMS" in stdout


def test_localise_bad_input(tmp_path, capsys):
    rc, _, err = run(["localise", "--map", tmp_path / "none.yaml", "--log", FR079], capsys)
    assert rc == 2 and "none.yaml" in err
    save_map(OccupancyGrid(np.zeros((10, 10), np.int8), 0.1), tmp_path / "m.yaml")
    rc, _, err = run(["localise", "--map", tmp_path / "m.yaml", "--log", FR079,
                      "--converged-std", "0"], capsys)
    assert rc == 2 and "--converged-std" in err
