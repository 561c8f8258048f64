"""The web console's session and JSON API (``navexec serve``), without a browser:
a goal by the API is reached in the simulator; the pose, the mission controls and
the emergency stop's reset act; bad requests and a missing token are refused."""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
import pytest
from starlette.testclient import TestClient

from navexec.executive.console.app import create_app, is_loopback
from navexec.executive.console.session import SCAN_POINTS, Console

pytestmark = pytest.mark.slow

START = {"x": 1.53, "y": 1.47, "th": 0.05}  # the lab's robot_start (the world file)
GOAL = {"x": 4.6, "y": 2.55, "th": 0.0}


def _until(client, pred, timeout: float = 90.0, what: str = "") -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        s = client.get("/api/state").json()
        if pred(s):
            return s
        time.sleep(0.1)
    raise AssertionError(f"not within {timeout} s: {what}; last state {s['status']}, "
                         f"{s['activity']}, {s['log'][-3:]}")


@pytest.fixture(scope="module")
def console():
    c = Console(speed=50.0, seed=0)
    c.start()
    yield c
    c.close()


@pytest.fixture(scope="module")
def client(console):
    with TestClient(create_app(console), client=("127.0.0.1", 5000)) as cl:
        yield cl


def test_info_map_and_stream(client, console):
    info = client.get("/api/info").json()
    assert info["mode"] == "simulator" and info["map"]["resolution"] == 0.05
    assert "reference" in info["missions"] and "recoveries" not in info["missions"]
    img = cv2.imdecode(np.frombuffer(client.get("/api/map.png").content, np.uint8),
                       cv2.IMREAD_GRAYSCALE)
    assert img.shape == (info["map"]["height"], info["map"]["width"])
    assert (img == 0).any() and (img == 254).any()  # walls and free floor
    with client.websocket_connect("/api/ws") as ws:
        a, b = ws.receive_json(), ws.receive_json()
    assert b["t"] > a["t"] and a["status"] == "idle" and not a["localised"]
    assert a["scan"] is None or len(a["scan"]) <= SCAN_POINTS


def test_a_goal_needs_a_pose_then_is_reached(client):
    r = client.post("/api/goal", json=GOAL)
    assert r.status_code == 409 and "localised" in r.json()["error"]
    assert client.post("/api/pose", json=START).status_code == 200
    s = _until(client, lambda s: s["localised"] and s["pose"] is not None,
               what="localised at the pose set")  # the next tick publishes it
    assert math.hypot(s["pose"][0] - 1.53, s["pose"][1] - 1.47) < 0.05
    assert client.post("/api/goal", json=GOAL).status_code == 200
    s = _until(client, lambda s: s["status"] in ("succeeded", "failed"), what="goal ends")
    assert s["status"] == "succeeded", s["outcome"]
    leg = s["outcome"]["legs"][0]
    assert leg["reached"] and leg["true_error"][0] < 0.1
    assert math.hypot(s["truth"][0] - 4.6, s["truth"][1] - 2.55) < 0.1
    assert any("goal 'goal' succeeded" in line for _, line in s["log"])


def test_mission_pause_resume_abort(client):
    assert client.post("/api/mission", json={"name": "reference"}).status_code == 200
    _until(client, lambda s: s["status"] == "running" and s["name"] == "reference-qr-tour",
           what="the mission runs")
    assert client.post("/api/pause").status_code == 200
    s = _until(client, lambda s: s["status"] == "paused" and s["safety"]["stopped"],
               what="paused and held")
    assert "paused by the operator" in s["safety"]["reasons"]
    # a while of simulated time (the wall time it takes depends on the machine's load)
    held = _until(client, lambda h: h["t"] - s["t"] > 1.5, what="1.5 s paused")
    assert held["status"] == "paused"
    assert abs(held["cmd"][0]) < 1e-9 and abs(held["cmd"][1]) < 1e-9
    # the pause does not count against the mission's timeouts (its clock stands)
    paused_for = held["t"] - s["t"]
    assert held["mission"]["held_s"] >= paused_for - 0.5
    assert client.post("/api/resume").status_code == 200
    _until(client, lambda s: s["status"] == "running" and not s["safety"]["stopped"],
           what="resumed")
    assert client.post("/api/abort").status_code == 200
    s = _until(client, lambda s: s["status"] == "aborted", what="aborted")
    assert s["kind"] == "standby" and s["outcome"]["name"] == "reference-qr-tour"
    assert client.post("/api/abort").status_code == 409  # nothing runs now


def test_the_emergency_stop_holds_until_the_reset(client):
    assert client.post("/api/estop", json={"pressed": True}).status_code == 200
    _until(client, lambda s: s["estop"]["held"] and s["estop"]["pressed"], what="held")
    assert client.post("/api/estop", json={"pressed": False}).status_code == 200
    time.sleep(0.5)
    s = client.get("/api/state").json()
    assert s["estop"]["held"] and s["estop"]["awaiting_reset"]  # released: still held
    assert client.post("/api/reset").status_code == 200
    _until(client, lambda s: not s["estop"]["held"] and s["link"] == "ready",
           what="re-armed after the reset")


@pytest.mark.parametrize(("path", "body", "status", "text"), [
    ("/api/goal", {"x": 1, "y": "a", "th": 0}, 400, "'y' must be a finite number"),
    ("/api/goal", {"x": 1, "y": 1}, 400, "'th' must be a finite number"),
    ("/api/pose", {"x": 50.0, "y": 2.0, "th": 0.0}, 409, "outside the map"),
    ("/api/mission", {"name": "atlantis"}, 409, "no shipped mission is called"),
    ("/api/mission", {"name": "recoveries"}, 409, "is for the world"),
    ("/api/estop", {"pressed": "yes"}, 400, "'pressed' must be true or false"),
    ("/api/resume", {}, 409, "not paused"),
])
def test_bad_requests_are_refused_with_the_reason(client, path, body, status, text):
    r = client.post(path, json=body)
    assert r.status_code == status and text in r.json()["error"]


def test_beyond_loopback_the_token_is_needed(console):
    app = create_app(console, token="s3cret")
    with TestClient(app, client=("192.0.2.7", 5000)) as far:
        assert far.get("/api/state").status_code == 401
        assert far.get("/api/state?token=s3cret").status_code == 200
        assert far.post("/api/reset").status_code == 401
        assert far.post("/api/reset", headers={"Authorization": "Bearer nope"}).status_code == 401
        assert far.post("/api/reset",
                        headers={"Authorization": "Bearer s3cret"}).status_code == 200
    with TestClient(app, client=("127.0.0.1", 5000)) as near:
        assert near.get("/api/state").status_code == 200  # reads open on loopback
        assert near.post("/api/reset").status_code == 401  # commands are not
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.0.2.7")
