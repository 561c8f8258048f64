"""The one error type of the log readers and writers (ROS bags, CARMEN logs)."""

from __future__ import annotations

from navexec.nav_stack.errors import InputError


class LogError(InputError):
    """A recording is missing, malformed or truncated; the message names the file and
    the line or message index.

    It is an :class:`~nav_stack.errors.InputError` (so a ``ValueError``): the command
    line prints it as one message with exit code 2, never a traceback.
    """
