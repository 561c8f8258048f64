"""Tests of ``navexec map info``, run through executive.cli.main."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import navexec.executive.cli as cli

MAPS_DIR = Path(__file__).parent / "data" / "maps"
MAP_NAMES = ["depot", "smoothers_world", "tb3_sandbox", "warehouse"]


@pytest.fixture(autouse=True)
def only_map_command(monkeypatch: pytest.MonkeyPatch) -> None:
    """Build the CLI with the map command alone, so these tests do not depend on the
    other sub-command modules."""
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.map_cmd",))


def expected_info(name: str) -> dict:
    """Size and trinary counts straight from the YAML and the PGM bytes (8-bit P5 with
    full-line comments, as the test maps are)."""
    meta = yaml.safe_load((MAPS_DIR / f"{name}.yaml").read_text())
    blob = (MAPS_DIR / meta["image"]).read_bytes()
    lines = [line for line in blob.split(b"\n")[:4] if not line.startswith(b"#")]
    tokens = [t for line in lines for t in line.split()]
    w, h = int(tokens[1]), int(tokens[2])
    pixels = np.frombuffer(blob[-w * h :], dtype=np.uint8).astype(float)
    occ = (255.0 - pixels) / 255.0
    occupied = int((occ > meta["occupied_thresh"]).sum())
    free = int((occ < meta["free_thresh"]).sum())
    return {
        "width": w,
        "height": h,
        "resolution": meta["resolution"],
        "origin": [float(v) for v in meta["origin"]],
        "free": free,
        "occupied": occupied,
        "unknown": w * h - free - occupied,
    }


@pytest.mark.parametrize("name", MAP_NAMES)
def test_info_json_reports_counts(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    rc = cli.main(["map", "info", str(MAPS_DIR / f"{name}.yaml"), "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    info = json.loads(out)
    expected = expected_info(name)
    assert {k: info[k] for k in expected} == expected
    assert info["mode"] == "trinary"
    assert info["image"] == str(MAPS_DIR / f"{name}.pgm")
    assert info["other"] == 0


def test_info_human_output(capsys: pytest.CaptureFixture[str]) -> None:
    rc = cli.main(["map", "info", str(MAPS_DIR / "tb3_sandbox.yaml")])
    out = capsys.readouterr().out
    assert rc == 0
    lines = {line.split()[0]: line.split(None, 1)[1] for line in out.splitlines()}
    exp = expected_info("tb3_sandbox")
    assert lines["width"].startswith("384 cells") and lines["height"].startswith("384 cells")
    assert lines["resolution"] == "0.05 m/cell"
    assert lines["origin"] == "x -10 m, y -10 m, yaw 0 rad"
    for key in ("free", "occupied", "unknown"):
        assert int(lines[key].split()[0]) == exp[key]
    # Names padded to one width, so the values line up.
    for line in out.splitlines():
        name = line.split()[0]
        assert line.startswith(f"{name:<11} "), line


def test_broken_map_exits_2_with_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "m.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes(3))
    path = tmp_path / "m.yaml"
    path.write_text(
        "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    rc = cli.main(["map", "info", str(path), "--json"])
    captured = capsys.readouterr()
    assert rc == 2
    assert captured.out == ""
    assert str(tmp_path / "m.pgm") in captured.err
    assert "truncated pixel data: expected 16 bytes" in captured.err


def test_bad_yaml_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "m.yaml"
    path.write_text("image: nowhere.pgm\nresolution: -1\n")
    assert cli.main(["map", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "resolution" in err and "nowhere.pgm" in err


def test_missing_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["map", "info", str(tmp_path / "absent.yaml")]) == 2
    assert "map file not found" in capsys.readouterr().err


def test_map_without_subcommand_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["map"]) == 2
    assert "info" in capsys.readouterr().err


def test_info_requires_a_map_argument(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["map", "info"]) == 2
    assert "MAP.yaml" in capsys.readouterr().err
