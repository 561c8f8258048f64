"""The LD06 / LD19 packet format: CRC-8, a resynchronising stream parser, an encoder.

The sensor streams 47-byte packets by itself (230400 baud, 8N1), little-endian::

    offset  size  field
    0       1     header 0x54
    1       1     0x2C: version 1 (top 3 bits), 12 points (low 5 bits)
    2       2     speed, degrees per second
    4       2     start angle, 0.01 degree
    6       36    12 x (distance u16 mm, intensity u8); distance 0 = no return
    42      2     end angle, 0.01 degree
    44      2     timestamp, ms; the sensor counts 0 .. 29999 and starts again
    46      1     CRC-8 of bytes 0..45: polynomial 0x4D, MSB first, init 0,
                  no reflection, no final xor

The 12 angles are spread evenly from start to end: ``step = (end - start) / 11``
with ``end += 360`` when ``end < start`` (the packet crosses 0), point ``i`` at
``(start + i * step) mod 360``. Raw angles grow clockwise seen from the top of the
sensor (see :mod:`hardware.lidar.assembler` for the frame).

Plausibility: at 5..13 Hz and 4500 samples/s one step is about 0.4..1.05 degree, so
a packet whose step exceeds :data:`MAX_STEP_DEG` (2 degrees, a span over 22 degrees)
or whose angles are not below 360 degrees did not come from a spinning sensor
(usually a random byte pattern that happened to pass the CRC); it is dropped and
counted as ``implausible``.

Because the CRC has init 0 and no final xor it is linear over GF(2): the CRC of a
46-byte message is the xor of one table entry per byte position,
``crc(m) = xor_k C[k, m_k]``. :data:`_CRC_BY_POSITION` holds ``C`` (46 x 256), so
the parser checks every candidate packet in a buffer with one gather and one
xor-reduction instead of a Python loop over bytes.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.planner.search import jit

HEADER = 0x54
VER_LEN = 0x2C
POINTS_PER_PACKET = 12
PACKET_SIZE = 47
CRC_POLY = 0x4D
TIMESTAMP_WRAP_MS = 30000  # the manual: the ms counter starts again when it reaches 30000
MAX_STEP_DEG = 2.0
MAX_SPAN_CDEG = round(MAX_STEP_DEG * 100) * (POINTS_PER_PACKET - 1)  # 2200 = 22.00 degrees
FULL_TURN_CDEG = 36000
_SYNC = bytes((HEADER, VER_LEN))
_CHUNK = 1 << 16  # bytes examined per vectorised pass (bounds the temporary arrays)

#: One packet as a numpy record (47 bytes, little-endian, no padding).
PACKET_DTYPE = np.dtype(
    [
        ("header", "u1"),
        ("ver_len", "u1"),
        ("speed", "<u2"),
        ("start", "<u2"),
        ("points", [("distance", "<u2"), ("intensity", "u1")], (POINTS_PER_PACKET,)),
        ("end", "<u2"),
        ("timestamp", "<u2"),
        ("crc", "u1"),
    ]
)
assert PACKET_DTYPE.itemsize == PACKET_SIZE


def _crc_table(poly: int) -> tuple[int, ...]:
    """CRC-8 of every single byte (MSB first, init 0): the usual 256-entry table."""
    table = []
    for byte in range(256):
        c = byte
        for _ in range(8):
            c = ((c << 1) ^ poly) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table.append(c)
    return tuple(table)


#: ``CRC_TABLE[b]`` is the CRC-8 (poly 0x4D) of the single byte ``b``.
CRC_TABLE: tuple[int, ...] = _crc_table(CRC_POLY)


def _crc_by_position(n: int) -> NDArray[np.uint8]:
    """``C[k, v]``: CRC of an n-byte message that is ``v`` at position k, zero elsewhere.

    A byte at position k is followed by ``n-1-k`` zero bytes, each of which maps the
    register ``c`` to ``T[c]``; so ``C[n-1] = T`` and ``C[k] = T[C[k+1]]``.
    """
    t = np.array(CRC_TABLE, dtype=np.uint8)
    out = np.empty((n, 256), dtype=np.uint8)
    out[n - 1] = t
    for k in range(n - 2, -1, -1):
        out[k] = t[out[k + 1]]
    return out


_CRC_BY_POSITION = _crc_by_position(PACKET_SIZE - 1)
_WINDOW = np.arange(PACKET_SIZE)


def crc8(data: bytes | bytearray | memoryview) -> int:
    """CRC-8 of ``data`` as the LD06 computes it (poly 0x4D, MSB first, init 0)."""
    c = 0
    table = CRC_TABLE
    for b in bytes(data):
        c = table[c ^ b]
    return c


def packet_crcs(windows: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """CRC of the first 46 bytes of each row of a ``(P, >=46)`` uint8 array.

    By the xor of one :data:`_CRC_BY_POSITION` entry per byte (module docstring), in a
    compiled loop over the rows (no ``(P, 46)`` index temporaries)."""
    windows = np.asarray(windows, dtype=np.uint8)
    if len(windows) == 0:
        return np.zeros(0, dtype=np.uint8)
    if windows.ndim != 2 or windows.shape[1] < PACKET_SIZE - 1:
        raise ValueError(f"need (P, >= {PACKET_SIZE - 1}) bytes, got {windows.shape}")
    return _crcs_kernel(windows, _CRC_BY_POSITION)


@jit
def _crcs_kernel(windows, table):
    n = windows.shape[0]
    out = np.empty(n, dtype=np.uint8)
    for p in range(n):
        c = np.uint8(0)
        for k in range(table.shape[0]):
            c ^= table[k, windows[p, k]]
        out[p] = c
    return out


def packet_angles_deg(start_deg: ArrayLike, end_deg: ArrayLike) -> NDArray[np.float64]:
    """The 12 point angles (degrees in [0, 360)) of packets from start to end angle.

    Scalars give (12,); arrays of P packets give (P, 12). The end may have wrapped
    past 360 degrees (end < start).
    """
    start = np.asarray(start_deg, dtype=float)
    end = np.asarray(end_deg, dtype=float)
    span = np.where(end < start, end + 360.0, end) - start
    step = span / (POINTS_PER_PACKET - 1)
    i = np.arange(POINTS_PER_PACKET)
    angles = start[..., None] + step[..., None] * i
    return np.mod(angles, 360.0)


@dataclass(frozen=True, slots=True, eq=False)
class Packet:
    """One decoded LD06 packet (fields in the sensor's units)."""

    speed_dps: int  # rotation speed, degrees per second
    start_deg: float  # angle of the first point, degrees (0.01 resolution)
    end_deg: float  # angle of the last point, degrees
    timestamp_ms: int  # the sensor's clock, ms, wraps at TIMESTAMP_WRAP_MS
    distances_mm: NDArray[np.uint16]  # (12,), 0 = no return
    intensities: NDArray[np.uint8]  # (12,)
    crc: int
    raw: bytes  # the 47 bytes as received

    @property
    def span_deg(self) -> float:
        """Angle from the first to the last point (degrees, across 360 if needed)."""
        span = self.end_deg - self.start_deg
        return span + 360.0 if span < 0 else span

    @property
    def angles_deg(self) -> NDArray[np.float64]:
        """(12,) point angles in degrees, [0, 360), growing clockwise."""
        return packet_angles_deg(self.start_deg, self.end_deg)

    def to_dict(self, digits: int = 4) -> dict[str, Any]:
        """JSON-ready dict (the ``navexec lidar decode`` line)."""
        angles = np.round(self.angles_deg, digits)
        return {
            "speed_dps": self.speed_dps,
            "start_deg": self.start_deg,
            "end_deg": self.end_deg,
            "timestamp_ms": self.timestamp_ms,
            "points": [
                {"angle_deg": float(a), "distance_mm": int(d), "intensity": int(i)}
                for a, d, i in zip(angles, self.distances_mm, self.intensities, strict=True)
            ],
        }

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Packet) and self.raw == other.raw

    def __repr__(self) -> str:
        return (
            f"Packet(speed_dps={self.speed_dps}, start_deg={self.start_deg:.2f}, "
            f"end_deg={self.end_deg:.2f}, timestamp_ms={self.timestamp_ms}, "
            f"distances_mm={self.distances_mm.tolist()})"
        )

    def __hash__(self) -> int:
        return hash(self.raw)


