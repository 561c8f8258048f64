"""Shipped missions, worlds and robot profiles (data files), and where to find them.

A file a user names (a mission's ``world:``, ``robot:`` or ``params:``, or ``--world``
and ``--robot`` on the command line) is looked for, in this order, relative to the
mission's folder (when there is one), relative to the working directory, relative to
this shipped folder (``worlds/lab/lab.yaml``), and last by the name of a shipped file
of its kind (``lab``, ``depot``, ``turtlebot3_burger``): :func:`resolve`.
:func:`catalogue` lists the shipped worlds, missions and profiles (``navexec worlds``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent

#: The kinds of shipped file and the folders they are in.
KINDS = ("world", "mission", "profile")

_TOP_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_-]*)\s*:(.*)$")


def path(*parts: str) -> Path:
    """Path of a shipped file, e.g. ``path("robots", "reference.yaml")``."""
    return ROOT.joinpath(*parts)


@dataclass(frozen=True)
class Shipped:
    """One shipped data file: its kind, the name it is found by, its path and what it is."""

    kind: str
    name: str
    path: Path
    description: str = ""
    own_name: str = ""  # the ``name:`` the file gives itself (a world: "depot")


def _top_keys(p: Path) -> dict[str, str]:
    """A YAML file's top-level keys with their inline values (a cheap scan, no parse)."""
    keys: dict[str, str] = {}
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return keys
    for line in text.splitlines():
        m = _TOP_KEY.match(line)
        if m:
            keys.setdefault(m.group(1), m.group(2).split("#", 1)[0].strip().strip("'\""))
    return keys


def _kind(p: Path, keys: dict[str, str]) -> str | None:
    """What a shipped YAML file is: a world, a mission, a profile, or None (a map)."""
    if p.parent == ROOT / "robots":
        return "profile"
    if "mission" in keys and "steps" in keys:
        return "mission"
    if "robot_start" in keys or ("map" in keys and "image" not in keys):
        return "world"
    return None


def catalogue() -> list[Shipped]:
    """Every shipped world, mission and profile, by kind then name."""
    out: list[Shipped] = []
    for p in sorted(ROOT.rglob("*.yaml")):
        if "__pycache__" in p.parts:
            continue
        keys = _top_keys(p)
        kind = _kind(p, keys)
        if kind is None:
            continue
        out.append(Shipped(kind, p.stem, p, keys.get("description", ""),
                           keys.get("name", "")))
    out.sort(key=lambda s: (KINDS.index(s.kind), s.name))
    return out


def names(kind: str) -> list[str]:
    """The names of the shipped files of ``kind``."""
    return [s.name for s in catalogue() if s.kind == kind]


def by_name(kind: str, name: str) -> Path | None:
    """The shipped file of ``kind`` called ``name`` (its file name without ``.yaml``,
    or, for a world, the ``name:`` it gives itself), or None."""
    stem = name[:-5] if name.endswith(".yaml") else name
    if not stem or "/" in stem or "\\" in stem:
        return None
    same_kind = [s for s in catalogue() if s.kind == kind]
    for s in same_kind:
        if s.name == stem:
            return s.path
    if kind == "world":  # the name a world gives itself (depot_world.yaml: "depot")
        for s in same_kind:
            if s.own_name == stem:
                return s.path
    return None


def _places(value: str | Path, base: Path | None) -> list[tuple[Path | None, Path]]:
    """(folder, candidate) pairs :func:`resolve` tries, in order (folder None: absolute)."""
    p = Path(value).expanduser()
    if p.is_absolute():
        return [(None, p)]
    out: list[tuple[Path | None, Path]] = []
    for folder in (base, Path.cwd(), ROOT):
        if folder is not None and all(c != folder / p for _, c in out):
            out.append((folder, folder / p))
    return out


def search_places(value: str | Path, base: Path | None = None) -> list[Path]:
    """Where :func:`resolve` looks for ``value``, in order."""
    return [c for _, c in _places(value, base)]


def resolve(value: str | Path, kind: str, base: Path | None = None) -> Path | None:
    """The file a user means by ``value``: relative to ``base`` (a mission's folder),
    then the working directory, then the shipped folder, then a shipped file of
    ``kind`` of that name (see the module docstring); None when there is none."""
    for folder, p in _places(value, base):
        try:
            if not p.exists():
                continue
        except (OSError, ValueError):  # a NUL byte, a name too long: not a file
            return None
        # a shipped file found by its path must be of the kind asked for
        # ("reference.yaml" is the reference mission; robots/reference.yaml the profile)
        if folder == ROOT and kind in KINDS and _kind(p.resolve(), _top_keys(p)) != kind:
            continue
        return p.resolve()
    return by_name(kind, str(value)) if kind in KINDS else None


def not_found(value: str | Path, kind: str, base: Path | None = None) -> str:
    """Why :func:`resolve` found nothing: the places tried and the shipped names."""
    places = ", ".join(str(p) for p in search_places(value, base))
    shipped = ", ".join(names(kind)) if kind in KINDS else ""
    by = f"; no shipped {kind} is called {str(value)!r} (shipped: {shipped})" if shipped else ""
    return f"file not found: {value} (looked for {places}{by})"
