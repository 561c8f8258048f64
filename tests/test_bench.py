"""`navexec bench`: every entry the issues name exists; the JSON has the agreed keys."""

from __future__ import annotations

import json

import pytest

from executive import bench, cli

REQUIRED = ("link.cycle", "ld06.parse", "sim.raycast", "qr.detect", "costmap.local_update",
            "costmap.inflate_warehouse", "plan.warehouse", "dwa.heavy", "amcl.5000x30",
            "amcl.500x30", "tick.full", "sim.rtf", "slam.scan_match", "slam.optimise",
            "approach.passage")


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