class PacketError(ValueError):
    """A buffer is not one valid LD06 packet (length, header or CRC)."""


def _packets_from_records(rec: NDArray[Any], raws: Sequence[bytes]) -> list[Packet]:
    speed = rec["speed"].tolist()
    start = rec["start"].tolist()
    end = rec["end"].tolist()
    stamp = rec["timestamp"].tolist()
    crc = rec["crc"].tolist()
    # One read-only copy of all the points; each packet gets its row (a read-only view).
    dist = rec["points"]["distance"].copy()
    inten = rec["points"]["intensity"].copy()
    dist.flags.writeable = False
    inten.flags.writeable = False
    return [
        Packet(speed[p], start[p] / 100.0, end[p] / 100.0, stamp[p], dist[p], inten[p], crc[p],
               raws[p])
        for p in range(len(rec))
    ]


def _plausible(start_cdeg: NDArray[Any], end_cdeg: NDArray[Any]) -> NDArray[np.bool_]:
    s = start_cdeg.astype(np.int64)
    e = end_cdeg.astype(np.int64)
    span = np.mod(e - s, FULL_TURN_CDEG)
    return (s < FULL_TURN_CDEG) & (e < FULL_TURN_CDEG) & (span <= MAX_SPAN_CDEG)


def decode_packet(buf: bytes | bytearray | memoryview) -> Packet:
    """Decode exactly one 47-byte packet; :class:`PacketError` names what is wrong.

    The angular plausibility check is the parser's, not this function's: any packet
    with a good header and CRC decodes.
    """
    raw = bytes(buf)
    if len(raw) != PACKET_SIZE:
        raise PacketError(f"an LD06 packet is {PACKET_SIZE} bytes, got {len(raw)}")
    if raw[0] != HEADER or raw[1] != VER_LEN:
        raise PacketError(
            f"bad header {raw[0]:#04x} {raw[1]:#04x} (expected {HEADER:#04x} {VER_LEN:#04x})"
        )
    crc = crc8(raw[:46])
    if crc != raw[46]:
        raise PacketError(f"bad CRC: packet says {raw[46]:#04x}, bytes give {crc:#04x}")
    rec = np.frombuffer(raw, dtype=PACKET_DTYPE)
    return _packets_from_records(rec, [raw])[0]


