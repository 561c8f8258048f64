"""Reading input files with a size limit, so that no file can exhaust memory or block.

Every file navexec reads from outside (missions, worlds, profiles, ROS parameters,
maps, recordings, trajectories, camera frames, lidar captures) is read through this
module. Before a file is opened it is checked with ``stat``: anything that is not a
regular file (a directory, a device such as ``/dev/zero``, a FIFO, a socket) is refused,
and so is a regular file larger than the limit of its kind. The file is then opened
with ``O_NONBLOCK`` (a FIFO swapped in between the check and the open cannot block; the
open file is checked again with ``fstat``), and at most limit + 1 bytes are read, so a
file that grows while it is read is still bounded. Compressed input (gzip) is limited
by its decompressed size (:func:`open_decompressed`). Each breach raises
:class:`InputLimitError`, an :class:`~nav_stack.errors.InputError` (exit code 2 on the
command line) whose message names the file, its kind and the limit.

The limits, by kind (:data:`LIMITS`; keys for the ``kind`` argument):

=================  =========================  ======================================
kind               limit                      why
=================  =========================  ======================================
``yaml``           4 MiB                      missions, worlds, robot profiles and
                                              ROS parameter files are hand-written:
                                              the shipped ones are 0.1-9 KB, Nav2's
                                              full parameter file ~15 KB
``map_yaml``       1 MiB                      a map_server YAML is ~10 lines (200 B)
``map_image``      4 B x 10^8 cells + 1 MiB   sized from the map cell cap
                   (~382 MiB)                 :data:`MAX_MAP_CELLS`: a 16-bit P5 PGM
                                              (2 B/cell), an ASCII P2 of 8-bit samples
                                              ("255 ", 4 B/cell) or an uncompressed
                                              RGBA PNG (4 B/cell) of the largest map
                                              fit; a 2000 x 2000 map is 4 MB
``carmen_log``     1 GiB (plain, and          the public CARMEN logs (Radish) are
                   decompressed for gzip)     well under 100 MB; 1 GiB is ~10 h of a
                                              10 Hz laser with 450 beams. The parsed
                                              scans take about as much memory as
                                              the text (float64 ranges), so this
                                              bounds the reader's memory too
``carmen_line``    4 MiB per line             a line holds at most 100 000 ranges
                                              and 100 000 remissions (the reader's
                                              count cap) of ~10 characters: 2 MB;
                                              a real FLASER line is 1-4 KB
``trajectory``     64 MiB                     ~40 B per pose: 1.6 million poses,
                                              46 h at 10 Hz (one pose per scan)
``relations``      64 MiB                     ~80 B per relation: 800 000; the
                                              freiburg-079 file has 1685 (133 KB)
``qr_image``       64 MiB; 64 Mpx decoded     a floor-camera frame (PNG/JPEG) is
                   (:data:`QR_MAX_PIXELS`)    0.1-10 MB; an 8K frame is 33 Mpx
``lidar_capture``  1 GiB (read as a stream)   the LD06 sends 17.6 KB/s (375 packets
                                              of 47 B), its 230400-baud line carries
                                              at most 23 KB/s: 1 GiB is 13 h of the
                                              serial line at full rate
``bag``            64 GiB per file (read as   a ROS bag is streamed chunk by chunk:
                   a stream)                  the reference robot records ~0.5 GB an
                                              hour; the limit only refuses nonsense
=================  =========================  ======================================

Each limit is far above any real file of its kind, and low enough that reading a file
at the limit takes at most a few GB of memory (a map at the cell cap; the others far
less). Standard input (``navexec lidar decode -``) is a stream the user chose and is not
bounded.
"""

from __future__ import annotations

import gzip
import io
import os
import stat
from dataclasses import dataclass
from typing import BinaryIO

from navexec.nav_stack.errors import InputError

KiB = 1024
MiB = 1024 * KiB
GiB = 1024 * MiB

