"""``navexec reset``: the operator's reset reaches the running ``navexec run``.

The link's side (no restart until a reset, a reset while the button is down does
nothing) is tested in ``test_plc_link.py`` and the scenarios; here the process side:
the run leaves its process id, ``navexec reset`` signals it, the run takes the signal
and goes on, and nothing else is ever signalled.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from navexec.executive.runner import OperatorReset

NAVEXEC = [sys.executable, "-m", "navexec.executive.cli"]


def test_operator_reset_hands_each_request_over_once():
    r = OperatorReset()
    assert not r.take()
    r.ask()
    r.ask()
    assert r.take() and not r.take()


@pytest.mark.slow
def test_navexec_reset_signals_the_running_run(tmp_path):
    env = {**os.environ, "XDG_RUNTIME_DIR": str(tmp_path)}
    pid_file = tmp_path / "navexec" / "run.pid"
    proc = subprocess.Popen([*NAVEXEC, "run", "--quiet", "--realtime"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not pid_file.exists() and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.2)
        assert pid_file.read_text().strip() == str(proc.pid)
        done = subprocess.run([*NAVEXEC, "reset"], env=env, capture_output=True, text=True,
                              timeout=60)
        assert done.returncode == 0, done.stderr
        assert f"process {proc.pid}" in done.stdout
        time.sleep(1.0)
        assert proc.poll() is None  # SIGUSR1 was handled, not fatal
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "INTERRUPTED" in out
    assert "Traceback" not in err
    assert not pid_file.exists()  # removed at the end


def test_navexec_reset_never_signals_another_process(tmp_path):
    env = {**os.environ, "XDG_RUNTIME_DIR": str(tmp_path)}
    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        (tmp_path / "navexec").mkdir()
        Path(tmp_path / "navexec" / "run.pid").write_text(f"{sleeper.pid}\n")  # stale id
        done = subprocess.run([*NAVEXEC, "reset"], env=env, capture_output=True, text=True,
                              timeout=60)
        assert done.returncode == 1 and "is not a navexec run" in done.stderr
        assert sleeper.poll() is None
    finally:
        sleeper.kill()
    done = subprocess.run([*NAVEXEC, "reset", "--pid", "0"], env=env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2 and "--pid" in done.stderr
