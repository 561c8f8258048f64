"""Slow work off the control thread: the worker and the planner server."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from navexec.nav_stack.costmap.grid import Costmap2D
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.planner.global_planner import GlobalPlanner, PlannerParams
from navexec.nav_stack.planner.server import PlannerServer, SyncPlanner, as_server
from navexec.nav_stack.worker import Worker, settle_due


def wait_result(w: Worker, now: float, timeout: float = 5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        done = w.poll(now)
        if done is not None:
            return done
        time.sleep(0.001)
    raise AssertionError("no result")


def test_in_real_time_a_result_is_handed_over_once_the_job_is_done():
    w = Worker("t")
    gate = threading.Event()
    assert w.submit(1.0, lambda: gate.wait(5.0) and 42, tag="a")
    assert w.busy and not w.submit(1.0, lambda: 0)  # one job at a time
    assert w.poll(1.0) is None  # not done yet
    gate.set()
    done = wait_result(w, 1.2)
    assert (done.value, done.tag, done.submitted, done.delivered) == (42, "a", 1.0, 1.2)
    assert not w.busy and w.poll(2.0) is None
    w.close()


def test_with_a_modelled_latency_the_hand_over_time_is_the_clocks_not_the_machines():
    w = Worker("t", latency=0.2)
    w.submit(1.0, lambda: "fast")
    time.sleep(0.05)  # long done on the wall clock
    assert w.poll(1.1) is None  # but not due yet in simulated time
    assert w.poll(1.2).value == "fast"
    # a job slower than its modelled latency: the poll at the due time waits for it
    w.submit(2.0, lambda: time.sleep(0.1) or "slow")
    t0 = time.perf_counter()
    done = w.poll(2.2)
    assert done.value == "slow" and time.perf_counter() - t0 >= 0.05
    assert done.compute_s >= 0.1 and w.max_compute_s >= 0.1
    w.close()


def test_settle_due_waits_for_the_jobs_due_so_the_polls_do_not():
    due, later, real = Worker("due", latency=0.2), Worker("later", latency=1.0), Worker("rt")
    gate = threading.Event()
    due.submit(1.0, lambda: time.sleep(0.1) or "a")
    later.submit(1.0, lambda: gate.wait(5.0) and "b")
    real.submit(1.0, lambda: gate.wait(5.0) and "c")
    t0 = time.perf_counter()
    assert settle_due(1.2) == 1  # only the job due at 1.2; the others are not waited for
    assert time.perf_counter() - t0 >= 0.05 and not gate.is_set()
    assert not due.wait()  # already finished: the tick's poll will not block
    assert due.poll(1.2).value == "a"
    assert later.poll(1.2) is None and real.poll(1.2) is None
    assert settle_due(1.2) == 0  # nothing more is due
    gate.set()
    assert later.poll(2.0).value == "b"
    for w in (due, later, real):
        w.close()


def test_a_failing_job_is_reported_not_raised():
    w = Worker("t", latency=0.0)
    w.submit(0.0, lambda: 1 / 0)
    done = w.poll(0.0)
    assert done.value is None and isinstance(done.error, ZeroDivisionError)
    w.close()


def test_a_cancelled_job_is_never_handed_over():
    w = Worker("t", latency=0.1)
    w.submit(0.0, lambda: "old")
    w.cancel()
    assert not w.busy and w.poll(1.0) is None
    w.submit(1.0, lambda: "new")
    assert w.poll(1.1).value == "new"
    w.close()


def test_a_negative_latency_is_refused():
    with pytest.raises(ValueError, match="latency"):
        Worker("t", latency=-0.1)


def room() -> Costmap2D:
    data = np.zeros((60, 80), np.uint8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 254
    data[10:50, 38:42] = 254  # a wall with gaps above and below
    return Costmap2D(data, 0.05, (0.0, 0.0))


def test_the_planner_server_plans_on_a_copy_and_gives_the_same_plan_as_a_direct_call():
    cm = room()
    planner = GlobalPlanner(PlannerParams())
    direct = planner.make_plan(cm, Pose2D(0.5, 1.5, 0.0), Pose2D(3.5, 1.5, 0.0))
    server = PlannerServer(GlobalPlanner(PlannerParams()), latency=0.2)
    assert server.request(10.0, cm, Pose2D(0.5, 1.5, 0.0), Pose2D(3.5, 1.5, 0.0), tag="g")
    cm.data[:] = 254  # the control thread changes the costmap meanwhile: not seen
    assert not server.request(10.0, cm, Pose2D(), Pose2D())  # busy
    assert server.result(10.1) is None
    done = server.result(10.2)
    assert done.tag == "g" and done.value.found
    np.testing.assert_array_equal(done.value.path, direct.path)
    assert done.value.cost == pytest.approx(direct.cost)
    server.close()


def test_a_synchronous_plan_waits_for_the_servers_thread():
    """Recoveries plan on the control thread with the same planner: the lock keeps the
    two from using its caches at once."""
    cm = room()
    order = []

    class Slow:
        footprint = None

        def make_plan(self, costmap, start, goal, planner=None):
            order.append(("start", threading.current_thread().name))
            time.sleep(0.05)
            order.append(("end", threading.current_thread().name))
            return "plan"

    server = PlannerServer(Slow())
    server.request(0.0, cm, Pose2D(), Pose2D())
    time.sleep(0.01)
    assert server.make_plan(cm, Pose2D(), Pose2D()) == "plan"
    assert [k for k, _ in order] == ["start", "end", "start", "end"]  # never interleaved
    server.close()


def test_any_make_plan_becomes_a_server_that_plans_at_the_request():
    class P:
        def make_plan(self, costmap, start, goal):
            return ("plan", start, goal)

    s = as_server(P())
    assert isinstance(s, SyncPlanner)
    s.request(3.0, None, 1, 2, tag="t")
    assert s.busy
    done = s.result(3.0)
    assert done.value == ("plan", 1, 2) and done.tag == "t" and not s.busy
    server = PlannerServer(P())
    assert as_server(server) is server
    server.close()


def test_inline_a_modelled_job_runs_at_submit_on_the_callers_thread(monkeypatch):
    """``run_inline``: the job runs inside submit(), on the submitting thread, and is
    handed over exactly when a threaded one would be (so a run is the same)."""
    from navexec.nav_stack import worker

    monkeypatch.setattr(worker, "_INLINE", [False])
    worker.run_inline(True)
    threads = []
    w = Worker("t", latency=0.2)
    w.submit(1.0, lambda: threads.append(threading.current_thread()) or "v")
    assert threads == [threading.current_thread()]  # already ran, here
    assert w.poll(1.19) is None and w.poll(1.2).value == "v"
    w.submit(2.0, lambda: 1 / 0)
    assert isinstance(w.poll(2.2).error, ZeroDivisionError)  # reported, not raised
    real = Worker("r")  # a real-time worker keeps its thread
    real.submit(0.0, lambda: threads.append(threading.current_thread()))
    assert wait_result(real, 0.0) is not None and threads[-1] is not threading.current_thread()
    w.close()
    real.close()
