"""ROS 1 roslaunch XML files as parameter documents for the profile loader.

A ROS user often has AMCL's (and sometimes move_base's) parameters only as ``<param>``
tags in a launch file, so the loader takes such a file as it is. :func:`read_launch`
walks the file as roslaunch would for its parameters, with the standard library's
``xml.etree`` only:

* ``<arg name= default=|value=>`` declares an argument; ``$(arg name)`` takes its
  value (the default: navexec has no ``name:=value`` command line, ``args=`` of
  :func:`read_launch` stands in for it). ``$(env NAME)``, ``$(optenv NAME default)``
  and ``$(dirname)`` resolve as in roslaunch; ``$(find ...)``, ``$(eval ...)`` and
  ``$(anon ...)`` cannot (navexec has no ROS package path) and are errors where their
  value is needed.
* ``if=`` / ``unless=`` on any element, ``<group ns=...>`` and a node's ``ns=``.
* ``<param name= value= type=>``: typed as roslaunch does (``str``, ``int``, ``double``,
  ``bool``, ``yaml``; without ``type`` an int, a float where the text has a dot or an
  exponent, a bool for true/false, else a string). A name may hold slashes
  (``DWAPlannerROS/min_vel_x``) or be private (``~x``) or absolute (``/move_base/x``).
* ``<rosparam file=... command="load" ns=... param=... subst_value=...>`` and inline
  YAML text; a relative ``file`` is read relative to the launch file's folder.

The parameters of the ``amcl`` node (``pkg="amcl"``) become the document's ``amcl``
section and those of the ``move_base`` node its ``move_base`` section, whose slash
names (``DWAPlannerROS/...``, ``global_costmap/...``, ``local_costmap/...``) the loader
hands on to those sections as it does for a YAML file with a ``move_base:`` namespace.
Each document remembers the line of every key, so a bad value names the line of its
``<param>``; what navexec does not read (another node's parameters, ``<include>``,
commands) becomes a warning. A malformed file is a :class:`ConfigError` naming the
file and the line.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from navexec.nav_stack.config.yamlio import Lines, parse_yaml
from navexec.nav_stack.errors import ConfigError
from navexec.nav_stack.inputs import InputLimitError, read_input_text

#: File names the profile loader reads as launch files.
LAUNCH_SUFFIXES: tuple[str, ...] = (".launch", ".launch.xml", ".xml")

#: The nodes whose parameters navexec reads: package -> the section of the document.
NODE_SECTIONS: dict[str, str] = {"amcl": "amcl", "move_base": "move_base"}

_SUBST = re.compile(r"\$\(([^()]*)\)")
_INT = re.compile(r"[-+]?\d+\Z")
_FLOAT = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\Z|[-+]?(?:inf|nan)\Z",
                    re.IGNORECASE)

Keys = tuple[str, ...]


def is_launch_file(path: str | os.PathLike[str]) -> bool:
    """Whether the loader reads ``path`` as a roslaunch XML file (by its name)."""
    name = str(path).lower()
    return name.endswith(LAUNCH_SUFFIXES)


@dataclass
class LaunchDoc:
    """One document of parameters from a launch file, as a YAML file would give it.

    ``data`` is namespaced (``{"amcl": {...}}``), ``lines`` the line of each key path
    in ``file`` (the launch file, or a YAML file a ``<rosparam file=...>`` loaded),
    ``dups`` warnings about a parameter set twice.
    """

    file: str
    data: dict[str, Any] = field(default_factory=dict)
    lines: Lines = field(default_factory=dict)
    dups: list[str] = field(default_factory=list)


@dataclass
class LaunchParams:
    """What :func:`read_launch` found: the documents in order (later ones win) and
    the warnings ``(key path, message, file, line)`` about what navexec does not read."""

    docs: list[LaunchDoc]
    warnings: list[tuple[str, str, str, int | None]]


class _ElementError(Exception):
    """A problem at one element; the walk collects it and goes on."""


@dataclass(frozen=True)
class _Node:
    name: str  # full name, e.g. "/move_base"
    pkg: str
    section: str | None
    line: int


def roslaunch_value(text: str, kind: str = "auto") -> Any:
    """A ``<param>`` value typed as roslaunch types it (``type=`` or ``auto``).

    ``auto``: an integer, a float where the text looks like one (a dot or an
    exponent; roslaunch itself leaves ``1e-5`` a string, navexec reads it as YAML
    files do here), true/false (any case) as a bool, else the text. Raises
    :class:`ValueError` for a value that is not of its declared type.
    """
    kind = kind.lower()
    if kind == "auto":
        stripped = text.strip()
        if _INT.match(stripped):
            return int(stripped)
        if _FLOAT.match(stripped):
            return float(stripped)
        if stripped.lower() in ("true", "false"):
            return stripped.lower() == "true"
        return text
    if kind in ("str", "string"):
        return text
    if kind == "int":
        try:
            return int(text.strip())
        except ValueError:
            raise ValueError(f"{text!r} is not an int") from None
    if kind == "double":
        try:
            return float(text.strip())
        except ValueError:
            raise ValueError(f"{text!r} is not a double") from None
    if kind in ("bool", "boolean"):
        low = text.strip().lower()
        if low in ("true", "1"):
            return True
        if low in ("false", "0"):
            return False
        raise ValueError(f"{text!r} is not a bool (true, false, 1 or 0)")
    if kind == "yaml":
        data, _lines, _dups = parse_yaml(text, "<param type=yaml>")
        return data
    raise ValueError(f"unknown type {kind!r} (str, int, double, bool or yaml)")


class _Reader:
    """One walk over a launch file; see :func:`read_launch`."""

    def __init__(self, path: str, args: Mapping[str, str]) -> None:
        self.path = path
        self.folder = Path(path).resolve().parent
        self.cli_args = dict(args)
        self.args: dict[str, str | None] = {}
        self.problems: list[str] = []
        self.warnings: list[tuple[str, str, str, int | None]] = []
        # every parameter set, in order: (full name as segments, value, file, line)
        self.entries: list[tuple[Keys, Any, str, int | None]] = []
        self.nodes: list[_Node] = []
        self.starts: dict[int, tuple[int, int]] = {}  # id(elem) -> (first line, tag end line)
        self.text_lines: list[str] = []

    # -- parsing ----------------------------------------------------------------

    def parse(self, text: str) -> ET.Element:
        """The element tree, with the lines of every element's start tag."""
        parser = ET.XMLPullParser(events=("start",))
        self.text_lines = text.splitlines(keepends=True)
        root: ET.Element | None = None
        try:
            for number, line in enumerate(self.text_lines, 1):
                parser.feed(line)
                for _event, elem in parser.read_events():
                    root = elem if root is None else root
                    self.starts[id(elem)] = (self._tag_start(elem.tag, number), number)
            parser.close()
        except ET.ParseError as exc:
            row, col = exc.position
            reason = str(exc).split(":")[0]
            raise ConfigError([f"XML syntax error at line {row}, column {col + 1}: {reason}"],
                              source=self.path) from None
        if root is None:
            raise ConfigError(["the file holds no XML element (a <launch> is expected)"],
                              source=self.path)
        return root

    def _tag_start(self, tag: str, end_line: int) -> int:
        """The line where ``<tag`` begins (the start tag may span several lines)."""
        for number in range(end_line, 0, -1):
            if f"<{tag}" in self.text_lines[number - 1]:
                return number
        return end_line

    def line(self, elem: ET.Element) -> int | None:
        """The first line of ``elem``'s start tag."""
        got = self.starts.get(id(elem))
        return got[0] if got else None

    def problem(self, elem: ET.Element | None, text: str) -> None:
        """Record an error at ``elem``'s line."""
        where = f"line {self.line(elem)}: " if elem is not None and self.line(elem) else ""
        self.problems.append(f"{where}{text}")

    def warn(self, elem: ET.Element, path: str, text: str) -> None:
        """Record a warning at ``elem``'s line."""
        self.warnings.append((path, text, self.path, self.line(elem)))

    # -- substitution ------------------------------------------------------------

    def subst(self, text: str, elem: ET.Element, attr: str) -> str:
        """``text`` with its ``$(...)`` substitutions resolved, or :class:`_ElementError`."""

        def one(m: re.Match[str]) -> str:
            words = m.group(1).split()
            if not words:
                raise _ElementError(f"{attr}={text!r}: empty substitution $()")
            kind, rest = words[0], words[1:]
            if kind == "arg" and len(rest) == 1:
                name = rest[0]
                if name not in self.args:
                    raise _ElementError(f"{attr}={text!r}: $(arg {name}) is not declared "
                                        f"(no <arg name=\"{name}\"> before it)")
                value = self.args[name]
                if value is None:
                    raise _ElementError(f"{attr}={text!r}: $(arg {name}) has no default or "
                                        "value (roslaunch would need it on its command line)")
                return value
            if kind == "env" and len(rest) == 1:
                if rest[0] not in os.environ:
                    raise _ElementError(f"{attr}={text!r}: environment variable {rest[0]} "
                                        "is not set")
                return os.environ[rest[0]]
            if kind == "optenv" and rest:
                return os.environ.get(rest[0], " ".join(rest[1:]))
            if kind == "dirname" and not rest:
                return str(self.folder)
            if kind in ("find", "eval", "anon"):
                raise _ElementError(f"{attr}={text!r}: $({kind} ...) is not supported: "
                                    "navexec has no ROS package path or launch evaluation; "
                                    "write the value, or a path relative to this launch file")
            raise _ElementError(f"{attr}={text!r}: cannot read the substitution $({m.group(1)})")

        return _SUBST.sub(one, text)

    def attr(self, elem: ET.Element, name: str, default: str | None = None) -> str | None:
        """An attribute with its substitutions resolved (``default`` when absent)."""
        raw = elem.get(name)
        return default if raw is None else self.subst(raw, elem, name)

    def enabled(self, elem: ET.Element) -> bool:
        """``if=`` / ``unless=``: whether roslaunch would use ``elem``."""
        for name, want in (("if", True), ("unless", False)):
            raw = self.attr(elem, name)
            if raw is None:
                continue
            low = raw.strip().lower()
            if low not in ("true", "1", "false", "0"):
                raise _ElementError(f"{name}={raw!r}: must be true, false, 1 or 0")
            if (low in ("true", "1")) != want:
                return False
        return True

    # -- the walk ----------------------------------------------------------------

    def walk(self, elem: ET.Element, ns: str, node: _Node | None) -> None:
        """Visit the children of ``elem`` in namespace ``ns`` (inside ``node``)."""
        for child in elem:
            if not isinstance(child.tag, str):  # comments, processing instructions
                continue
            try:
                if not self.enabled(child):
                    continue
                self.visit(child, ns, node)
            except _ElementError as exc:
                self.problem(child, f"<{child.tag}>: {exc}")

    def visit(self, elem: ET.Element, ns: str, node: _Node | None) -> None:
        tag = elem.tag
        if tag == "arg":
            name = self.attr(elem, "name")
            if not name:
                raise _ElementError("needs a name")
            value, default = self.attr(elem, "value"), self.attr(elem, "default")
            if value is not None and default is not None:
                raise _ElementError(f"'{name}' has both value and default")
            if value is not None:
                self.args[name] = value
            else:
                self.args[name] = self.cli_args.get(name, default)
        elif tag == "group":
            sub = self.attr(elem, "ns")
            self.walk(elem, _join(ns, sub) if sub else ns, node)
        elif tag == "node":
            if node is not None:
                raise _ElementError("a <node> cannot hold another <node>")
            self.node(elem, ns)
        elif tag == "param":
            self.param(elem, ns, node)
        elif tag == "rosparam":
            self.rosparam(elem, ns, node)
        elif tag == "remap":
            frm, to = self.attr(elem, "from"), self.attr(elem, "to")
            if frm != to:
                self.warn(elem, "", f"<remap from={frm!r} to={to!r}>: not supported: "
                                    "navexec has no ROS topics; ignored")
        elif tag == "include":
            self.warn(elem, "", f"<include file={elem.get('file')!r}>: not followed: "
                                "give the included file to navexec itself")
        elif tag in ("machine", "env", "test"):
            self.warn(elem, "", f"<{tag}>: ignored (it sets no parameters navexec reads)")
        else:
            self.warn(elem, "", f"<{tag}>: unknown launch tag, ignored")

    def node(self, elem: ET.Element, ns: str) -> None:
        pkg = self.attr(elem, "pkg") or ""
        name = self.attr(elem, "name") or ""
        if not name:
            raise _ElementError("needs a name")
        sub = self.attr(elem, "ns")
        full = _join(_join(ns, sub) if sub else ns, name)
        node = _Node(full, pkg, NODE_SECTIONS.get(pkg), self.line(elem) or 0)
        before = len(self.entries)
        self.walk(elem, full, node)
        if node.section is None:
            mine = self.entries[before:]
            del self.entries[before:]
            if mine:
                shown = ", ".join("/".join(k[len(_segs(full)):]) for k, *_ in mine[:6])
                more = f" and {len(mine) - 6} more" if len(mine) > 6 else ""
                self.warn(elem, full.lstrip("/"),
                          f"not loaded: node '{name}' (pkg {pkg or '?'}) is not one navexec "
                          f"runs (it reads the amcl and move_base nodes' parameters); its "
                          f"parameters ({shown}{more}) are not used")
        self.nodes.append(node)

    def param_name(self, name: str, ns: str, node: _Node | None) -> Keys:
        """The full name of a parameter, as segments."""
        if name.startswith("~"):
            if node is None:
                raise _ElementError(f"private name {name!r} outside a <node>")
            return _segs(_join(node.name, name[1:]))
        if name.startswith("/"):
            return _segs(name)
        return _segs(_join(ns, name))

    def param(self, elem: ET.Element, ns: str, node: _Node | None) -> None:
        name = self.attr(elem, "name")
        if not name:
            raise _ElementError("needs a name")
        for other in ("command", "textfile", "binfile"):
            if elem.get(other) is not None:
                self.warn(elem, name, f"<param {other}=...>: not supported: navexec runs no "
                                      "commands and reads no files for a parameter; not set")
                return
        raw = self.attr(elem, "value")
        if raw is None:
            raise _ElementError(f"'{name}' needs a value")
        try:
            value = roslaunch_value(raw, self.attr(elem, "type", "auto") or "auto")
        except ConfigError as exc:
            raise _ElementError(f"'{name}': {'; '.join(exc.problems)}") from None
        except ValueError as exc:
            raise _ElementError(f"'{name}': {exc}") from None
        self.entries.append((self.param_name(name, ns, node), value, self.path, self.line(elem)))

    def rosparam(self, elem: ET.Element, ns: str, node: _Node | None) -> None:
        command = self.attr(elem, "command", "load")
        if command != "load":
            self.warn(elem, "", f"<rosparam command={command!r}>: not supported: only "
                                "load sets parameters; ignored")
            return
        sub = self.attr(elem, "ns")
        base = ns if node is None else node.name
        where = _join(base, sub) if sub else base
        param = self.attr(elem, "param")
        subst = (self.attr(elem, "subst_value", "false") or "false").strip().lower()
        file = self.attr(elem, "file")
        if file is not None:
            target = Path(file)
            if not target.is_absolute():  # shown as the launch file's path is
                target = Path(self.path).parent / target
            try:
                text = read_input_text(target, "yaml")
            except InputLimitError as exc:
                raise _ElementError(f"file={file!r}: {exc.problem}") from None
            except FileNotFoundError:
                raise _ElementError(f"file={file!r}: file not found ({target})") from None
            except (OSError, UnicodeDecodeError) as exc:
                raise _ElementError(f"file={file!r}: cannot read it: {exc}") from None
            source, offset = str(target), 0
        else:
            text = elem.text or ""
            source = self.path
            offset = self.starts.get(id(elem), (0, 1))[1] - 1
            if not text.strip():
                raise _ElementError("has neither a file nor YAML text")
        if subst in ("true", "1"):
            text = self.subst(text, elem, "text")
        try:
            data, lines, dups = parse_yaml(text, source)
        except ConfigError as exc:
            raise _ElementError("; ".join(exc.problems)) from None
        for d in dups:
            self.warnings.append(("", d, source, None))
        prefix = _segs(where)
        if param:
            prefix = self.param_name(param, where, node)
            self.entries.append((prefix, data, source, self.line(elem) if file is None
                                 else None))
            return
        if data is None:
            return  # an empty file sets nothing, as in roslaunch
        if not isinstance(data, Mapping):
            raise _ElementError(f"the YAML of {file or 'its text'} must be a mapping (or give "
                           "param=...)")
        for keys, value in _leaves(data, ()):
            line = lines.get(keys)
            self.entries.append(((*prefix, *keys), value, source,
                                 None if line is None else line + offset))

    # -- the result --------------------------------------------------------------

    def documents(self) -> list[LaunchDoc]:
        """The entries of the known nodes as documents, one per run of one file."""
        by_name = {_segs(n.name): n for n in self.nodes if n.section is not None}
        docs: list[LaunchDoc] = []
        seen: dict[tuple[str, Keys], int | None] = {}
        for keys, value, file, line in self.entries:
            node = next((n for prefix, n in by_name.items()
                         if keys[:len(prefix)] == prefix and len(keys) > len(prefix)), None)
            if node is None:
                self.warnings.append(("/".join(keys), "not loaded: not a parameter of an "
                                      "amcl or move_base node in this file", file, line))
                continue
            doc_keys = (node.section or "", *keys[len(_segs(node.name)):])
            if not docs or docs[-1].file != file:
                docs.append(LaunchDoc(file))
            doc = docs[-1]
            if (file, doc_keys) in seen:
                first = seen[(file, doc_keys)]
                doc.dups.append(f"{'.'.join(doc_keys)}: given twice (lines {first} and "
                                f"{line}); the second value is used")
            seen[(file, doc_keys)] = line
            _put(doc, doc_keys, value, line, node.line if file == self.path else None)
        return docs


