"""``navexec tune``: search navigation parameters against a scenario suite (Optuna).

The **space** is a YAML file naming each parameter by its dotted name, a ROS one
(``DWAPlannerROS.path_distance_bias``) or navexec's (``navexec.line_up.tight_margin``),
with its range or its choices::

    params:
      DWAPlannerROS.path_distance_bias: {low: 16, high: 64}
      DWAPlannerROS.occdist_scale: {low: 0.005, high: 0.05, log: true}
      DWAPlannerROS.vx_samples: {choices: [6, 8, 10]}

The **suite** is cells of the scenario matrix (shell patterns, as ``scenarios --only``).
Each trial runs every cell on seeds drawn afresh from the tuning range (so no trial is
fitted to a fixed set), with the trial's values written as a ROS parameter file laid
over the robot's profile (exactly what ``navexec run --params`` takes).

The **objective**, lower is better: the share of feasible runs that failed first,
then the mean mission time, ``(1 − success rate) × 10⁴ + mean sim time (s)``
(missions last far less than 10⁴ s, so any gain in success outweighs any in time);
a trial with a collision is infeasible (Optuna's constraint), whatever its score. The
winner is then scored again, beside the reference profile, on a seed range no trial
saw, and written to ``--out`` with a report: the trials table (JSON, Markdown) and a
plot of the objective over the trials and the parameters' importance.
"""

from __future__ import annotations

import json
import math
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from navexec.nav_stack.errors import InputError

#: The objective's weight of one unit of failure rate against a second of mission time.
FAILURE_WEIGHT = 1e4


@dataclass(frozen=True)
class Param:
    """One searched parameter: its dotted name and its range or choices."""

    name: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False
    choices: tuple[Any, ...] | None = None

    def suggest(self, trial: Any) -> Any:
        """The trial's value of this parameter."""
        if self.choices is not None:
            return trial.suggest_categorical(self.name, list(self.choices))
        if self.integer:
            return trial.suggest_int(self.name, int(self.low), int(self.high), log=self.log)
        return trial.suggest_float(self.name, float(self.low), float(self.high), log=self.log)


def load_space(path: str | Path) -> list[Param]:
    """The parameters of a space file; an :class:`InputError` naming every problem."""
    from navexec.nav_stack.config.yamlio import read_yaml
    from navexec.nav_stack.errors import ConfigError

    try:
        data, _lines, _dups = read_yaml(Path(path))
    except ConfigError as exc:
        raise InputError(f"--space {path}: {'; '.join(exc.problems)}") from None
    return parse_space(data, str(path))


def parse_space(data: Any, source: str = "<space>") -> list[Param]:
    """The parameters of parsed space data (see the module docstring)."""
    problems: list[str] = []
    params = data.get("params") if isinstance(data, dict) else None
    if not isinstance(params, dict) or not params:
        raise InputError(f"{source}: needs 'params:', a mapping of dotted parameter names "
                         "to {low, high} or {choices}")
    out = []
    for name, spec in params.items():
        where = f"{source}: params.{name}"
        if not isinstance(name, str) or "." not in name:
            problems.append(f"{where}: a parameter is Namespace.name (e.g. "
                            "DWAPlannerROS.path_distance_bias)")
            continue
        if not isinstance(spec, dict):
            problems.append(f"{where}: must be {{low, high}} or {{choices}}, got {spec!r}")
            continue
        unknown = set(spec) - {"low", "high", "log", "choices"}
        if unknown:
            problems.append(f"{where}: unknown keys {sorted(unknown)}")
            continue
        if "choices" in spec:
            ch = spec["choices"]
            if not isinstance(ch, list) or not ch:
                problems.append(f"{where}.choices: must be a non-empty list")
                continue
            out.append(Param(name, choices=tuple(ch)))
            continue
        lo, hi = spec.get("low"), spec.get("high")
        nums = all(isinstance(v, int | float) and not isinstance(v, bool)
                   and math.isfinite(v) for v in (lo, hi))
        if not nums or not lo < hi:
            problems.append(f"{where}: needs finite numbers low < high, got {lo!r}, {hi!r}")
            continue
        log = bool(spec.get("log", False))
        if log and lo <= 0:
            problems.append(f"{where}: a log range needs low > 0, got {lo!r}")
            continue
        out.append(Param(name, float(lo), float(hi), log,
                         integer=isinstance(lo, int) and isinstance(hi, int)))
    if problems:
        raise InputError("; ".join(problems))
    return out


