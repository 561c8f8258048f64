"""``navexec bench``: every hot path timed in one run.

Each entry is a function that sets up its inputs once and returns the callable to
time (plus, optionally, extra fields for the report). The runner warms each entry
up, then times repeated calls and reports the median, p99 and max in milliseconds of
wall time (:func:`time.perf_counter`) and, beside them, the median and p99 of the
calling thread's CPU time (:func:`time.thread_time`): on a shared machine wall time
is inflated by other processes, CPU time much less so.
Entries register with :func:`entry`; modules listed in :data:`ENTRY_MODULES` are
imported so their entries exist.
"""

from __future__ import annotations

import importlib
import json
import os
import platform
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Modules that define bench entries (imported lazily by :func:`registry`).
ENTRY_MODULES: tuple[str, ...] = (
    "navexec.executive.bench_entries",
    "navexec.executive.bench_lidar",
    "navexec.executive.bench_qr",
    "navexec.executive.bench_sim",
    "navexec.executive.bench_costmap",
    "navexec.executive.bench_planner",
    "navexec.executive.bench_amcl",
    "navexec.executive.bench_dwa",
    "navexec.executive.bench_slam",
    "navexec.executive.bench_people",
)

Setup = Callable[[], "Callable[[], Any] | tuple[Callable[[], Any], Callable[[], None]]"]


@dataclass
class Entry:
    """A named benchmark: ``setup()`` returns the callable to time, or
    ``(callable, teardown)``."""

    name: str
    setup: Setup
    repeats: int = 200
    quick_repeats: int = 30
    warmup: int = 5
    description: str = ""


@dataclass
class Result:
    """Timings of one entry in milliseconds."""

    name: str
    median_ms: float
    p99_ms: float
    max_ms: float
    mean_ms: float
    runs: int
    description: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    cpu_median_ms: float = float("nan")
    cpu_p99_ms: float = float("nan")

    def as_dict(self) -> dict[str, Any]:
        d = {
            "name": self.name,
            "median_ms": self.median_ms,
            "p99_ms": self.p99_ms,
            "max_ms": self.max_ms,
            "mean_ms": self.mean_ms,
            "runs": self.runs,
            "cpu_median_ms": self.cpu_median_ms,
            "cpu_p99_ms": self.cpu_p99_ms,
            "description": self.description,
        }
        d.update(self.extra)
        return d


_REGISTRY: dict[str, Entry] = {}


def entry(
    name: str, repeats: int = 200, quick_repeats: int = 30, warmup: int = 5, description: str = ""
) -> Callable[[Setup], Setup]:
    """Decorator: register ``setup`` as the bench entry ``name``."""

    def deco(setup: Setup) -> Setup:
        _REGISTRY[name] = Entry(name, setup, repeats, quick_repeats, warmup, description)
        return setup

    return deco


def registry() -> dict[str, Entry]:
    """Every registered entry, by name."""
    for mod in ENTRY_MODULES:
        importlib.import_module(mod)
    return dict(_REGISTRY)


def machine_info() -> dict[str, Any]:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    blas = "unknown"
    try:
        from threadpoolctl import threadpool_info  # optional

        libs = [f"{i.get('internal_api')} {i.get('version')}" for i in threadpool_info()]
        blas = ", ".join(libs) or blas
    except ImportError:
        cfg = np.show_config(mode="dicts") if hasattr(np, "show_config") else None
        if isinstance(cfg, dict):
            b = cfg.get("Build Dependencies", {}).get("blas", {})
            blas = f"{b.get('name', '?')} {b.get('version', '')}".strip()
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "blas": blas,
        "platform": platform.platform(),
    }


def run_entry(e: Entry, quick: bool = False) -> Result:
    """Set up, warm up and time one entry."""
    import inspect

    # a setup may take ``quick`` (e.g. to run a shorter scenario)
    takes_quick = "quick" in inspect.signature(e.setup).parameters
    made = e.setup(quick=quick) if takes_quick else e.setup()
    fn, teardown = made if isinstance(made, tuple) else (made, None)
    try:
        for _ in range(e.warmup):
            fn()
        n = e.quick_repeats if quick else e.repeats
        times = np.empty(n)
        cpu = np.empty(n)
        extra: dict[str, Any] = {}
        for i in range(n):
            t0, c0 = time.perf_counter(), time.thread_time()
            out = fn()
            times[i] = time.perf_counter() - t0
            cpu[i] = time.thread_time() - c0
            if isinstance(out, dict):
                extra = dict(out)
                # an entry that must do untimed work each call times itself
                if "elapsed_s" in extra:
                    times[i] = float(extra.pop("elapsed_s"))
                    cpu[i] = float(extra.pop("cpu_s", times[i]))
    finally:
        if teardown is not None:
            teardown()
    ms = times * 1e3
    cpu_ms = cpu * 1e3
    return Result(
        name=e.name,
        median_ms=float(np.median(ms)),
        p99_ms=float(np.percentile(ms, 99)),
        max_ms=float(ms.max()),
        mean_ms=float(ms.mean()),
        runs=n,
        description=e.description,
        extra=extra,
        cpu_median_ms=float(np.median(cpu_ms)),
        cpu_p99_ms=float(np.percentile(cpu_ms, 99)),
    )


#: Called after each entry with its result, its number (from 1), the number of entries
#: and the entry's wall time in seconds (setup, warm-up and runs).
Progress = Callable[[Result, int, int, float], None]


def run(names: Iterable[str] | None = None, quick: bool = False,
        progress: Progress | None = None) -> list[Result]:
    """Run the named entries (all when None), in registration order, telling
    ``progress`` about each as it ends (a whole bench takes minutes)."""
    reg = registry()
    wanted = list(reg) if not names else list(names)
    unknown = [n for n in wanted if n not in reg]
    if unknown:
        raise KeyError(f"unknown bench entries {unknown}; known: {sorted(reg)}")
    results = []
    for i, name in enumerate(wanted, start=1):
        t0 = time.perf_counter()
        results.append(run_entry(reg[name], quick))
        if progress is not None:
            progress(results[-1], i, len(wanted), time.perf_counter() - t0)
    return results


def format_row(r: Result, width: int) -> str:
    """One entry's line of :func:`format_table`, its name padded to ``width``."""
    value = r.extra.get("value")
    return (
        f"{r.name:<{width}}  {r.median_ms:>10.3f}  {r.p99_ms:>10.3f}  {r.max_ms:>10.3f}  "
        f"{r.cpu_median_ms:>10.3f}  {r.runs:>5}"
        + (f"  value {value:.2f}" if isinstance(value, int | float) else "")
    )


def format_table(results: list[Result], machine: dict[str, Any]) -> str:
    """The results as an aligned text table (also pasted into the README)."""
    w = max([len(r.name) for r in results] + [5])
    lines = [
        f"machine: {machine['cpu']}, {machine['cores']} cores, Python {machine['python']}, "
        f"numpy {machine['numpy']} ({machine['blas']})",
        f"{'entry':<{w}}  {'median ms':>10}  {'p99 ms':>10}  {'max ms':>10}  "
        f"{'cpu med ms':>10}  {'runs':>5}",
    ]
    lines.extend(format_row(r, w) for r in results)
    return "\n".join(lines)


def to_json(results: list[Result], machine: dict[str, Any]) -> str:
    """``{"machine": {...}, "entries": [{name, median_ms, p99_ms, ...}, ...]}``."""
    return json.dumps(
        {"machine": machine, "entries": [r.as_dict() for r in results]}, indent=2
    )
