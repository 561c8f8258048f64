"""Tests of ``navexec plan``, run through executive.cli.main."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import navexec.executive.cli as cli
from navexec.nav_stack.maps import load_map

MAPS = Path(__file__).parent / "data" / "maps"
DEPOT = str(MAPS / "depot.yaml")
KEYS = {"found", "length_m", "cost", "expansions", "time_ms", "path"}


@pytest.fixture(autouse=True)
def only_plan_command(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.plan_cmd",))


def plan(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        code = cli.main(["plan", *args])
    except SystemExit as exc:  # argparse's own errors
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_plan(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = plan(capsys, "--map", DEPOT, "--start", "17.125", "0.875", "0",
                          "--goal", "14.225", "4.375", "1.0", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == KEYS
    assert doc["found"] is True
    path = np.array(doc["path"])
    assert path.shape[1] == 3 and len(path) >= 2
    np.testing.assert_allclose(path[0, :2], [17.125, 0.875])
    np.testing.assert_allclose(path[-1], [14.225, 4.375, 1.0])
    steps = np.hypot(*np.diff(path[:, :2], axis=0).T)
    assert doc["length_m"] == pytest.approx(steps.sum())
    assert steps.max() < 0.1  # neighbouring cells at 0.05 m
    assert doc["cost"] > 55 * doc["length_m"] / 0.05 * 0.99  # at least the neutral cost
    assert doc["expansions"] > 0 and doc["time_ms"] > 0


def test_astar_same_cost_and_params_files(capsys, tmp_path: Path) -> None:
    args = ["--map", DEPOT, "--start", "14.525", "1.325", "0", "--goal", "24.725", "7.225",
            "0", "--json", "--footprint", "off"]
    d = json.loads(plan(capsys, *args, "--planner", "dijkstra")[1])
    a = json.loads(plan(capsys, *args, "--planner", "astar")[1])
    assert a["cost"] == pytest.approx(d["cost"], rel=1e-6)
    params = tmp_path / "gp.yaml"
    params.write_text("GlobalPlanner:\n  neutral_cost: 150\n  cost_factor: 3.0\n")
    far = json.loads(plan(capsys, *args, "--params", str(params))[1])
    assert far["cost"] != pytest.approx(d["cost"])


def test_no_path_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    grid = load_map(DEPOT)
    rows, cols = np.nonzero(grid.data == 100)
    x, y = grid.cell_to_world([cols[len(cols) // 2], rows[len(rows) // 2]])
    code, out, err = plan(capsys, "--map", DEPOT, "--start", "17.125", "0.875", "0",
                          "--goal", f"{x}", f"{y}", "0", "--json")
    assert code == 1
    doc = json.loads(out)
    assert set(doc) == KEYS and doc["found"] is False and doc["path"] == []
    assert doc["cost"] is None
    assert "blocked cell" in err
    code, out, _ = plan(capsys, "--map", DEPOT, "--start", "17.125", "0.875", "0",
                        "--goal", f"{x}", f"{y}", "0")
    assert code == 1 and out.startswith("no path:")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--map", DEPOT, "--start", "1", "x", "0", "--goal", "2", "2", "0"], "--start Y"),
        (["--map", DEPOT, "--start", "1", "1", "0", "--goal", "2", "nan", "0"], "finite"),
        (["--map", DEPOT, "--start", "1", "1", "0", "--goal", "250", "2", "0"], "off the map"),
        (["--map", str(MAPS / "missing.yaml"), "--start", "1", "1", "0", "--goal", "2", "2",
          "0"], "not found"),
        (["--map", DEPOT, "--start", "1", "1", "0", "--goal", "2", "2", "0",
          "--planner", "bfs"], "invalid choice"),
    ],
)
def test_bad_input_exits_2(capsys, args: list[str], message: str) -> None:
    code, _, err = plan(capsys, *args)
    assert code == 2
    assert message in err


def test_bad_params_file_exits_2(capsys, tmp_path: Path) -> None:
    params = tmp_path / "gp.yaml"
    params.write_text("GlobalPlanner:\n  orientation_mode: 9\n")
    code, _, err = plan(capsys, "--map", DEPOT, "--start", "1", "1", "0", "--goal", "2", "2",
                        "0", "--params", str(params))
    assert code == 2
    assert "orientation_mode" in err
