"""How the PLC link reaches a PLC: one sum write and one sum read per call.

:class:`AdsTransport` speaks real ADS through pyads, to a TwinCAT PLC or to the
twin served on loopback; :class:`TwinTransport` calls an in-process
:class:`~hardware.plc.twin.PlcTwin` directly, for simulations in lockstep with a
simulated clock. The link above does not know which one it has.

Every transport error is raised as :class:`LinkError` with a message in words.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator, Mapping, Sequence
from typing import Protocol

Value = float | bool


class LinkError(ConnectionError):
    """The PLC could not be reached or refused a request; the message says why."""


class NoRouterError(LinkError):
    """Nothing accepts TCP at the ADS router's address: no PLC, router or twin there."""


class Transport(Protocol):
    """A connection to the PLC's GVL symbols."""

    def open(self) -> None:
        """Connect; raise :class:`LinkError` when the PLC cannot be reached."""
        ...

    def close(self) -> None:
        """Disconnect (idempotent, never raises)."""
        ...

    def write(self, values: Mapping[str, Value]) -> None:
        """Write several symbols in one request."""
        ...

    def read(self, names: Sequence[str]) -> dict[str, Value]:
        """Read several symbols in one request."""
        ...


# ADS error codes that mean something a user can act on (Beckhoff ADS return codes).
ADS_HINTS: dict[int, str] = {
    6: "target port not found: is the PLC runtime (port 851) running?",
    7: "target machine not found: is there an ADS route on the PLC for this computer?",
    1792: "service not supported by the PLC",
    1793: "invalid index group",
    1808: "symbol not found in the PLC program (check the GVL names)",
    1810: "symbol version invalid: the PLC program was reloaded",
    1814: "device not in RUN or the request was refused: is the PLC in RUN mode?",
    1861: "timeout: the PLC did not answer (cable, IP address or route?)",
    1864: "port not connected",
    1872: "target not reachable (ADS router)",
}


def describe_ads_error(exc: BaseException) -> str:
    """A sentence for an exception raised by pyads."""
    code = getattr(exc, "err_code", None)
    if code is not None:
        hint = ADS_HINTS.get(int(code))
        text = getattr(exc, "msg", None) or str(exc)
        return f"ADS error {code}: {hint or text}"
    return f"{type(exc).__name__}: {exc}"


ADS_TCP_PORT = 48898  # the ADS router's TCP port (pyads' default)

#: The C++ AdsLib logger's threshold (pyads' ``AdsLib.so``): messages below it are not
#: printed. 0 verbose, 1 info, 2 warn, 3 error; anything above silences it.
_ADSLIB_LOG_LEVEL = "_ZN6Logger8logLevelE"


@contextlib.contextmanager
def quiet_adslib() -> Iterator[None]:
    """Silence the AdsLib logger, which writes lines such as ``Info: connection closed
    by remote`` straight to stderr, for the duration of the block (a no-op when the
    library does not export its threshold)."""
    level = None
    try:
        import ctypes

        from pyads import pyads_ex

        level = ctypes.c_size_t.in_dll(pyads_ex._adsDLL, _ADSLIB_LOG_LEVEL)
    except (ImportError, AttributeError, ValueError, OSError):
        pass
    if level is None:
        yield
        return
    before = level.value
    level.value = 1_000
    try:
        yield
    finally:
        level.value = before