def encode_packet(
    speed_dps: int,
    start_deg: float,
    end_deg: float,
    distances_mm: ArrayLike,
    intensities: ArrayLike,
    timestamp_ms: int,
) -> bytes:
    """The 47 bytes the sensor would send; the exact inverse of the parser.

    Angles are rounded to 0.01 degree and taken modulo 360; distances are rounded to
    whole millimetres (0 = no return). Out-of-range fields raise ``ValueError``: speed,
    distances and timestamp are u16 (the real sensor's timestamp stays below
    :data:`TIMESTAMP_WRAP_MS`; see :func:`wrap_timestamp_ms`), intensities u8.
    """
    speed = _u16(speed_dps, "speed_dps")
    stamp = _u16(timestamp_ms, "timestamp_ms")
    start = _centidegrees(start_deg, "start_deg")
    end = _centidegrees(end_deg, "end_deg")
    d = np.rint(np.asarray(distances_mm, dtype=float)).reshape(-1)
    i = np.rint(np.asarray(intensities, dtype=float)).reshape(-1)
    if d.shape != (POINTS_PER_PACKET,) or i.shape != (POINTS_PER_PACKET,):
        raise ValueError(
            f"a packet carries {POINTS_PER_PACKET} distances and intensities, got "
            f"{d.size} and {i.size}"
        )
    if not (np.all(np.isfinite(d)) and d.min() >= 0 and d.max() <= 0xFFFF):
        raise ValueError(f"distances_mm must be 0..65535 mm, got {d.tolist()}")
    if not (np.all(np.isfinite(i)) and i.min() >= 0 and i.max() <= 0xFF):
        raise ValueError(f"intensities must be 0..255, got {i.tolist()}")
    rec = np.zeros(1, dtype=PACKET_DTYPE)
    rec["header"] = HEADER
    rec["ver_len"] = VER_LEN
    rec["speed"] = speed
    rec["start"] = start
    rec["points"]["distance"][0] = d.astype(np.uint16)
    rec["points"]["intensity"][0] = i.astype(np.uint8)
    rec["end"] = end
    rec["timestamp"] = stamp
    body = rec.tobytes()[:46]
    return body + bytes((crc8(body),))


