"""The localiser knows when it is lost: the scan's fit, the nearby-pose test, recovery."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import navexec.executive.cli as cli
from navexec.hardware.logs import read_log
from navexec.nav_stack.amcl.filter import AmclFilter, AmclParams
from navexec.nav_stack.amcl.fit import FitJudge, FitParams, scan_fit
from navexec.nav_stack.errors import ConfigError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import load_map

FR079 = Path(__file__).parent / "data" / "radish" / "freiburg-079-corrected-first300.log.gz"


@pytest.fixture(autouse=True)
def only_these_commands(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.map_cmd",
                                                 "navexec.executive.commands.localise_cmd"))


def run(args: list[object], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module")
def fr079_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The map of the excerpt's corrected poses."""
    from navexec.executive.commands.map_cmd import build_map_from_log
    from navexec.nav_stack.maps import save_map

    out = tmp_path_factory.mktemp("map") / "fr079.yaml"
    built = build_map_from_log(read_log(FR079), "truth")
    save_map(built["grid"], out, "fr079.pgm")
    return out


def test_fit_params_are_checked():
    with pytest.raises(ConfigError, match="lost_below"):
        FitParams(lost_below=0.9, found_above=0.8)
    with pytest.raises(ConfigError, match="unknown keys"):
        FitParams.from_section({"beam": 10})
    assert FitParams.from_section({"beams": 60}).beams == 60


def test_the_fit_tells_a_wrong_pose_from_a_changed_room(fr079_map):
    log = read_log(FR079)
    grid = load_map(fr079_map)
    params = AmclParams(laser_sigma_hit=0.045)
    field = AmclFilter(grid, params, log.mount, 0).field
    fit = FitParams()
    scan, truth = log.scans[100], Pose2D(*log.truth[100])
    right = scan_fit(field, 0.045, scan, log.mount, truth, fit)
    wrong = scan_fit(field, 0.045, scan, log.mount, Pose2D(truth.x + 0.4, truth.y - 0.3,
                                                          truth.theta + 0.15), fit)
    assert right > 0.9 and wrong < 0.5
    judge = FitJudge(grid, field, 0.045, log.mount, fit)
    # From a wrong pose: a pose nearby explains far more of the scan; three such scans
    # in a row and the localiser is lost.
    off = Pose2D(0.3, -0.25, 0.1)
    states = [judge.judge(log.scans[k], Pose2D(*log.truth[k]).compose(off)) for k in
              range(100, 103)]
    assert states == ["tracking", "tracking", "lost"] and judge.lost_count == 1
    assert judge.better is not None
    assert judge.better.distance_to(Pose2D(*log.truth[102])) < 0.1
    # Ten well-fitting scans and it is tracking again.
    states = [judge.judge(log.scans[k], Pose2D(*log.truth[k])) for k in range(103, 113)]
    assert states[-2:] == ["lost", "tracking"]
    # Half the beams blocked by something the map lacks (a crowd right in front): the
    # fit is poor from the right pose too, no pose nearby does better: not lost.
    crowd = log.scans[120]
    blocked = crowd.ranges.copy()
    blocked[: len(blocked) * 9 // 10] = 0.6
    from dataclasses import replace

    crowd = replace(crowd, ranges=blocked)
    judge = FitJudge(grid, field, 0.045, log.mount, fit)
    pose = Pose2D(*log.truth[120])
    assert scan_fit(field, 0.045, crowd, log.mount, pose, fit) < 0.5
    assert [judge.judge(crowd, pose) for _ in range(5)] == ["tracking"] * 5
    assert judge.better is None


def reference_file(tmp_path: Path) -> Path:
    """A trajectory file of the excerpt's corrected poses, stamped as the log."""
    log = read_log(FR079)
    traj = tmp_path / "truth.txt"
    from navexec.nav_stack.slam.trajectory import write_trajectory

    write_trajectory(traj, log.log_stamps, log.truth)
    return traj


def test_localise_tracks_says_lost_or_recovers(tmp_path, fr079_map, capsys, monkeypatch):
    import navexec.executive.commands.localise_cmd as loc
    from navexec.nav_stack.geometry import compose_arrays, inverse_arrays

    traj = reference_file(tmp_path)
    rc, out, err = run(["localise", "--map", fr079_map, "--log", FR079, "--reference", traj,
                        "--json"], capsys)
    assert rc == 0, err
    rep = json.loads(out)
    assert rep["status"] == "converged" and not rep["lost"] and rep["lost_spells"] == []
    assert rep["error_all"]["trans_rms"] < 0.1
    assert "300 of 300 scans matched" in rep["errors_against"]
    # Wheels that slip: from scan 150 the odometry says the robot is 0.6 m to its left.
    real = loc.replay

    def slipping(grid, log, params, odom, *a, **kw):
        o = odom.copy()
        jump = compose_arrays(o[150], np.array([0.0, 0.6, 0.0]))
        o[150:] = compose_arrays(compose_arrays(jump[None], inverse_arrays(o[150:151])),
                                 o[150:])
        return real(grid, log, params, o, *a, **kw)

    monkeypatch.setattr(loc, "replay", slipping)
    rc, out, _ = run(["localise", "--map", fr079_map, "--log", FR079, "--reference", traj,
                      "--no-recover"], capsys)
    assert rc == 1
    assert "lost: scans 15" in out and "did not fit the map" in out
    rc, out, _ = run(["localise", "--map", fr079_map, "--log", FR079, "--reference", traj,
                      "--no-recover", "--json"], capsys)
    rep = json.loads(out)
    assert rep["status"] == "lost" and rep["lost_spells"][0]["first_scan"] >= 150
    # Never called tracking while far off.
    assert rep["error_while_tracking"]["trans_max"] < 0.3
    # With recovery (the default) the better-fitting pose nearby takes over.
    rc, out, _ = run(["localise", "--map", fr079_map, "--log", FR079, "--reference", traj,
                      "--json"], capsys)
    rep = json.loads(out)
    assert rc == 0 and rep["status"] == "converged" and rep["recoveries"] >= 1
    assert rep["error_all"]["trans_rms"] < 0.15


def test_worse_odometry_tracks_or_says_lost_never_far_off_while_tracking(
        tmp_path, fr079_map, capsys):
    traj = reference_file(tmp_path)
    for seed in (1, 2):
        rc, out, err = run(["localise", "--map", fr079_map, "--log", FR079, "--reference",
                            traj, "--worse-odometry", seed, "--json"], capsys)
        rep = json.loads(out)
        assert rep["worse_odometry_seed"] == seed
        assert (rc, rep["status"]) in ((0, "converged"), (1, "lost")), err
        tracking = rep["error_while_tracking"]
        assert tracking["scans"] > 0 and tracking["trans_max"] < 0.5
    rc, _, err = run(["localise", "--map", fr079_map, "--log", FR079, "--reference", traj,
                      "--worse-odometry", 1, "--noisy-odometry", 1], capsys)
    assert rc == 2 and "not both" in err
