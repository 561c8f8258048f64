"""``navexec lidar``: look at the LD06's bytes and scans.

* ``decode FILE|-``: parse raw bytes (a capture of the serial line; ``-`` reads
  stdin) and print one JSON object per valid packet, then one line of counters
  ``{"packets": N, "bad_crc": N, "implausible": N, "bytes_skipped": N}``. Exit 0
  when at least one packet decoded, 1 when none did, 2 when the file cannot be read.
  The file is read as a stream, bounded by :mod:`nav_stack.inputs` (kind
  ``lidar_capture``: a regular file of at most 1 GiB; a device or FIFO is refused;
  pipe a live line in through ``-``).
* ``scan [--port DEV] [--count N] [--json] [--raw] [--timeout S] [--robot PROFILE]``:
  read the sensor live (port from the profile unless given; a pty path works) and
  print one summary line per scan: points, valid returns, min/max range, rate.
  Exit 0 after ``--count`` scans (or on Ctrl-C), 1 when no scan came for
  ``--timeout`` seconds (the reader's health and last error are printed).
  ``--profile YAML`` is the old name of ``--robot``, kept as a deprecated alias.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from navexec.executive.profile_args import add_robot_argument, deprecated_alias, load_robot
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.inputs import open_input

EXIT_OK = 0
EXIT_FAILED = 1
_READ_SIZE = 1 << 16


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "lidar",
        help="decode LD06 bytes, watch live scans",
        description="Decode LD06 packets from a file or watch live scans from the sensor.",
    )
    lsub = p.add_subparsers(dest="lidar_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda args: _no_sub(p))

    d = lsub.add_parser(
        "decode",
        help="print every valid packet of a byte capture as JSON lines",
        description="Parse raw LD06 bytes; one JSON object per valid packet, then the counts.",
    )
    d.add_argument("file", metavar="FILE|-", help="raw bytes to parse ('-': standard input)")
    d.set_defaults(func=_run_decode)

    s = lsub.add_parser(
        "scan",
        help="read the sensor and print one line per scan",
        description="Read the LD06 live and summarise each scan.",
    )
    s.add_argument("--port", help="serial device or pty path (default: the profile's lidar.port)")
    add_robot_argument(s)
    deprecated_alias(s, "--profile", "--robot", "robot")
    s.add_argument("--count", type=int, default=0, help="stop after N scans (default: forever)")
    s.add_argument("--json", action="store_true", help="one JSON object per scan")
    s.add_argument("--raw", action="store_true", help="no self or blind-sector filter")
    s.add_argument(
        "--timeout",
        type=float,
        default=5.0,
        help="give up when no scan arrives for this many seconds (default 5)",
    )
    s.set_defaults(func=_run_scan)


def _no_sub(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


# --------------------------------------------------------------------------- decode


def _chunks(stream: IO[bytes]) -> Iterator[bytes]:
    while True:
        chunk = stream.read(_READ_SIZE)
        if not chunk:
            return
        yield chunk


def decode_stream(stream: IO[bytes], out: IO[str]) -> dict[str, int]:
    """Write one JSON line per valid packet of ``stream`` to ``out``; the counters."""
    from navexec.hardware.lidar.ld06 import Ld06Parser

    parser = Ld06Parser()
    for chunk in _chunks(stream):
        for packet in parser.feed(chunk):
            out.write(json.dumps(packet.to_dict()) + "\n")
    parser.reset()  # a trailing partial packet counts as skipped bytes
    return parser.stats.as_dict()


def _run_decode(args: argparse.Namespace) -> int:
    if args.file == "-":
        counts = decode_stream(sys.stdin.buffer, sys.stdout)
    else:
        path = Path(args.file)
        try:
            fh = open_input(path, "lidar_capture")
        except OSError as exc:
            raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from None
        with fh:
            try:
                counts = decode_stream(fh, sys.stdout)
            except OSError as exc:
                raise InputError(f"{path}: read failed: {exc.strerror or exc}") from None
    print(json.dumps(counts))
    return EXIT_OK if counts["packets"] > 0 else EXIT_FAILED


# --------------------------------------------------------------------------- scan


def _scan_line(n: int, scan: Any, rate: float | None) -> dict[str, Any]:
    info = scan.summary()
    return {"scan": n, **info, "rate_hz": rate}


def _format_line(d: dict[str, Any]) -> str:
    def metres(v: float | None) -> str:
        return "   -   " if v is None else f"{v:6.3f} m"

    rate = "  -  " if d["rate_hz"] is None else f"{d['rate_hz']:5.2f}"
    return (
        f"scan {d['scan']:>5}  t {d['stamp']:10.3f} s  points {d['points']:>4}  "
        f"valid {d['valid']:>4}  min {metres(d['min_range'])}  max {metres(d['max_range'])}  "
        f"rate {rate} Hz"
    )


def _run_scan(args: argparse.Namespace) -> int:
    from navexec.hardware.lidar.serial_reader import SerialLidarReader
    from navexec.nav_stack.clock import WallClock

    # --count and --timeout are range-checked as parsed (cli.FLAG_RANGES)
    profile = load_robot(args)
    reader = SerialLidarReader.from_profile(
        profile, WallClock(), filters=not args.raw, port=args.port
    )
    port = reader.port
    seen = 0
    last_stamp: float | None = None
    try:
        reader.start()
        while args.count == 0 or seen < args.count:
            scan = reader.wait_scan(after=reader.status.scans, timeout=args.timeout)
            if scan is None:
                st = reader.status
                why = f": {st.last_error}" if st.last_error else ""
                print(
                    f"navexec lidar scan: no scan from {port} in {args.timeout:g} s "
                    f"(health {st.health.value}{why})",
                    file=sys.stderr,
                )
                return EXIT_FAILED
            seen += 1
            rate = None
            if last_stamp is not None and scan.stamp > last_stamp:
                rate = 1.0 / (scan.stamp - last_stamp)
            last_stamp = scan.stamp
            line = _scan_line(seen, scan, rate)
            print(json.dumps(line) if args.json else _format_line(line), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        reader.stop()
    return EXIT_OK