#: The most cells a map image may have (10 000 x 10 000: 500 m x 500 m at 5 cm). A
#: header claiming more is refused before any pixel memory is allocated.
MAX_MAP_CELLS = 10**8
#: The most pixels a QR camera frame may decode to (an 8K frame is 33 Mpx; 64 Mpx of
#: 4 channels is 256 MB of pixels).
QR_MAX_PIXELS = 64 * 10**6

_READ_CHUNK = 1 * MiB
_STREAM_BUFFER = 256 * KiB
_GZIP_MAGIC = b"\x1f\x8b"


@dataclass(frozen=True)
class InputKind:
    """A kind of input file and its size limit (bytes; for compressed files: of the
    decompressed content)."""

    key: str
    name: str
    limit: int


def _kinds(*kinds: InputKind) -> dict[str, InputKind]:
    return {k.key: k for k in kinds}


#: The limits by kind: see the table in the module docstring for why each is what it is.
LIMITS: dict[str, InputKind] = _kinds(
    InputKind("yaml", "YAML file (mission, world, robot profile or ROS parameters)", 4 * MiB),
    InputKind("map_yaml", "map YAML file", 1 * MiB),
    InputKind("map_image", "map image (PGM/PNG)", 4 * MAX_MAP_CELLS + 1 * MiB),
    InputKind("carmen_log", "CARMEN log", 1 * GiB),
    InputKind("carmen_line", "CARMEN log line", 4 * MiB),
    InputKind("trajectory", "trajectory file", 64 * MiB),
    InputKind("relations", "relations file (SLAM benchmark)", 64 * MiB),
    InputKind("qr_image", "QR camera image", 64 * MiB),
    InputKind("lidar_capture", "lidar capture (LD06 serial bytes)", 1 * GiB),
    InputKind("bag", "ROS bag file (ROS 1 .bag, MCAP or sqlite3)", 64 * GiB),
)


class InputLimitError(InputError):
    """An input file refused: not a regular file, or over the limit of its kind.

    ``path`` and ``kind`` say which file and what it was read as; ``problem`` is the
    message without the path (for errors that add the path themselves).
    """

    def __init__(self, path: str | os.PathLike[str], kind: InputKind, problem: str) -> None:
        self.path = str(path)
        self.kind = kind
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def kind_of(kind: str | InputKind) -> InputKind:
    """The :class:`InputKind` for a key of :data:`LIMITS` (or the kind itself)."""
    if isinstance(kind, InputKind):
        return kind
    try:
        return LIMITS[kind]
    except KeyError:
        raise ValueError(f"unknown input kind {kind!r}: one of {sorted(LIMITS)}") from None


def format_size(n: int) -> str:
    """``n`` bytes in binary units: ``'4 MiB'``, ``'1.5 GiB'``, ``'812 bytes'``."""
    for unit, size in (("GiB", GiB), ("MiB", MiB), ("KiB", KiB)):
        if n >= size:
            value = n / size
            return f"{value:.0f} {unit}" if value >= 100 else f"{value:.3g} {unit}"
    return f"{n} bytes"


def limit_text(kind: str | InputKind) -> str:
    """The limit of ``kind`` for messages: ``'4 MiB (4194304 bytes)'``."""
    k = kind_of(kind)
    return f"{format_size(k.limit)} ({k.limit} bytes)"