class AdsTransport:
    """Real ADS over pyads. A new ``pyads.Connection`` on every :meth:`open`.

    A reused connection keeps symbol handles that are stale after the PLC
    restarts, so reconnecting always builds a fresh one. Use one transport per
    thread: pyads connections are not shared between threads.
    """

    def __init__(
        self, ams_net_id: str, ip: str, port: int = 851, timeout: float = 0.2,
        tcp_port: int = ADS_TCP_PORT,
    ) -> None:
        """``port``: the ADS (AMS) port of the PLC program; ``tcp_port``: the TCP port of
        the ADS router at ``ip`` (48898 on every TwinCAT; another for a twin served on
        one, e.g. by ``navexec bench``)."""
        self.ams_net_id = ams_net_id
        self.ip = ip
        self.port = int(port)
        self.tcp_port = int(tcp_port)
        self.timeout = float(timeout)
        self._conn = None
        self.local_net_id: str | None = None  # this computer's AMS Net ID, once open

    def _reachable(self) -> None:
        """Raise :class:`NoRouterError` unless something accepts TCP at ``ip``:``tcp_port``.

        pyads' C library retries a refused connection itself and prints every retry
        to stderr; asking the socket first gives one clear message instead, naming
        the address that did not answer.
        """
        import socket

        try:
            with socket.create_connection((self.ip, self.tcp_port),
                                          timeout=max(self.timeout, 0.5)):
                pass
        except OSError as exc:
            raise NoRouterError(
                f"nothing answered at {self.ip}:{self.tcp_port} (ADS over TCP: "
                f"{exc.strerror or exc}): no ADS router listens there. Is TwinCAT (or "
                "navexec sim plc) running on that computer, and is the address right?"
            ) from None

    def open(self) -> None:
        import pyads

        self.close()
        self._reachable()
        try:
            host = self.ip if self.tcp_port == ADS_TCP_PORT else f"{self.ip}:{self.tcp_port}"
            conn = pyads.Connection(self.ams_net_id, self.port, host)
            conn.open()
            conn.set_timeout(max(1, int(self.timeout * 1000)))
        except Exception as exc:  # pyads raises ADSError, OSError, RuntimeError ...
            raise LinkError(
                f"cannot open ADS connection to {self.ams_net_id}:{self.port} at {self.ip}: "
                f"{describe_ads_error(exc)}"
            ) from exc
        self._conn = conn
        try:
            self.local_net_id = str(conn.get_local_address().netid)
        except Exception:  # only for the messages; pyads may not know it yet
            self.local_net_id = None

    def _failed(self, what: str, exc: BaseException) -> LinkError:
        """A :class:`LinkError` for a failed request, naming the PLC that did not answer.

        A TwinCAT router closes the connection of a computer it has no route for
        without answering (the request times out, 1861), and answers 7 for an AMS Net
        ID it does not know: both are said in words, with the addresses involved.
        """
        code = getattr(exc, "err_code", None)
        where = f"PLC {self.ams_net_id}:{self.port} at {self.ip}"
        me = f"this computer's AMS Net ID {self.local_net_id or '(unknown)'}"
        if code == 1861:
            detail = (
                f"{where} did not answer within {self.timeout:g} s (ADS error 1861): check "
                f"the cable and the IP address, and that the PLC has an ADS route for {me} "
                "(a TwinCAT PLC closes the connection of a computer it has no route for, "
                "without answering)"
            )
        elif code == 7:
            detail = (
                f"the ADS router at {self.ip} has no route to AMS Net ID {self.ams_net_id} "
                "(ADS error 7, target machine not found): is plc.ams_net_id in the robot "
                "profile the PLC's?"
            )
        else:
            detail = f"{where}: {describe_ads_error(exc)}"
        return LinkError(f"{what} failed: {detail}")

    def close(self) -> None:
        conn, self._conn = self._conn, None
        if conn is not None:
            with contextlib.suppress(Exception):  # closing a dead link must not raise
                conn.close()

    @property
    def connection(self):
        """The underlying ``pyads.Connection`` (for device info in ``plc check``)."""
        if self._conn is None:
            raise LinkError("not connected")
        return self._conn

    def write(self, values: Mapping[str, Value]) -> None:
        try:
            errors = self.connection.write_list_by_name(dict(values))
        except LinkError:
            raise
        except Exception as exc:
            raise self._failed("sum write", exc) from exc
        bad = {k: v for k, v in (errors or {}).items() if v not in ("no error", 0, None)}
        if bad:
            raise LinkError(f"sum write to PLC {self.ams_net_id} at {self.ip} refused for {bad}")

    def read(self, names: Sequence[str]) -> dict[str, Value]:
        try:
            return dict(self.connection.read_list_by_name(list(names)))
        except LinkError:
            raise
        except Exception as exc:
            raise self._failed("sum read", exc) from exc


class TwinTransport:
    """Direct calls into an in-process PLC twin (no sockets, no threads).

    ``lock`` is shared with whoever cycles the twin, so a sum write is never seen
    half applied. ``online`` lets tests cut and restore the link.
    """

    def __init__(self, twin, lock: threading.Lock | None = None) -> None:
        self.twin = twin
        self.lock = lock or threading.Lock()
        self.online = True
        self.is_open = False
        self.requests = 0

    def _check(self) -> None:
        if not self.online:
            self.is_open = False
            raise LinkError("PLC twin unreachable (link cut)")
        if not self.is_open:
            raise LinkError("not connected")

    def open(self) -> None:
        if not self.online:
            raise LinkError("cannot reach the PLC twin (link cut)")
        self.is_open = True

    def close(self) -> None:
        self.is_open = False

    def write(self, values: Mapping[str, Value]) -> None:
        self._check()
        with self.lock:
            self.requests += 1
            self.twin.write_many(values)

    def read(self, names: Sequence[str]) -> dict[str, Value]:
        self._check()
        with self.lock:
            self.requests += 1
            return dict(zip(names, self.twin.read_many(names), strict=True))
