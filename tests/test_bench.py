"""`navexec bench`: every entry the issues name exists; the JSON has the agreed keys."""

from __future__ import annotations

import json

import pytest

from executive import bench, cli

REQUIRED = ("link.cycle", "ld06.parse", "sim.raycast", "qr.detect", "costmap.local_update",
            "costmap.inflate_warehouse", "plan.warehouse", "dwa.heavy", "amcl.5000x30",
            "amcl.500x30", "tick.full", "sim.rtf", "slam.scan_match", "slam.optimise",
            "slam.fr079", "approach.passage")


def test_every_named_entry_is_registered() -> None:
    missing = [n for n in REQUIRED if n not in bench.registry()]
    assert not missing, missing


@pytest.mark.slow
def test_tick_full_times_the_tree_only_and_reports_json(tmp_path, capsys) -> None:
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--quick", "--only", "tick.full", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    (row,) = [r for r in doc["entries"] if r["name"] == "tick.full"]
    assert row["runs"] == 40 and 0.0 < row["median_ms"] <= row["p99_ms"] <= row["max_ms"]
    assert "tick.full" in capsys.readouterr().out


def test_the_passage_tick_entry_runs_on_its_corridor(capsys) -> None:
    """approach.passage: its scene is valid (both walls seen) and it reports a time."""
    assert cli.main(["bench", "--quick", "--only", "approach.passage"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines()
                if x.startswith("approach.passage"))
    assert float(line.split()[1]) > 0.0


def test_the_manoeuvre_entries_find_their_way_out_or_exhaust_the_budget(capsys) -> None:
    """manoeuvre.corridor: a pinch it can leave; manoeuvre.dead_end: one it cannot,
    searched to its max_nodes (each raises otherwise); both report a time."""
    assert cli.main(["bench", "--quick", "--only", "manoeuvre.corridor",
                     "manoeuvre.dead_end"]) == 0
    out = capsys.readouterr().out.splitlines()
    for name in ("manoeuvre.corridor", "manoeuvre.dead_end"):
        line = next(x for x in out if x.startswith(name))
        assert float(line.split()[1]) > 0.0


def test_the_people_entries_time_a_scene_with_walkers(monkeypatch) -> None:
    """people.track tracks walkers that move; monitor.people's command is slowed by the
    people rule (not by a stop): each entry times the work its name says."""
    monkeypatch.setattr(bench, "ENTRY_MODULES", ("executive.bench_people",))
    reg = bench.registry()
    track = reg["people.track"].setup()
    for _ in range(30):  # 3 s of scans: the tracks span their 2 s
        out = track()
    assert out["tracks"] >= 2 and out["unmapped_points"] > 20
    monitor = reg["monitor.people"].setup()()
    assert monitor["action"] == "people" and 0.0 < monitor["v"] < 0.3
    row = bench.run_entry(reg["people.track"], quick=True).as_dict()
    assert 0.0 < row["median_ms"] <= row["p99_ms"]


def test_the_fr079_entry_runs_the_slam_on_the_shipped_excerpt(monkeypatch, tmp_path) -> None:
    """slam.fr079 --quick: the SLAM over the shipped first 500 scans (no shared data
    needed), timed in CPU, scored on the excerpt's relations; without --quick and
    without the shared archive it falls back to the same excerpt."""
    from executive import bench_slam

    monkeypatch.setattr(bench, "ENTRY_MODULES", ("executive.bench_slam",))
    row = bench.run_entry(bench.registry()["slam.fr079"], quick=True).as_dict()
    assert row["log"] == "fr079-raw-first500.log.gz" and row["scans"] == 500
    assert row["cpu_median_ms"] > 0.0 and row["median_ms"] > 0.0
    assert row["value"] == pytest.approx(row["log_seconds"] / (row["cpu_median_ms"] / 1e3),
                                         rel=1e-3)
    assert row["relations_used"] == 107 and row["matches_failed"] == 0
    assert row["trans_mean_m"] < 0.05 and row["rot_mean_deg"] < 0.5
    monkeypatch.setattr(bench_slam, "FR079_ARCHIVES", (str(tmp_path / "missing.tar.xz"),))
    monkeypatch.delenv("NAVEXEC_FR079_LOG", raising=False)
    assert bench_slam._fr079_whole(str(tmp_path)) is None
