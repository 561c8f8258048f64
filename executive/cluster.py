"""Scenario runs on an existing cluster engine: ``navexec scenarios --cluster ADDRESS``.

The engine is Dask distributed (the ``cluster`` extra: ``pip install
'navexec[cluster]'``): its scheduler and workers are started with its own launchers
(``dask scheduler``, ``dask worker ADDRESS``, or a cluster manager such as
dask-jobqueue or dask-kubernetes); navexec is only a client of the scheduler at
``ADDRESS`` (``tcp://host:8786``). Every worker needs the same navexec installed.

**One run, one task, one fresh process.** A task runs its job in a new Python process
on the worker (``python -m navexec.executive.cluster``: the job pickled on standard
input, the record pickled back on standard output), as the local pool runs each job
in a process of its own. A run leaves global state behind (the blackboard, the
interpreter's switch interval), so two runs never share an interpreter, and each
record is the one a local run of the same seed gives.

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
import subprocess
import sys
import uuid
from collections.abc import Callable, Sequence
from typing import Any

#: A run that takes longer than this (s) on a worker is recorded as crashed.
RUN_TIMEOUT_S = 3 * 3600.0


class ClusterError(RuntimeError):
    """The cluster cannot be used (the reason says why: no engine, no scheduler)."""


def run_isolated(job: Any, timeout: float = RUN_TIMEOUT_S) -> dict[str, Any]:
    """``job.run()`` in a fresh Python process (the module docstring); its record, or
    ``job.crashed(why)`` when the process died. Never raises."""
    try:
        done = subprocess.run([sys.executable, "-m", "navexec.executive.cluster"],
                              input=pickle.dumps(job), capture_output=True,
                              timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return job.crashed(f"the run took over {timeout:.0f} s on {os.uname().nodename}")
    except OSError as exc:
        return job.crashed(f"cannot start a run process: {exc}")
    if done.returncode != 0 or not done.stdout:
        tail = done.stderr.decode(errors="replace").strip().splitlines()[-3:]
        return job.crashed(f"the run process exited with {done.returncode}: "
                           + " | ".join(tail))
    return pickle.loads(done.stdout)


def _main() -> int:
    """The run process: a pickled job on standard input, its pickled record out."""
    out = sys.stdout.buffer
    job = pickle.loads(sys.stdin.buffer.read())
    with contextlib.redirect_stdout(sys.stderr):  # only the record goes to stdout
        rec = job.run()
    out.write(pickle.dumps(rec))
    out.flush()
    return 0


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
    raise SystemExit(_main())
