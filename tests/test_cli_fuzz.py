"""Fuzz the whole command line: any argument list ends in exit 0, 1 or 2, never a
traceback, and never hangs.

Each example takes one subcommand, starts from a *base* argument list that keeps a
valid run short (a 1 s mission, a bench listing, ...) and then sets one to three of
the subcommand's options, found by walking ``navexec``'s own parser, to values from
pools: numbers at their edges (0, -1, 1e308, 1e-300, NaN, inf, huge integers),
wrong types, missing, unwritable, special and garbage files. It runs in-process
(``cli.main``), bounded by an alarm; an exception out of ``main`` or an exit code
other than 0/1/2 fails the example.

Left out of the random walk, each for a reason: the servers that run until stopped
(``sim plc`` and ``sim lidar`` without ``--duration``, ``sim all``, ``teleop``,
``lidar scan``, ``serve``), ``tune`` (every call runs suites of missions), and the
flags that reach for hardware (``--hardware``, ``--viewer``, ``--realtime``:
wall-clock work). The servers' own argument errors are covered by
the fixed cases below.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import signal
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from navexec import missions
from navexec.executive import cli

pytestmark = pytest.mark.slow

DATA = Path(__file__).parent / "data"
BOUND_S = 90  # no example may take longer (the slowest valid base: a 1 s mission)

#: Subcommands and the base that keeps a valid run short. ``{tmp}`` is the scratch
#: folder the examples run in; every file they name is a copy there (a fuzzed output
#: path may well be an input's: the checkout is never written).
BASES: dict[tuple[str, ...], list[str]] = {
    ("run",): ["{tmp}/missions/reference.yaml", "--max-sim-time", "1", "--quiet"],
    ("reset",): ["--pid", "1"],
    ("validate",): ["{tmp}/missions/reference.yaml"],
    ("tree",): ["{tmp}/missions/reference.yaml"],
    ("goto",): ["4.6", "2.55", "0", "--max-sim-time", "1", "--quiet"],
    ("worlds",): [],
    ("map", "info"): ["{map}"],
    ("map", "build"): ["{log}", "--out", "{tmp}/built.yaml", "--limit", "20"],
    ("map", "clean"): ["{map}", "--out", "{tmp}/clean.yaml"],
    ("map", "eval"): ["{log}", "{log}"],
    ("calibrate", "linear"): ["--odom", "1", "--measured", "1.01", "--scaling-factor", "1"],
    ("calibrate", "angular"): ["--odom", "6.28", "--measured", "6.3", "--wheel-base", "0.4"],
    ("config", "check"): ["{robot}"],
    ("config", "params"): ["move_base"],
    ("plc", "check"): ["--ip", "127.0.0.1", "--robot", "{robot}"],
    ("lidar", "decode"): ["{log}"],
    ("qr", "decode"): ["{tmp}/code.png"],
    ("qr", "make"): ["goal 1 2 0 map", "{tmp}/made.png"],
    ("sim", "lidar"): ["--world", "{world}", "--duration", "0.2", "--link", "{tmp}/tty"],
    ("sim", "camera"): ["--world", "{world}", "--out", "{tmp}/frames"],
    ("sim", "plc"): ["--duration", "0.2", "--tcp-port", "0"],
    ("plan",): ["--map", "{map}", "--start", "1.5", "1.5", "0", "--goal", "4", "2.5", "0"],
    ("bench",): ["--list"],
    ("log", "info"): ["{log}"],
    ("log", "repair"): ["{tmp}/none.bag"],
    ("record",): ["{tmp}/rec", "--duration", "0.5", "--world", "{world}"],
    ("localise",): ["--map", "{map}", "--log", "{log}"],
    ("scenarios",): ["--list"],
    ("world", "generate"): ["--kind", "office", "--seed", "1", "--out", "{tmp}/gen"],
    ("world", "from-map"): ["{map}", "--seed", "1", "--out", "{tmp}/onmap"],
}


def stage(tmp: Path) -> None:
    """Copy the files the bases name into ``tmp``."""
    shutil.copytree(missions.ROOT, tmp / "missions", dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("__pycache__", "*.py", "maps"))
    shutil.copy(DATA / "radish" / "intel-corrected-first150.log.gz", tmp / "intel.log.gz")
    shutil.copy(DATA / "qr" / "err_402.png", tmp / "code.png")


def _fill(words: list[str], where: dict[str, str]) -> list[str]:
    out = []
    for w in words:
        for key, value in where.items():
            w = w.replace(key, value)
        out.append(w)
    return out


LONG_RUNNING = {"duration", "max_sim_time"}  # valid values up to a day: the run takes that
SKIP_FLAGS = {"--hardware", "--viewer", "--realtime", "--help", "-h"}


def _parsers() -> dict[tuple[str, ...], argparse.ArgumentParser]:
    out: dict[tuple[str, ...], argparse.ArgumentParser] = {}

    def walk(p: argparse.ArgumentParser, path: tuple[str, ...]) -> None:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            out[path] = p
            return
        for name, sp in subs[0].choices.items():
            walk(sp, (*path, name))

    walk(cli.build_parser(), ())
    return out


PARSERS = _parsers()

NUMBERS = ["0", "-1", "-5", "1", "0.5", "1e308", "-1e308", "1e-300", "nan", "-nan", "inf",
           "-inf", "1e999", "99999999999999999999999", "2147483648", "0x10", "1_000", "",
           "abc", " 3 "]


def _files(tmp: Path) -> list[str]:
    garbage = tmp / "garbage.bin"
    garbage.write_bytes(bytes(range(256)) * 8)
    empty = tmp / "empty.yaml"
    empty.write_text("")
    fifo = tmp / "fifo"
    if not fifo.exists():
        os.mkfifo(fifo)
    return [str(tmp / "missing.yaml"), "/dev/zero", "/dev/null", str(tmp), str(fifo),
            str(empty), str(garbage), "/proc/1/nope/out.json", str(tmp / "no" / "dir" / "x"),
            "", "-", str(tmp / "missions/worlds/lab/lab_map.yaml"), str(tmp / "intel.log.gz")]


def _values(action: argparse.Action, tmp: Path) -> st.SearchStrategy[list[str]]:
    """Strategy for the words one option (or positional) takes."""
    n = action.nargs
    count = (1 if n in (None, "?") else n if isinstance(n, int)
             else 2 if n in ("+", "*") else 1)
    if action.choices:
        word = st.sampled_from([*map(str, action.choices), "nope", ""])
    elif action.dest in LONG_RUNNING:  # a valid long duration is no hang: keep them short
        word = st.sampled_from([w for w in NUMBERS if w not in ("1_000", " 3 ")])
    elif action.type is not None and getattr(action.type, "__name__", "") in ("int", "float"):
        word = st.sampled_from(NUMBERS)
    else:
        word = st.one_of(st.sampled_from(_files(tmp)), st.sampled_from(NUMBERS),
                         st.text(max_size=12))
    return st.lists(word, min_size=count, max_size=count)


@st.composite
def command_lines(draw, tmp: Path) -> list[str]:
    path = draw(st.sampled_from(sorted(BASES)))
    parser = PARSERS[path]
    base = _fill(BASES[path], stage_paths(tmp))
    actions = [a for a in parser._actions if not isinstance(a, argparse._HelpAction)
               and not (set(a.option_strings) & SKIP_FLAGS)]
    words = list(base)
    for action in draw(st.lists(st.sampled_from(actions), min_size=1, max_size=3, unique=True)):
        if not action.option_strings:  # a positional: replace the base's value, if any
            value = draw(_values(action, tmp))
            if words and not words[0].startswith("-"):
                words[0] = value[0]
            else:
                words = value + words
            continue
        flag = action.option_strings[-1]
        if action.nargs == 0:
            words.append(flag)
            continue
        words += [flag, *draw(_values(action, tmp))]
    return [*path, *words]


class _HangError(Exception):
    pass


def _alarm(signum, frame):
    raise _HangError(f"no answer within {BOUND_S} s")


def stage_paths(tmp: Path) -> dict[str, str]:
    """The placeholders of a staged ``tmp`` (staged once)."""
    if not (tmp / "intel.log.gz").exists():
        stage(tmp)
    return {"{tmp}": str(tmp), "{map}": str(tmp / "missions/worlds/lab/lab_map.yaml"),
            "{world}": str(tmp / "missions/worlds/lab/lab.yaml"),
            "{log}": str(tmp / "intel.log.gz"),
            "{robot}": str(tmp / "missions/robots/reference.yaml")}


def run_cli(argv: list[str], cwd: Path | None = None) -> tuple[int, str]:
    """``cli.main(argv)`` in-process, in ``cwd`` (relative outputs land there), with an
    empty standard input (``lidar decode -`` reads it): (exit code, stderr), bounded by
    an alarm."""
    err = io.StringIO()
    stdin, sys.stdin = sys.stdin, io.TextIOWrapper(io.BytesIO(b""))
    previous = signal.signal(signal.SIGALRM, _alarm)
    here = os.getcwd()
    if cwd is not None:
        os.chdir(cwd)
    signal.alarm(BOUND_S)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = cli.main(argv)
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 2
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        os.chdir(here)
        sys.stdin = stdin
    return code, err.getvalue()


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cli_fuzz")


@pytest.fixture(scope="module")
def edge_scratch(tmp_path_factory) -> Path:
    """The edge cases' own staging: the random walk may write over its inputs (an
    ``--out`` drawn from the staged files), and an edge case must read them intact."""
    return tmp_path_factory.mktemp("cli_edges")


def test_every_subcommand_has_a_fuzz_base():
    servers = {("sim", "all"), ("teleop",), ("lidar", "scan"), ("serve",), ("tune",)}
    assert set(PARSERS) - set(BASES) == servers


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_any_command_line_exits_0_1_or_2_without_a_traceback(scratch, data):
    argv = data.draw(command_lines(scratch))
    code, err = run_cli(argv, cwd=scratch)
    assert code in (0, 1, 2), (argv, code, err[-500:])


EDGES = [
    (["run", "--seed", "-1"], "--seed: must be in [0, 4294967295]"),
    (["run", "--max-sim-time", "nan"], "--max-sim-time: must be a finite number"),
    (["run", "--max-sim-time", "-5"], "--max-sim-time: must be in (0, 86400]"),
    (["plc", "check", "--ams-net-id", "hello"], "hello"),
    (["plan", "--map", "{map}", "--start", "1.5", "1.5", "0", "--goal", "1e-300", "0",
      "nan"], "--goal"),
    (["plan", "--map", "{map}", "--start", "1e308", "1.5", "0", "--goal", "4", "2", "0"],
     "--start"),
    (["sim", "plc", "--tcp-port", "70000"], "--tcp-port: must be in [1, 65535]"),
    (["sim", "all", "--profile-out", "/proc/1/nope/p.yaml", "--duration", "0.1"], "p.yaml"),
    (["validate", "p/\x00"], "not a usable file name"),
    (["localise", "--map", "{map}", "--log", "{log}", "--robot", "\x00"],
     "not a usable file name"),
    (["plc", "check", "--ip", "\x80"], "--ip: must be an IP address"),
    (["sim", "lidar", "--world", "{world}", "--duration", "0.1", "--link", "{tmp}/no/dir/x"],
     "--link"),
    (["lidar", "scan", "--port", "/dev/null", "--timeout", "nan"], "--timeout"),
    (["scenarios", "--seeds", "0", "--list"], "--seeds: must be in [1, 100000]"),
    (["serve", "--port", "0"], "--port: must be in [1, 65535]"),
    (["tune", "--space", "{tmp}/none.yaml", "--suite", "x", "--out", "{tmp}/b.yaml",
      "--tune-seeds", "9-3"], "--tune-seeds: a seed range is A-B with A <= B"),
    (["tune", "--space", "{tmp}/none.yaml", "--suite", "depot_short/none", "--out",
      "{tmp}/b.yaml"], "none.yaml"),
    (["serve", "--sim", "atlantis"], "--sim: file not found: atlantis"),
    (["serve", "--robot", "{robot}"], "give --world WORLD"),
    (["map", "build", "{log}", "--out", "{tmp}/x.yaml", "--resolution", "1e-300"],
     "--resolution: must be in [0.001, 10]"),
]


@pytest.mark.parametrize(("argv", "says"), EDGES, ids=lambda v: " ".join(v)[:40]
                         if isinstance(v, list) else None)
def test_edge_values_are_refused_with_exit_2_naming_the_flag(edge_scratch, argv, says):
    code, err = run_cli(_fill(argv, stage_paths(edge_scratch)), cwd=edge_scratch)
    assert code == 2, (code, err)
    assert says in err


def test_a_map_with_a_tiny_resolution_is_refused(tmp_path):
    """(Before, a resolution of 1e-300 put the goal at an infinite cell.)"""
    (tmp_path / "m.pgm").write_bytes(b"P5 2 2 255\n\0\0\0\0")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 1e-300\norigin: [0, 0, 0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    for argv in (["map", "info", str(tmp_path / "m.yaml")],
                 ["plan", "--map", str(tmp_path / "m.yaml"), "--start", "0", "0", "0",
                  "--goal", "1e-300", "0", "0"]):
        code, err = run_cli(argv, cwd=tmp_path)
        assert code == 2 and "resolution" in err, (argv, code, err)
