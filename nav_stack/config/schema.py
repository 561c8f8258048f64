"""Declarative parameter tables and the checker that holds values against them.

A table maps each parameter name to a :class:`Param`: how to convert and check a raw
YAML value, its default and a one-line meaning. :func:`check_table` walks one mapping
of a file against a table, converts every known value, and reports every problem in
a :class:`Report` instead of stopping at the first: a wrong type or a value out of
range is an error naming its key path ("amcl.kld_err: must be in (0, 1), got 1.5");
an unknown key is a warning with the closest known name.

Values that passed are kept as :class:`Given` (value plus where it was written), so
later checks that involve several keys, or several files, can still say where each
value came from.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import reprlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

# --------------------------------------------------------------------------- reporting


class BadValueError(Exception):
    """Raised by a converter: the value is wrong; the text says why (without the key)."""


@dataclass(frozen=True)
class Ctx:
    """Where a value sits: the file, its line map, the shown key path, the file's keys.

    ``path`` is what messages show (it may carry the implied ROS namespace of a file
    that has none); ``keys`` are the keys inside the file, used to find the line.
    """

    file: str | None = None
    lines: Mapping[tuple[Any, ...], int] = field(default_factory=dict, repr=False)
    path: str = ""
    keys: tuple[Any, ...] = ()

    def child(self, key: Any) -> Ctx:
        """Context of ``key`` inside this mapping (or index inside this list)."""
        if isinstance(key, int):
            shown = f"{self.path}[{key}]"
        else:
            shown = f"{self.path}.{key}" if self.path else str(key)
        return Ctx(self.file, self.lines, shown, (*self.keys, key))

    @property
    def line(self) -> int | None:
        """Line (1-based) of this key in its file, when known."""
        return self.lines.get(self.keys)


Entry = tuple[str, str, "str | None", "int | None"]


class Report:
    """Collects errors and warnings, each once, in the order they were found.

    Entries are kept as (key path, message, file, line) and rendered as text on
    demand: with ``multi`` (several files in one load) a location names the file as
    well as the line. A ``quiet`` report drops everything.
    """

    def __init__(self, multi: bool = False, quiet: bool = False) -> None:
        self.multi = multi
        self.quiet = quiet
        self.error_entries: list[Entry] = []
        self.warning_entries: list[Entry] = []

    def where(self, file: str | None, line: int | None) -> str:
        """The location suffix of a message: " (line 7)" or " (file.yaml, line 7)"."""
        if self.multi and file:
            return f" ({file}, line {line})" if line else f" ({file})"
        return f" (line {line})" if line else ""

    def render(self, entry: Entry) -> str:
        """The text of one entry: ``key.path: message (line N)``."""
        path, message, file, line = entry
        return (f"{path}: {message}" if path else message) + self.where(file, line)

    @property
    def errors(self) -> list[str]:
        return [self.render(e) for e in self.error_entries]

    @property
    def warnings(self) -> list[str]:
        return [self.render(e) for e in self.warning_entries]

    def _add(self, bucket: list[Entry], entry: Entry) -> None:
        if not self.quiet and entry not in bucket:
            bucket.append(entry)

    def error(
        self, path: str, message: str, file: str | None = None, line: int | None = None
    ) -> None:
        """Record ``path: message`` as an error."""
        self._add(self.error_entries, (path, message, file, line))

    def warn(
        self, path: str, message: str, file: str | None = None, line: int | None = None
    ) -> None:
        """Record ``path: message`` as a warning."""
        self._add(self.warning_entries, (path, message, file, line))

    def error_for(self, path: str, message: str, given: Given | None) -> None:
        """Record an error located where ``given`` was written (if it was)."""
        self.error(path, message, given.file if given else None, given.line if given else None)

    def warn_for(self, path: str, message: str, given: Given | None) -> None:
        """Record a warning located where ``given`` was written (if it was)."""
        self.warn(path, message, given.file if given else None, given.line if given else None)

    def error_at(self, ctx: Ctx, message: str) -> None:
        """Record an error about the value at ``ctx``."""
        self.error(ctx.path, message, ctx.file, ctx.line)

    def warn_at(self, ctx: Ctx, message: str) -> None:
        """Record a warning about the value at ``ctx``."""
        self.warn(ctx.path, message, ctx.file, ctx.line)


@dataclass(frozen=True)
class Given:
    """A value that passed its checks, with the key path, file and line it came from."""

    value: Any
    path: str
    file: str | None = None
    line: int | None = None

    @staticmethod
    def at(value: Any, ctx: Ctx) -> Given:
        return Given(value, ctx.path, ctx.file, ctx.line)


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 6, 6, 4
_REPR.maxstring, _REPR.maxother = 48, 48


def _short(value: Any, limit: int) -> str:
    try:
        text = _REPR.repr(value)
    except Exception:  # a broken __repr__ of some object handed in from Python
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def describe(value: Any, limit: int = 60) -> str:
    """Short text of a value and its YAML-ish type for messages: ``'many' (str)``."""
    if value is None:
        return "nothing (null)"
    return f"{_short(value, limit)} ({type(value).__name__})"


def show(value: Any, limit: int = 60) -> str:
    """Short text of a value for messages, without its type."""
    if isinstance(value, bool | int | float):
        return str(value)
    return _short(value, limit)


def suggest(name: str, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest known name, or an empty string."""
    close = difflib.get_close_matches(
        name, [k for k in known if isinstance(k, str)], n=1, cutoff=0.7
    )
    return f" (did you mean '{close[0]}'?)" if close else ""


