"""Scenario runs on an existing cluster engine: ``navexec scenarios --cluster ADDRESS``.

The engine is Dask distributed (the ``cluster`` extra: ``pip install
'navexec[cluster]'``): its scheduler and workers are started with its own launchers
(``dask scheduler``, ``dask worker ADDRESS``, or a cluster manager such as
dask-jobqueue or dask-kubernetes); navexec is only a client of the scheduler at
``ADDRESS`` (``tcp://host:8786``). Every worker needs the same navexec installed.

**One run, one task, one fresh process.** A task runs its job in a process of its
own, as the local pool does: forked from a run server on the worker
(``python -m navexec.executive.cluster --serve``, one a worker thread, started with
the worker by ``--preload navexec.executive.cluster`` or else with its first task;
the job and its record go over its pipes, pickled), which imported
the stack once, so a run costs the cluster no more start-up than a local one. A run
leaves global state behind (the blackboard, the interpreter's switch interval), so
two runs never share an interpreter, and each record is the one a local run of the
same seed gives.

**Lost workers.** A worker that dies mid-run (killed, out of memory, its machine
gone) has its tasks given to the other workers by the scheduler, up to
``distributed.scheduler.allowed-failures`` deaths a task (then the run is recorded
as crashed, with the reason). Each task's result is collected once, so nothing is
lost or counted twice.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import select
import struct
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from typing import Any

#: A run that takes longer than this (s) on a worker is recorded as crashed.
RUN_TIMEOUT_S = 3 * 3600.0


class ClusterError(RuntimeError):
    """The cluster cannot be used (the reason says why: no engine, no scheduler)."""


def run_isolated(job: Any, timeout: float = RUN_TIMEOUT_S) -> dict[str, Any]:
    """``job.run()`` in a fresh process (the module docstring): forked from an idle run
    server of this worker, which imported the stack once; its record, or
    ``job.crashed(why)`` when the run's process died. Never raises."""
    for attempt in (1, 2):
        try:
            server = _take_server()
        except OSError as exc:
            return job.crashed(f"cannot start a run server: {exc}")
        try:
            record = server.run(job, timeout)
        except (OSError, EOFError, pickle.UnpicklingError) as exc:
            server.kill()  # the server itself died: a new one, and the run once more
            if attempt == 2:
                return job.crashed(f"the run server died twice: {exc}")
            continue
        _give_server(server)
        return record
    raise AssertionError("unreachable")


#: The Dask worker's periodic callbacks of its statistical profiler, which the
#: preload stops.
PROFILER_CALLBACKS = ("profile", "profile-cycle")

#: This worker's idle run servers (a Dask worker may run tasks on several threads:
#: each takes one for its run and gives it back).
_IDLE: list[_RunServer] = []
_IDLE_LOCK = threading.Lock()


def _take_server() -> _RunServer:
    with _IDLE_LOCK:
        while _IDLE:
            server = _IDLE.pop()
            if server.poll() is None:
                return server
    return _RunServer()


def _give_server(server: _RunServer) -> None:
    with _IDLE_LOCK:
        _IDLE.append(server)


def dask_setup(worker: Any) -> None:
    """Dask's preload hook (``dask worker ADDRESS --preload navexec.executive.cluster``):
    a run server for each of the worker's threads, started with the worker, so the
    first runs of a suite do not wait for the stack's import (about 1–2 s a worker;
    without the preload each is started with the worker's first run); and the
    worker's profiler off."""
    n = int(getattr(getattr(worker, "state", worker), "nthreads", 1) or 1)
    for _ in range(n):
        _give_server(_RunServer())
    # A task here only waits on its run server's pipe: the worker's statistical
    # profiler, sampling that wait every 10 ms, is a few per cent of a core taken from
    # the runs beside it (distributed.worker.profile.enabled: False does the same).
    callbacks = getattr(worker, "periodic_callbacks", {})
    for name in PROFILER_CALLBACKS:
        callback = callbacks.pop(name, None)
        if callback is not None:
            callback.stop()


class _RunServer:
    """``python -m navexec.executive.cluster --serve``: a process that has imported the
    stack (the local pool's preload) and forks a fresh process for each job it is
    sent, as a forkserver does. (A Dask worker is a daemonic process, which
    multiprocessing does not let have children; a plain subprocess it may.)"""

    def __init__(self) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "navexec.executive.cluster",
                                      "--serve"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=run_environment())

    def poll(self) -> int | None:
        return self.proc.poll()

    def kill(self) -> None:
        with contextlib.suppress(OSError):
            self.proc.kill()
        self.proc.wait()

    def run(self, job: Any, timeout: float) -> dict[str, Any]:
        _send(self.proc.stdin, pickle.dumps((job, timeout)))
        return pickle.loads(_receive(self.proc.stdout))


def run_environment(environ: dict[str, str] | None = None) -> dict[str, str]:
    """The environment runs get on a worker: the worker's, without what Dask's nanny
    set for its own process (``distributed.nanny.pre-spawn-environ``: a malloc trim
    threshold and one-thread BLAS). With the trim threshold a run took a third longer
    here; without them a run behaves and is timed as a local one."""
    env = dict(os.environ if environ is None else environ)
    try:
        import dask

        preset = dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {}
    except ImportError:
        preset = {}
    for key, value in preset.items():
        if env.get(key) == str(value):
            del env[key]
    return env


