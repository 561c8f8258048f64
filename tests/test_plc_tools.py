"""Commissioning tools: plc check, sim plc, teleop, and the link.cycle bench."""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import subprocess
import sys
import time

import pytest

from navexec.executive import cli
from navexec.executive.teleop import TeleopKeys, split_keys
from navexec.hardware.plc.ads_server import TwinAdsServer

pytestmark = pytest.mark.xdist_group("ads")  # one ADS port: never two of these at once


@pytest.fixture
def server():
    s = TwinAdsServer(ip="127.0.0.9").start()
    yield s
    s.stop()


def test_plc_check_all_good(server, capsys):
    rc = cli.main(["plc", "check", "--ip", "127.0.0.9", "--ams-net-id", "127.0.0.9.1.1", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert rc == 0, report["problems"]
    assert report["ok"] and report["state"] == "RUN"
    assert set(report["symbols"]) >= {"GVL.Vx", "GVL.ros_ready", "GVL.Vthth"}
    assert all(s["ok"] for s in report["symbols"].values())


def test_plc_check_names_missing_and_mistyped_symbols(server, capsys):
    data = server.handler._data
    for key, var in list(data.items()):
        if var.name == "GVL.Vthth":
            del data[key]
        if var.name == "GVL.ros_coms":
            var.symbol_type = "INT"
    rc = cli.main(["plc", "check", "--ip", "127.0.0.9", "--ams-net-id", "127.0.0.9.1.1"])
    out = capsys.readouterr().out
    assert rc == 1
    assert re.search(r"symbol GVL.Vthth missing", out)
    assert "symbol GVL.ros_coms has type INT, navexec needs BOOL" in out


def test_plc_check_unreachable(capsys):
    rc = cli.main(["plc", "check", "--ip", "127.0.0.10", "--ams-net-id", "127.0.0.10.1.1"])
    out = capsys.readouterr().out
    assert rc == 1
    assert "problem:" in out and "127.0.0.10" in out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_plc_check_with_nothing_listening_says_so_and_prints_no_library_lines(capfd):
    port = _free_port()
    rc = cli.main(["plc", "check", "--ip", "127.0.0.1", "--tcp-port", str(port)])
    out, err = capfd.readouterr()
    assert rc == 1
    assert f"nothing answered at 127.0.0.1:{port}" in out
    assert "TwinCAT" in out and "not in RUN" not in out
    assert err == ""


def test_plc_check_keeps_the_ads_library_log_off_stderr(capfd):
    """A listener that never answers ADS: the ADS library logs the closed connection
    on stderr by itself; the check says what happened in its report instead."""
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(1)
        port = listener.getsockname()[1]
        rc = cli.main(["plc", "check", "--ip", "127.0.0.1", "--tcp-port", str(port)])
    out, err = capfd.readouterr()
    assert rc == 1 and "does not answer" in out
    assert err == ""


def test_plc_check_reaches_a_twin_on_another_tcp_port_and_the_old_port_flag_still_works(capsys):
    port = _free_port()
    s = TwinAdsServer(ip="127.0.0.1", tcp_port=port).start()
    try:
        argv = ["plc", "check", "--ip", "127.0.0.1", "--tcp-port", str(port), "--json"]
        assert cli.main([*argv, "--ads-port", "851"]) == 0
        assert json.loads(capsys.readouterr().out)["port"] == 851
        assert cli.main([*argv, "--port", "851"]) == 0
        captured = capsys.readouterr()
        assert json.loads(captured.out)["ok"]
        assert "--port is deprecated; use --ads-port" in captured.err
    finally:
        s.stop()


def _subparser(parser: argparse.ArgumentParser, *names: str) -> argparse.ArgumentParser:
    for name in names:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[name]
    return parser


def test_sim_plc_calls_its_port_the_tcp_port_and_keeps_the_old_flag():
    parser = cli.build_parser(["sim", "plc"])
    assert parser.parse_args(["sim", "plc", "--tcp-port", "5000"]).tcp_port == 5000
    assert parser.parse_args(["sim", "plc", "--port", "5001"]).tcp_port == 5001
    assert parser.parse_args(["sim", "plc"]).tcp_port == 48898
    text = _subparser(parser, "sim", "plc").format_help()
    assert "--tcp-port" in text and "48898" in text and "--port " not in text


def test_teleop_keys_respect_limits():
    k = TeleopKeys(v_max=0.3, w_max=0.5)
    for key in split_keys("wwwwwwww"):
        k.press(key)
    assert k.v == 0.3
    for key in split_keys("\x1b[D" * 10):  # left arrow
        k.press(key)
    assert k.w == 0.5
    k.press(" ")
    assert (k.v, k.w) == (0.0, 0.0)
    for key in split_keys("\x1b[B\x1b[B"):  # down arrow: backwards
        k.press(key)
    assert k.v == pytest.approx(-0.1)
    assert k.press("q") is False and k.v == 0.0


def test_teleop_without_terminal_says_so():
    res = subprocess.run(
        [sys.executable, "-m", "navexec.executive.cli", "teleop", "--sim"],
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60,
    )
    assert res.returncode == 2
    assert "needs an interactive terminal" in res.stderr


@pytest.mark.slow
def test_teleop_drives_the_simulated_robot_in_a_terminal(read_until):
    master, slave = os.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "navexec.executive.cli", "teleop", "--sim", "--ip", "127.0.0.11"],
        stdin=slave, stdout=slave, stderr=slave, close_fds=True,
    )
    os.close(slave)
    try:
        out = read_until(master, r"link ready", 30.0)
        assert "link ready" in out, out
        os.write(master, b"www")  # 0.15 m/s forward
        out = read_until(master, r"odom x\s+\+(0\.[3-9]|[1-9])", 15.0)
        xs = [float(x) for x in re.findall(r"odom x\s+([+-]\d+\.\d+)", out)]
        assert xs and max(xs) >= 0.3, out[-500:]
        os.write(master, b"q")
        out += read_until(master, r"ended at", 15.0)
        assert proc.wait(timeout=15) == 0
        end = re.search(r"ended at \(([-\d.]+), ([-\d.]+)", out)
        assert end and float(end.group(1)) >= 0.3
        assert "zero velocity sent" in out
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)


