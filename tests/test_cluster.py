"""``navexec scenarios --cluster``: the matrix on a real local Dask cluster (a
scheduler and two worker processes on loopback, started with Dask's own launcher)
gives the local run's records; a worker killed mid-run loses nothing and counts
nothing twice. ``--resume`` after a killed driver runs only the missing runs."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

# many processes at once: never beside the wall-clock hardware-in-the-loop tests
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("hil")]

SLICE = ["--only", "depot_short/link_drops", "unreachable/none", "--seeds", "3"]  # 6 runs
DASK = Path(sys.executable).with_name("dask")
NAVEXEC = [sys.executable, "-m", "navexec.executive.cli"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(args, stdout=log.open("w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


@pytest.fixture
def cluster(tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_start([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                     "--no-dashboard"], tmp_path / "scheduler.log")]
    for i in (1, 2):  # the first starts its run server with it, the second with a run
        preload = ["--preload", "navexec.executive.cluster"] if i == 1 else []
        procs.append(_start([str(DASK), "worker", address, "--nworkers", "1", "--nthreads",
                             "1", "--no-dashboard", "--name", f"w{i}", *preload],
                            tmp_path / f"worker{i}.log"))
    from distributed import Client

    deadline = time.monotonic() + 120
    while True:
        try:
            with Client(address, timeout=5) as c:
                if len(c.scheduler_info()["workers"]) == 2:
                    break
        except OSError:
            pass
        assert time.monotonic() < deadline, (tmp_path / "scheduler.log").read_text()
        time.sleep(0.5)
    yield address, procs
    for p in procs:
        _kill(p)


def _runs(path: Path) -> list[dict]:
    return json.loads(path.read_text())["runs"]


def _same(a: list[dict], b: list[dict]) -> bool:
    strip = lambda r: {k: v for k, v in r.items() if k != "wall_time_s"}  # noqa: E731
    return [strip(r) for r in a] == [strip(r) for r in b]


def test_the_cluster_gives_the_local_records_and_survives_a_lost_worker(cluster, tmp_path):
    """One suite on the cluster, a worker killed after its first result: every run
    arrives once, and every record is the local run's."""
    address, procs = cluster
    local = tmp_path / "local.json"
    subprocess.run([*NAVEXEC, "scenarios", *SLICE, "--jobs", "2", "--json", str(local)],
                   check=True, capture_output=True, timeout=900)

    lost = tmp_path / "lost.json"
    driver = subprocess.Popen([*NAVEXEC, "scenarios", *SLICE, "--cluster", address, "--json",
                               str(lost)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True)
    deadline = time.monotonic() + 300
    while not (lost.exists() and len(_runs(lost)) >= 1):  # the first run is done
        assert driver.poll() is None and time.monotonic() < deadline, driver.communicate()
        time.sleep(0.2)
    _kill(procs[1])  # a worker, with the run it has under way
    _, err = driver.communicate(timeout=900)
    assert driver.returncode == 0, err[-2000:]
    runs = _runs(lost)
    assert len(runs) == 6 and len({(r["cell"], r["seed"]) for r in runs}) == 6
    assert _same(runs, _runs(local))  # the lost worker's run was run again, elsewhere


def test_resume_after_a_killed_driver_runs_only_the_missing_runs(tmp_path):
    report = tmp_path / "r.json"
    driver = subprocess.Popen([*NAVEXEC, "scenarios", *SLICE, "--jobs", "1", "--json",
                               str(report)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, start_new_session=True)
    deadline = time.monotonic() + 600
    while not (report.exists() and len(_runs(report)) >= 2):
        assert driver.poll() is None and time.monotonic() < deadline, driver.communicate()
        time.sleep(0.2)
    os.killpg(driver.pid, signal.SIGKILL)  # the driver and its pool, mid-suite
    driver.wait(timeout=30)
    partial = json.loads(report.read_text())  # valid JSON: written whole each time
    assert partial["complete"] is False and not partial["ok"]
    held = {(r["cell"], r["seed"]) for r in partial["runs"]}
    assert 2 <= len(held) < 6 and partial["missing"] == 6 - len(held)

    done = subprocess.run([*NAVEXEC, "scenarios", *SLICE, "--jobs", "2", "--resume",
                           str(report)], capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    final = json.loads(report.read_text())
    assert final["complete"] and final["ok"] and final["resumed_runs"] == len(held)
    assert len(final["runs"]) == 6 and len({(r["cell"], r["seed"]) for r in final["runs"]}) == 6
    ran = [line for line in done.stderr.splitlines() if line.startswith("[")]
    assert len(ran) == 6 - len(held)  # only the missing ones were run


def test_runs_do_not_get_the_nannys_own_settings():
    """Dask's nanny sets a malloc trim threshold and one-thread BLAS for its worker; a
    run gets the environment without them (what the worker's own shell set stays)."""
    from navexec.executive.cluster import run_environment

    env = run_environment({"MALLOC_TRIM_THRESHOLD_": "65536", "OMP_NUM_THREADS": "1",
                           "OPENBLAS_NUM_THREADS": "4", "PATH": "/usr/bin"})
    assert env == {"OPENBLAS_NUM_THREADS": "4", "PATH": "/usr/bin"}


def test_the_preload_starts_a_run_server_for_each_worker_thread():
    """``--preload navexec.executive.cluster``: the worker's threads find their run
    servers already started (importing the stack) when the first runs come, and the
    worker's profiler is off."""
    from types import SimpleNamespace

    from navexec.executive import cluster as cl

    stopped = []
    callbacks = {name: SimpleNamespace(stop=lambda name=name: stopped.append(name))
                 for name in ("profile", "profile-cycle", "heartbeat")}
    cl.dask_setup(SimpleNamespace(state=SimpleNamespace(nthreads=2),
                                  periodic_callbacks=callbacks))
    assert stopped == ["profile", "profile-cycle"] and list(callbacks) == ["heartbeat"]
    started = list(cl._IDLE)
    try:
        assert len(started) == 2 and all(s.poll() is None for s in started)
        taken = [cl._take_server(), cl._take_server()]
        assert sorted(map(id, taken)) == sorted(map(id, started))  # none started anew
    finally:
        for server in started:
            server.kill()
        cl._IDLE.clear()