def unknown_key(name: str, known: Iterable[str], what: str = "key") -> str:
    """The text of an unknown-key warning, with a suggestion when one is close."""
    return f"unknown {what}{suggest(name, known)}"


# --------------------------------------------------------------------------- converters

Converter = Callable[[Any], Any]


@dataclass(frozen=True)
class Param:
    """One parameter: converter (raises :class:`BadValueError`), default, kind and meaning.

    ``unsupported``: empty for a parameter that acts as its meaning says; otherwise
    what navexec does instead (a ROS parameter it accepts, so that a ROS file loads,
    but does not honour). A file that sets such a parameter to anything but
    ``acts_as`` (the value whose meaning navexec's behaviour matches, or a frozenset
    of them; :data:`ANY`: none does) gets a "not supported" warning with that text.
    """

    convert: Converter
    default: Any
    kind: str
    doc: str
    unsupported: str = ""
    acts_as: Any = None


#: ``acts_as`` of a parameter whose every value asks for something navexec does not do.
ANY = object()


def not_supported(param: Param, instead: str, acts_as: Any = None) -> Param:
    """``param`` marked as accepted but not honoured; ``instead`` says what navexec
    does; ``acts_as`` the value navexec behaves as (default: the parameter's default)."""
    return dataclasses.replace(param, unsupported=instead,
                               acts_as=param.default if acts_as is None else acts_as)


def asks_unsupported(param: Param, value: Any) -> bool:
    """Whether ``value`` of ``param`` asks for something navexec does not do."""
    if not param.unsupported:
        return False
    if isinstance(param.acts_as, frozenset):
        return value not in param.acts_as
    return param.acts_as is ANY or value != param.acts_as


@dataclass(frozen=True)
class Group:
    """A nested mapping of parameters (e.g. ``lidar.mount``)."""

    table: Mapping[str, Param | Group]
    doc: str


Table = Mapping[str, "Param | Group"]


def _fmt_bound(b: float) -> str:
    return f"{b:g}"


def _interval(gt: float | None, ge: float | None, lt: float | None, le: float | None) -> str:
    low = (gt, "(") if gt is not None else (ge, "[") if ge is not None else None
    high = (lt, ")") if lt is not None else (le, "]") if le is not None else None
    if low and high:
        return f"must be in {low[1]}{_fmt_bound(low[0])}, {_fmt_bound(high[0])}{high[1]}"
    if low:
        return f"must be {'>' if low[1] == '(' else '>='} {_fmt_bound(low[0])}"
    if high:
        return f"must be {'<' if high[1] == ')' else '<='} {_fmt_bound(high[0])}"
    return ""


def _check_range(
    v: float, orig: Any, gt: float | None, ge: float | None, lt: float | None, le: float | None
) -> None:
    ok = (
        (gt is None or v > gt)
        and (ge is None or v >= ge)
        and (lt is None or v < lt)
        and (le is None or v <= le)
    )
    if not ok:
        raise BadValueError(f"{_interval(gt, ge, lt, le)}, got {show(orig)}")