def _join(ns: str, name: str) -> str:
    """roslaunch's name join: ``/a`` + ``b`` = ``/a/b``; an absolute name stays."""
    if name.startswith("/"):
        return name
    return f"{ns.rstrip('/')}/{name}"


def _segs(name: str) -> Keys:
    return tuple(s for s in name.split("/") if s)


def _leaves(data: Mapping[Any, Any], keys: tuple[Any, ...]) -> list[tuple[tuple[Any, ...], Any]]:
    """Every non-mapping value (and empty mapping) below ``data`` with its key path."""
    out: list[tuple[tuple[Any, ...], Any]] = []
    for k, v in data.items():
        if isinstance(v, Mapping) and v:
            out.extend(_leaves(v, (*keys, k)))
        else:
            out.append(((*keys, k), v))
    return out


def _put(doc: LaunchDoc, keys: tuple[Any, ...], value: Any, line: int | None,
         node_line: int | None) -> None:
    """Set ``keys`` in ``doc.data`` (mappings made on the way) and note the lines."""
    d: Any = doc.data
    for i, k in enumerate(keys[:-1]):
        here = keys[:i + 1]
        if not isinstance(d.get(k), dict):
            d[k] = {}
        if here not in doc.lines:
            known = line if i else (node_line or line)
            if known is not None:
                doc.lines[here] = known
        d = d[k]
    d[keys[-1]] = dict(value) if isinstance(value, Mapping) else value
    if line is not None:
        doc.lines[keys] = line


