"""The PLC twin served over real ADS on loopback, with ``pyads.testserver``.

A :class:`TwinAdsServer` holds the GVL symbols in a pyads ``AdvancedHandler`` and
runs the twin's 10 ms cycle in its own thread. Before each cycle the values that
clients wrote are copied into the twin; after it, every GVL value is copied back,
so clients see what a TwinCAT PLC would show (including ``Vx`` forced to 0 by the
watchdog).

Pitfalls of the test server, handled here:

* requests are answered on the connection's thread while the PLC cycles on
  another: one lock guards both, so a sum write is never seen half applied;
* its ``request_history`` grows without bound: it is replaced by a bounded deque,
  and :attr:`TwinAdsServer.request_count` counts requests instead;
* a request for an unknown symbol raises inside the server and the client then
  times out: here it is answered with ADS error 1808 (symbol not found);
* it takes one ``recv`` for one AMS packet: here the TCP stream is cut into packets
  by their AMS/TCP header's length.

**Routes.** The test server answers any AMS Net ID; a TwinCAT runtime does not. The
twin has an AMS Net ID of its own (``<ip>.1.1`` unless told otherwise, what ``navexec
sim plc`` and ``sim all`` announce and write into the profile) and a route table of
the clients' Net IDs. It behaves as a TwinCAT router does:

* a request from a source Net ID that is neither the twin's own (a client on the
  PLC's computer) nor in the route table gets no answer: the connection is closed
  (TwinCAT closes it; the client then sees "connection closed by remote" and its
  request times out, ADS error 1861);
* a request from a known source to another target Net ID is answered with ADS error
  7, "target machine not found" (the router has no route to that Net ID).

The default table holds :data:`LOOPBACK_CLIENT_NET_ID`, the Net ID pyads gives the
navigation computer's driver here: pyads' ADS library names itself after the IP of
its end of the TCP connection (+ ``.1.1``), 127.0.0.1 on loopback, unless
``pyads.set_local_address`` says otherwise. With the reference profile (PLC at
127.0.0.1, ``ams_net_id`` 127.0.0.1.1.1) the driver and the twin share that Net ID.
"""

from __future__ import annotations

import contextlib
import ipaddress
import logging
import select
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Iterable

from pyads import constants
from pyads.testserver import AdsTestServer, AdvancedHandler, PLCVariable
from pyads.testserver.handler import AmsPacket, AmsResponseData
from pyads.testserver.testserver import AdsClientConnection

from navexec.hardware.plc.symbols import SYMBOLS
from navexec.hardware.plc.transport import ADS_TCP_PORT
from navexec.hardware.plc.twin import PlcTwin

log = logging.getLogger(__name__)

_ADS_TYPES = {"LREAL": (constants.ADST_REAL64, "<d"), "BOOL": (constants.ADST_BIT, "<?")}
ADSERR_SYMBOL_NOT_FOUND = 1808
ADSERR_DEVICE_ERROR = 1793
ADSERR_TARGET_MACHINE_NOT_FOUND = 7  # Beckhoff: "target machine not found, AMS route not found"

#: The AMS Net ID of an ADS client on this computer's loopback, as pyads (AdsLib) names
#: itself by default: the IP of its end of the connection + ".1.1".
LOOPBACK_CLIENT_NET_ID = "127.0.0.1.1.1"

_AMS_TCP_HEADER = 6  # reserved u16 + length u32
_AMS_HEADER = 32


def twin_net_id(ip: str) -> str:
    """The AMS Net ID of the twin served at ``ip``: ``<ip>.1.1``, as TwinCAT derives one
    from its IP address (a host name such as ``localhost`` is looked up first)."""
    try:
        addr = str(ipaddress.IPv4Address(ip))
    except ValueError:
        addr = socket.gethostbyname(ip)
    return check_net_id(f"{addr}.1.1")


def check_net_id(net_id: str) -> str:
    """``net_id`` if it is six numbers 0..255 joined by dots, else ValueError naming it."""
    parts = str(net_id).split(".")
    if len(parts) != 6 or not all(p.isascii() and p.isdigit() and int(p) <= 255 for p in parts):
        raise ValueError(f"not an AMS Net ID (a.b.c.d.e.f, numbers 0..255): {net_id!r}")
    return ".".join(str(int(p)) for p in parts)


def _net_id(raw: bytes) -> str:
    return ".".join(str(b) for b in raw)


def _error_response(request: AmsPacket, code: int) -> AmsResponseData:
    """A response carrying only an ADS error code in its AMS header."""
    state = struct.unpack("<H", request.ams_header.state_flags)[0] | 0x0001
    return AmsResponseData(struct.pack("<H", state), struct.pack("<I", code), b"")


