"""``navexec log`` and ``navexec record``: recordings of drives (placeholder)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Nothing yet."""