def _file_type(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "is not a regular file"


def special_file_problem(mode: int, kind: str | InputKind) -> str | None:
    """Why a file of ``mode`` (``st_mode``) is refused as ``kind``, or None if it is a
    regular file."""
    if stat.S_ISREG(mode):
        return None
    k = kind_of(kind)
    what = _file_type(mode)
    what = what if what.startswith("is") else f"is {what}, not a regular file"
    return f"{what}; a {k.name} must be a regular file of at most {limit_text(k)}"


def _too_large(path: str | os.PathLike[str], k: InputKind, size: int) -> InputLimitError:
    return InputLimitError(
        path, k, f"{format_size(size)} ({size} bytes) is over the limit of {limit_text(k)} "
        f"for a {k.name}"
    )


def _grew(path: str | os.PathLike[str], k: InputKind) -> InputLimitError:
    return InputLimitError(
        path, k, f"grew past the limit of {limit_text(k)} for a {k.name} while it was read"
    )


def check_input_file(path: str | os.PathLike[str], kind: str | InputKind) -> os.stat_result:
    """``stat`` of ``path`` if it may be read as ``kind``; :class:`InputLimitError` for a
    special file or one over the limit. A missing file raises ``FileNotFoundError``
    (and other ``OSError``\\ s) unchanged, for the caller's own message."""
    k = kind_of(kind)
    try:
        st = os.stat(path)
    except ValueError as exc:  # a NUL byte in the name: no file can have it
        raise InputLimitError(path, k, f"not a usable file name ({exc})") from None
    problem = special_file_problem(st.st_mode, k)
    if problem is not None:
        raise InputLimitError(path, k, problem)
    if st.st_size > k.limit:
        raise _too_large(path, k, st.st_size)
    return st


def _open_fd(path: str | os.PathLike[str], k: InputKind) -> int:
    """A read-only descriptor of the regular file ``path``, checked before and after
    opening (``O_NONBLOCK``: a FIFO put in its place meanwhile cannot block the open)."""
    check_input_file(path, k)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOCTTY", 0)
    fd = os.open(path, flags)
    try:
        st = os.fstat(fd)
        problem = special_file_problem(st.st_mode, k)
        if problem is not None:
            raise InputLimitError(path, k, problem)
        if st.st_size > k.limit:
            raise _too_large(path, k, st.st_size)
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_input_bytes(path: str | os.PathLike[str], kind: str | InputKind) -> bytes:
    """The bytes of the regular file ``path``, at most the limit of ``kind``.

    Raises :class:`InputLimitError` for a special file, a file over the limit or one
    that grows past it while read; ``OSError`` (``FileNotFoundError``, ...) otherwise.
    """
    k = kind_of(kind)
    fd = _open_fd(path, k)
    parts: list[bytes] = []
    total = 0
    try:
        while total <= k.limit:
            chunk = os.read(fd, min(_READ_CHUNK, k.limit + 1 - total))
            if not chunk:
                break
            parts.append(chunk)
            total += len(chunk)
    finally:
        os.close(fd)
    if total > k.limit:
        raise _grew(path, k)
    return b"".join(parts)


def read_input_text(
    path: str | os.PathLike[str], kind: str | InputKind, encoding: str = "utf-8"
) -> str:
    """:func:`read_input_bytes` decoded (``UnicodeDecodeError`` for bad text)."""
    return read_input_bytes(path, kind).decode(encoding)


class _Bounded(io.RawIOBase):
    """A raw stream that raises :class:`InputLimitError` once more than the limit of
    its kind has been read from ``inner`` (decompressed bytes, for a gzip stream)."""

    def __init__(self, inner: BinaryIO, path: str | os.PathLike[str], k: InputKind,
                 compressed: bool, closes: tuple[BinaryIO, ...] = ()) -> None:
        super().__init__()
        self._inner = inner
        self._path = path
        self._kind = k
        self._compressed = compressed
        self._closes = (inner, *closes)
        self.count = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: memoryview | bytearray) -> int:  # type: ignore[override]
        n = self._inner.readinto(buffer)  # type: ignore[attr-defined]
        if n:
            self.count += n
            if self.count > self._kind.limit:
                k = self._kind
                if self._compressed:
                    raise InputLimitError(
                        self._path, k, f"decompresses to more than the limit of "
                        f"{limit_text(k)} for a {k.name} (decompressed size): a gzip bomb?"
                    )
                raise _grew(self._path, k)
        return n or 0

    def close(self) -> None:
        if not self.closed:
            for f in self._closes:
                f.close()
        super().close()