def params_document(values: dict[str, Any]) -> dict[str, Any]:
    """Dotted names and values as a nested ROS parameter mapping."""
    doc: dict[str, Any] = {}
    for name, value in sorted(values.items()):
        *path, key = name.split(".")
        node = doc
        for part in path:
            node = node.setdefault(part, {})
        node[key] = value.item() if hasattr(value, "item") else value
    return doc


def params_text(values: dict[str, Any], header: str = "") -> str:
    """A ROS parameter file (YAML) of the values, with an optional comment header."""
    import yaml

    lines = "".join(f"# {line}\n" for line in header.splitlines()) if header else ""
    return lines + yaml.safe_dump(params_document(values), sort_keys=True)


@dataclass
class Score:
    """A suite's outcome: success rate of the feasible runs, mean sim time, collisions."""

    success_rate: float
    mean_time_s: float
    collisions: int
    runs: int
    met: int

    @property
    def objective(self) -> float:
        """Lower is better (the module docstring)."""
        return (1.0 - self.success_rate) * FAILURE_WEIGHT + self.mean_time_s

    def to_json(self) -> dict[str, Any]:
        return {"success_rate": self.success_rate, "mean_time_s": self.mean_time_s,
                "collisions": self.collisions, "runs": self.runs, "met": self.met,
                "objective": self.objective}


def score(records: Sequence[dict[str, Any]]) -> Score:
    """The score of a suite's run records (feasible runs count for success and time)."""
    feasible = [r for r in records if r.get("feasible", True)]
    ok = sum(1 for r in feasible if r.get("success"))
    times = [float(r["sim_time_s"]) for r in feasible if r.get("sim_time_s") is not None]
    return Score(success_rate=ok / len(feasible) if feasible else 0.0,
                 mean_time_s=sum(times) / len(times) if times else FAILURE_WEIGHT,
                 collisions=sum(int(r.get("collisions") or 0) for r in records),
                 runs=len(records), met=sum(1 for r in records if r.get("met")))


def run_suite(cells: Sequence[Any], seeds: Sequence[int], text: str, jobs: int,
              cluster: str | None = None,
              on_done: Callable[[dict[str, Any], int, int], None] | None = None,
              ) -> list[dict[str, Any]]:
    """Every cell on every seed with the parameter file ``text`` laid over the profile."""
    import tempfile

    from navexec.executive.scenarios import make_jobs, run_jobs

    with tempfile.TemporaryDirectory(prefix="navexec-tune-") as folder:
        return run_jobs(make_jobs(cells, seeds, folder, text), jobs, on_done,
                        cluster=cluster)


def draw_seeds(rng: random.Random, tune_range: range, n: int) -> list[int]:
    """``n`` distinct seeds of the tuning range, drawn with ``rng`` (from the range
    itself: ``--tune-seeds`` may span 2^32 seeds, too many to list)."""
    return sorted(rng.sample(tune_range, min(n, len(tune_range))))


