"""Writing output files so that a crash never leaves half of one.

Every file navexec writes (maps, summaries, JSON reports, trajectories) goes to a
temporary name in the same directory, is flushed to disk, and is then renamed over the
target: a reader sees the old file or the new one, never a torn one. Output paths are
checked before the work that fills them starts (:func:`check_output_path`), so a typo
in ``--json`` fails at once with exit 2 instead of after a two-hour matrix.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from navexec.nav_stack.errors import InputError


class OutputPathError(InputError):
    """An output path that cannot be written (names the path and why)."""


def check_output_path(path: str | os.PathLike[str], what: str = "output file") -> Path:
    """``path`` as a :class:`Path` if a file can be written there, else
    :class:`OutputPathError` naming ``what``, the path and the reason.

    Checks that the parent directory exists and is writable and that the target is
    not a directory or a special file; it writes nothing.
    """
    p = Path(path)
    if str(path) == "":
        raise OutputPathError(f"{what}: the path is empty")
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise OutputPathError(f"{what} {p}: is a directory")
    if p.exists() and not p.is_file():
        raise OutputPathError(f"{what} {p}: is not a regular file (a device, FIFO or socket)")
    if not parent.is_dir():
        raise OutputPathError(f"{what} {p}: the directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what} {p}: the directory {parent} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{what} {p}: the file is not writable")
    return p


def write_atomic(path: str | os.PathLike[str], data: bytes | str,
                 encoding: str = "utf-8") -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename.

    The temporary file lies beside the target (a rename is atomic only within one
    file system), is fsynced before the rename, and is removed if anything fails.
    An existing target keeps its permission bits.
    """
    p = Path(path)
    blob = data.encode(encoding) if isinstance(data, str) else bytes(data)
    parent = p.parent if str(p.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(blob)
            fh.flush()
            os.fsync(fh.fileno())
        mode = p.stat().st_mode & 0o777 if p.exists() else 0o666 & ~_umask()
        os.chmod(tmp, mode)
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(parent)
    return p


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_dir(directory: Path) -> None:
    """Make a rename durable (best effort: not every file system allows it)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


__all__ = ["OutputPathError", "check_output_path", "write_atomic"]
