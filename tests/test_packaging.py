"""One installed package: the wheel puts ``navexec`` and nothing else at the top of
site-packages, holds the shipped data and the console's page, and an installed navexec
runs from a folder that has a ``missions/`` of its own (which must not shadow it)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAYERS = ("executive", "behaviours", "nav_stack", "hardware", "missions")


def test_pyproject_lists_every_package_of_the_checkout():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = {"navexec"} | {
        "navexec." + ".".join(init.parent.relative_to(ROOT).parts)
        for layer in LAYERS for init in (ROOT / layer).rglob("__init__.py")
        if "__pycache__" not in init.parts}
    assert listed == found


@pytest.mark.slow
def test_the_wheel_installs_one_package_that_runs_anywhere(tmp_path):
    src, dist = tmp_path / "src", tmp_path / "dist"  # a copy: the build writes build/
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "__pycache__", "build", "dist", "*.egg-info", ".*_cache",
        ".hypothesis", "tests"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(dist), str(src)], check=True, timeout=600)
    (wheel,) = dist.glob("navexec-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"navexec", wheel.name.split("-py3")[0]
                                                  + ".dist-info"}
    for data in ("navexec/missions/reference.yaml", "navexec/missions/worlds/lab/lab_map.pgm",
                 "navexec/missions/robots/turtlebot3_burger.yaml",
                 "navexec/executive/console/static/index.html",
                 "navexec/executive/cli.py", "navexec/nav_stack/planner/search.py"):
        assert data in names, data
    assert not any(n.startswith("navexec/tests/") or "/__pycache__/" in n for n in names)

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                                "['purelib'])"], capture_output=True, text=True,
                               check=True).stdout.strip())
    # the dependencies come from this environment: a path entry, so its own .pth files
    # (this checkout's editable install among them) are not read
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                    "--no-deps", str(wheel)], check=True, timeout=600)
    assert (site / "navexec" / "__init__.py").is_file()
    assert not any((site / layer).exists() for layer in LAYERS)

    work = tmp_path / "work"
    (work / "missions").mkdir(parents=True)  # a user's own folder of that name
    (work / "missions" / "__init__.py").write_text("raise ImportError('the wrong missions')\n")
    run = subprocess.run([str(venv / "bin" / "navexec"), "run", "--max-sim-time", "5",
                          "--quiet"], cwd=work, capture_output=True, text=True, timeout=900)
    assert "Traceback" not in run.stderr, run.stderr[-2000:]
    assert run.returncode in (0, 1), run.stderr[-2000:]
    assert "mission reference-qr-tour: FAILED (mission time limit of 5 s reached)" in run.stdout
    where = subprocess.run([str(py), "-c", "import navexec.missions as m; print(m.ROOT)"],
                           cwd=work, capture_output=True, text=True, check=True).stdout.strip()
    assert Path(where) == site / "navexec" / "missions"