def tune(space: Sequence[Param], cells: Sequence[Any], trials: int, tune_range: range,
         seeds_per_trial: int, test_seeds: Sequence[int], jobs: int, out: Path,
         cluster: str | None = None, seed: int = 0,
         log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the search (the module docstring); write ``out`` and its report beside it
    (``out`` with ``.report.json``, ``.report.md`` and ``.report.png``); return the report."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    rng = random.Random(seed)
    sampler = optuna.samplers.TPESampler(seed=seed)  # constraints: Trial.set_constraint
    study = optuna.create_study(direction="minimize", sampler=sampler)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()

    def objective(trial: Any) -> float:
        values = {p.name: p.suggest(trial) for p in space}
        seeds = draw_seeds(rng, tune_range, seeds_per_trial)
        recs = run_suite(cells, seeds, params_text(values), jobs, cluster)
        sc = score(recs)
        trial.set_user_attr("collisions", sc.collisions)
        trial.set_constraint("collisions", float(sc.collisions))  # feasible: <= 0
        rows.append({"trial": trial.number, "seeds": seeds, **sc.to_json(), "params": values})
        log(f"trial {trial.number + 1}/{trials}: success {100 * sc.success_rate:.0f} %, "
            f"mean {sc.mean_time_s:.1f} s, collisions {sc.collisions} -> "
            f"objective {sc.objective:.1f} ({time.perf_counter() - t0:.0f} s so far)")
        return sc.objective

    study.optimize(objective, n_trials=trials)
    feasible = [t for t in study.trials if t.user_attrs.get("collisions", 0) == 0
                and t.value is not None]
    if not feasible:
        raise InputError("every trial collided: no parameter set to recommend; widen or "
                         "move the space")
    best = min(feasible, key=lambda t: (t.value, t.number))
    log(f"best: trial {best.number + 1}, objective {best.value:.1f}; re-scoring it and the "
        f"reference on the unseen seeds {test_seeds[0]}..{test_seeds[-1]}")
    winner = score(run_suite(cells, test_seeds, params_text(best.params), jobs, cluster))
    reference = score(run_suite(cells, test_seeds, "", jobs, cluster))
    header = (f"navexec tune: trial {best.number + 1} of {trials}, objective {best.value:.1f} "
              f"on the tuning seeds;\nunseen seeds {test_seeds[0]}..{test_seeds[-1]}: "
              f"success {100 * winner.success_rate:.0f} %, mean {winner.mean_time_s:.1f} s "
              f"(reference {100 * reference.success_rate:.0f} %, "
              f"{reference.mean_time_s:.1f} s)")
    out.write_text(params_text(best.params, header))
    report = {
        "space": [p.__dict__ for p in space], "cells": [c.name for c in cells],
        "trials": rows, "best": {"trial": best.number, "params": best.params,
                                 "objective": best.value},
        "unseen_seeds": list(test_seeds), "winner_unseen": winner.to_json(),
        "reference_unseen": reference.to_json(),
        "winner_at_least_as_good": winner.collisions == 0
        and winner.objective <= reference.objective,
        "importance": _importance(study),
        "wall_time_s": time.perf_counter() - t0,
    }
    base = out.with_suffix("")
    Path(f"{base}.report.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    Path(f"{base}.report.md").write_text(report_markdown(report))
    _plot(report, Path(f"{base}.report.png"))
    return report


def _importance(study: Any) -> dict[str, float]:
    """Each parameter's importance to the objective (Optuna's fANOVA), when it can tell."""
    import optuna

    try:
        return {k: float(v) for k, v in optuna.importance.get_param_importances(study).items()}
    except (RuntimeError, ValueError, ZeroDivisionError):  # too few distinct trials
        return {}


def report_markdown(report: dict[str, Any]) -> str:
    """The trials as a Markdown table, and the re-scoring."""
    names = [p["name"] for p in report["space"]]
    head = ["trial", "success", "mean s", "collisions", "objective", *names]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in report["trials"]:
        vals = [f"{r['params'][n]:.4g}" if isinstance(r["params"][n], float) else
                str(r["params"][n]) for n in names]
        lines.append(f"| {r['trial'] + 1} | {100 * r['success_rate']:.0f} % | "
                     f"{r['mean_time_s']:.1f} | {r['collisions']} | {r['objective']:.1f} | "
                     + " | ".join(vals) + " |")
    w, ref = report["winner_unseen"], report["reference_unseen"]
    lines += ["", f"Unseen seeds: winner {100 * w['success_rate']:.0f} % in "
              f"{w['mean_time_s']:.1f} s, reference {100 * ref['success_rate']:.0f} % in "
              f"{ref['mean_time_s']:.1f} s."]
    return "\n".join(lines) + "\n"


def _plot(report: dict[str, Any], path: Path) -> None:
    """Objective over the trials (and the best so far), and the importances."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6), gridspec_kw={"width_ratios": [3, 2]})
    xs = [r["trial"] + 1 for r in report["trials"]]
    ys = [r["objective"] for r in report["trials"]]
    best = [min(ys[: i + 1]) for i in range(len(ys))]
    a.plot(xs, ys, "o", color="#1565c0", label="trial")
    a.step(xs, best, where="post", color="#2e7d32", label="best so far")
    ref = report["reference_unseen"]["objective"]
    a.axhline(ref, color="#c62828", ls="--", lw=1, label="reference (unseen seeds)")
    a.set_yscale("log")  # a failed run adds 10^4 / runs: the scale spans both
    a.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    a.set_xlabel("trial")
    a.set_ylabel("objective (lower is better, log)")
    a.legend(fontsize=8)
    imp = report["importance"]
    if imp:
        names = list(imp)[::-1]
        b.barh([n.split(".", 1)[-1] for n in names], [imp[n] for n in names], color="#455a64")
        b.set_xlabel("importance")
    else:
        b.text(0.5, 0.5, "too few trials to rank", ha="center", va="center")
        b.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