def test_bench_link_cycle_json(tmp_path, capsys):
    path = tmp_path / "bench.json"
    assert cli.main(["bench", "--quick", "--only", "link.cycle", "--json", str(path)]) == 0
    data = json.loads(path.read_text())
    (e,) = data["entries"]
    assert e["name"] == "link.cycle" and 0 < e["median_ms"] <= e["p99_ms"] <= e["max_ms"]
    assert data["machine"]["cores"] >= 1
    assert cli.main(["bench", "--only", "nope"]) == 2


@pytest.mark.slow
def test_sim_plc_serves_a_drivable_twin():
    """`navexec sim plc` in its own process; our link drives it over real ADS."""
    from navexec.hardware.plc.link import PlcLink
    from navexec.hardware.plc.transport import AdsTransport
    from navexec.nav_stack.clock import WallClock

    proc = subprocess.Popen(
        [sys.executable, "-m", "navexec.executive.cli", "sim", "plc", "--ip", "127.0.0.13",
         "--duration", "6"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        assert "serving ADS on 127.0.0.13:48898" in proc.stdout.readline()
        link = PlcLink(lambda: AdsTransport("127.0.0.13.1.1", "127.0.0.13"), WallClock())
        link.start()
        assert link.wait_ready(5.0), link.status.last_error
        t_end = time.monotonic() + 1.5
        while time.monotonic() < t_end:
            link.command(0.2, 0.0)
            time.sleep(0.1)
        odo = link.odometry
        link.stop()
        assert odo.pose.x > 0.1 and odo.speed > 0.1
        out = proc.communicate(timeout=20)[0]
        assert proc.returncode == 0
        x = float(re.search(r"true pose \(([-\d.]+),", out).group(1))
        assert x == pytest.approx(odo.pose.x, abs=0.1)
    finally:
        if proc.poll() is None:
            proc.kill()
