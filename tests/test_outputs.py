"""No data lost, the output half: output paths are checked before the work, every output
file is written through a temporary file and a rename, and Ctrl-C / SIGTERM end
``navexec run`` with its partial summary (on stdout and in ``--summary-json``)."""

from __future__ import annotations

import json
import os
import pty
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import navexec.executive.cli as cli

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"
INTEL = DATA / "radish" / "intel-corrected-first150.log.gz"
FR079 = DATA / "radish" / "freiburg-079-corrected-first300.log.gz"
MAP = DATA / "maps" / "depot.yaml"
NAVEXEC = [sys.executable, "-m", "navexec.executive.cli"]

#: Seconds a command may take to refuse a bad output path: its start-up (imports, 1-3 s
#: on an idle machine, much more on a loaded CI one), never the work itself.
REFUSE_WITHIN = 60.0


def navexec(args: list[str], timeout: float = REFUSE_WITHIN) -> subprocess.CompletedProcess:
    """``navexec ARGS`` in a subprocess, with a timeout."""
    return subprocess.run([*NAVEXEC, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


# --------------------------------------------------------------------------- checked first

#: (name, the arguments given the missing folder, the option the message must name)
MISSING_FOLDER_CASES = [
    ("run --summary-json",
     lambda d: ["run", "--max-sim-time", "2", "--quiet", "--summary-json", d / "s.json"],
     "--summary-json"),
    ("run --record",
     lambda d: ["run", "--max-sim-time", "2", "--quiet", "--record", d / "bag"],
     "--record"),
    ("scenarios --json",
     lambda d: ["scenarios", "--only", "depot_short/link_drops", "--seeds", "1", "--jobs", "1",
                "--json", d / "report.json"],
     "--json"),
    ("bench --json",
     lambda d: ["bench", "--quick", "--only", "sim.rtf", "--json", d / "bench.json"],
     "--json"),
    ("map build --trajectory",
     lambda d: ["map", "build", INTEL, "--poses", "truth", "--out", d.parent / "m.yaml",
                "--trajectory", d / "t.txt"],
     "--trajectory"),
    ("map clean --out",
     lambda d: ["map", "clean", MAP, "--out", d / "clean.yaml"],
     "--out"),
    ("localise --trajectory",
     lambda d: ["localise", "--map", MAP, "--log", FR079, "--trajectory", d / "t.txt"],
     "--trajectory"),
    ("qr make OUT.png",
     lambda d: ["qr", "make", "initial_pos 1 0 0.5", d / "code.png"],
     "OUT.png"),
]


@pytest.mark.parametrize(("name", "args", "option"), MISSING_FOLDER_CASES,
                         ids=[c[0] for c in MISSING_FOLDER_CASES])
def test_an_output_in_a_missing_folder_is_refused_before_the_work(tmp_path, name, args,
                                                                   option):
    missing = tmp_path / "no-such-folder"
    t0 = time.monotonic()
    res = navexec(args(missing))
    took = time.monotonic() - t0
    assert res.returncode == 2, (name, res.returncode, res.stderr[-2000:])
    err = res.stderr
    assert "Traceback" not in err, err
    assert option in err and str(missing) in err and "does not exist" in err, err
    assert took < REFUSE_WITHIN
    # nothing was made: no work, no other outputs
    assert sorted(p.name for p in tmp_path.iterdir()) == [], list(tmp_path.iterdir())


def test_run_record_to_an_existing_bag_is_refused_naming_the_option(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    res = navexec(["run", "--max-sim-time", "2", "--quiet", "--record", bag])
    assert res.returncode == 2, res.stderr[-2000:]
    assert "--record" in res.stderr and str(bag) in res.stderr
    assert "exists already" in res.stderr and "Traceback" not in res.stderr


# --------------------------------------------------------------------------- atomic writes


@pytest.fixture
def replace_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    """``os.replace`` raises: the last step of a write through a temporary file."""

    def boom(src: object, dst: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)


def only_the_old_file(path: Path, old: str) -> None:
    """``path`` still holds ``old`` and its folder holds nothing else (no temporary)."""
    assert path.read_text() == old
    assert [p.name for p in path.parent.iterdir()] == [path.name]


def test_the_run_summary_is_written_atomically(tmp_path, replace_fails):
    from navexec.executive.runner import write_summary

    out = tmp_path / "s.json"
    out.write_text("old summary\n")
    with pytest.raises(OSError, match="No space"):
        write_summary(out, {"mission": "m", "success": True})
    only_the_old_file(out, "old summary\n")


def test_the_bench_results_are_written_atomically(tmp_path, monkeypatch, capsys,
                                                  replace_fails):
    from navexec.executive import bench

    monkeypatch.setattr(bench, "run", lambda names, quick=False, progress=None: [])
    out = tmp_path / "bench.json"
    out.write_text("old results\n")
    assert cli.main(["bench", "--json", str(out)]) == 2
    assert f"--json {out}" in capsys.readouterr().err
    only_the_old_file(out, "old results\n")


def test_the_scenario_report_is_written_atomically(tmp_path, monkeypatch, capsys,
                                                   replace_fails):
    from navexec.executive import scenarios

    report = {"ok": True, "seeds": 1, "jobs": 1, "cells": [], "runs": [],
              "totals": {"cells": 0, "cells_ok": 0, "runs": 0, "wall_time_s": 0.0}}
    monkeypatch.setattr(scenarios, "run_matrix", lambda matrix, progress=True, **kw: report)
    out = tmp_path / "report.json"
    out.write_text("old report\n")
    code = cli.main(["scenarios", "--only", "depot_short/link_drops", "--seeds", "1",
                     "--jobs", "1", "--json", str(out)])
    assert code == 2
    assert f"--json {out}" in capsys.readouterr().err
    only_the_old_file(out, "old report\n")


def test_the_qr_sheet_is_written_atomically(tmp_path, capsys, replace_fails):
    out = tmp_path / "code.png"
    out.write_text("old image\n")
    assert cli.main(["qr", "make", "initial_pos 1 0 0.5", str(out)]) == 2
    assert str(out) in capsys.readouterr().err
    only_the_old_file(out, "old image\n")


def test_trajectories_are_written_atomically(tmp_path, replace_fails):
    from navexec.executive.commands.map_cmd import write_trajectory_atomic
    from navexec.nav_stack.errors import InputError

    out = tmp_path / "t.txt"
    out.write_text("old trajectory\n")
    with pytest.raises(InputError, match="--trajectory"):
        write_trajectory_atomic(out, [0.0, 1.0], np.zeros((2, 3)))
    only_the_old_file(out, "old trajectory\n")


def test_trajectories_written_atomically_read_back(tmp_path):
    from navexec.executive.commands.map_cmd import write_trajectory_atomic
    from navexec.nav_stack.slam.trajectory import read_trajectory

    out = tmp_path / "t.txt"
    out.write_text("old trajectory\n")
    write_trajectory_atomic(out, [0.0, 1.0], [[0, 0, 0], [1, 2, 0.5]], "a comment")
    t, p = read_trajectory(out)
    np.testing.assert_allclose(t, [0.0, 1.0])
    np.testing.assert_allclose(p[1], [1, 2, 0.5])
    assert [q.name for q in tmp_path.iterdir()] == ["t.txt"]


# --------------------------------------------------------------------------- Ctrl-C, SIGTERM


class LiveRun:
    """``navexec run --realtime`` in the simulator, its standard error on a terminal (so
    it prints the live progress line, the sign that the tick loop runs)."""

    def __init__(self, tmp: Path) -> None:
        self.summary = tmp / "summary.json"
        master, slave = pty.openpty()
        self.master = master
        self.proc = subprocess.Popen(
            [*NAVEXEC, "run", "--realtime", "--max-sim-time", "120", "--summary-json",
             str(self.summary)],
            stdout=subprocess.PIPE, stderr=slave, text=True, cwd=ROOT)
        os.close(slave)
        self.err = ""

    def read_err(self, until: str | None, timeout: float) -> str:
        """What standard error printed, until ``until`` appears or ``timeout`` passes."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            ready, _, _ = select.select([self.master], [], [], 0.1)
            if ready:
                try:
                    chunk = os.read(self.master, 4096).decode(errors="replace")
                except OSError:
                    break
                if not chunk:
                    break
                self.err += chunk
                if until is not None and until in self.err:
                    break
            elif until is None and self.proc.poll() is not None:
                break
        return self.err

    def wait_until_ticking(self) -> None:
        """Until the progress line shows the loop ticking (then a little more)."""
        self.read_err("legs", 120.0)
        assert "legs" in self.err, self.err
        self.read_err(None, 1.0)

    def finish(self, timeout: float = 120.0) -> tuple[int, str, str]:
        """(exit code, stdout, stderr) once it ended."""
        out, _ = self.proc.communicate(timeout=timeout)
        self.read_err(None, 1.0)
        os.close(self.master)
        return self.proc.returncode, out, self.err

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def interrupted_run(tmp_path: Path, signals: list[int], gap: float = 0.0) -> tuple[
        int, str, str, dict]:
    run = LiveRun(tmp_path)
    try:
        run.wait_until_ticking()
        for k, sig in enumerate(signals):
            if k:
                time.sleep(gap)
            run.proc.send_signal(sig)
        code, out, err = run.finish()
    finally:
        run.kill()
    assert run.summary.exists(), (code, out, err)
    return code, out, err, json.loads(run.summary.read_text())


def test_ctrl_c_ends_the_run_with_its_partial_summary(tmp_path):
    code, out, err, summary = interrupted_run(tmp_path, [signal.SIGINT])
    assert code == 130, (out, err)
    assert "Traceback" not in err, err
    assert "INTERRUPTED (interrupted by the operator (SIGINT)" in out, out
    assert "sim time" in out and "collisions" in out  # the whole summary, as at the end
    assert summary["interrupted"] == "SIGINT" and summary["success"] is False
    assert summary["reason"].startswith("interrupted by the operator (SIGINT)")
    assert summary["ticks"] > 0 and summary["sim_time_s"] > 0


def test_sigterm_ends_the_run_the_same_way(tmp_path):
    code, out, err, summary = interrupted_run(tmp_path, [signal.SIGTERM])
    assert code == 143, (out, err)
    assert "Traceback" not in err, err
    assert "interrupted by the operator (SIGTERM)" in out
    assert summary["interrupted"] == "SIGTERM" and summary["success"] is False


def test_a_second_ctrl_c_during_the_shutdown_leaves_no_traceback(tmp_path):
    code, out, err, summary = interrupted_run(tmp_path, [signal.SIGINT, signal.SIGINT],
                                              gap=0.05)
    assert code == 130, (out, err)
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert "interrupted by the operator (SIGINT)" in out
    assert summary["interrupted"] == "SIGINT"



def test_after_a_stop_the_stop_signals_stay_ignored_until_the_process_ends():
    """Between the summary and the exit a second Ctrl-C must not end the process by
    the signal (exit -2) instead of its 130; without a stop the old handlers return."""
    from navexec.executive.runner import operator_stop

    before = signal.getsignal(signal.SIGINT)
    try:
        with operator_stop() as stop:
            pass
        assert not stop.requested and signal.getsignal(signal.SIGINT) is before
        with operator_stop() as stop:
            stop.handle(signal.SIGINT, None)
        assert stop.requested
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
