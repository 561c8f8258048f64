"""The web console in a real headless browser (Debian's Chromium, driven by
Playwright): ``navexec serve --sim`` on a free loopback port; set the pose and click
a goal on the map, and the simulated robot reaches it; start and abort a mission;
press and release the simulator's emergency button and reset it.

Without Chromium the test is skipped, unless ``NAVEXEC_REQUIRE_BROWSER`` is set
(``.ci/run`` installs Chromium and sets it, so in CI it cannot be skipped).
``NAVEXEC_SCREENSHOT=PATH`` keeps a screenshot of the page (the README's)."""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _state(url: str) -> dict:
    with urllib.request.urlopen(url + "api/state", timeout=10) as r:
        return json.loads(r.read())


@pytest.fixture
def server(tmp_path):
    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "navexec.executive.cli", "serve", "--sim", "--speed", "5",
         "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    url = f"http://127.0.0.1:{port}/"
    deadline = time.monotonic() + 180
    while True:
        assert proc.poll() is None, proc.communicate()[0]
        try:
            _state(url)
            break
        except OSError:
            assert time.monotonic() < deadline, "navexec serve did not come up in 180 s"
            time.sleep(0.5)
    yield url
    proc.terminate()
    out = proc.communicate(timeout=60)[0]
    assert "Traceback" not in out, out


def _drag(page, x: float, y: float, th: float) -> None:
    """Press on the map at (x, y) m and drag 0.5 m along heading ``th``."""
    a = page.evaluate(f"window.navexecConsole.worldToClient({x}, {y})")
    b = page.evaluate(f"window.navexecConsole.worldToClient({x + 0.5 * math.cos(th)}, "
                      f"{y + 0.5 * math.sin(th)})")
    page.mouse.move(*a)
    page.mouse.down()
    page.mouse.move(*b, steps=5)
    page.mouse.up()


def test_the_console_drives_the_robot_from_the_page(server, tmp_path):
    if CHROMIUM is None:
        if os.environ.get("NAVEXEC_REQUIRE_BROWSER"):
            pytest.fail("Chromium is not installed (apt-get install chromium)")
        pytest.skip("Chromium is not installed")
    from playwright.sync_api import expect, sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        page = browser.new_page(viewport={"width": 1300, "height": 900})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(server)
        expect(page.locator("#conn")).to_have_text("live", timeout=30_000)
        expect(page.locator("#status")).to_have_text("idle")
        expect(page.locator("#localised")).to_have_text("no")

        # set the pose where the robot stands (the lab's robot_start), then a goal
        page.click("#tool-pose")
        _drag(page, 1.53, 1.47, 0.05)
        expect(page.locator("#localised")).to_have_text("yes", timeout=20_000)
        _drag(page, 4.6, 2.55, 0.0)
        expect(page.locator("#status")).to_have_text("running (goal)", timeout=20_000)
        expect(page.locator("#status")).to_have_text("succeeded", timeout=180_000)
        expect(page.locator("#outcome")).to_contain_text("goal succeeded")
        truth = _state(server)["truth"]
        assert math.hypot(truth[0] - 4.6, truth[1] - 2.55) < 0.1
        assert abs(math.remainder(truth[2], 2 * math.pi)) < math.radians(10)

        # a mission, started and aborted
        page.select_option("#missions", "reference")
        page.click("#start")
        expect(page.locator("#status")).to_contain_text("running (mission", timeout=20_000)
        page.click("#abort")
        expect(page.locator("#status")).to_have_text("aborted", timeout=20_000)

        # the emergency stop: held when pressed, still held when released, reset
        page.click("#estop-press")
        expect(page.locator("#estop")).to_contain_text("PRESSED", timeout=20_000)
        page.click("#estop-release")
        expect(page.locator("#estop")).to_contain_text("waiting for the reset",
                                                       timeout=20_000)
        expect(page.locator("#reset")).to_be_enabled()
        page.click("#reset")
        expect(page.locator("#estop")).to_contain_text("clear", timeout=30_000)

        shot = os.environ.get("NAVEXEC_SCREENSHOT")
        page.screenshot(path=shot or str(tmp_path / "console.png"))
        if shot:
            assert Path(shot).stat().st_size > 10_000
        browser.close()
    assert errors == []
