"""``navexec tune``: the space file, the parameter file it writes, the objective's
order, and a tiny search end to end (its file loads as ``run --params`` takes it)."""

from __future__ import annotations

import json

import pytest

from navexec import missions
from navexec.executive import cli
from navexec.executive.tune import Score, draw_seeds, params_text, parse_space, score
from navexec.nav_stack.config import load_config
from navexec.nav_stack.errors import InputError

pytest.importorskip("optuna")


def test_a_space_names_each_parameter_with_its_range_or_choices():
    space = parse_space({"params": {
        "DWAPlannerROS.path_distance_bias": {"low": 8, "high": 64},
        "DWAPlannerROS.occdist_scale": {"low": 0.002, "high": 0.05, "log": True},
        "DWAPlannerROS.vx_samples": {"choices": [6, 8, 10]},
    }})
    by = {p.name: p for p in space}
    assert by["DWAPlannerROS.path_distance_bias"].integer
    assert by["DWAPlannerROS.occdist_scale"].log and not by["DWAPlannerROS.occdist_scale"].integer
    assert by["DWAPlannerROS.vx_samples"].choices == (6, 8, 10)


@pytest.mark.parametrize(("params", "says"), [
    ({}, "needs 'params:'"),
    ({"path_distance_bias": {"low": 1, "high": 2}}, "Namespace.name"),
    ({"A.b": {"low": 2, "high": 1}}, "low < high"),
    ({"A.b": {"low": 0, "high": 1, "log": True}}, "log range needs low > 0"),
    ({"A.b": {"choices": []}}, "non-empty list"),
    ({"A.b": {"lo": 1, "high": 2}}, "unknown keys"),
])
def test_a_bad_space_is_refused_naming_the_parameter(params, says):
    with pytest.raises(InputError, match=says):
        parse_space({"params": params} if params else {})


def test_the_parameter_file_loads_as_run_params_takes_it(tmp_path):
    f = tmp_path / "best.yaml"
    f.write_text(params_text({"DWAPlannerROS.path_distance_bias": 40.5,
                              "navexec.line_up.tight_margin": 0.1}, header="a header"))
    p = load_config([missions.path("robots", "reference.yaml"), f])
    assert p.nav.dwa["path_distance_bias"] == 40.5
    assert p.navexec.line_up["tight_margin"] == 0.1


def test_success_outweighs_time_and_collisions_are_counted():
    ok = [{"feasible": True, "success": True, "sim_time_s": 60.0, "collisions": 0}] * 4
    one_fails = [*ok[:3], {"feasible": True, "success": False, "sim_time_s": 10.0,
                           "collisions": 1}]
    a, b = score(ok), score(one_fails)
    assert a.success_rate == 1.0 and b.success_rate == 0.75 and b.collisions == 1
    assert a.objective < b.objective  # faster on average, but a run failed
    assert Score(1.0, 20.0, 0, 4, 4).objective < Score(1.0, 30.0, 0, 4, 4).objective


def test_seeds_are_drawn_distinct_and_reproducible_from_any_range():
    """The same search seed draws the same trial seeds; a range as wide as --tune-seeds
    allows (2^32 seeds) is sampled, not listed."""
    import random

    a = draw_seeds(random.Random(3), range(0, 100), 5)
    assert a == draw_seeds(random.Random(3), range(0, 100), 5) == sorted(set(a))
    wide = draw_seeds(random.Random(3), range(0, 2**32), 5)
    assert len(set(wide)) == 5 and all(0 <= s < 2**32 for s in wide)
    assert draw_seeds(random.Random(3), range(7, 9), 5) == [7, 8]


@pytest.mark.slow
def test_a_tiny_search_writes_a_loadable_file_and_its_report(tmp_path, capsys):
    space = tmp_path / "space.yaml"
    space.write_text("params:\n  DWAPlannerROS.path_distance_bias: {low: 16.0, high: 48.0}\n"
                     "  DWAPlannerROS.goal_distance_bias: {low: 12.0, high: 36.0}\n")
    out = tmp_path / "best.yaml"
    code = cli.main(["tune", "--space", str(space), "--suite", "depot_short/none",
                     "--trials", "2", "--seeds-per-trial", "1", "--tune-seeds", "0-9",
                     "--test-seeds", "1000", "--jobs", "2", "--out", str(out)])
    assert code in (0, 1)  # 1: the winner of two trials did not beat the reference
    p = load_config([missions.path("robots", "reference.yaml"), out])
    assert 16.0 <= p.nav.dwa["path_distance_bias"] <= 48.0
    report = json.loads((tmp_path / "best.report.json").read_text())
    assert len(report["trials"]) == 2 and report["winner_unseen"]["runs"] == 1
    assert all(0 <= t["seeds"][0] <= 9 for t in report["trials"])
    assert (tmp_path / "best.report.png").stat().st_size > 5000
    assert "| trial | success |" in (tmp_path / "best.report.md").read_text()
    assert "best parameters written to" in capsys.readouterr().out


def test_tune_refuses_test_seeds_it_tunes_on(tmp_path, capsys):
    space = tmp_path / "space.yaml"
    space.write_text("params:\n  DWAPlannerROS.path_distance_bias: {low: 16.0, high: 48.0}\n")
    assert cli.main(["tune", "--space", str(space), "--suite", "depot_short/none",
                     "--tune-seeds", "0-9", "--test-seeds", "5-12",
                     "--out", str(tmp_path / "b.yaml")]) == 2
    assert "seeds no trial sees" in capsys.readouterr().err
