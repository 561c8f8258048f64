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
  times out: here it is answered with ADS error 1808 (symbol not found).
"""

from __future__ import annotations

import logging
import struct
import threading
import time
from collections import deque

from pyads import constants
from pyads.testserver import AdsTestServer, AdvancedHandler, PLCVariable
from pyads.testserver.handler import AmsResponseData

from hardware.plc.symbols import SYMBOLS
from hardware.plc.transport import ADS_TCP_PORT
from hardware.plc.twin import PlcTwin

log = logging.getLogger(__name__)

_ADS_TYPES = {"LREAL": (constants.ADST_REAL64, "<d"), "BOOL": (constants.ADST_BIT, "<?")}
ADSERR_SYMBOL_NOT_FOUND = 1808
ADSERR_DEVICE_ERROR = 1793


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
            state = struct.unpack("<H", request.ams_header.state_flags)[0] | 0x0001
            return AmsResponseData(struct.pack("<H", state), struct.pack("<I", code), b"")


class TwinAdsServer:
    """Serve a :class:`PlcTwin` over ADS at ``ip``:48898 and cycle it in real time.

    Use as a context manager or call :meth:`start` / :meth:`stop`. ``ip`` may be
    any loopback address (127.0.0.2, ...) so several servers can run at once.
    """

    def __init__(
        self,
        twin: PlcTwin | None = None,
        ip: str = "127.0.0.1",
        tcp_port: int = ADS_TCP_PORT,
        history: int = 1000,
    ) -> None:
        self.twin = twin or PlcTwin()
        self.ip = ip
        self.tcp_port = tcp_port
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
        server = AdsTestServer(
            handler=self.handler, ip_address=self.ip, port=self.tcp_port, logging=False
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
