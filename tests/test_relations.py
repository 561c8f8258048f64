"""The SLAM benchmark's relations: reading them, matching by stamp, the metric, the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import navexec.executive.cli as cli
from navexec.hardware.logs import read_log
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import compose_arrays, inverse_arrays
from navexec.nav_stack.slam.relations import (
    Relations,
    match_stamps,
    read_relations,
    relation_errors,
    score_relations,
)

DATA = Path(__file__).parent / "data" / "freiburg"
RAW = DATA / "fr079-raw-first300.log.gz"
RELATIONS = DATA / "fr079-first300.relations"


@pytest.fixture(autouse=True)
def only_map(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.map_cmd",))


def run(args: list[object], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def exact_relations(stamps: np.ndarray, poses: np.ndarray, i: np.ndarray,
                    j: np.ndarray) -> Relations:
    motion = compose_arrays(inverse_arrays(poses[i]), poses[j])
    return Relations(stamps[i], stamps[j], motion)


def test_read_relations_and_bad_lines(tmp_path):
    rel = read_relations(RELATIONS)
    assert len(rel) == 64
    first = RELATIONS.read_text().split("\n", 1)[0].split()
    assert rel.t1[0] == float(first[0]) and rel.t2[0] == float(first[1])
    np.testing.assert_array_equal(rel.motion[0], [float(first[k]) for k in (2, 3, 7)])
    bad = tmp_path / "bad.relations"
    bad.write_text("# comment\n1 2 0 0 0 0 0 0\n1 2 0 0 0 0 0\n")
    with pytest.raises(InputError, match=r"bad.relations: line 3: expected 8 numbers"):
        read_relations(bad)
    bad.write_text("1 2 0 0 0 0 0 nan\n")
    with pytest.raises(InputError, match="line 1"):
        read_relations(bad)
    bad.write_text("# nothing\n")
    with pytest.raises(InputError, match="no relations"):
        read_relations(bad)


def test_stamps_match_exactly_not_to_the_nearest_pose():
    t = np.array([3.0, 1.0, 2.000001, 5.5])  # in any order
    assert match_stamps(t, [1.0, 2.000001, 5.5, 3.0]).tolist() == [1, 2, 3, 0]
    # One microsecond off is another scan (the files print microseconds).
    assert match_stamps(t, [2.000002, 2.0, 4.0]).tolist() == [-1, -1, -1]


def test_the_metric_is_zero_for_the_truth_and_sees_one_bad_turn():
    rng = np.random.default_rng(4)
    n = 50
    truth = np.cumsum(rng.normal(0, 0.2, (n, 3)), axis=0)
    t = 100.0 + 0.2 * np.arange(n)
    i = np.arange(0, n - 5)
    rel = exact_relations(t, truth, i, i + 5)
    score = score_relations(t, truth, rel)
    assert score.relations_used == score.relations_total == len(i)
    assert score.trans_max_m < 1e-9 and score.rot_max_deg < 1e-9
    # An estimate turned 2 degrees at pose 20: only the relations across it see it,
    # each by exactly 2 degrees of rotation.
    est = truth.copy()
    turn = np.array([0.0, 0.0, math.radians(2.0)])
    est[20:] = compose_arrays(compose_arrays(est[20], turn)[None, :],
                              compose_arrays(inverse_arrays(est[20:21]), est[20:]))
    trans, rot, used = relation_errors(t, est, rel)
    across = (i < 20) & (i + 5 >= 20)
    assert used.all()
    np.testing.assert_allclose(np.degrees(rot[across]), 2.0, atol=1e-9)
    assert rot[~across].max() < 1e-9 and trans[~across].max() < 1e-9
    score = score_relations(t, est, rel)
    assert score.rot_max_deg == pytest.approx(2.0)
    assert score.rot_mean_deg == pytest.approx(2.0 * across.sum() / len(i))
    assert score.rot_sq_mean_deg2 == pytest.approx(4.0 * across.sum() / len(i))
    # Relations naming scans the trajectory does not have are counted, not used.
    part = score_relations(t[:30], est[:30], rel)
    assert part.relations_total == len(i) and part.relations_used == 30 - 5


def test_eval_relations_from_a_log_and_from_its_trajectory_file(tmp_path, capsys):
    rc, stdout, err = run(["map", "eval", RAW, "--relations", RELATIONS, "--json"], capsys)
    assert rc == 0, err
    rep = json.loads(stdout)
    for key in ("relations_total", "relations_used", "trans_mean_m", "trans_std_m",
                "trans_max_m", "rot_mean_deg", "rot_std_deg", "rot_max_deg"):
        assert key in rep
    assert rep["relations_total"] == rep["relations_used"] == 64
    # The raw odometry over a minute of driving is off by centimetres a relation.
    assert 0.005 < rep["trans_mean_m"] < 0.2
    # A trajectory file of the same poses carries the log's ipc stamps: the same score.
    out = tmp_path / "odom.yaml"
    traj = tmp_path / "odom.txt"
    rc, _, err = run(["map", "build", RAW, "--out", out, "--poses", "odometry",
                      "--trajectory", traj], capsys)
    assert rc == 0, err
    assert ("raw log; odometry: the laser lines' odom_x odom_y odom_theta (the robot's) "
            "fields; true poses: none") in err
    lines = [x.split() for x in traj.read_text().splitlines() if not x.startswith("#")]
    log = read_log(RAW)
    assert len(lines) == 300 and all(len(x) == 5 for x in lines)
    np.testing.assert_allclose([float(x[0]) for x in lines], log.log_stamps, atol=1e-6)
    np.testing.assert_allclose([float(x[4]) for x in lines], log.extras["logger_stamps"],
                               atol=1e-6)
    rc, stdout, _ = run(["map", "eval", traj, "--relations", RELATIONS, "--json"], capsys)
    assert rc == 0
    again = json.loads(stdout)
    assert again["trans_mean_m"] == pytest.approx(rep["trans_mean_m"], abs=1e-6)
    assert again["rot_mean_deg"] == pytest.approx(rep["rot_mean_deg"], abs=1e-4)
    rc, stdout, _ = run(["map", "eval", traj, "--relations", RELATIONS], capsys)
    assert rc == 0 and "relations: 64 of 64 matched by stamp" in stdout
    assert "translational error" in stdout and "rotational error" in stdout


def test_eval_relations_refuses_what_cannot_be_scored(tmp_path, capsys):
    by_index = tmp_path / "index.txt"
    by_index.write_text("".join(f"{k} {0.1 * k} 0 0\n" for k in range(300)))
    rc, _, err = run(["map", "eval", by_index, "--relations", RELATIONS], capsys)
    assert rc == 2 and "none of its 64 relations" in err and "ipc" in err
    rc, _, err = run(["map", "eval", RAW, RAW, "--relations", RELATIONS], capsys)
    assert rc == 2 and "not both" in err
    rc, _, err = run(["map", "eval", RAW], capsys)
    assert rc == 2 and "--relations" in err
    # A raw log has no true poses to be the reference.
    rc, _, err = run(["map", "eval", RAW, RAW], capsys)
    assert rc == 2 and "raw CARMEN log" in err


def test_eval_of_a_corrected_log_against_itself_is_not_a_perfect_score(tmp_path, capsys):
    corrected = Path(__file__).parent / "data" / "radish" / "freiburg-079-corrected-first300.log.gz"
    rc, stdout, err = run(["map", "eval", corrected, corrected, "--json"], capsys)
    assert rc == 0, err
    rep = json.loads(stdout)
    assert "rebuilt from the ODOM lines" in rep["estimate_is"] and not rep["circular"]
    assert rep["relative_error"][0]["trans_mean"] > 0.01
    # Read as the fields (what was read before), it is circular, and says so.
    rc, stdout, err = run(["map", "eval", corrected, corrected, "--log-odometry", "fields",
                           "--json"], capsys)
    assert rc == 0 and json.loads(stdout)["circular"] and "measures nothing" in err
