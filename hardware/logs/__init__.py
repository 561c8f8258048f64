"""Recorded drives on disk: read them into a :class:`nav_stack.drivelog.DriveLog`.

``read_log(path)`` picks the reader from the file: CARMEN logs (``.log``, ``.clf``,
optionally ``.gz``) go to :mod:`hardware.logs.carmen`; ROS bags (a ROS 1 ``.bag``
file, or a ROS 2 bag directory or its ``.mcap``/``.db3`` file) to
:mod:`hardware.logs.bag`. ``log_info(path)`` lists what a recording holds.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from navexec.nav_stack.drivelog import DriveLog

CARMEN_SUFFIXES = (".log", ".clf", ".log.gz", ".clf.gz", ".gz")


def is_carmen(path: str | os.PathLike[str]) -> bool:
    """True when ``path`` names a CARMEN log (by its suffix)."""
    name = Path(path).name.lower()
    return Path(path).is_file() and name.endswith(CARMEN_SUFFIXES)


def check_recording(path: str | os.PathLike[str]) -> None:
    """Refuse a recording that is a device, FIFO or socket, or holds one, before any
    reader opens it (a FIFO would block it for ever); InputError naming the file. A
    missing path is left to the readers' own messages."""
    from navexec.nav_stack.inputs import check_input_file

    p = Path(path)
    kind = "carmen_log" if p.name.lower().endswith(CARMEN_SUFFIXES) else "bag"
    try:
        if p.is_dir():
            for f in p.iterdir():
                if f.suffix in (".mcap", ".db3", ".yaml", ".bag") or f.name == "metadata.yaml":
                    check_input_file(f, "yaml" if f.suffix == ".yaml" else "bag")
        elif os.path.lexists(p):
            check_input_file(p, kind)
    except FileNotFoundError:
        return


def read_log(path: str | os.PathLike[str], **options: Any) -> DriveLog:
    """Read a recording (CARMEN log or ROS bag) into a DriveLog.

    ``options`` go to the reader (for bags: topic names and frames).
    """
    check_recording(path)
    if is_carmen(path):
        from navexec.hardware.logs.carmen import read_carmen

        return read_carmen(path, **options)
    from navexec.hardware.logs.bag import read_bag

    return read_bag(path, **options)


def log_info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """What a recording holds: streams, message counts, time span."""
    check_recording(path)
    if is_carmen(path):
        from navexec.hardware.logs.carmen import carmen_info

        return carmen_info(path)
    from navexec.hardware.logs.bag import bag_info

    return bag_info(path)