def to_float(value: Any, *, finite: bool = True) -> float:
    """A YAML number as float; bools, strings and (unless allowed) NaN/inf are refused."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise BadValueError(f"must be a number, got {describe(value)}")
    try:
        v = float(value)
    except OverflowError:
        raise BadValueError(f"is too large, got {show(value)}") from None
    if finite and not math.isfinite(v):
        raise BadValueError(f"must be a finite number, got {show(value)}")
    return v


def to_int(value: Any) -> int:
    """A YAML integer; a float with an integral value (``55.0``) is taken as that integer."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise BadValueError(f"must be an integer, got {describe(value)}")
    if isinstance(value, float):
        if not math.isfinite(value) or not value.is_integer():
            raise BadValueError(f"must be an integer, got {describe(value)}")
        return int(value)
    return value


def real(
    default: float,
    doc: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
) -> Param:
    """A float parameter (ints are accepted) with an optional range."""

    def convert(value: Any) -> float:
        v = to_float(value)
        _check_range(v, value, gt, ge, lt, le)
        return v

    return Param(convert, float(default), "float", doc)


def integer(
    default: int,
    doc: str,
    *,
    gt: int | None = None,
    ge: int | None = None,
    lt: int | None = None,
    le: int | None = None,
    choices: Sequence[int] | None = None,
) -> Param:
    """An int parameter (bools refused) with an optional range or set of choices."""

    def convert(value: Any) -> int:
        v = to_int(value)
        if choices is not None and v not in choices:
            raise BadValueError(f"must be one of {', '.join(map(str, choices))}, got {show(value)}")
        _check_range(v, value, gt, ge, lt, le)
        return v

    return Param(convert, int(default), "int", doc)


def boolean(default: bool, doc: str) -> Param:
    """A YAML bool (true/false; PyYAML also reads yes/no/on/off as bools)."""

    def convert(value: Any) -> bool:
        if not isinstance(value, bool):
            raise BadValueError(f"must be true or false, got {describe(value)}")
        return value

    return Param(convert, bool(default), "bool", doc)


def string(
    default: str,
    doc: str,
    *,
    choices: Sequence[str] | None = None,
    pattern: str | None = None,
    nonempty: bool = False,
) -> Param:
    """A string parameter, optionally one of ``choices`` or matching ``pattern``."""
    regex = re.compile(pattern) if pattern else None

    def convert(value: Any) -> str:
        if not isinstance(value, str):
            raise BadValueError(f"must be a string, got {describe(value)}")
        if choices is not None and value not in choices:
            hint = suggest(value, choices)
            raise BadValueError(f"must be one of {', '.join(choices)}, got {show(value)}{hint}")
        if nonempty and not value.strip():
            raise BadValueError("must not be empty")
        if regex is not None and not regex.fullmatch(value):
            raise BadValueError(f"is not of the form {pattern}, got {show(value)}")
        return value

    return Param(convert, default, "str", doc)


def custom(convert: Converter, default: Any, kind: str, doc: str) -> Param:
    """A parameter with its own converter (lists, polygons, quaternions, ...)."""
    return Param(convert, default, kind, doc)


def number_list(value: Any, n: int | None = None, what: str = "list") -> tuple[float, ...]:
    """A YAML list of finite numbers (exactly ``n`` when given) as a tuple of floats."""
    if not isinstance(value, list | tuple):
        raise BadValueError(f"must be a {what}, got {describe(value)}")
    if n is not None and len(value) != n:
        raise BadValueError(f"must be a {what}, got {len(value)} values")
    out = []
    for i, item in enumerate(value):
        try:
            out.append(to_float(item))
        except BadValueError as exc:
            raise BadValueError(f"item {i} {exc}") from None
    return tuple(out)


# --------------------------------------------------------------------------- results


def freeze(value: Any) -> Any:
    """Lists become tuples, so a loaded configuration cannot be changed by accident."""
    if isinstance(value, list | tuple):
        return tuple(freeze(v) for v in value)
    return value


def thaw(value: Any) -> Any:
    """JSON-ready copy: Sections become dicts, tuples become lists."""
    if isinstance(value, Section):
        return value.to_dict()
    if isinstance(value, Mapping):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [thaw(v) for v in value]
    return value


