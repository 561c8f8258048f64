"""Reading YAML parameter files with the line of every key.

PyYAML's safe loader, with one change a ROS user would expect: ``1e-5`` is a
number (YAML 1.1 wants a dot, ``1.0e-5``, and PyYAML reads ``1e-5`` as a string).
Besides the data, :func:`read_yaml` returns the line of each key, so a problem can
name it, and warns about a key written twice in one mapping (PyYAML silently keeps
the last one).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from navexec.nav_stack.errors import ConfigError
from navexec.nav_stack.inputs import InputLimitError, read_input_text


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads exponent-only floats such as ``1e-5``."""


_Loader.yaml_implicit_resolvers = {
    key: list(value) for key, value in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)

Lines = dict[tuple[Any, ...], int]


def _walk(
    node: yaml.Node, keys: tuple[Any, ...], lines: Lines, dups: list[str], seen: set[int]
) -> None:
    """Record the line of every mapping key below ``node``; note duplicate keys."""
    if id(node) in seen:  # an alias seen before: its keys are already recorded
        return
    seen.add(id(node))
    if isinstance(node, yaml.MappingNode):
        first: dict[str, int] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
                continue
            name = key_node.value
            line = key_node.start_mark.line + 1
            if name in first:
                where = ".".join(str(k) for k in (*keys, name))
                dups.append(
                    f"{where}: given twice (lines {first[name]} and {line}); "
                    "the second value is used"
                )
            first[name] = line
            lines[(*keys, name)] = line
            _walk(value_node, (*keys, name), lines, dups, seen)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            lines.setdefault((*keys, i), item.start_mark.line + 1)
            _walk(item, (*keys, i), lines, dups, seen)


def _bad_value(root: yaml.Node, exc: Exception) -> str:
    """The message for a value PyYAML's constructors fail on without a YAML error (a
    date such as ``2001-02-30``, ``!!int abc``, an integer of more than 4300 digits):
    the first scalar that cannot be constructed on its own, with its line."""
    probe = _Loader("")
    try:
        stack, seen = [root], set()
        while stack:  # depth first, in document order
            node = stack.pop()
            if id(node) in seen:
                continue
            seen.add(id(node))
            if isinstance(node, yaml.ScalarNode):
                try:
                    probe.construct_object(node, deep=True)
                except Exception as err:
                    value = node.value if len(node.value) <= 40 else node.value[:37] + "..."
                    return (f"YAML error at line {node.start_mark.line + 1}, column "
                            f"{node.start_mark.column + 1}: cannot read {value!r} as "
                            f"{node.tag.rsplit(':', 1)[-1]}: {_reason(err)}")
            elif isinstance(node, yaml.SequenceNode):
                stack.extend(reversed(node.value))
            elif isinstance(node, yaml.MappingNode):
                stack.extend(n for pair in reversed(node.value) for n in reversed(pair))
    finally:
        probe.dispose()
    return f"YAML error: a value cannot be read: {_reason(exc)}"


def _reason(exc: Exception) -> str:
    if isinstance(exc, KeyError):  # the bool constructor's look-up
        return "not a value of that type"
    text = " ".join(str(exc).split())
    return (text[:120] + "...") if len(text) > 120 else (text or type(exc).__name__)


def parse_yaml(text: str, source: str) -> tuple[Any, Lines, list[str]]:
    """Parse ``text``: (data, line of each key path, duplicate-key warnings).

    Raises :class:`ConfigError` naming ``source`` and the line for a syntax error.
    """
    try:
        loader = _Loader(text)
    except yaml.reader.ReaderError as exc:
        char = exc.character if isinstance(exc.character, int) else ord(str(exc.character)[0])
        raise ConfigError(
            [f"not YAML text: {exc.reason} (character #x{char:04x} at position {exc.position})"],
            source=source,
        ) from None
    try:
        node = loader.get_single_node()
        try:
            data = loader.construct_document(node) if node is not None else None
        except (yaml.YAMLError, RecursionError):
            raise
        except Exception as exc:  # PyYAML's own constructors: ValueError, KeyError, ...
            raise ConfigError([_bad_value(node, exc)], source=source) from None
        lines: Lines = {}
        dups: list[str] = []
        if node is not None:
            _walk(node, (), lines, dups, set())
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "cannot parse"
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError([f"YAML syntax error{where}: {problem}"], source=source) from None
    except yaml.reader.ReaderError as exc:
        raise ConfigError(
            [f"not YAML text: {exc.reason} (at position {exc.position})"], source=source
        ) from None
    except yaml.YAMLError as exc:
        raise ConfigError([f"YAML error: {' '.join(str(exc).split())}"], source=source) from None
    except RecursionError:
        raise ConfigError(["YAML error: the data is nested too deeply"], source=source) from None
    finally:
        loader.dispose()
    return data, lines, dups


def read_yaml(path: str | Path, kind: str = "yaml") -> tuple[Any, Lines, list[str]]:
    """Read and parse a YAML file; a missing or unreadable file is a ConfigError.

    The file is read through :mod:`nav_stack.inputs`: a special file (device, FIFO,
    socket, directory) or a file over the limit of ``kind`` (``"yaml"``: missions,
    worlds, robot profiles and ROS parameter files, 4 MiB) is a ConfigError naming the
    file, its kind and the limit.
    """
    source = str(path)
    try:
        text = read_input_text(path, kind)
    except InputLimitError as exc:
        raise ConfigError([exc.problem], source=source) from None
    except FileNotFoundError:
        raise ConfigError(["file not found"], source=source) from None
    except IsADirectoryError:
        raise ConfigError(["is a directory, not a YAML file"], source=source) from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            [f"not UTF-8 text (bad byte at offset {exc.start})"], source=source
        ) from None
    except OSError as exc:
        raise ConfigError([f"cannot read the file: {exc.strerror or exc}"], source=source) from None
    return parse_yaml(text, source)
