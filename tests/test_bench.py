"""`navexec bench`: every entry the issues name exists; the JSON has the agreed keys."""

from __future__ import annotations

import json

import pytest

from navexec.executive import bench, cli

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
    monkeypatch.setattr(bench, "ENTRY_MODULES", ("navexec.executive.bench_people",))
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
    from navexec.executive import bench_slam

    monkeypatch.setattr(bench, "ENTRY_MODULES", ("navexec.executive.bench_slam",))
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


def test_each_entry_is_reported_as_it_ends_not_after_the_last(monkeypatch) -> None:
    seen: list[str] = []
    monkeypatch.setattr(bench, "_REGISTRY", {})
    monkeypatch.setattr(bench, "ENTRY_MODULES", ())

    def make(name: str):
        def setup():
            seen.append(f"setup {name}")
            return lambda: None
        return setup

    for name in ("a", "b"):
        bench.entry(name, quick_repeats=3, warmup=1)(make(name))
    results = bench.run(quick=True, progress=lambda r, i, n, wall: seen.append(
        f"done {r.name} {i}/{n} {wall >= 0}"))
    assert [r.name for r in results] == ["a", "b"]
    assert seen == ["setup a", "done a 1/2 True", "setup b", "done b 2/2 True"]


@pytest.mark.xdist_group("ads")
def test_bench_prints_progress_on_stderr_and_needs_no_fixed_ads_port(capsys) -> None:
    """link.cycle serves its PLC twin on a port the OS picks: it runs while another
    socket holds the ADS router's port 48898."""
    import contextlib
    import socket

    with contextlib.ExitStack() as stack:
        holder = stack.enter_context(socket.socket())
        try:
            holder.bind(("127.0.0.1", 48898))
            holder.listen(1)
        except OSError:  # already held by someone else: just as good
            pass
        rc = cli.main(["bench", "--quick", "--only", "link.cycle", "ld06.parse"])
    out, err = capsys.readouterr()
    assert rc == 0
    progress = [line for line in err.splitlines() if line.startswith("[")]
    assert [line.split()[:2] for line in progress] == [["[1/2]", "link.cycle"],
                                                       ["[2/2]", "ld06.parse"]]
    assert "link.cycle" in out and "ld06.parse" in out
