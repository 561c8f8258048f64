"""Missions: the YAML format, its validation, and the loaded mission.

A mission file says what the robot does, step by step, and how it recovers::

    mission: reference-qr-tour
    world: ../worlds/lab/lab.yaml     # the simulator's world (relative to this file)
    max_time: 900                     # seconds of mission time
    steps:
      - localise_qr: {timeout: 60, search: turn}
      - qr_tour: {first_goal: shown, until: return_to_start}
    recovery:
      behaviours: [clear_costmap, manoeuvre, spin_90, wait, back_up, spin_360]
      budget: 6

Step kinds (each a one-key mapping):

``localise_qr``
    wait for an ``initial_pos`` code and localise from it; ``search`` (turn, creep
    or none) moves slowly until a whole code is in view; ``timeout`` s.
``qr_tour``
    follow goal codes: the first goal from a code a person shows (``first_goal:
    shown``) or from the floor (``floor``); at each goal read the next code from
    the floor; ``until`` ``return_to_start`` (back where the tour started),
    ``no_more_codes`` (no goal code at a goal) or ``legs`` (after ``legs`` legs).
``goto``
    drive to ``pose: [x, y, th]`` in ``frame`` (map, odom or base_link).
``waypoints``
    drive to each of ``poses`` in turn.
``repeat``
    run ``steps`` ``times`` times.
``wait``
    hold still for ``duration`` s.

Every problem is reported with its field path and line, all at once, as one
:class:`~nav_stack.errors.InputError` (``navexec validate`` exits 2).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from navexec import missions
from navexec.nav_stack.bounds import COORDINATE_LIMIT, DURATION_LIMIT, outside_map, pose_problem
from navexec.nav_stack.config.ros import RECOVERY_KINDS
from navexec.nav_stack.config.schema import show, suggest
from navexec.nav_stack.config.yamlio import parse_yaml, read_yaml
from navexec.nav_stack.errors import ConfigError, InputError

FRAMES = ("map", "odom", "base_link")
RECOVERIES = RECOVERY_KINDS
DEFAULT_RECOVERIES = (
    "clear_costmap", "manoeuvre", "spin_90", "wait", "back_up", "spin_360", "closest_reachable",
    "code_search",
)


class MissionError(InputError):
    """A mission file is broken; lists every problem with its field path and line."""

    def __init__(self, problems: list[str], source: str) -> None:
        self.problems = problems
        self.source = source
        body = problems[0] if len(problems) == 1 else (
            f"{len(problems)} problems:\n  " + "\n  ".join(problems)
        )
        super().__init__(f"{source}: {body}")


# -- the loaded mission --------------------------------------------------------------

@dataclass(frozen=True)
class Step:
    """One step: its kind and its checked options (nested steps for ``repeat``)."""

    kind: str
    options: Mapping[str, Any]
    steps: tuple[Step, ...] = ()
    path: str = ""  # field path in the file, for messages ("steps[1].qr_tour")


@dataclass(frozen=True)
class RecoveryPolicy:
    """Which recoveries to try, in which order, and how many per goal.

    ``names`` (one per behaviour, or empty: the kinds) name the tree's nodes, as
    move_base's ``recovery_behaviors`` names its entries; ``options`` (one mapping per
    behaviour, or empty) override the policy's values for one entry (a
    ``clear_radius`` of its own). ``given``: the fields the mission file wrote.
    """

    behaviours: tuple[str, ...] = DEFAULT_RECOVERIES
    budget: int = 6
    clear_radius: float = 3.0
    spin_speed: float = 0.4
    backup_distance: float = 0.3
    backup_speed: float = 0.1
    wait_time: float = 5.0
    code_search_distance: float = 0.25
    names: tuple[str, ...] = ()
    options: tuple[Mapping[str, Any], ...] = ()
    given: frozenset[str] = frozenset()

    def entries(self) -> list[tuple[str, str, Mapping[str, Any]]]:
        """``(kind, name, options)`` of each behaviour, in order."""
        return [(k, self.names[i] if i < len(self.names) else k,
                 self.options[i] if i < len(self.options) else {})
                for i, k in enumerate(self.behaviours)]


@dataclass(frozen=True)
class Mission:
    """A checked mission."""

    name: str
    steps: tuple[Step, ...]
    recovery: RecoveryPolicy = field(default_factory=RecoveryPolicy)
    description: str = ""
    world: Path | None = None
    robot: Path | None = None
    params: tuple[Path, ...] = ()
    seed: int = 0
    max_time: float = 900.0
    source: str = "<mission>"


# -- the schema ----------------------------------------------------------------------

Check = Callable[[Any], str | None]  # returns a problem or None


def _number(lo: float | None = None, hi: float | None = None, strict_lo: bool = False,
            integer: bool = False) -> Check:
    def check(v: Any) -> str | None:
        if isinstance(v, bool) or not isinstance(v, int | float):
            return f"must be {'an integer' if integer else 'a number'}, got {show(v)}"
        try:
            f = float(v)
        except OverflowError:  # an integer of hundreds of digits
            return f"is too large, got {show(v)}"
        if integer and not f.is_integer():
            return f"must be an integer, got {show(v)}"
        if not math.isfinite(f):
            return f"must be finite, got {show(v)}"
        if lo is not None and (v <= lo if strict_lo else v < lo):
            return f"must be {'>' if strict_lo else '>='} {lo}, got {show(v)}"
        if hi is not None and v > hi:
            return f"must be <= {hi}, got {show(v)}"
        return None
    return check


def _choice(options: tuple[str, ...]) -> Check:
    def check(v: Any) -> str | None:
        if not isinstance(v, str) or v not in options:
            hint = suggest(v, options) if isinstance(v, str) else ""
            return f"must be one of {', '.join(options)}, got {show(v)}{hint}"
        return None
    return check


def _string(v: Any) -> str | None:
    if isinstance(v, str) and v.strip():
        return None
    return f"must be a non-empty string, got {show(v)}"


def _boolean(v: Any) -> str | None:
    return None if isinstance(v, bool) else f"must be true or false, got {show(v)}"


def _pose(v: Any) -> str | None:
    if not isinstance(v, list | tuple) or len(v) != 3:
        return f"must be a pose [x, y, th], got {show(v)}"
    for c in v:
        p = _number()(c)
        if p:
            return f"must be a pose [x, y, th] of finite numbers, got {show(v)}"
    return pose_problem(*v, name="the pose")


def _poses(v: Any) -> str | None:
    if not isinstance(v, list) or not v:
        return f"must be a non-empty list of poses [x, y, th], got {show(v)}"
    for i, p in enumerate(v):
        bad = _pose(p)
        if bad:
            return f"[{i}] {bad}"
    return None


def _recoveries(v: Any) -> str | None:
    if not isinstance(v, list):
        return f"must be a list of recovery names, got {show(v)}"
    for i, name in enumerate(v):
        bad = _choice(RECOVERIES)(name)
        if bad:
            return f"[{i}] {bad}"
    return None


POSITIVE = _number(0.0, strict_lo=True)
NON_NEGATIVE = _number(0.0)
DURATION = _number(0.0, DURATION_LIMIT, strict_lo=True)  # s
PAUSE = _number(0.0, DURATION_LIMIT)  # s, may be 0
DISTANCE = _number(0.0, COORDINATE_LIMIT, strict_lo=True)  # m

STEP_SCHEMAS: dict[str, dict[str, tuple[Check, Any]]] = {
    "localise_qr": {
        "timeout": (DURATION, 60.0),
        "search": (_choice(("turn", "creep", "none")), "turn"),
    },
    "qr_tour": {
        "first_goal": (_choice(("shown", "floor")), "shown"),
        "until": (_choice(("return_to_start", "no_more_codes", "legs")), "return_to_start"),
        "legs": (_number(1, integer=True), 4),
        "fetch_timeout": (DURATION, 30.0),
        "leg_timeout": (DURATION, 300.0),
        "return_tolerance": (DISTANCE, 0.3),
    },
    "goto": {
        "pose": (_pose, None),
        "frame": (_choice(FRAMES), "map"),
        "timeout": (DURATION, 300.0),
    },
    "waypoints": {
        "poses": (_poses, None),
        "frame": (_choice(FRAMES), "map"),
        "timeout_per_goal": (DURATION, 300.0),
    },
    "repeat": {
        "times": (_number(1, integer=True), None),
        "steps": (None, None),  # checked recursively
    },
    "wait": {"duration": (PAUSE, None)},
}

RECOVERY_SCHEMA: dict[str, tuple[Check, Any]] = {
    "behaviours": (_recoveries, list(DEFAULT_RECOVERIES)),
    "budget": (_number(0, integer=True), 6),
    "clear_radius": (DISTANCE, 3.0),
    "spin_speed": (POSITIVE, 0.4),
    "backup_distance": (DISTANCE, 0.3),
    "backup_speed": (POSITIVE, 0.1),
    "wait_time": (PAUSE, 5.0),
    "code_search_distance": (DISTANCE, 0.25),
}

TOP_LEVEL = ("mission", "description", "world", "robot", "params", "seed", "max_time",
             "steps", "recovery")


class _Checker:
    """Collects problems with their field paths and lines."""

    def __init__(self, lines: dict[tuple[Any, ...], int]) -> None:
        self.lines = lines
        self.problems: list[str] = []

    def add(self, keys: tuple[Any, ...], message: str) -> None:
        path = "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in keys).lstrip(".")
        line = self.lines.get(keys)
        if line is None:  # fall back to the nearest enclosing key with a line
            for n in range(len(keys) - 1, 0, -1):
                line = self.lines.get(keys[:n])
                if line is not None:
                    break
        where = f" (line {line})" if line else ""
        self.problems.append(f"{path or '<top>'}: {message}{where}")

    def fields(
        self, data: Mapping[str, Any], schema: dict[str, tuple[Check, Any]], keys: tuple[Any, ...]
    ) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name in data:
            if name not in schema:
                self.add((*keys, name), f"unknown field{suggest(str(name), schema)}")
        for name, (check, default) in schema.items():
            if name not in data:
                if default is None and check is not None:
                    self.add((*keys, name), "is required")
                out[name] = default
                continue
            value = data[name]
            if check is not None:
                bad = check(value)
                if bad:
                    self.add((*keys, name), bad)
            out[name] = value
        return out

    def steps(self, data: Any, keys: tuple[Any, ...], depth: int = 0) -> tuple[Step, ...]:
        if not isinstance(data, list):
            self.add(keys, f"must be a list of steps, got {type(data).__name__}")
            return ()
        if not data:
            self.add(keys, "must hold at least one step")
            return ()
        if depth > 8:
            self.add(keys, "repeat steps are nested too deeply (at most 8 levels)")
            return ()
        out = []
        for i, item in enumerate(data):
            k = (*keys, i)
            if isinstance(item, str):
                item = {item: {}}
            if not isinstance(item, dict) or len(item) != 1:
                self.add(k, f"a step is a mapping with exactly one kind "
                            f"({', '.join(STEP_SCHEMAS)}), got {show(item)}")
                continue
            (kind, opts), = item.items()
            if kind not in STEP_SCHEMAS:
                self.add((*k, kind), f"unknown step kind{suggest(str(kind), STEP_SCHEMAS)}; "
                                     f"known: {', '.join(STEP_SCHEMAS)}")
                continue
            if opts is None:
                opts = {}
            if not isinstance(opts, dict):
                self.add((*k, kind), f"options must be a mapping, got {show(opts)}")
                continue
            checked = self.fields(opts, STEP_SCHEMAS[kind], (*k, kind))
            nested: tuple[Step, ...] = ()
            if kind == "repeat":
                if "steps" not in opts:
                    self.add((*k, kind, "steps"), "is required")
                else:
                    nested = self.steps(opts["steps"], (*k, kind, "steps"), depth + 1)
            path = "".join(f"[{x}]" if isinstance(x, int) else f".{x}" for x in (*k, kind))
            out.append(Step(kind, checked, nested, path.lstrip(".")))
        return tuple(out)


def parse_mission(data: Any, lines: dict | None = None, source: str = "<mission>",
                  base: Path | None = None, check_files: bool = True) -> Mission:
    """Check mission data (already parsed from YAML); raise :class:`MissionError`."""
    c = _Checker(lines or {})
    if not isinstance(data, dict):
        c.add((), f"a mission file must be a mapping, got {type(data).__name__}")
        raise MissionError(c.problems, source)
    for name in data:
        if name not in TOP_LEVEL:
            c.add((name,), f"unknown field{suggest(str(name), TOP_LEVEL)}")
    name = data.get("mission")
    if name is None:
        c.add(("mission",), "is required (the mission's name)")
    elif _string(name):
        c.add(("mission",), _string(name))
    steps = c.steps(data["steps"], ("steps",)) if "steps" in data else ()
    if "steps" not in data:
        c.add(("steps",), "is required")
    for key, check in (("seed", _number(0, integer=True)), ("max_time", DURATION),
                       ("description", lambda v: None if isinstance(v, str) else
                        f"must be text, got {show(v)}")):
        if key in data:
            bad = check(data[key])
            if bad:
                c.add((key,), bad)
    base = base or Path.cwd()

    def file_field(key: str, value: Any, keys: tuple[Any, ...],
                   kind: str = "") -> Path | None:
        # the mission's folder, the working directory, the shipped data (missions.resolve)
        bad = _string(value)
        if bad:
            c.add(keys, bad)
            return None
        try:
            p = (base / value).resolve() if not Path(value).is_absolute() else Path(value)
            p.exists()
        except (OSError, ValueError) as exc:  # a NUL byte, a name too long, ...
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            c.add(keys, f"not a usable file name {show(value)}: {why}")
            return None
        found = missions.resolve(value, kind, base)
        if found is not None:
            return found
        if check_files:
            c.add(keys, missions.not_found(value, kind, base))
        return p

    world = (file_field("world", data["world"], ("world",), "world")
             if data.get("world") else None)
    robot = (file_field("robot", data["robot"], ("robot",), "profile")
             if data.get("robot") else None)
    params: list[Path] = []
    if "params" in data:
        if not isinstance(data["params"], list):
            c.add(("params",), f"must be a list of ROS parameter files, got {show(data['params'])}")
        else:
            for i, v in enumerate(data["params"]):
                p = file_field("params", v, ("params", i))
                if p:
                    params.append(p)
    recovery = RecoveryPolicy()
    if "recovery" in data:
        r = data["recovery"]
        if not isinstance(r, dict):
            c.add(("recovery",), f"must be a mapping, got {show(r)}")
        else:
            f = c.fields(r, RECOVERY_SCHEMA, ("recovery",))
            if not c.problems:
                recovery = RecoveryPolicy(
                    behaviours=tuple(f["behaviours"]), budget=int(f["budget"]),
                    clear_radius=float(f["clear_radius"]), spin_speed=float(f["spin_speed"]),
                    backup_distance=float(f["backup_distance"]),
                    backup_speed=float(f["backup_speed"]), wait_time=float(f["wait_time"]),
                    code_search_distance=float(f["code_search_distance"]),
                    given=frozenset(k for k in r if k in RECOVERY_SCHEMA),
                )
    if c.problems:
        raise MissionError(c.problems, source)
    return Mission(
        name=str(name), steps=steps, recovery=recovery,
        description=str(data.get("description", "")), world=world, robot=robot,
        params=tuple(params), seed=int(data.get("seed", 0)),
        max_time=float(data.get("max_time", 900.0)), source=source,
    )


def load_mission(path: str | Path, check_files: bool = True) -> Mission:
    """Read and check a mission file."""
    path = Path(path)
    try:
        data, lines, dups = read_yaml(path)
    except ConfigError as exc:
        raise MissionError(exc.problems, str(path)) from None
    if dups:
        raise MissionError(dups, str(path))
    return parse_mission(data, lines, str(path), path.parent, check_files)


def parse_mission_text(text: str, source: str = "<mission>", base: Path | None = None,
                       check_files: bool = True) -> Mission:
    """Check mission YAML text."""
    try:
        data, lines, dups = parse_yaml(text, source)
    except ConfigError as exc:
        raise MissionError(exc.problems, source) from None
    if dups:
        raise MissionError(dups, source)
    return parse_mission(data, lines, source, base, check_files)


#: ``goto_mission``'s localisation step timeout (s): as the reference mission's.
LOCALISE_TIMEOUT = 60.0


def goto_mission(x: float, y: float, th: float, frame: str = "map", timeout: float = 300.0,
                 localise: bool = True, world: Path | None = None, name: str = "goto",
                 description: str | None = None) -> str:
    """The mission YAML text of one goal: localise from the code under the robot (unless
    ``localise`` is False), then drive to ``(x, y, th)`` in ``frame`` within ``timeout``
    s (``navexec goto``, the web console's goals)."""
    steps = []
    if localise:
        steps.append(f"  - localise_qr: {{timeout: {LOCALISE_TIMEOUT:g}}}")
    steps.append(f"  - goto: {{pose: [{x!r}, {y!r}, {th!r}], frame: {frame}, "
                 f"timeout: {timeout!r}}}")
    max_time = timeout + (LOCALISE_TIMEOUT if localise else 0.0) + 30.0
    lines = [f"mission: {name}",
             f"description: {description or f'drive to {x:g} {y:g} {th:g} ({frame})'}"]
    if world is not None:
        lines.append(f"world: {str(world)!r}")
    lines += [f"max_time: {max_time!r}", "steps:", *steps]
    return "\n".join(lines) + "\n"


def _walk(steps: tuple[Step, ...]):
    for s in steps:
        yield s
        yield from _walk(s.steps)


def use_problems(mission: Mission, grid: Any = None, profile: Any = None) -> list[str]:
    """What in ``mission`` the robot cannot do with this map and robot: a ``map``-frame
    goal off ``grid`` (:func:`nav_stack.bounds.outside_map`), a recovery speed above the
    profile's limits. ``navexec validate`` and ``navexec run`` both apply it."""
    out: list[str] = []
    if grid is not None:
        for step in _walk(mission.steps):
            o = step.options
            if step.kind == "goto" and o.get("frame") == "map":
                poses = [(f"{step.path}.pose", o["pose"])]
            elif step.kind == "waypoints" and o.get("frame") == "map":
                poses = [(f"{step.path}.poses[{i}]", p) for i, p in enumerate(o["poses"])]
            else:
                continue
            for where, p in poses:
                off = outside_map(float(p[0]), float(p[1]), grid, "the goal")
                if off:
                    out.append(f"{where}: {off}")
    if profile is not None:
        dwa, r = profile.nav.dwa, mission.recovery
        limits = (("spin_speed", r.spin_speed, dwa["max_vel_theta"], "rad/s",
                   "DWAPlannerROS.max_vel_theta"),
                  ("backup_speed", r.backup_speed, dwa["max_vel_trans"], "m/s",
                   "DWAPlannerROS.max_vel_trans"))
        for name, value, top, unit, key in limits:
            if value > top:
                out.append(f"recovery.{name}: {value:g} {unit} is more than the robot's "
                           f"{key} ({top:g} {unit})")
    return out


def mission_warnings(mission: Mission) -> list[str]:
    """What in ``mission`` works but likely not as meant (``navexec validate`` prints
    them): a first goal in the ``map`` frame with no ``localise_qr`` step before it,
    so the robot sets out from the profile's AMCL initial pose and must find itself
    on the map while driving (recoveries, minutes) instead of reading the code under it."""
    for step in _walk(mission.steps):
        if step.kind == "localise_qr":
            return []
        in_map = step.kind == "qr_tour" or (
            step.kind in ("goto", "waypoints") and step.options.get("frame") == "map")
        if in_map:
            return [f"{step.path}: a goal in the map frame with no localise_qr step before "
                    "it: the robot starts from the AMCL initial pose (initial_pose_x, "
                    "initial_pose_y, initial_pose_a) and must find itself on the map while "
                    "it drives; put '- localise_qr: {timeout: 60}' first where a code lies "
                    "under the start"]
    return []


def check_use(mission: Mission, grid: Any = None, profile: Any = None) -> None:
    """Raise :class:`MissionError` listing :func:`use_problems`, if there are any."""
    problems = use_problems(mission, grid, profile)
    if problems:
        raise MissionError(problems, mission.source)