def _send(stream: Any, data: bytes) -> None:
    stream.write(struct.pack("<Q", len(data)) + data)
    stream.flush()


def _receive(stream: Any) -> bytes:
    head = stream.read(8)
    if len(head) < 8:
        raise EOFError("the run server closed its output")
    (n,) = struct.unpack("<Q", head)
    data = stream.read(n)
    if len(data) < n:
        raise EOFError("the run server closed its output mid-record")
    return data


def _serve() -> int:
    """The run server's loop: a framed pickled (job, timeout) in, its record out; each
    job runs in a child forked from this process, so no two runs share an interpreter."""
    import importlib
    import signal

    from navexec.executive.scenarios import _PRELOAD, _init_worker

    _init_worker()  # quiet, as the local pool's workers: warnings end in the records
    for name in _PRELOAD:
        importlib.import_module(name)
    proto_in = sys.stdin.buffer
    proto_out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # whatever a run prints goes to standard error, never into the records
    while True:
        try:
            job, timeout = pickle.loads(_receive(proto_in))
        except EOFError:
            return 0
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the run's own process
            os.close(r)
            try:
                data = pickle.dumps(job.run())
                with os.fdopen(w, "wb") as out:
                    out.write(data)
            finally:
                os._exit(0)
        os.close(w)
        with os.fdopen(r, "rb") as result:
            deadline = time.monotonic() + timeout
            data = b""
            while True:
                left = deadline - time.monotonic()
                ready = select.select([result], [], [], max(0.0, left))[0]
                if not ready:
                    os.kill(pid, signal.SIGKILL)
                    break
                chunk = os.read(result.fileno(), 1 << 20)
                if not chunk:
                    break
                data += chunk
        _, status = os.waitpid(pid, 0)
        if data:
            _send(proto_out, data)
        elif time.monotonic() >= deadline:
            _send(proto_out, pickle.dumps(job.crashed(f"the run took over {timeout:.0f} s on "
                                                      f"{os.uname().nodename}")))
        else:
            _send(proto_out, pickle.dumps(job.crashed(
                f"the run's process died ({_status(status)}) on {os.uname().nodename}")))


def _status(status: int) -> str:
    if os.WIFSIGNALED(status):
        return f"signal {os.WTERMSIG(status)}"
    return f"exit {os.WEXITSTATUS(status)}"


def connect(address: str, timeout: float = 30.0) -> Any:
    """A Dask client of the scheduler at ``address``; :class:`ClusterError` when the
    engine is not installed or nothing answers there."""
    try:
        from distributed import Client
    except ImportError:
        raise ClusterError("--cluster needs Dask distributed: pip install "
                           "'navexec[cluster]'") from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"--cluster {address}: no Dask scheduler answered within "
                           f"{timeout:.0f} s ({exc})") from None


def workers_of(client: Any) -> int:
    """How many runs the cluster runs at once (its workers' threads)."""
    return max(1, sum(client.nthreads().values()))


def cluster_size(address: str) -> int:
    """How many runs the cluster at ``address`` runs at once (:class:`ClusterError`
    when it cannot be reached)."""
    client = connect(address)
    try:
        return workers_of(client)
    finally:
        client.close()


def run_jobs_on_cluster(jobs: Sequence[Any], address: str,
                        on_done: Callable[[dict[str, Any], int, int], None] | None = None,
                        client: Any = None) -> list[dict[str, Any]]:
    """Every job as a task on the cluster at ``address``, longest first; the records in
    the jobs' order. ``on_done(record, done, total)`` as each finishes (the same
    contract as :func:`navexec.executive.scenarios.run_jobs`)."""
    from distributed import as_completed

    own = client is None
    client = client or connect(address)
    tag = uuid.uuid4().hex[:8]
    records: list[dict[str, Any]] = []
    futures: dict[str, tuple[Any, Any]] = {}
    try:
        for job in sorted(jobs, key=lambda j: -j.wall_s):
            fut = client.submit(run_isolated, job, key=f"navexec-{tag}-{job.name}-{job.seed}",
                                pure=False, priority=int(job.wall_s))
            futures[fut.key] = (fut, job)
        for fut in as_completed([f for f, _ in futures.values()], loop=client.loop):
            job = futures[fut.key][1]
            try:
                rec = fut.result()
            except Exception as exc:  # KilledWorker: it took allowed-failures workers down
                rec = job.crashed(f"lost on the cluster: {type(exc).__name__}: {exc}")
            records.append(rec)
            if on_done is not None:
                on_done(rec, len(records), len(futures))
    except BaseException:
        client.cancel([f for f, _ in futures.values()])
        raise
    finally:
        if own:
            client.close()
    order = {(j.name, j.seed): i for i, j in enumerate(jobs)}
    records.sort(key=lambda r: order[(r["cell"], r["seed"])])
    return records


if __name__ == "__main__":
    if sys.argv[1:] != ["--serve"]:
        raise SystemExit("python -m navexec.executive.cluster --serve: the run server "
                         "(navexec scenarios --cluster starts it on each worker)")
    raise SystemExit(_serve())
