"""The zoo of real buildings (missions/worlds/zoo): worlds on maps built from public
lidar logs, each with a QR tour.

Every shipped world loads (world, map, mission), its tour is one component of the
reference robot's configuration space, its codes parse and chain the tour back to the
start, its files are small, and they are in the installed package. One world is made
again with the exact command its README records and must come out byte for byte.
"""

from __future__ import annotations

import fnmatch
import itertools
import re
import shlex
import tomllib
from pathlib import Path

import numpy as np
import pytest

from navexec import missions
from navexec.executive.mission import load_mission, use_problems
from navexec.hardware.sim import worldgen
from navexec.hardware.sim.world import load_world
from navexec.nav_stack.maps import load_map, read_map_yaml, read_png
from navexec.nav_stack.qr import QrGoal, QrInitialPose, parse_qr_text

ZOO = missions.path("worlds", "zoo")
NAMES = ("aces", "fhw", "csail", "freiburg-079", "freiburg-101")
FOOTPRINT = worldgen.reference_footprint()
#: The most bytes a shipped map image may have (a PGM of one of these is 1-2 MB).
MAX_IMAGE_BYTES = 200_000
#: The world re-made from its recorded command (the quickest to make, a few seconds).
REMADE = "freiburg-079"
REPO = Path(__file__).resolve().parent.parent


def files(name: str) -> dict[str, Path]:
    """The four files of a zoo world."""
    d = ZOO / name
    return {"image": d / f"{name}_map.png", "map": d / f"{name}_map.yaml",
            "world": d / f"{name}.yaml", "mission": d / f"{name}_mission.yaml"}


def readme_commands(name: str) -> list[list[str]]:
    """The ``navexec`` commands the README records for a world, as argument lists."""
    text = (ZOO / "README.md").read_text(encoding="utf-8")
    section = text.split(f"### {name}\n", 1)[1].split("\n### ", 1)[0]
    blocks = re.findall(r"```sh\n(.*?)```", section, flags=re.S)
    assert blocks, f"README: no commands for {name}"
    lines = " ".join(blocks[0].replace("\\\n", " ").splitlines())
    return [shlex.split(c) for c in lines.split("&&") if c.strip()]


@pytest.mark.parametrize("name", NAMES)
def test_world_map_and_mission_load(name):
    f = files(name)
    for p in f.values():
        assert p.is_file(), p
    meta = read_map_yaml(f["map"])
    assert meta.image == f["image"] and meta.image_sha256 is not None
    grid = load_map(f["map"])
    assert grid.resolution == pytest.approx(0.05) and grid.mode == "trinary"
    assert read_png(f["image"]).shape == grid.data.shape  # 8-bit grayscale
    world = load_world(f["world"])
    assert np.array_equal(world.grid.data, grid.data)
    mission = load_mission(f["mission"])
    assert mission.world == f["world"].resolve()
    assert use_problems(mission, world.grid) == []
    assert [s.kind for s in mission.steps] == ["localise_qr", "qr_tour"]
    assert 1 <= len(world.people) <= 2 and world.obstacles


@pytest.mark.parametrize("name", NAMES)
def test_tour_is_connected_and_its_codes_chain(name):
    world = load_world(files(name)["world"])
    poses = [c.pose for c in world.codes]
    assert 4 <= len(poses) <= 5  # the start and 3-4 goals
    assert worldgen.poses_connected(world, poses, FOOTPRINT)
    for p in poses:
        assert not world.collides(FOOTPRINT, p, margin=0.05)
    first = parse_qr_text(world.codes[0].text)
    assert isinstance(first, QrInitialPose) and first.pose == poses[0]
    for code, target in zip(world.codes[1:], [*poses[2:], poses[0]], strict=True):
        goal = parse_qr_text(code.text)
        assert isinstance(goal, QrGoal) and goal.frame == "map" and goal.pose == target
    shown = parse_qr_text(world.shown_codes[0])
    assert isinstance(shown, QrGoal) and shown.pose == poses[1]
    make = readme_commands(name)[1]
    min_leg = float(make[make.index("--min-leg") + 1])
    for a, b in itertools.pairwise([*poses, poses[0]]):
        assert np.hypot(b.x - a.x, b.y - a.y) >= min_leg - 1e-9


@pytest.mark.parametrize("name", NAMES)
def test_shipped_files_are_small(name):
    f = files(name)
    assert f["image"].stat().st_size < MAX_IMAGE_BYTES
    for key in ("map", "world", "mission"):
        assert f[key].stat().st_size < 10_000, f[key]


def test_zoo_files_are_package_data():
    """Every shipped file matches a package-data glob of ``navexec.missions``
    (pyproject.toml)."""
    conf = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    globs = conf["tool"]["setuptools"]["package-data"]["navexec.missions"]
    for name in NAMES:
        for p in files(name).values():
            rel = p.relative_to(missions.ROOT).as_posix()
            assert any(fnmatch.fnmatch(rel, g) or fnmatch.fnmatch(p.name, g.split("/")[-1])
                       for g in globs), rel


@pytest.mark.parametrize("name", NAMES)
def test_readme_records_the_commands(name):
    build, make = readme_commands(name)
    assert build[:3] == ["navexec", "map", "build"]
    assert build[3] == f"/work/shared/datasets/radish/{name}-corrected.log.gz"
    for flag, value in (("--poses", "truth"), ("--resolution", "0.05"), ("--image", "png")):
        assert build[build.index(flag) + 1] == value
    assert make[:3] == ["navexec", "world", "from-map"]
    assert make[make.index("--out") + 1] == f"missions/worlds/zoo/{name}"
    assert make[make.index("--name") + 1] == name
    # the world's header records the same choices
    header = " ".join(files(name)["world"].read_text(encoding="utf-8").splitlines()[:2])
    for flag in ("--seed", "--goals", "--people", "--min-leg", "--image"):
        assert f"{flag} {make[make.index(flag) + 1]}" in header


def test_a_world_is_made_again_byte_for_byte(tmp_path, monkeypatch):
    """``navexec world from-map`` as the README records it, on the map ``map build``
    made (the shipped copy, under the name it had), gives the shipped bytes."""
    import navexec.executive.cli as cli

    f = files(REMADE)
    build, make = readme_commands(REMADE)
    built = Path(build[build.index("--out") + 1])
    # the built map as map build left it: its image beside it under the YAML's name
    src = tmp_path / built.name
    (tmp_path / f"{src.stem}.png").write_bytes(f["image"].read_bytes())
    text = f["map"].read_text(encoding="utf-8")
    src.write_text(text.replace(f["image"].name, f"{src.stem}.png"), encoding="utf-8")
    out = tmp_path / "out"
    args = [str(src) if a == str(built) else a for a in make[1:]]
    args[args.index("--out") + 1] = str(out)
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.world_cmd",))
    assert cli.main(args) == 0
    for key, p in f.items():
        assert (out / p.name).read_bytes() == p.read_bytes(), key