class Section(Mapping[str, Any]):
    """Read-only parameters of one section: ``s["sim_time"]`` or ``s.sim_time``.

    ``key_path`` is the section's name ("DWAPlannerROS", "lidar.mount");
    :meth:`is_set` tells a value written in a file from a default.
    """

    __slots__ = ("_given", "_key_path", "_values")

    def __init__(self, key_path: str, values: Mapping[str, Any], given: Iterable[str] = ()) -> None:
        object.__setattr__(self, "_key_path", key_path)
        object.__setattr__(self, "_values", {k: freeze(v) for k, v in values.items()})
        object.__setattr__(self, "_given", frozenset(given))

    @property
    def key_path(self) -> str:
        """Dotted name of this section."""
        return self._key_path

    def is_set(self, key: str) -> bool:
        """True when ``key`` was written in a file (False: it holds its default)."""
        return key in self._given

    def __getitem__(self, key: str) -> Any:
        return self._values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __getattr__(self, key: str) -> Any:
        if key.startswith("__"):  # protocols (copy, pickle) are not parameters
            raise AttributeError(key)
        try:
            return self._values[key]
        except KeyError:
            raise AttributeError(f"{self._key_path} has no parameter {key!r}") from None

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self._key_path, self._values, self._given))

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError(f"{self._key_path} is read-only")

    def __delattr__(self, key: str) -> None:
        raise AttributeError(f"{self._key_path} is read-only")

    def __repr__(self) -> str:
        return f"Section({self._key_path!r}, {self._values!r})"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready plain dict of the values (nested sections included)."""
        return {k: thaw(v) for k, v in self._values.items()}


# --------------------------------------------------------------------------- checking

#: A mapping of checked values: name -> Given, or name -> nested mapping for a Group.
Checked = dict[str, Any]

UnknownHandler = Callable[[str, Any, Ctx], bool]


def check_table(
    table: Table,
    body: Any,
    ctx: Ctx,
    rep: Report,
    *,
    aliases: Mapping[str, tuple[str, bool]] | None = None,
    on_unknown: UnknownHandler | None = None,
) -> Checked:
    """Check one mapping of a file against ``table``; return the values that passed.

    ``aliases`` maps another accepted name to ``(canonical name, deprecated)``; a
    deprecated one gives a warning. ``on_unknown(key, value, ctx)`` may take a key
    the table does not know (returning True); otherwise it is warned about.
    """
    if body is None:
        return {}
    if not isinstance(body, Mapping):
        rep.error_at(ctx, f"must be a mapping of parameters, got {describe(body)}")
        return {}
    out: Checked = {}
    known = [*table.keys(), *(aliases or {}).keys()]
    for key, value in body.items():
        if not isinstance(key, str):
            rep.error_at(ctx, f"key {key!r} is not a string")
            continue
        c = ctx.child(key)
        name = key
        if aliases and key in aliases:
            name, deprecated = aliases[key]
            if name in body:
                rep.warn_at(c, f"ignored: '{name}' is also given and is used")
                continue
            if deprecated:
                rep.warn_at(c, f"deprecated name, use '{name}'")
        spec = table.get(name)
        if spec is None:
            if on_unknown is not None and on_unknown(key, value, c):
                continue
            rep.warn_at(c, unknown_key(key, known))
            continue
        if isinstance(spec, Group):
            out[name] = check_table(spec.table, value, c, rep)
            continue
        try:
            out[name] = Given.at(spec.convert(value), c)
        except BadValueError as exc:
            rep.error_at(c, str(exc))
            continue
        if asks_unsupported(spec, out[name].value):
            rep.warn_at(c, f"not supported: {spec.unsupported}")
    return out


def defaults_of(table: Table) -> dict[str, Any]:
    """The default value of every parameter of a table (nested for groups)."""
    return {
        k: defaults_of(p.table) if isinstance(p, Group) else p.default for k, p in table.items()
    }


def merge_checked(base: Checked, over: Checked) -> Checked:
    """``over`` laid on ``base``: later values win, nested groups merge key by key."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge_checked(out[k], v)
        else:
            out[k] = v
    return out


def build_section(key_path: str, table: Table, checked: Checked) -> Section:
    """Defaults of ``table`` overlaid with ``checked`` values, as a :class:`Section`."""
    values: dict[str, Any] = {}
    given: list[str] = []
    for k, p in table.items():
        got = checked.get(k)
        if isinstance(p, Group):
            values[k] = build_section(f"{key_path}.{k}", p.table, got or {})
            if got:
                given.append(k)
        elif isinstance(got, Given):
            values[k] = got.value
            given.append(k)
        else:
            values[k] = p.default
    return Section(key_path, values, given)


def ref(section: str, key: str, checked: Checked) -> str:
    """Key path of a value for messages: where it was written, else ``section.key``."""
    got = checked.get(key)
    return got.path if isinstance(got, Given) else f"{section}.{key}"
