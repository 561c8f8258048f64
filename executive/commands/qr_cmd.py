"""``navexec qr``: read QR codes from camera frames and print codes for the floor.

* ``qr decode IMAGE [--json] [--robot PROFILE] [--code-size-mm N]``: find every code
  in a camera frame and print, for the first valid one, ``{"text", "kind",
  "corners", "code_in_base_link": [x, y, th], "robot_in_map": [x, y, th]`` (an
  ``initial_pos`` code, else null), ``"goal": [x, y, th, frame]`` (a goal code, else
  null), ``"error"}`` and the extra keys ``pose_error``, ``*_std`` (one standard
  deviation of each pose), ``flags``, ``visible``, ``mirrored``; ``"codes"`` lists
  the same object for every code found, ``"image"`` names the file. "Valid" means
  a text that follows the grammar and, for ``initial_pos``, a trustworthy pose.
  Exit 0 when a valid code was read, 1 otherwise, 2 for an unreadable image or
  profile. The geometry is the profile's camera model; an image of another size
  than a camera frame gives text but no pose.
* ``qr make TEXT OUT.png [--size-mm 60] [--dpi 300] [--ecc L] [--force]``: a PNG to
  print. The symbol (quiet zone excluded) is ``--size-mm`` wide when printed at
  100 %: every module is a whole number of pixels and the PNG's pHYs chunk holds
  the exact pixels per metre (so the real resolution is close to, not exactly,
  ``--dpi``). Around it: a white quiet zone of 4 modules, an arrow above showing the
  code's +x ("up", the direction its heading measures), the text below. A text
  that does not follow the grammar is refused (exit 2) unless ``--force``.
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
import zlib
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from navexec.hardware.camera.detector import Detection, QrDetector
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.inputs import QR_MAX_PIXELS, image_size, read_input_bytes
from navexec.nav_stack.qr import (
    CORRECTION_LEVELS,
    CameraModel,
    QrReading,
    parse_qr_text,
    qr_modules,
)

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
QUIET_ZONE_MODULES = 4

# --------------------------------------------------------------------------- make


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_with_resolution(png: bytes, px_per_metre: int) -> bytes:
    """The PNG ``png`` with its pHYs chunk (pixels per metre, both axes) set."""
    if png[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG")
    out = [png[:8]]
    pos = 8
    phys = _png_chunk(b"pHYs", struct.pack(">IIB", px_per_metre, px_per_metre, 1))
    while pos < len(png):
        (length,) = struct.unpack(">I", png[pos : pos + 4])
        kind = png[pos + 4 : pos + 8]
        end = pos + 12 + length
        if kind != b"pHYs":  # drop any old one
            out.append(png[pos:end])
        if kind == b"IHDR":
            out.append(phys)  # pHYs must come before the first IDAT
        pos = end
    return b"".join(out)


def png_resolution(png: bytes) -> tuple[int, int, int] | None:
    """(x, y, unit) of a PNG's pHYs chunk (unit 1: per metre), or None."""
    pos = 8
    while pos + 8 <= len(png):
        (length,) = struct.unpack(">I", png[pos : pos + 4])
        if png[pos + 4 : pos + 8] == b"pHYs":
            return struct.unpack(">IIB", png[pos + 8 : pos + 17])
        pos += 12 + length
    return None


def _fit_text(text: str, width: int, height: int, thickness: int) -> float:
    """The Hershey font scale that makes ``text`` at most ``width`` x ``height``."""
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 1.0, thickness)
    return min(width / max(tw, 1), height / max(th + base, 1))