class _LockedHandler(AdvancedHandler):
    """AdvancedHandler that serialises requests with the PLC cycle."""

    def __init__(self, lock: threading.Lock) -> None:
        super().__init__()
        self.lock = lock
        self.request_count = 0

    def handle_request(self, request):  # type: ignore[override]
        with self.lock:
            self.request_count += 1
            try:
                return super().handle_request(request)
            except KeyError as exc:
                code = ADSERR_SYMBOL_NOT_FOUND
                log.warning("ADS request for an unknown symbol: %s", exc)
            except Exception as exc:  # never let a bad request kill the server thread
                code = ADSERR_DEVICE_ERROR
                log.warning("ADS request failed in the PLC twin server: %s", exc)
            return _error_response(request, code)


class _NoRouteError(Exception):
    """The router refuses the request's source: close the connection, answer nothing."""


class _RoutedConnection(AdsClientConnection):
    """One client's TCP connection, its AMS packets checked against the twin's routes."""

    def __init__(self, router: TwinAdsServer, **kwargs) -> None:
        super().__init__(**kwargs)
        self.router = router

    def run(self) -> None:
        try:
            # refused by the router, or the client or the server closed the socket
            with contextlib.suppress(_NoRouteError, OSError):
                self._serve()
        finally:
            self._run = False
            with contextlib.suppress(OSError):
                self.client.shutdown(socket.SHUT_RDWR)
            self.client.close()

    def _serve(self) -> None:
        buf = b""
        while self._run:
            ready, _, _ = select.select([self.client], [], [], 0.1)
            if not ready:
                continue
            data = self.client.recv(65536)
            if not data:
                return
            buf += data
            while len(buf) >= _AMS_TCP_HEADER:
                end = _AMS_TCP_HEADER + struct.unpack_from("<I", buf, 2)[0]
                if len(buf) < end:
                    break
                frame, buf = buf[:end], buf[end:]
                if end < _AMS_TCP_HEADER + _AMS_HEADER:
                    log.warning("ADS twin: malformed packet from %s:%s discarded",
                                *self.client_address)
                    continue
                self._answer(frame)

    def _answer(self, frame: bytes) -> None:
        request = self.construct_request(frame)
        self.server.request_history.append(request)
        response = self.router.route(request, self.client_address)
        if response is None:
            response = self.handler.handle_request(request)
        self.client.sendall(self.construct_response(response, request))


class _RoutedAdsServer(AdsTestServer):
    """``AdsTestServer`` whose connections go through the twin's router."""

    def __init__(self, router: TwinAdsServer, **kwargs) -> None:
        super().__init__(**kwargs)
        self.router = router
        # Listen now, not in the thread (pyads does): a client that connects as soon as
        # serve() returns must not be refused.
        self.server.listen(5)

    def run(self) -> None:
        self._run = True
        while self._run:
            try:
                ready, _, _ = select.select([self.server], [], [], 0.1)
                if not ready:
                    continue
                client, address = self.server.accept()
            except (OSError, ValueError):  # closed by stop()
                continue
            conn = _RoutedConnection(
                self.router, handler=self.handler, client=client, address=address, server=self
            )
            conn.daemon = True
            conn.start()
            self.clients.append(conn)


