"""Error types shared by the whole stack.

Bad input from outside (a file, a QR text, a packet, a command-line value) raises an
:class:`InputError` whose message names what was wrong and where. The command line
turns it into exit code 2; the executive logs it and carries on safely.
"""

from __future__ import annotations

import math


class InputError(ValueError):
    """Bad input from outside; the message names what was wrong and where."""


class MapError(InputError):
    """A map file (YAML or image) is missing, malformed or inconsistent."""


class ConfigError(InputError):
    """A robot profile or ROS parameter file has bad values; lists every problem."""

    def __init__(self, problems: list[str], source: str | None = None) -> None:
        self.problems = list(problems)
        self.source = source
        where = f"{source}: " if source else ""
        if len(self.problems) == 1:
            msg = f"{where}{self.problems[0]}"
        else:
            msg = f"{where}{len(self.problems)} problems:\n  " + "\n  ".join(self.problems)
        super().__init__(msg)


class FrameError(LookupError):
    """A transform was asked between frames that are unknown, unconnected or stale."""


def finite_floats(
    tokens: list[str], where: str, error: type[InputError] = InputError
) -> list[float]:
    """The words of a text line as finite floats, or ``error`` naming ``where`` and the
    first word that is not a number (for the line-based log and trajectory readers)."""
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        bad = next(t for t in tokens if not _is_float(t))
        raise error(f"{where}: {bad!r} is not a number") from None
    if not all(math.isfinite(v) for v in values):
        raise error(f"{where}: values must be finite")
    return values


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