def make_code_sheet(
    text: str, size_mm: float = 60.0, dpi: float = 300.0, correction: str = "L"
) -> tuple[np.ndarray, int, dict[str, Any]]:
    """The printable image (uint8 grey), its pixels per metre, and a summary.

    The symbol is ``n`` modules of ``p`` whole pixels, ``p`` the nearest to ``dpi``;
    the pixels per metre make ``n·p`` pixels exactly ``size_mm``.
    """
    modules = qr_modules(text, correction)
    n = modules.shape[0]
    p = max(1, round(dpi / 25.4 * size_mm / n))
    ppm = round(n * p / (size_mm / 1000.0))
    q = QUIET_ZONE_MODULES
    block = cv2.copyMakeBorder(modules, q, q, q, q, cv2.BORDER_CONSTANT, value=255)
    block = cv2.resize(block, None, fx=p, fy=p, interpolation=cv2.INTER_NEAREST)
    width = block.shape[1]
    band = max(6 * p, round(0.012 * ppm))  # at least 12 mm for the arrow and the text
    thick = max(1, round(band / 14))

    top = np.full((band, width), 255, np.uint8)
    cx = width // 2
    cv2.arrowedLine(top, (cx, band - 2 * thick), (cx, 2 * thick), 0, 2 * thick,
                    cv2.LINE_AA, tipLength=0.35)  # fmt: skip
    label = "+x (up)"
    scale = _fit_text(label, width // 2 - 4 * thick - 2 * p, band // 2, thick)
    cv2.putText(top, label, (cx + 3 * thick, band // 2 + band // 6), cv2.FONT_HERSHEY_SIMPLEX,
                scale, 0, thick, cv2.LINE_AA)  # fmt: skip

    note = f"{size_mm:g} mm - print at 100 %"
    bottom = np.full((2 * band, width), 255, np.uint8)
    for row, line, frac in ((0, text, 0.8), (1, note, 0.55)):
        scale = _fit_text(line, width - 2 * p, int(band * frac), thick)
        (tw, th), _ = cv2.getTextSize(line, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
        y = row * band + (band + th) // 2
        cv2.putText(bottom, line, ((width - tw) // 2, y), cv2.FONT_HERSHEY_SIMPLEX, scale, 0,
                    thick, cv2.LINE_AA)  # fmt: skip
    sheet = np.vstack([top, block, bottom])
    info = {
        "text": text,
        "modules": n,
        "module_mm": size_mm / n,
        "size_mm": n * p / ppm * 1000.0,
        "px_per_module": p,
        "px_per_metre": ppm,
        "dpi": ppm * 0.0254,
        "width_px": sheet.shape[1],
        "height_px": sheet.shape[0],
        "symbol_px": (band + q * p, q * p, n * p),  # top row, left column, side
    }
    return sheet, ppm, info


def _run_make(args: argparse.Namespace) -> int:
    from navexec.nav_stack.outputs import check_output_path, write_atomic

    text = args.text
    try:
        parse_qr_text(text)
    except InputError as exc:
        if not args.force:
            raise InputError(
                f"{exc}; refusing to print it (use --force to print it anyway)"
            ) from None
        print(f"warning: {exc}; printing it anyway (--force)", file=sys.stderr)
    if not (math.isfinite(args.size_mm) and 5.0 <= args.size_mm <= 2000.0):
        raise InputError(f"--size-mm must be between 5 and 2000 mm, got {args.size_mm:g}")
    if not (math.isfinite(args.dpi) and 50.0 <= args.dpi <= 4800.0):
        raise InputError(f"--dpi must be between 50 and 4800, got {args.dpi:g}")
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise InputError(f"{out}: the output must be a .png file")
    check_output_path(out, "OUT.png")  # before the rendering; names the path and why
    sheet, ppm, info = make_code_sheet(text, args.size_mm, args.dpi, args.ecc)
    ok, encoded = cv2.imencode(".png", sheet)
    if not ok:
        raise InputError(f"{out}: could not encode the PNG")
    try:
        write_atomic(out, png_with_resolution(encoded.tobytes(), ppm))  # temp + rename
    except OSError as exc:
        raise InputError(f"OUT.png {out}: cannot write: {exc.strerror or exc}") from None
    print(
        f"wrote {out}: {text!r}, symbol {info['size_mm']:.2f} mm ({info['modules']} modules "
        f"of {info['module_mm']:.2f} mm), {info['width_px']} x {info['height_px']} px at "
        f"{info['dpi']:.1f} dpi. Print at 100 % (no fit to page); the arrow is the code's "
        "+x (up)."
    )
    return EXIT_OK


# --------------------------------------------------------------------------- decode


def _reading_dict(d: Detection | None, r: QrReading) -> dict[str, Any]:
    out = r.to_dict()
    out["visible"] = None if d is None else round(d.visible, 3)
    out["mirrored"] = None if d is None else d.mirrored
    return out


def decode_image(
    path: str | Path, camera: CameraModel, expected_side: float | None = None
) -> tuple[list[Detection], list[QrReading]]:
    """Every code in an image file, with its reading; :class:`InputError` if the file
    cannot be read as an image.

    The file is read bounded (:mod:`nav_stack.inputs`, kind ``qr_image``: a regular
    file of at most 64 MiB) and a PNG or JPEG whose header claims more than
    :data:`~nav_stack.inputs.QR_MAX_PIXELS` pixels is refused before it is decoded.
    """
    p = Path(path)
    try:
        blob = read_input_bytes(p, "qr_image")
    except FileNotFoundError:
        raise InputError(f"{p}: no such image file") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read: {exc.strerror or exc}") from None
    size = image_size(blob)
    if size is not None and size[0] * size[1] > QR_MAX_PIXELS:
        raise InputError(
            f"{p}: image of {size[0]} x {size[1]} pixels: over the limit of {QR_MAX_PIXELS} "
            "pixels for a QR camera image"
        )
    try:
        image = cv2.imdecode(np.frombuffer(blob, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        image = None
    if image is None:
        raise InputError(f"{p}: cannot read it as an image (PNG, JPEG, BMP, ...)")
    detections = QrDetector().detect(image)
    size = (int(image.shape[1]), int(image.shape[0]))
    readings = [d.read(camera, expected_side=expected_side, image_size=size) for d in detections]
    return detections, readings


def _fmt_pose(pose: list[float] | None, std: list[float] | None, frame: str) -> str:
    if pose is None:
        return "-"
    x, y, th = pose
    s = f"x {x:+.4f} m  y {y:+.4f} m  th {th:+.4f} rad ({math.degrees(th):+.2f} deg)  [{frame}]"
    if std is not None:
        s += f"  +/- {1000 * max(std[0], std[1]):.2f} mm, {math.degrees(std[2]):.2f} deg"
    return s


def _format_text(result: dict[str, Any]) -> str:
    codes = result["codes"]
    lines = [f"{result['image']}: {len(codes)} code{'s' if len(codes) != 1 else ''}"]
    if not codes:
        lines.append(f"  error        {result['error']}")
    for i, c in enumerate(codes, 1):
        corners = " ".join(f"({u:.1f}, {v:.1f})" for u, v in c["corners"] or [])
        rows = [
            ("text", repr(c["text"])),
            ("kind", c["kind"] or "-"),
            ("corners", corners or "-"),
            ("code", _fmt_pose(c["code_in_base_link"], c["code_in_base_link_std"], "base_link")),
        ]
        if c["kind"] == "initial_pos":
            rows.append(("robot", _fmt_pose(c["robot_in_map"], c["robot_in_map_std"], "map")))
        if c["goal"] is not None:
            x, y, th, frame = c["goal"]
            rows.append(("goal", f"x {x:g} m  y {y:g} m  th {th:g} rad  [{frame}]"))
        shown = (c["error"] or "").removeprefix("no robot pose: ")
        if c["pose_error"] and c["pose_error"] != shown:
            rows.append(("pose error", c["pose_error"]))
        rows.append(("status", "ok" if c["error"] is None else f"error: {c['error']}"))
        lines.append(f"  code {i}")
        lines.extend(f"    {k:<11} {v}" for k, v in rows)
    return "\n".join(lines)


def _run_decode(args: argparse.Namespace) -> int:
    profile_path = args.robot or _default_profile()
    camera = CameraModel.from_profile(load_profile(profile_path))
    side = None
    if args.code_size_mm is not None:  # range-checked as parsed (cli.FLAG_RANGES)
        side = args.code_size_mm / 1000.0
    detections, readings = decode_image(args.image, camera, side)
    codes = [_reading_dict(d, r) for d, r in zip(detections, readings, strict=True)]
    if codes:
        best = next((i for i, r in enumerate(readings) if r.ok), 0)
        result = dict(codes[best])
    else:
        empty = QrReading(text="", error=f"no QR code found in {args.image}")
        result = _reading_dict(None, empty)
        result["text"] = None
    result["codes"] = codes
    result["image"] = str(args.image)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(_format_text(result))
    return EXIT_OK if result["error"] is None else EXIT_FAILED


def _default_profile() -> Path:
    from navexec import missions

    return missions.path("robots", "reference.yaml")


# --------------------------------------------------------------------------- parser


def register(subparsers: Any) -> None:
    """Add ``qr decode`` and ``qr make`` to the ``navexec`` command line."""
    parser = subparsers.add_parser(
        "qr",
        help="read QR codes from camera frames, print codes for the floor",
        description="Read mission QR codes (goal / initial_pos) and make printable ones.",
    )
    sub = parser.add_subparsers(dest="qr_command", metavar="QR_COMMAND")

    d = sub.add_parser(
        "decode",
        help="decode the QR codes in a camera frame and compute their poses",
        description="Find every QR code in IMAGE (a floor camera frame), parse its text and "
        "compute the code's pose in base_link and, for initial_pos, the robot's pose in map. "
        "Exit 0 when a valid code was read, 1 otherwise.",
    )
    d.add_argument("image", metavar="IMAGE", help="camera frame (PNG, JPEG, ...)")
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.add_argument(
        "--robot", metavar="PROFILE", help="robot profile (default: the reference robot)"
    )
    d.add_argument(
        "--code-size-mm", type=float, metavar="N",
        help="printed symbol size; codes of another size get no pose",
    )  # fmt: skip
    d.set_defaults(func=_run_decode)

    m = sub.add_parser(
        "make",
        help="make a printable PNG of a mission QR code",
        description="Render TEXT as a QR code to print and put on the floor: exact size at "
        "100 %, a quiet zone, an arrow showing the code's +x (up) and the text below.",
    )
    m.add_argument("text", metavar="TEXT", help="e.g. 'initial_pos 1 0 0.5'")
    m.add_argument("out", metavar="OUT.png", help="output PNG")
    m.add_argument("--size-mm", type=float, default=60.0, metavar="N",
                   help="side of the printed symbol, quiet zone excluded (default 60)")  # fmt: skip
    m.add_argument("--dpi", type=float, default=300.0, help="target resolution (default 300)")
    m.add_argument("--ecc", choices=sorted(CORRECTION_LEVELS), default="L",
                   help="error correction level (default L: the largest modules)")  # fmt: skip
    m.add_argument("--force", action="store_true", help="print a text that breaks the grammar")
    m.set_defaults(func=_run_make)

    def no_subcommand(args: argparse.Namespace) -> int:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT

    parser.set_defaults(func=no_subcommand)