def read_launch(path: str | os.PathLike[str], args: Mapping[str, str] | None = None
                ) -> LaunchParams:
    """The amcl and move_base parameters a roslaunch XML file sets, as documents.

    ``args`` overrides ``<arg default=...>`` values (roslaunch's ``name:=value``).
    Raises :class:`ConfigError` naming the file and the line of every problem (XML
    syntax, an undeclared ``$(arg)``, a value not of its ``type``, a missing
    ``<rosparam file>``).
    """
    source = str(path)
    try:
        text = read_input_text(path, "yaml")
    except InputLimitError as exc:
        raise ConfigError([exc.problem], source=source) from None
    except FileNotFoundError:
        raise ConfigError(["file not found"], source=source) from None
    except IsADirectoryError:
        raise ConfigError(["is a directory, not a launch file"], source=source) from None
    except UnicodeDecodeError as exc:
        raise ConfigError([f"not UTF-8 text (bad byte at offset {exc.start})"],
                          source=source) from None
    except OSError as exc:
        raise ConfigError([f"cannot read the file: {exc.strerror or exc}"],
                          source=source) from None
    reader = _Reader(source, args or {})
    root = reader.parse(text)
    if root.tag != "launch":
        raise ConfigError([f"line {reader.line(root) or 1}: the root element must be "
                           f"<launch>, got <{root.tag}>"], source=source)
    reader.walk(root, "/", None)
    if reader.problems:
        raise ConfigError(reader.problems, source=source)
    docs = reader.documents()
    if not any(n.section for n in reader.nodes):
        reader.warnings.append(("", "has no amcl or move_base node: no parameters loaded",
                                source, None))
    return LaunchParams(docs, reader.warnings)
