"""The PLC twin's ADS route table: it answers the robot profile's driver, and refuses
other AMS Net IDs the way a TwinCAT router does, so the driver reports them in words.

* unknown source Net ID: no answer, the connection is closed (the client times out);
* known source, another target Net ID: ADS error 7, target machine not found.
"""

from __future__ import annotations

import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from navexec import missions
from navexec.hardware.plc.ads_server import LOOPBACK_CLIENT_NET_ID, TwinAdsServer, twin_net_id
from navexec.hardware.plc.factory import ads_transport, link_from_profile, twin_from_profile
from navexec.hardware.plc.transport import AdsTransport, LinkError
from navexec.nav_stack.clock import WallClock
from navexec.nav_stack.config import load_profile, parse_profile

pytestmark = pytest.mark.xdist_group("ads")

REPO = Path(__file__).resolve().parents[1]
REFERENCE = missions.path("robots", "reference.yaml")
FOREIGN = "10.20.30.40.1.1"  # a navigation computer the twin has no route for


def profile_at(ip: str):
    """The reference robot with its PLC at ``ip`` (what ``navexec sim all`` writes)."""
    doc = yaml.safe_load(REFERENCE.read_text())
    doc["plc"].update(ip=ip, ams_net_id=f"{ip}.1.1")
    return parse_profile(doc, source=f"reference at {ip}")


@pytest.fixture
def served():
    """Start a twin's ADS server (cycling in real time) at a loopback address."""
    servers: list[TwinAdsServer] = []

    def start(ip: str, **kw) -> TwinAdsServer:
        s = TwinAdsServer(ip=ip, **kw).start()
        servers.append(s)
        return s

    yield start
    for s in servers:
        s.stop()


# -- the route table -------------------------------------------------------------------


def test_by_default_the_twin_is_the_profiles_plc_and_routes_its_driver():
    prof = load_profile(REFERENCE)
    server = TwinAdsServer(ip=prof.plc.ip)  # not started: nothing is bound
    assert server.net_id == prof.plc.ams_net_id == "127.0.0.1.1.1"
    # pyads names the driver after its end of the connection: 127.0.0.1 on loopback
    assert server.routes == frozenset({LOOPBACK_CLIENT_NET_ID})
    assert twin_net_id("127.0.0.9") == "127.0.0.9.1.1"


def test_net_ids_are_checked():
    with pytest.raises(ValueError, match="not an AMS Net ID"):
        TwinAdsServer(routes=["10.0.0.1"])
    with pytest.raises(ValueError, match="not an AMS Net ID"):
        TwinAdsServer(net_id="1.2.3.4.5.256")
    assert TwinAdsServer(routes=["010.0.0.1.1.1"]).routes == {"10.0.0.1.1.1"}


# -- the driver, through pyads ---------------------------------------------------------


def test_the_profiles_driver_is_answered(served):
    prof = profile_at("127.0.0.63")
    server = served(prof.plc.ip)
    transport = ads_transport(prof)()
    transport.open()
    try:
        transport.write({"GVL.Vx": 0.0, "GVL.Vth": 0.0})
        assert transport.read(["GVL.B"])["GVL.B"] == pytest.approx(server.twin.wheel_base * 1e3)
    finally:
        transport.close()
    assert not server.refusals


def test_the_profiles_link_gets_ready():
    prof = profile_at("127.0.0.64")
    server = TwinAdsServer(twin_from_profile(prof), ip=prof.plc.ip).start()
    try:
        link = link_from_profile(prof, WallClock())
        link.begin()
        end = time.monotonic() + 3.0
        while not link.status.ready and time.monotonic() < end:
            link.step()
            time.sleep(0.02)
        assert link.status.ready, link.status.last_error
        link.stop()
    finally:
        server.stop()
    assert not server.refusals


def test_a_computer_without_a_route_is_not_answered_and_told_so(served):
    ip = "127.0.0.65"
    server = served(ip, routes=["192.168.1.20.1.1"])  # the robot's own computer only
    transport = AdsTransport(f"{ip}.1.1", ip)
    try:
        transport.open()  # TCP connects: the router is there
        t0 = time.monotonic()
        with pytest.raises(LinkError) as info:
            transport.write({"GVL.Vx": 0.0, "GVL.Vth": 0.0, "GVL.ros_start": True})
        took = time.monotonic() - t0
    finally:
        transport.close()
    msg = str(info.value)
    assert took < 1.0  # the transport's timeout, not a hang
    assert f"PLC {ip}.1.1:851 at {ip} did not answer" in msg
    assert f"ADS route for this computer's AMS Net ID {LOOPBACK_CLIENT_NET_ID}" in msg
    assert any(f"no route for {LOOPBACK_CLIENT_NET_ID}" in r for r in server.refusals)
    with server.lock:
        assert server.twin.read("GVL.ros_start") is False  # nothing got through