def open_input(path: str | os.PathLike[str], kind: str | InputKind) -> BinaryIO:
    """The regular file ``path`` as a buffered binary stream that raises
    :class:`InputLimitError` once more than the limit of ``kind`` has been read
    (for streaming reads of large files; the size is checked at opening too)."""
    k = kind_of(kind)
    raw = io.FileIO(_open_fd(path, k), "rb", closefd=True)
    bounded = _Bounded(raw, path, k, compressed=False)
    return io.BufferedReader(bounded, buffer_size=_STREAM_BUFFER)  # type: ignore[return-value]


def open_decompressed(path: str | os.PathLike[str], kind: str | InputKind) -> BinaryIO:
    """A plain or gzip file (recognised by its magic bytes) as a buffered binary stream
    of its content, raising :class:`InputLimitError` once more than the limit of
    ``kind`` has been read, counted after decompression. The file on disk must itself
    be a regular file within the limit.

    A broken gzip stream raises what :mod:`gzip` raises (``gzip.BadGzipFile``,
    ``EOFError``, ``zlib.error``) while reading.
    """
    k = kind_of(kind)
    raw = io.FileIO(_open_fd(path, k), "rb", closefd=True)
    try:
        magic = raw.read(2) or b""
        raw.seek(0)
    except BaseException:
        raw.close()
        raise
    if magic == _GZIP_MAGIC:
        gz = gzip.GzipFile(fileobj=raw, mode="rb")
        bounded = _Bounded(gz, path, k, compressed=True, closes=(raw,))  # type: ignore[arg-type]
    else:
        bounded = _Bounded(raw, path, k, compressed=False)
    return io.BufferedReader(bounded, buffer_size=_STREAM_BUFFER)  # type: ignore[return-value]


def read_line(stream: BinaryIO, path: str | os.PathLike[str], kind: str | InputKind,
              line: int) -> bytes:
    """The next line of ``stream`` (b"" at the end), at most the limit of ``kind``
    (a per-line kind such as ``carmen_line``) including its newline; ``line`` is its
    number, for the message."""
    k = kind_of(kind)
    raw = stream.readline(k.limit + 1)
    if len(raw) > k.limit:
        raise InputLimitError(
            path, k, f"line {line} is longer than the limit of {limit_text(k)} for a {k.name}"
        )
    return raw


def image_size(blob: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from the header of a PNG or JPEG image, else None (for
    refusing a decompression bomb before it is decoded)."""
    if blob[:8] == b"\x89PNG\r\n\x1a\n" and blob[12:16] == b"IHDR" and len(blob) >= 24:
        return int.from_bytes(blob[16:20], "big"), int.from_bytes(blob[20:24], "big")
    if blob[:2] != b"\xff\xd8":
        return None
    pos, n = 2, len(blob)
    while pos + 4 <= n:  # JPEG segments: FF marker, 2-byte length (includes itself)
        if blob[pos] != 0xFF:
            return None
        marker = blob[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # markers without a length
            pos += 2
            continue
        length = int.from_bytes(blob[pos + 2 : pos + 4], "big")
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):  # SOFn
            if pos + 9 > n:
                return None
            height = int.from_bytes(blob[pos + 5 : pos + 7], "big")
            width = int.from_bytes(blob[pos + 7 : pos + 9], "big")
            return width, height
        if marker == 0xDA or length < 2:  # start of scan before a frame header
            return None
        pos += 2 + length
    return None


__all__ = [
    "LIMITS",
    "MAX_MAP_CELLS",
    "QR_MAX_PIXELS",
    "GiB",
    "InputKind",
    "InputLimitError",
    "KiB",
    "MiB",
    "check_input_file",
    "format_size",
    "image_size",
    "kind_of",
    "limit_text",
    "open_decompressed",
    "open_input",
    "read_input_bytes",
    "read_input_text",
    "read_line",
    "special_file_problem",
]