def encode_packets(
    speed_dps: int,
    start_cdeg: ArrayLike,
    end_cdeg: ArrayLike,
    distances_mm: ArrayLike,
    intensities: ArrayLike,
    timestamps_ms: ArrayLike,
) -> bytes:
    """:func:`encode_packet` for ``P`` packets at once (angles in whole 0.01 degree,
    taken modulo 360; ``(P, 12)`` distances and intensities; ``(P,)`` stamps)."""
    speed = _u16(speed_dps, "speed_dps")
    d = _whole(distances_mm)
    i = _whole(intensities)
    stamps = np.asarray(timestamps_ms)
    n = len(stamps)
    if d.shape != (n, POINTS_PER_PACKET) or i.shape != (n, POINTS_PER_PACKET):
        raise ValueError(
            f"{n} packets need ({n}, {POINTS_PER_PACKET}) distances and intensities, got "
            f"{d.shape} and {i.shape}"
        )
    if n == 0:
        return b""
    if not (_finite(d) and d.min() >= 0 and d.max() <= 0xFFFF):
        raise ValueError("distances_mm must be 0..65535 mm")
    if not (_finite(i) and i.min() >= 0 and i.max() <= 0xFF):
        raise ValueError("intensities must be 0..255")
    whole = stamps.dtype.kind in "iu" or bool(np.all(stamps == np.floor(stamps)))
    if not (whole and stamps.min() >= 0 and stamps.max() <= 0xFFFF):
        raise ValueError("timestamps_ms must be integers 0..65535")
    rec = np.zeros(n, dtype=PACKET_DTYPE)
    rec["header"] = HEADER
    rec["ver_len"] = VER_LEN
    rec["speed"] = speed
    rec["start"] = np.asarray(start_cdeg, dtype=np.int64) % FULL_TURN_CDEG
    rec["points"]["distance"] = d.astype(np.uint16)
    rec["points"]["intensity"] = i.astype(np.uint8)
    rec["end"] = np.asarray(end_cdeg, dtype=np.int64) % FULL_TURN_CDEG
    rec["timestamp"] = stamps.astype(np.uint16)
    rec["crc"] = packet_crcs(rec.view(np.uint8).reshape(n, PACKET_SIZE))
    return rec.tobytes()


def _whole(values: ArrayLike) -> NDArray[Any]:
    """``values`` rounded to whole numbers: integer arrays as they are (the twin's),
    anything else as ``rint`` of floats."""
    a = np.asarray(values)
    return a if a.dtype.kind in "iu" else np.rint(np.asarray(values, dtype=float))


def _finite(a: NDArray[Any]) -> bool:
    return a.dtype.kind in "iu" or bool(np.all(np.isfinite(a)))


def wrap_timestamp_ms(t_ms: float) -> int:
    """A time in ms as the sensor's counter shows it (0 .. TIMESTAMP_WRAP_MS-1)."""
    return math.floor(t_ms) % TIMESTAMP_WRAP_MS


