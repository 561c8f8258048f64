"""The command line loads only the module of the command it runs."""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys

import pytest

from navexec.executive import cli


def _registered(module: str) -> list[str]:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    importlib.import_module(module).register(sub)
    return list(sub.choices)


def test_the_command_table_names_the_module_that_registers_each_command():
    table = {}
    for module in cli.COMMAND_MODULES:
        for name in _registered(module):
            table[name] = module
    assert table == cli.COMMANDS


@pytest.mark.parametrize("argv, word", [
    (["plan", "--map", "m.yaml"], "plan"),
    (["-v", "-v", "run", "--seed", "1"], "run"),
    (["--verbose", "map", "build"], "map"),
    (["-h"], None),
    ([], None),
    (["--", "run"], None),
])
def test_the_command_word_is_the_first_word_that_is_not_an_option(argv, word):
    assert cli.command_word(argv) == word


def test_a_named_command_builds_its_parser_alone_and_help_lists_every_command():
    one = cli.build_parser(["plan", "--help"])
    sub = next(a for a in one._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == ["plan"]
    every = cli.build_parser(["--help"])
    sub = next(a for a in every._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == set(cli.COMMANDS)
    unknown = cli.build_parser(["plna"])  # the "invalid choice" message lists them all
    sub = next(a for a in unknown._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == set(cli.COMMANDS)


def test_plan_on_the_command_line_imports_neither_the_slam_nor_the_simulator():
    code = ("import sys; from navexec.executive.cli import main; main(['plan', '--help']); "
            "print(sorted(m for m in sys.modules if m.startswith(('navexec.nav_stack.slam', "
            "'navexec.hardware.sim', 'py_trees'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_sim_help_names_every_sim_subcommand_even_one_added_later(monkeypatch, capsys):
    from navexec.executive.commands import sim_cmd

    def add_extra(sub):
        sub.add_parser("extra", help="a twin added later")

    monkeypatch.setattr(sim_cmd, "SIM_SUBCOMMANDS", [*sim_cmd.SIM_SUBCOMMANDS, add_extra])
    assert cli.main(["sim", "--help"]) == 0
    text = capsys.readouterr().out
    usage, description = text.split("\n\n")[:2]
    for name in ("lidar", "camera", "plc", "all", "extra"):
        assert name in usage, usage
        assert name in description.split(".")[0], description
