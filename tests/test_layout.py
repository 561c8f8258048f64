"""The architecture holds: dependencies point down and the code is ruff clean.

executive → behaviours → hardware → nav_stack. nav_stack imports only numpy,
scipy, OpenCV, PyYAML and the standard library, so each of its modules can be used
on its own.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAYERS = ["nav_stack", "hardware", "behaviours", "executive"]
NAV_STACK_THIRD_PARTY = {"numpy", "scipy", "cv2", "yaml", "numba"}


def _top(module: str) -> str:
    """The layer or package a module belongs to: ``navexec.nav_stack.maps`` is in
    ``nav_stack`` (the installed package's subpackages are the layers), ``numpy.linalg``
    in ``numpy``."""
    parts = module.split(".")
    return parts[1] if parts[0] == "navexec" and len(parts) > 1 else parts[0]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(_top(a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "navexec":  # from navexec import missions
                names.update(a.name for a in node.names)
            else:
                names.add(_top(node.module))
    return names


def test_the_layers_are_imported_through_the_navexec_package():
    """Every import of the project's own code names it as ``navexec.…``: a bare
    ``import nav_stack`` works only from a checkout, never from an installed wheel."""
    own = {*LAYERS, "missions"}
    bad = []
    for path in sorted(ROOT.glob("*/**/*.py")):
        if path.parts[len(ROOT.parts)] in (".venv", "navexec") or "__pycache__" in path.parts:
            continue
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                    [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0
                    and node.module else [])
            bad += [f"{path.relative_to(ROOT)}:{node.lineno} imports {m}"
                    for m in mods if m.split(".")[0] in own]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("layer", LAYERS)
def test_dependencies_point_down(layer):
    allowed_own = set(LAYERS[: LAYERS.index(layer) + 1]) | {"missions"}
    forbidden = set(LAYERS) - allowed_own
    bad = []
    for path in sorted((ROOT / layer).rglob("*.py")):
        wrong = _imports(path) & forbidden
        if wrong:
            bad.append(f"{path.relative_to(ROOT)} imports {sorted(wrong)}")
    assert not bad, "\n".join(bad)


def test_nav_stack_imports_only_numeric_libraries():
    stdlib = set(sys.stdlib_module_names)
    bad = []
    for path in sorted((ROOT / "nav_stack").rglob("*.py")):
        extra = _imports(path) - stdlib - NAV_STACK_THIRD_PARTY - {"nav_stack", "__future__"}
        if extra:
            bad.append(f"{path.relative_to(ROOT)} imports {sorted(extra)}")
    assert not bad, "\n".join(bad)


def test_ruff_is_clean():
    ruff = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    if not Path(ruff).exists():
        pytest.fail("ruff is not installed: install the 'test' extra")
    res = subprocess.run([ruff, "check", str(ROOT)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