def encode_revolution(
    distances_mm: ArrayLike,
    intensities: ArrayLike | None = None,
    speed_dps: int = 3600,
    timestamp_ms: float = 0.0,
    start_deg: float = 0.0,
) -> bytes:
    """The packets of ``N`` points spread evenly over one turn (N a multiple of 12).

    Point ``j`` is at raw angle ``start_deg + 360 j / N`` (clockwise, mod 360);
    packet ``k`` carries points ``12k .. 12k+11`` and is stamped with the sensor time
    of its first point, ``timestamp_ms + 12 k dt`` with ``dt = 360 / (N speed)`` s,
    wrapped like the sensor's counter. For tests, benches and simple twins.
    """
    d = np.asarray(distances_mm, dtype=float).reshape(-1)
    n = len(d)
    if n == 0 or n % POINTS_PER_PACKET:
        raise ValueError(f"a revolution needs a multiple of {POINTS_PER_PACKET} points, got {n}")
    inten = np.zeros(n) if intensities is None else np.asarray(intensities, float).reshape(-1)
    if inten.shape != d.shape:
        raise ValueError(f"{len(inten)} intensities for {n} distances")
    if speed_dps <= 0:
        raise ValueError(f"speed_dps must be > 0, got {speed_dps}")
    step = 360.0 / n
    dt_ms = 1000.0 * step / speed_dps
    out = bytearray()
    for k in range(n // POINTS_PER_PACKET):
        j = k * POINTS_PER_PACKET
        a0 = start_deg + j * step
        a1 = a0 + (POINTS_PER_PACKET - 1) * step
        out += encode_packet(
            speed_dps,
            a0,
            a1,
            d[j : j + POINTS_PER_PACKET],
            inten[j : j + POINTS_PER_PACKET],
            wrap_timestamp_ms(timestamp_ms + j * dt_ms),
        )
    return bytes(out)


def _u16(value: Any, name: str) -> int:
    v = int(value)
    if v != value or not 0 <= v <= 0xFFFF:
        raise ValueError(f"{name} must be an integer 0..65535, got {value!r}")
    return v


def _centidegrees(deg: float, name: str) -> int:
    if not math.isfinite(deg):
        raise ValueError(f"{name} must be finite, got {deg!r}")
    return round(deg * 100.0) % FULL_TURN_CDEG


@dataclass(frozen=True)
class ParserStats:
    """What the parser has seen so far.

    ``packets`` good packets returned; ``bad_crc`` header candidates whose CRC failed
    (each one costs one skipped byte, then the search goes on); ``implausible``
    packets with a good CRC but impossible angles (dropped, their bytes skipped);
    ``bytes_skipped`` bytes that belong to no returned packet; ``pending`` bytes held
    for the next :meth:`Ld06Parser.feed` (at most 46). Always
    ``bytes_in == 47 * packets + bytes_skipped + pending``.
    """

    packets: int
    bad_crc: int
    implausible: int
    bytes_skipped: int
    bytes_in: int
    pending: int

    def as_dict(self) -> dict[str, int]:
        return {
            "packets": self.packets,
            "bad_crc": self.bad_crc,
            "implausible": self.implausible,
            "bytes_skipped": self.bytes_skipped,
        }


class Ld06Parser:
    """Incremental byte stream -> packets, resynchronising after any damage.

    :meth:`feed` takes whatever bytes arrived and returns the complete packets among
    them. The search: find the next ``54 2C``; if 47 bytes are there, check the CRC;
    a good, plausible packet is returned and the search continues after it; a bad
    CRC (or an implausible packet) skips only that header's first byte, so a real
    packet starting inside a damaged one is still found. Bytes before a header are
    skipped; at most 46 bytes (an incomplete candidate) are kept between calls.
    """

    def __init__(self) -> None:
        self._buf = b""
        self.packets = 0
        self.bad_crc = 0
        self.implausible = 0
        self.bytes_skipped = 0
        self.bytes_in = 0

    @property
    def stats(self) -> ParserStats:
        return ParserStats(
            self.packets,
            self.bad_crc,
            self.implausible,
            self.bytes_skipped,
            self.bytes_in,
            len(self._buf),
        )

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a packet."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget held bytes (the stream was interrupted); counters are kept."""
        self.bytes_skipped += len(self._buf)
        self._buf = b""

    def feed(
        self, data: bytes | bytearray | memoryview, ends: list[int] | None = None
    ) -> list[Packet]:
        """Add bytes; return the packets completed by them, in stream order.

        ``ends``, when given, gets for each packet the offset in ``data`` just past its
        last byte (where it was completed), so a caller that joined several arrivals
        can tell which one completed each packet.
        """
        out: list[Packet] = []
        for buf, idx, win in self._feed(data, ends):
            raws = [buf[c : c + PACKET_SIZE] for c in idx.tolist()]
            out.extend(_packets_from_records(_records(win), raws))
        return out

    def feed_records(
        self, data: bytes | bytearray | memoryview, ends: list[int] | None = None
    ) -> NDArray[Any]:
        """:meth:`feed`, but the packets as one ``(P,)`` array of :data:`PACKET_DTYPE`
        records (the same packets, found and checked the same way): no Python object
        per packet, for callers that take the fields as arrays
        (:meth:`~hardware.lidar.assembler.ScanAssembler.add_records`)."""
        parts = [win for _, _, win in self._feed(data, ends)]
        if not parts:
            return np.zeros(0, dtype=PACKET_DTYPE)
        return _records(parts[0] if len(parts) == 1 else np.concatenate(parts))

    def feed_all(self, chunks: Iterable[bytes]) -> list[Packet]:
        """:meth:`feed` every chunk; all packets in order."""
        out: list[Packet] = []
        for c in chunks:
            out.extend(self.feed(c))
        return out

    def _feed(
        self, data: bytes | bytearray | memoryview, ends: list[int] | None
    ) -> list[tuple[bytes, NDArray[np.int64], NDArray[np.uint8]]]:
        """Parse ``data``: per slice with packets, the buffer, the packets' offsets in it
        and their ``(P, 47)`` bytes."""
        data = bytes(data)
        self.bytes_in += len(data)
        out = []
        # Large inputs go through in slices so the vectorised temporaries stay small.
        for i in range(0, max(len(data), 1), _CHUNK):
            held = len(self._buf)
            got = self._feed_chunk(data[i : i + _CHUNK], ends)
            if got is None:
                continue
            if ends is not None:
                shift = i - held  # buffer offsets -> offsets in data
                k = len(got[1])
                ends[len(ends) - k:] = [e + shift for e in ends[len(ends) - k:]]
            out.append(got)
        return out

    def _feed_chunk(
        self, data: bytes, ends: list[int] | None = None
    ) -> tuple[bytes, NDArray[np.int64], NDArray[np.uint8]] | None:
        buf = self._buf + data if self._buf else data
        n = len(buf)
        if n < 2:
            if n == 1 and buf[0] != HEADER:
                self.bytes_skipped += 1
                buf = b""
            self._buf = buf
            return None
        a = np.frombuffer(buf, dtype=np.uint8)
        cand = np.flatnonzero((a[:-1] == HEADER) & (a[1:] == VER_LEN))
        n_full = int(np.searchsorted(cand, n - PACKET_SIZE, side="right"))
        full = cand[:n_full]
        accepted: list[int] | slice = []
        pos = 0
        win = None
        if n_full:
            win = a[full[:, None] + _WINDOW]
            good = packet_crcs(win) == win[:, 46]
            start = win[:, 4].astype(np.uint16) | (win[:, 5].astype(np.uint16) << 8)
            end = win[:, 42].astype(np.uint16) | (win[:, 43].astype(np.uint16) << 8)
            plausible = _plausible(start, end)
            if good.all() and plausible.all() and (
                    n_full == 1 or int(np.diff(full).min()) >= PACKET_SIZE):
                # The clean stream: every candidate a packet, none inside another; what
                # the loop below would do, in one step.
                accepted = slice(None)
                last = int(full[-1])
                self.bytes_skipped += last - PACKET_SIZE * (n_full - 1)
                pos = last + PACKET_SIZE
            else:
                for j, (c, g, p) in enumerate(
                    zip(full.tolist(), good.tolist(), plausible.tolist(), strict=True)
                ):
                    if c < pos:
                        continue  # a header pattern inside a packet already taken
                    if not g:
                        self.bad_crc += 1
                    elif not p:
                        self.implausible += 1
                    else:
                        accepted.append(j)
                        self.bytes_skipped += c - pos
                        pos = c + PACKET_SIZE
        # Keep the first incomplete candidate at or after pos, or a trailing 0x54.
        rest = cand[n_full:]
        rest = rest[rest >= pos]
        if len(rest):
            keep = int(rest[0])
        elif n - 1 >= pos and buf[-1] == HEADER:
            keep = n - 1
        else:
            keep = n
        self.bytes_skipped += keep - pos
        self._buf = buf[keep:]
        if win is None or (isinstance(accepted, list) and not accepted):
            return None
        idx = full[accepted]
        if ends is not None:
            ends.extend((idx + PACKET_SIZE).tolist())  # in buf's offsets; feed() moves them
        self.packets += len(idx)
        return buf, idx, win[accepted]


def _records(win: NDArray[np.uint8]) -> NDArray[Any]:
    """``(P, 47)`` packet bytes as a ``(P,)`` array of :data:`PACKET_DTYPE` records."""
    return np.ascontiguousarray(win).view(PACKET_DTYPE).reshape(-1)


def parse_bytes(data: bytes) -> tuple[list[Packet], ParserStats]:
    """Parse a whole byte string at once: the packets and the parser's counters."""
    parser = Ld06Parser()
    packets = parser.feed(data)
    return packets, parser.stats
