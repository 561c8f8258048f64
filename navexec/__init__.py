"""navexec: a mission executive for autonomous differential-drive robots.

One installed package whose subpackages are the repository's top-level folders:
``navexec.nav_stack`` (algorithms and data), ``navexec.hardware`` (devices and their
simulated twins), ``navexec.behaviours`` (the tree's nodes), ``navexec.executive``
(trees, the tick loop, the command line) and ``navexec.missions`` (shipped missions,
worlds and robot profiles). An install maps them here (``pyproject.toml``'s
``package-dir``); run from a source checkout, the checkout's folders are found too.
"""

from __future__ import annotations

from pathlib import Path

__version__ = "0.1.0"

_CHECKOUT = Path(__file__).resolve().parent.parent
if not (Path(__file__).resolve().parent / "nav_stack").is_dir() and (
        _CHECKOUT / "nav_stack" / "__init__.py").is_file():
    # a source checkout (or an editable install reached through it): the subpackages
    # are the folders beside this one
    __path__.append(str(_CHECKOUT))  # type: ignore[name-defined]
