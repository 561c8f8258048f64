"""Shared test helpers: paths of the test data copied into the repository, and a reader
of a pseudo-terminal for the tests that drive ``navexec teleop`` through one."""

from __future__ import annotations

import os
import re
import select
import time
from collections.abc import Callable
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture
def data_dir() -> Path:
    """Folder of the test data (maps, parameter files) shipped in the repo."""
    return DATA


def _read_until(fd: int, pattern: str, timeout: float) -> str:
    buf, end = "", time.monotonic() + timeout
    while time.monotonic() < end:
        r, _, _ = select.select([fd], [], [], 0.1)
        if r:
            try:
                buf += os.read(fd, 4096).decode(errors="ignore")
            except OSError:
                break
            if re.search(pattern, buf):
                return buf
    return buf


@pytest.fixture
def read_until() -> Callable[[int, str, float], str]:
    """``read_until(fd, pattern, timeout)``: what a terminal printed until ``pattern``
    appeared (or the timeout passed, or the other side closed)."""
    return _read_until