class TwinAdsServer:
    """Serve a :class:`PlcTwin` over ADS at ``ip``:48898 and cycle it in real time.

    Use as a context manager or call :meth:`start` / :meth:`stop`. ``ip`` may be
    any loopback address (127.0.0.2, ...) so several servers can run at once.
    ``net_id`` is the twin's AMS Net ID (default ``<ip>.1.1``); ``routes`` the
    clients' AMS Net IDs it answers besides its own (default
    :data:`LOOPBACK_CLIENT_NET_ID`). Requests from elsewhere are refused as a TwinCAT
    router refuses them (see the module's notes) and listed in :attr:`refusals`.
    """

    def __init__(
        self,
        twin: PlcTwin | None = None,
        ip: str = "127.0.0.1",
        tcp_port: int = ADS_TCP_PORT,
        history: int = 1000,
        *,
        net_id: str | None = None,
        routes: Iterable[str] | None = None,
    ) -> None:
        self.twin = twin or PlcTwin()
        self.ip = ip
        self.tcp_port = tcp_port
        self.net_id = check_net_id(net_id) if net_id is not None else twin_net_id(ip)
        given = (LOOPBACK_CLIENT_NET_ID,) if routes is None else routes
        self.routes: frozenset[str] = frozenset(check_net_id(r) for r in given)
        self.refusals: deque[str] = deque(maxlen=100)  # newest last
        self._refusal_lock = threading.Lock()
        self._logged: set[str] = set()
        self.lock = threading.Lock()
        self.handler = _LockedHandler(self.lock)
        self._vars: dict[str, tuple[PLCVariable, str]] = {}
        for name, sym in SYMBOLS.items():
            ads_type, fmt = _ADS_TYPES[sym.plc_type]
            var = PLCVariable(name, self.twin.read(name), ads_type, sym.plc_type)
            self.handler.add_variable(var)
            self._vars[name] = (var, fmt)
        self._history = history
        self._server: AdsTestServer | None = None
        self._thread: threading.Thread | None = None
        self._run = threading.Event()
        self.overruns = 0

    @property
    def request_count(self) -> int:
        """ADS requests answered since the server started."""
        return self.handler.request_count

    def route(self, request: AmsPacket, peer: tuple[str, int]) -> AmsResponseData | None:
        """The router's verdict on one request: None to pass it to the PLC, an error
        response to send, or :class:`_NoRouteError` raised for an unknown source."""
        hdr = request.ams_header
        source, target = _net_id(hdr.source_net_id), _net_id(hdr.target_net_id)
        if source != self.net_id and source not in self.routes:
            self._refuse(
                f"request from AMS Net ID {source} (at {peer[0]}) to {target}: no "
                f"route for {source} (routes: {', '.join(sorted(self.routes)) or 'none'}); "
                "connection closed without an answer"
            )
            raise _NoRouteError
        if target != self.net_id:
            self._refuse(
                f"request from {source} to AMS Net ID {target}: this PLC is {self.net_id}; "
                f"answered ADS error {ADSERR_TARGET_MACHINE_NOT_FOUND} (target machine not found)"
            )
            return _error_response(request, ADSERR_TARGET_MACHINE_NOT_FOUND)
        return None

    def _refuse(self, message: str) -> None:
        """Keep a refusal; log each kind once (a client retries every few 100 ms)."""
        with self._refusal_lock:
            self.refusals.append(message)
            first = message not in self._logged
            if first and len(self._logged) < 1000:
                self._logged.add(message)
        if first:
            log.warning("PLC twin ADS router: %s", message)

    def _sync_in(self) -> None:
        for name, (var, fmt) in self._vars.items():
            if SYMBOLS[name].direction == "to_plc":
                self.twin.write(name, struct.unpack(fmt, var.value)[0])

    def _sync_out(self) -> None:
        for name, (var, fmt) in self._vars.items():
            var.value = struct.pack(fmt, self.twin.read(name))

    def cycle(self) -> None:
        """One PLC cycle with the client-visible symbols synchronised."""
        with self.lock:
            self._sync_in()
            self.twin.cycle()
            self._sync_out()

    def _loop(self) -> None:
        dt = self.twin.cycle_time
        next_t = time.monotonic()
        while self._run.is_set():
            self.cycle()
            next_t += dt
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -dt:
                self.overruns += 1
                next_t = time.monotonic()

    def start(self) -> TwinAdsServer:
        """Start cycling the PLC and listen for ADS clients."""
        if self._thread is None:
            self._run.set()
            self._thread = threading.Thread(target=self._loop, name="plc-twin", daemon=True)
            self._thread.start()
        self.serve()
        return self

    def serve(self) -> None:
        """(Re)open the ADS port; the PLC keeps cycling either way."""
        if self._server is not None:
            return
        server = _RoutedAdsServer(
            self, handler=self.handler, ip_address=self.ip, port=self.tcp_port, logging=False
        )
        server.request_history = deque(maxlen=self._history)  # bounded
        server.start()
        self._server = server

    def unserve(self) -> None:
        """Close the ADS port and every client connection: the link is cut, the PLC
        goes on cycling (and its watchdog stops the wheels)."""
        server, self._server = self._server, None
        if server is not None:
            server.close()
            server.join(timeout=2.0)

    @property
    def bound_port(self) -> int | None:
        """The TCP port it listens on while serving (the one the OS chose for
        ``tcp_port=0``), else None."""
        if self._server is None:
            return None
        return int(self._server.server.getsockname()[1])

    @property
    def serving(self) -> bool:
        """Whether the ADS port is open."""
        return self._server is not None

    def stop(self) -> None:
        """Close the ADS port and stop cycling the PLC."""
        self.unserve()
        self._run.clear()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def __enter__(self) -> TwinAdsServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