def test_another_net_id_is_refused_with_a_clear_message(served):
    """A navigation computer whose AMS Net ID is not in the table (set with
    pyads.set_local_address, in a process of its own: it is process-wide)."""
    ip = "127.0.0.66"
    server = served(ip)
    code = f"""
import time, pyads
pyads.open_port(); pyads.set_local_address({FOREIGN!r}); pyads.close_port()
from navexec.hardware.plc.link import PlcLink
from navexec.hardware.plc.transport import AdsTransport
from navexec.nav_stack.clock import WallClock
link = PlcLink(lambda: AdsTransport("{ip}.1.1", "{ip}"), WallClock())
link.begin()
t0 = time.monotonic()
while time.monotonic() - t0 < 1.0 and not link.status.ready:
    link.step()
    time.sleep(0.02)
print(link.status.health.value, round(time.monotonic() - t0, 2))
print(link.status.last_error)
"""
    res = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, timeout=30)
    assert res.returncode == 0, res.stderr
    health, last_error = res.stdout.splitlines()[:2]
    assert health.split()[0] == "lost"
    assert f"PLC {ip}.1.1:851 at {ip} did not answer" in last_error
    assert f"AMS Net ID {FOREIGN}" in last_error
    assert any(f"from AMS Net ID {FOREIGN}" in r for r in server.refusals)
    with server.lock:
        assert server.twin.read("GVL.ros_start") is False


def test_a_wrong_plc_net_id_is_answered_error_7(served):
    ip = "127.0.0.65"
    server = served(ip)
    transport = AdsTransport("127.0.0.99.1.1", ip)
    try:
        transport.open()
        with pytest.raises(LinkError) as info:
            transport.read(["GVL.x"])
    finally:
        transport.close()
    msg = str(info.value)
    assert "no route to AMS Net ID 127.0.0.99.1.1" in msg and "ADS error 7" in msg
    assert f"at {ip}" in msg
    assert any(f"this PLC is {ip}.1.1" in r for r in server.refusals)


# -- on the wire -----------------------------------------------------------------------

READ_DEVICE_INFO = 1


def ams_packet(target: str, source: str, invoke: int, command: int = READ_DEVICE_INFO) -> bytes:
    def nid(s: str) -> bytes:
        return bytes(int(p) for p in s.split("."))

    header = (nid(target) + struct.pack("<H", 851) + nid(source) + struct.pack("<H", 32905)
              + struct.pack("<HHIII", command, 0x0004, 0, 0, invoke))
    return struct.pack("<HI", 0, len(header)) + header


class Responses:
    """AMS responses read off a socket, one at a time (a segment may hold several)."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.buf = b""

    def next(self) -> tuple[int, int, bytes] | None:
        """``(AMS error code, invoke id, data)``, or None once the server closed."""
        while len(self.buf) < 6 or len(self.buf) < 6 + struct.unpack_from("<I", self.buf, 2)[0]:
            try:
                chunk = self.sock.recv(4096)
            except ConnectionResetError:
                return None
            if not chunk:
                return None
            self.buf += chunk
        end = 6 + struct.unpack_from("<I", self.buf, 2)[0]
        frame, self.buf = self.buf[:end], self.buf[end:]
        error, invoke = struct.unpack_from("<II", frame, 6 + 24)
        return error, invoke, frame[6 + 32 :]


def test_on_the_wire_known_answered_unknown_dropped_wrong_target_error_7(served):
    ip = "127.0.0.65"
    server = served(ip)
    own = f"{ip}.1.1"
    with socket.create_connection((ip, 48898), timeout=2.0) as sock:
        responses = Responses(sock)
        # two requests in one segment: both answered, in order
        sock.sendall(ams_packet(own, LOOPBACK_CLIENT_NET_ID, 1) + ams_packet(own, own, 2))
        first, second = responses.next(), responses.next()
        assert first[:2] == (0, 1) and b"TestServer" in first[2]
        assert second[:2] == (0, 2)  # a client on the PLC's own computer
        sock.sendall(ams_packet("127.0.0.99.1.1", LOOPBACK_CLIENT_NET_ID, 3))
        assert responses.next() == (7, 3, b"")  # target machine not found
        sock.sendall(ams_packet(own, FOREIGN, 4))
        assert responses.next() is None  # no answer: the connection is closed
    assert len(server.refusals) == 2
