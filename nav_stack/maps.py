"""ROS map_server maps: a YAML description plus an image, loaded as an occupancy grid.

The semantics follow map_server (ROS 1 Noetic, ``image_loader.cpp`` and ``map_saver``)
so that a map means the same cells here as on the robot:

* Each pixel's value is the mean of its colour channels (a PGM is grey: the sample
  itself, brought to 0..255 as ``sample * 255 / maxval`` when maxval is not 255). With
  ``negate: 1`` the value is replaced by ``255 - value``.
* ``occ = (255 - value) / 255`` is the pixel's probability of being occupied.
* ``trinary`` (the default): ``occ > occupied_thresh`` -> 100, ``occ < free_thresh`` -> 0,
  else -1 (unknown).
* ``scale``: the same two thresholds, and in between
  ``trunc(99 * (occ - free_thresh) / (occupied_thresh - free_thresh))`` (0..99), or -1
  for a pixel whose alpha is 0. Only images with an alpha channel can hold unknown cells.
* ``raw``: the (negated) pixel value itself, truncated to a byte. As in
  ``nav_msgs/OccupancyGrid`` the byte is stored in an int8 array, so 128..255 read as
  -128..-1; ``grid.data.view(np.uint8)`` gives the bytes back.

Two map_server quirks are kept on purpose: in trinary mode an alpha channel is averaged
in with the colours, and in scale mode alpha only matters for pixels between the
thresholds.

The image's top row is the map's last row: ``data[0]`` is the bottom row of the image.
``origin = (x, y, yaw)`` is the pose of the lower-left corner of cell (0, 0) in the map
frame, so cell (i = column, j = row) has its centre at

    origin_xy + R(yaw) @ ((i + 0.5) * resolution, (j + 0.5) * resolution)

map_server publishes the yaw but costmap_2d ignores it; here it is applied properly, so a
rotated origin gives the right world positions (for yaw = 0 both agree exactly).

PGM (binary P5 and ASCII P2, 8 or 16 bit, comments anywhere in the header) is parsed
here so that a broken file gets a precise message; other formats (PNG, BMP, ...) are
read with OpenCV, as map_server reads them (colour channels averaged, alpha as above).
:func:`read_png` / :func:`write_png` are the strict 8-bit grayscale PNG pair beside
:func:`read_pgm` / :func:`write_pgm`: the same pixels in a file some 30 times smaller (a
building's map: 30-45 KB instead of 1-2 MB), for maps shipped in the repository. Every
problem with the files raises :class:`~nav_stack.errors.MapError` naming the file and
what is wrong.

Files are read through :mod:`nav_stack.inputs`: a map YAML of at most 1 MiB, an image of
at most 4 bytes per cell of :data:`MAX_MAP_CELLS` (plus 1 MiB), regular files only.

:func:`save_map` writes the image first and the YAML last, each atomically, and the YAML
records the size and SHA-256 of the image it was written with, in a comment line that
map_server and Nav2's map_io never see (``# navexec-image: bytes=N sha256=HEX``). A map
build killed between the two writes leaves the new image under the old YAML; loading
such a pair is a :class:`~nav_stack.errors.MapError` naming both files. A YAML without the
line (written by map_saver or by hand) is loaded as before.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import reprlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from navexec.nav_stack.errors import MapError
from navexec.nav_stack.inputs import (
    MAX_MAP_CELLS,
    InputLimitError,
    image_size,
    read_input_bytes,
    read_input_text,
    special_file_problem,
)
from navexec.nav_stack.outputs import write_atomic

#: Map modes understood by map_server.
MODES: tuple[str, ...] = ("trinary", "scale", "raw")

#: Cell values of a trinary grid.
FREE = 0
OCCUPIED = 100
UNKNOWN = -1

#: What :func:`save_map` writes for trinary maps, as map_saver does.
SAVE_FREE_PIXEL = 254
SAVE_OCCUPIED_PIXEL = 0
SAVE_UNKNOWN_PIXEL = 205
SAVE_OCCUPIED_THRESH = 0.65
SAVE_FREE_THRESH = 0.196
#: Thresholds written for scale maps: 0.8 = 204/255 exactly, so that a pixel lands exactly
#: on ``occupied_thresh`` and the value 99 can be stored (see :func:`_scale_pixel_table`).
SAVE_SCALE_OCCUPIED_THRESH = 0.8
SAVE_SCALE_FREE_THRESH = 0.2

_PGM_SUFFIXES = (".pgm", ".pnm")
_WHITESPACE = b" \t\n\r\v\f"
_MAX_HEADER_DIGITS = 9  # far above any real map; keeps int() and allocations sane
# MAX_MAP_CELLS, the most cells a map image may have (10 000 x 10 000: 500 m x 500 m at
# 5 cm), is defined with the other input limits in nav_stack.inputs and imported above. A
# header claiming more is refused before any pixel memory is allocated.
#: The comment line in which :func:`save_map` records the image it wrote.
IMAGE_RECORD_PREFIX = "# navexec-image:"
_IMAGE_RECORD = re.compile(
    r"^# navexec-image: bytes=(?P<bytes>\d{1,15}) sha256=(?P<sha>[0-9a-f]{64})[ \t]*$", re.M
)

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 2, 6, 4, 60, 60


def _show(value: Any, limit: int = 200) -> str:
    """A bounded repr for messages (a YAML alias bomb must not make a huge message)."""
    try:
        text = _REPR.repr(value)
    except Exception:  # e.g. an int too long to print
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --------------------------------------------------------------------------- grid


#: The range of a map's cell size (m): a 0.1 mm cell is finer than any sensor maps, a
#: 100 m cell is no map of a building; outside it cell arithmetic overflows or means
#: nothing (a resolution of 1e-300 put every point at an infinite cell index).
MIN_RESOLUTION = 1e-4
MAX_RESOLUTION = 100.0


@dataclass(eq=False)
class OccupancyGrid:
    """An occupancy grid in map_server's convention.

    ``data[j, i]`` is cell (column ``i``, row ``j``), row 0 at the bottom (the last row
    of the image). Values: 0 free, 100 occupied, -1 unknown, 1..99 in scale mode, any
    byte (as int8) in raw mode.
    """

    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mode: str = "trinary"
    source: Path | None = None

    def __post_init__(self) -> None:
        data = np.asarray(self.data)
        if data.ndim != 2:
            raise ValueError(f"OccupancyGrid: data must be 2-D (height, width), got {data.shape}")
        if data.dtype != np.int8:
            if data.size and (data.min() < -128 or data.max() > 127):
                raise ValueError("OccupancyGrid: data values must fit in int8")
            data = data.astype(np.int8)
        self.data = np.ascontiguousarray(data)
        self.resolution = float(self.resolution)
        if not (math.isfinite(self.resolution) and self.resolution > 0.0):
            raise ValueError(f"OccupancyGrid: resolution must be > 0, got {self.resolution}")
        if len(self.origin) != 3:
            raise ValueError(f"OccupancyGrid: origin must be (x, y, yaw), got {self.origin!r}")
        x, y, yaw = (float(v) for v in self.origin)
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise ValueError(f"OccupancyGrid: origin must be finite, got {self.origin!r}")
        self.origin = (x, y, yaw)
        if self.mode not in MODES:
            raise ValueError(f"OccupancyGrid: mode must be one of {MODES}, got {self.mode!r}")
        if self.source is not None:
            self.source = Path(self.source)

    @property
    def width(self) -> int:
        """Number of columns (cells along the map's x axis)."""
        return int(self.data.shape[1])

    @property
    def height(self) -> int:
        """Number of rows (cells along the map's y axis)."""
        return int(self.data.shape[0])

    def cell_to_world(self, cells: Any) -> np.ndarray:
        """Map-frame centres of ``cells`` (array ``(..., 2)`` of ``[col, row]``)."""
        c = _as_pairs(cells, "cells")
        lx = (c[..., 0] + 0.5) * self.resolution
        ly = (c[..., 1] + 0.5) * self.resolution
        cos_t, sin_t = math.cos(self.origin[2]), math.sin(self.origin[2])
        x = self.origin[0] + cos_t * lx - sin_t * ly
        y = self.origin[1] + sin_t * lx + cos_t * ly
        return np.stack([x, y], axis=-1)

    def world_to_cell(self, xy: Any) -> np.ndarray:
        """Cells ``[col, row]`` (int64, ``(..., 2)``) containing map-frame points ``xy``.

        The inverse of :meth:`cell_to_world` with ``floor``; points off the map give
        cells outside ``0..width-1`` / ``0..height-1`` (see :meth:`in_bounds`).
        """
        p = _as_pairs(xy, "xy")
        dx = p[..., 0] - self.origin[0]
        dy = p[..., 1] - self.origin[1]
        cos_t, sin_t = math.cos(self.origin[2]), math.sin(self.origin[2])
        lx = cos_t * dx + sin_t * dy
        ly = -sin_t * dx + cos_t * dy
        cells = np.stack([lx, ly], axis=-1) / self.resolution
        return np.floor(cells).astype(np.int64)

    def in_bounds(self, cells: Any) -> np.ndarray:
        """Boolean array ``(...)``: which ``[col, row]`` cells lie on the grid."""
        c = np.asarray(cells)
        if c.ndim == 0 or c.shape[-1] != 2:
            raise ValueError(f"cells must have shape (..., 2), got {c.shape}")
        col, row = c[..., 0], c[..., 1]
        return (col >= 0) & (col < self.width) & (row >= 0) & (row < self.height)

    def counts(self) -> dict[str, int]:
        """Cells by value: ``free`` (0), ``occupied`` (100), ``unknown`` (-1) and ``other``.

        ``other`` holds the rest: the intermediate values of a scale map (1..99) or the
        bytes of a raw map that are none of 0, 100 and 255.
        """
        free = int(np.count_nonzero(self.data == FREE))
        occupied = int(np.count_nonzero(self.data == OCCUPIED))
        unknown = int(np.count_nonzero(self.data == UNKNOWN))
        other = int(self.data.size) - free - occupied - unknown
        return {"free": free, "occupied": occupied, "unknown": unknown, "other": other}


def _as_pairs(values: Any, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 2:
        raise ValueError(f"{name} must have shape (..., 2), got {arr.shape}")
    return arr


# --------------------------------------------------------------------------- YAML


@dataclass(frozen=True)
class MapMetadata:
    """The validated content of a map YAML file (``image`` resolved to a path)."""

    yaml_path: Path
    image: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str = "trinary"
    #: Size (bytes) and SHA-256 (hex) of the image the YAML was written with, when it
    #: records them (:func:`save_map` does); None otherwise.
    image_bytes: int | None = None
    image_sha256: str | None = None


def _problem_message(path: Path, problems: list[str]) -> str:
    if len(problems) == 1:
        return f"{path}: {problems[0]}"
    return f"{path}: {len(problems)} problems:\n  " + "\n  ".join(problems)


def _number(value: Any) -> float | None:
    """A finite float from a YAML scalar (int, float or numeric string), else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        try:
            out = float(value)
        except OverflowError:  # an integer of hundreds of digits
            return None
    elif isinstance(value, str):
        try:
            out = float(value.strip())
        except ValueError:
            return None
    else:
        return None
    return out if math.isfinite(out) else None


def read_map_yaml(yaml_path: str | os.PathLike[str]) -> MapMetadata:
    """Read and check a map_server YAML file; every problem found is reported at once.

    Required keys: ``image``, ``resolution``, ``origin`` ([x, y, yaw]),
    ``occupied_thresh``, ``free_thresh``; optional ``negate`` (0) and ``mode``
    (trinary). A relative ``image`` is relative to the YAML file's folder.
    """
    path = Path(yaml_path)
    try:
        text = read_input_text(path, "map_yaml")
    except InputLimitError as exc:
        raise MapError(str(exc)) from None
    except FileNotFoundError:
        raise MapError(f"{path}: map file not found") from None
    except IsADirectoryError:
        raise MapError(f"{path}: is a directory, expected a map YAML file") from None
    except UnicodeDecodeError as exc:
        raise MapError(f"{path}: not a text (UTF-8) file: byte {exc.start}") from None
    except OSError as exc:
        raise MapError(f"{path}: cannot read: {exc.strerror or exc}") from None

    try:
        doc = yaml.safe_load(text)
        node = yaml.compose(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise MapError(f"{path}: {where}YAML syntax error: {problem}") from None
    except RecursionError:
        raise MapError(f"{path}: YAML error: the data is nested too deeply") from None
    except Exception as exc:  # PyYAML's constructors: a date 2001-02-30, !!int abc, ...
        why = " ".join(str(exc).split())[:120] or type(exc).__name__
        raise MapError(f"{path}: YAML error: a value cannot be read: {why}") from None

    if doc is None:
        raise MapError(f"{path}: empty file, expected a mapping with image, resolution, ...")
    if not isinstance(doc, dict):
        raise MapError(f"{path}: top level must be a mapping, got {type(doc).__name__}")

    lines: dict[str, int] = {}
    if isinstance(node, yaml.MappingNode):
        for key_node, _ in node.value:
            if isinstance(key_node, yaml.ScalarNode):
                lines.setdefault(key_node.value, key_node.start_mark.line + 1)

    problems: list[str] = []

    def bad(key: str, msg: str) -> None:
        line = f" (line {lines[key]})" if key in lines else ""
        problems.append(f"key '{key}'{line}: {msg}")

    def required(key: str) -> Any:
        if key not in doc:
            problems.append(f"missing required key '{key}'")
        return doc.get(key)

    # image
    image_path: Path | None = None
    image = required("image")
    if "image" in doc:
        if not isinstance(image, str) or not image.strip():
            bad("image", f"must be a file name, got {_show(image)}")
        else:
            image_path = Path(image)
            if not image_path.is_absolute():
                image_path = path.parent / image_path
            try:
                image_mode = image_path.stat().st_mode
            except FileNotFoundError:
                bad("image", f"image file not found: {image_path}")
            except (OSError, ValueError) as exc:  # a NUL byte, a name too long, ...
                why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
                bad("image", f"not a usable file name {_show(image)}: {why}")
                image_path = None
            else:
                special = special_file_problem(image_mode, "map_image")
                if special is not None:
                    bad("image", f"{image_path} {special}")

    # resolution
    resolution = math.nan
    raw = required("resolution")
    if "resolution" in doc:
        res = _number(raw)
        if res is None:
            bad("resolution", f"must be a number (metres per cell), got {_show(raw)}")
        elif not MIN_RESOLUTION <= res <= MAX_RESOLUTION:
            bad("resolution", f"must be {MIN_RESOLUTION:g}..{MAX_RESOLUTION:g} m per cell, "
                              f"got {res:g}")
        else:
            resolution = res

    # origin
    origin = (0.0, 0.0, 0.0)
    raw = required("origin")
    if "origin" in doc:
        vals = [_number(v) for v in raw] if isinstance(raw, list) else []
        nums = [v for v in vals if v is not None]
        if len(vals) != 3 or len(nums) != 3:
            bad("origin", f"must be a list of 3 numbers [x, y, yaw], got {_show(raw)}")
        else:
            origin = (nums[0], nums[1], nums[2])

    # negate
    negate = False
    if "negate" in doc:
        raw = doc["negate"]
        if isinstance(raw, bool):
            negate = raw
        elif isinstance(raw, int) and raw in (0, 1):
            negate = bool(raw)
        elif isinstance(raw, str) and raw.strip() in ("0", "1"):
            negate = raw.strip() == "1"
        else:
            bad("negate", f"must be 0 or 1, got {_show(raw)}")

    # thresholds
    thresh: dict[str, float] = {}
    for key in ("occupied_thresh", "free_thresh"):
        raw = required(key)
        if key not in doc:
            continue
        val = _number(raw)
        if val is None:
            bad(key, f"must be a number in [0, 1], got {_show(raw)}")
        elif not 0.0 <= val <= 1.0:
            bad(key, f"must be in [0, 1], got {val}")
        else:
            thresh[key] = val
    if len(thresh) == 2 and thresh["free_thresh"] >= thresh["occupied_thresh"]:
        bad(
            "free_thresh",
            f"must be below occupied_thresh, got free_thresh {thresh['free_thresh']} >= "
            f"occupied_thresh {thresh['occupied_thresh']}",
        )

    # mode
    mode = "trinary"
    if "mode" in doc:
        raw = doc["mode"]
        if raw not in MODES:
            bad("mode", f"unknown mode {_show(raw)}, expected one of {', '.join(MODES)}")
        else:
            mode = raw

    if problems:
        raise MapError(_problem_message(path, problems))
    assert image_path is not None
    record = _IMAGE_RECORD.search(text)
    return MapMetadata(
        yaml_path=path,
        image=image_path,
        resolution=resolution,
        origin=origin,
        negate=negate,
        occupied_thresh=thresh["occupied_thresh"],
        free_thresh=thresh["free_thresh"],
        mode=mode,
        image_bytes=int(record["bytes"]) if record else None,
        image_sha256=record["sha"] if record else None,
    )


# --------------------------------------------------------------------------- PGM


def _read_bytes(path: Path, what: str) -> bytes:
    """The bytes of a map image, bounded (:mod:`nav_stack.inputs`, kind ``map_image``)."""
    try:
        return read_input_bytes(path, "map_image")
    except InputLimitError as exc:
        raise MapError(str(exc)) from None
    except FileNotFoundError:
        raise MapError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise MapError(f"{path}: is a directory, expected {what}") from None
    except OSError as exc:
        raise MapError(f"{path}: cannot read: {exc.strerror or exc}") from None


def _skip_separators(blob: bytes, pos: int) -> int:
    """Skip whitespace and ``#`` comments (a comment runs to the end of its line)."""
    n = len(blob)
    while pos < n:
        c = blob[pos]
        if c in _WHITESPACE:
            pos += 1
        elif c == 0x23:  # '#'
            while pos < n and blob[pos] not in b"\r\n":
                pos += 1
        else:
            break
    return pos


def parse_pgm(blob: bytes, source: str | os.PathLike[str] = "<bytes>") -> tuple[np.ndarray, int]:
    """Decode a PGM image (P5 binary or P2 ASCII) from ``blob``; see :func:`read_pgm`."""
    where = str(source)
    magic = blob[:2]
    if magic not in (b"P5", b"P2"):
        raise MapError(
            f"{where}: bad magic {magic!r}: expected b'P5' (binary PGM) or b'P2' (ASCII PGM)"
        )
    pos = 2
    header: dict[str, int] = {}
    after = "the magic number"
    for name in ("width", "height", "maxval"):
        start = _skip_separators(blob, pos)
        if start == len(blob):
            raise MapError(f"{where}: bad header: file ends before {name}")
        if start == pos:
            raise MapError(
                f"{where}: bad header: expected whitespace after {after} at byte {pos}, "
                f"found {blob[pos : pos + 8]!r}"
            )
        end = start
        while end < len(blob) and 0x30 <= blob[end] <= 0x39:
            end += 1
        if end == start:
            raise MapError(
                f"{where}: bad header: expected {name} (a decimal number) at byte {start}, "
                f"found {blob[start : start + 8]!r}"
            )
        if end - start > _MAX_HEADER_DIGITS:
            raise MapError(f"{where}: bad header: {name} {blob[start:end][:20]!r}... is too large")
        header[name] = int(blob[start:end])
        pos = end
        after = name
    width, height, maxval = header["width"], header["height"], header["maxval"]
    if width == 0 or height == 0:
        raise MapError(f"{where}: bad header: empty image ({width} x {height} pixels)")
    if width * height > MAX_MAP_CELLS:
        raise MapError(
            f"{where}: image too large: {width} x {height} pixels, at most "
            f"{MAX_MAP_CELLS} cells are supported"
        )
    if not 1 <= maxval <= 65535:
        raise MapError(f"{where}: bad maxval {maxval}: must be 1..65535")

    # Exactly one whitespace character (or a comment and its newline) ends the header.
    if pos < len(blob):
        c = blob[pos]
        if c == 0x23:
            while pos < len(blob) and blob[pos] not in b"\r\n":
                pos += 1
            pos += 1
        elif c in _WHITESPACE:
            pos += 1
        else:
            raise MapError(
                f"{where}: bad header: expected whitespace after maxval at byte {pos}, "
                f"found {blob[pos : pos + 8]!r}"
            )

    count = width * height
    if magic == b"P5":
        bytes_per_sample = 1 if maxval < 256 else 2
        expected = count * bytes_per_sample
        raster = blob[pos : pos + expected]
        if len(raster) < expected:
            raise MapError(
                f"{where}: truncated pixel data: expected {expected} bytes "
                f"({width} x {height} x {bytes_per_sample}), found {len(raster)}"
            )
        dtype = np.uint8 if bytes_per_sample == 1 else np.dtype(">u2")
        pixels = np.frombuffer(raster, dtype=dtype).reshape(height, width)
        pixels = pixels.astype(np.uint8 if bytes_per_sample == 1 else np.uint16)
    else:
        pixels = _parse_plain_raster(blob[pos:], width, height, where)

    if maxval not in (255, 65535) or magic == b"P2":
        too_big = pixels > maxval
        if too_big.any():
            row, col = (int(v) for v in np.argwhere(too_big)[0])
            raise MapError(
                f"{where}: pixel value {int(pixels[row, col])} at row {row}, column {col} "
                f"exceeds maxval {maxval}"
            )
    return pixels.astype(np.uint8 if maxval < 256 else np.uint16, copy=False), maxval


def _parse_plain_raster(text: bytes, width: int, height: int, where: str) -> np.ndarray:
    """The samples of a P2 raster: decimal numbers separated by whitespace or comments."""
    count = width * height
    tokens = re.sub(rb"#[^\r\n]*", b" ", text).split()
    if len(tokens) < count:
        raise MapError(
            f"{where}: truncated pixel data: expected {count} samples "
            f"({width} x {height}), found {len(tokens)}"
        )
    arr = np.array(tokens[:count])
    ok = np.char.isdigit(arr) & (np.char.str_len(arr) <= 5)
    if not ok.all():
        k = int(np.argmin(ok))
        raise MapError(
            f"{where}: sample {k} (row {k // width}, column {k % width}) is not a number "
            f"in 0..65535: {tokens[k][:20]!r}"
        )
    return arr.astype(np.int64).reshape(height, width)


def read_pgm(path: str | os.PathLike[str]) -> tuple[np.ndarray, int]:
    """Read a PGM file; returns ``(pixels, maxval)`` with pixels in image order.

    ``pixels`` has shape (height, width), top row first, dtype uint8 when maxval < 256
    else uint16 (16-bit P5 samples are big-endian). Comments (``#`` to end of line) may
    appear anywhere in the header, also between tokens; P2 rasters may hold them too.
    """
    p = Path(path)
    return parse_pgm(_read_bytes(p, "image file"), p)


def write_pgm(
    path: str | os.PathLike[str],
    pixels: np.ndarray,
    *,
    maxval: int | None = None,
    comment: str | None = None,
) -> Path:
    """Write ``pixels`` (2-D, image order) as a binary P5 PGM.

    maxval defaults to 255 for uint8 data and 65535 otherwise; 16-bit samples are written
    big-endian as the format requires.
    """
    arr = np.asarray(pixels)
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"write_pgm: pixels must be a non-empty 2-D array, got {arr.shape}")
    if maxval is None:
        maxval = 255 if arr.dtype == np.uint8 else 65535
    if not 1 <= maxval <= 65535:
        raise ValueError(f"write_pgm: maxval must be 1..65535, got {maxval}")
    if arr.min() < 0 or arr.max() > maxval:
        raise ValueError(f"write_pgm: pixel values must be in 0..{maxval}")
    out = Path(path)
    _atomic_write(out, _pgm_bytes(arr, maxval, comment))
    return out


def _pgm_bytes(arr: np.ndarray, maxval: int, comment: str | None) -> bytes:
    """The bytes of a binary P5 PGM of ``arr`` (checked by :func:`write_pgm`)."""
    height, width = arr.shape
    head = "P5\n"
    if comment:
        head += "".join(f"# {line}\n" for line in comment.splitlines())
    head += f"{width} {height}\n{maxval}\n"
    dtype = np.uint8 if maxval < 256 else np.dtype(">u2")
    return head.encode("ascii", "replace") + arr.astype(dtype).tobytes()


# --------------------------------------------------------------------------- PNG

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_COLOUR_TYPES = {0: "grayscale", 2: "RGB", 3: "palette", 4: "grayscale + alpha",
                     6: "RGBA"}


def parse_png(blob: bytes, source: str | os.PathLike[str] = "<bytes>") -> np.ndarray:
    """Decode an 8-bit grayscale PNG from ``blob``; see :func:`read_png`."""
    where = str(source)
    if blob[:8] != _PNG_SIGNATURE:
        raise MapError(f"{where}: not a PNG file: bad signature {blob[:8]!r}")
    if len(blob) < 33 or blob[12:16] != b"IHDR":
        raise MapError(f"{where}: corrupt PNG: no image header (IHDR) after the signature")
    width, height = int.from_bytes(blob[16:20], "big"), int.from_bytes(blob[20:24], "big")
    depth, colour = blob[24], blob[25]
    if colour != 0 or depth != 8:
        kind = _PNG_COLOUR_TYPES.get(colour, f"colour type {colour}")
        raise MapError(f"{where}: not an 8-bit grayscale PNG: {kind}, {depth} bit per sample "
                       "(save the map as 8-bit grayscale)")
    if width == 0 or height == 0:
        raise MapError(f"{where}: bad PNG header: empty image ({width} x {height} pixels)")
    if width * height > MAX_MAP_CELLS:
        raise MapError(f"{where}: image too large: {width} x {height} pixels, at most "
                       f"{MAX_MAP_CELLS} cells are supported")
    try:
        img = cv2.imdecode(np.frombuffer(blob, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise MapError(f"{where}: corrupt PNG: cannot decode it: {exc}") from None
    if img is None:
        raise MapError(f"{where}: corrupt PNG: cannot decode it (truncated or damaged data)")
    if img.ndim != 2 or img.dtype != np.uint8 or img.shape != (height, width):
        raise MapError(f"{where}: corrupt PNG: decoded to {img.shape} {img.dtype}, the header "
                       f"says {width} x {height} 8-bit grayscale")
    return img


def read_png(path: str | os.PathLike[str]) -> np.ndarray:
    """Read an 8-bit grayscale PNG map image: pixels (height, width) uint8, top row first.

    Decoded with OpenCV; a file that is not a PNG, is damaged or truncated, or holds
    colour, alpha, a palette or 16-bit samples is a :class:`MapError` naming it. Its
    pixels mean what a PGM's do (:func:`pixels_to_occupancy` with maxval 255).
    """
    p = Path(path)
    return parse_png(_read_bytes(p, "image file"), p)


def _png_bytes(arr: np.ndarray, where: Path) -> bytes:
    """The bytes of a PNG of ``arr`` (uint8, 2-D grey or 3-D BGR(A))."""
    ok, buf = cv2.imencode(".png", arr)
    if not ok:  # pragma: no cover - OpenCV always encodes uint8 1/3/4-channel images
        raise MapError(f"{where}: PNG encoding failed")
    return buf.tobytes()


def write_png(path: str | os.PathLike[str], pixels: np.ndarray) -> Path:
    """Write ``pixels`` (2-D uint8, image order) as an 8-bit grayscale PNG, atomically.

    Lossless: :func:`read_png` gives the same pixels back. A PNG of a building's map is
    some 30 times smaller than its PGM (long runs of one grey level compress well).
    """
    arr = np.asarray(pixels)
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"write_png: pixels must be a non-empty 2-D array, got {arr.shape}")
    if arr.dtype != np.uint8:
        if arr.size and (arr.min() < 0 or arr.max() > 255):
            raise ValueError("write_png: pixel values must be in 0..255")
        arr = arr.astype(np.uint8)
    out = Path(path)
    _atomic_write(out, _png_bytes(np.ascontiguousarray(arr), out))
    return out


# --------------------------------------------------------------------------- loading


def read_image(path: str | os.PathLike[str]) -> tuple[np.ndarray, int]:
    """Read a map image: ``(pixels, maxval)`` with pixels (h, w) or (h, w, channels).

    PGM files (by suffix or by a P2/P5 magic number) go through :func:`read_pgm`; any
    other format is decoded by OpenCV (channels in BGR(A) order, which does not matter
    since only their mean and the alpha channel are used).
    """
    p = Path(path)
    return _decode_image(_read_bytes(p, "image file"), p)


def _decode_image(blob: bytes, p: Path) -> tuple[np.ndarray, int]:
    """:func:`read_image` of the bytes ``blob`` of the file ``p``."""
    if p.suffix.lower() in _PGM_SUFFIXES or blob[:2] in (b"P5", b"P2"):
        return parse_pgm(blob, p)
    if not blob:
        raise MapError(f"{p}: empty image file")
    size = image_size(blob)  # PNG or JPEG: refused before OpenCV allocates the pixels
    if size is not None:
        width, height = size
        if width * height > MAX_MAP_CELLS:
            raise MapError(
                f"{p}: image too large: {width} x {height} pixels, at most "
                f"{MAX_MAP_CELLS} cells are supported"
            )
    try:
        img = cv2.imdecode(np.frombuffer(blob, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise MapError(f"{p}: cannot decode image: {exc}") from None
    if img is None:
        raise MapError(f"{p}: cannot decode image (not a format OpenCV reads, or corrupt)")
    if img.dtype == np.uint8:
        return img, 255
    if img.dtype == np.uint16:
        return img, 65535
    raise MapError(f"{p}: unsupported pixel type {img.dtype}: expected 8 or 16 bit")


def pixels_to_occupancy(
    pixels: np.ndarray,
    *,
    mode: str = "trinary",
    negate: bool = False,
    occupied_thresh: float = SAVE_OCCUPIED_THRESH,
    free_thresh: float = SAVE_FREE_THRESH,
    maxval: int = 255,
) -> np.ndarray:
    """Occupancy values (int8, same image order) of ``pixels`` as map_server computes them.

    ``pixels`` is (h, w) grey or (h, w, c); with 2 or 4 channels the last is alpha.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    img = np.asarray(pixels)
    chans = img[..., None] if img.ndim == 2 else img
    n = chans.shape[-1]
    has_alpha = img.ndim == 3 and n in (2, 4)
    n_avg = n - 1 if (has_alpha and mode != "trinary") else n
    value = chans[..., :n_avg].sum(axis=-1, dtype=np.float64) / n_avg
    if maxval != 255:
        value = value * 255.0 / maxval
    if negate:
        value = 255.0 - value
    if mode == "raw":
        return np.clip(value, 0.0, 255.0).astype(np.uint8).view(np.int8)

    occ = (255.0 - value) / 255.0
    out = np.full(occ.shape, UNKNOWN, dtype=np.int8)
    if mode == "scale":
        between = (occ <= occupied_thresh) & (occ >= free_thresh)
        if has_alpha:
            between &= chans[..., -1] >= 1
        ratio = (occ[between] - free_thresh) / (occupied_thresh - free_thresh)
        out[between] = (99.0 * ratio).astype(np.int8)  # truncation, as the C++ cast
    out[occ > occupied_thresh] = OCCUPIED
    out[occ < free_thresh] = FREE
    return out


def load_map(source: str | os.PathLike[str] | MapMetadata) -> OccupancyGrid:
    """Load a map_server map from its YAML file (or already-read :class:`MapMetadata`)."""
    meta = source if isinstance(source, MapMetadata) else read_map_yaml(source)
    try:
        blob = _read_bytes(meta.image, "image file")
    except MapError as exc:
        raise MapError(f"{exc} (image of map {meta.yaml_path})") from None
    _check_image_record(meta, blob)
    try:
        pixels, maxval = _decode_image(blob, meta.image)
    except MapError as exc:
        raise MapError(f"{exc} (image of map {meta.yaml_path})") from None
    values = pixels_to_occupancy(
        pixels,
        mode=meta.mode,
        negate=meta.negate,
        occupied_thresh=meta.occupied_thresh,
        free_thresh=meta.free_thresh,
        maxval=maxval,
    )
    return OccupancyGrid(
        data=np.flipud(values),
        resolution=meta.resolution,
        origin=meta.origin,
        mode=meta.mode,
        source=meta.yaml_path,
    )


def _check_image_record(meta: MapMetadata, blob: bytes) -> None:
    """A MapError when the YAML records another image than ``blob`` (module docstring)."""
    if meta.image_sha256 is None:
        return
    digest = hashlib.sha256(blob).hexdigest()
    if len(blob) == meta.image_bytes and digest == meta.image_sha256:
        return
    raise MapError(
        f"{meta.image}: the image does not belong to this YAML {meta.yaml_path}: written by "
        f"an interrupted map build? The YAML records {meta.image_bytes} bytes with SHA-256 "
        f"{meta.image_sha256[:16]}..., the image has {len(blob)} bytes with SHA-256 "
        f"{digest[:16]}.... Build the map again; if the image was edited on purpose, delete "
        f"the line '{IMAGE_RECORD_PREFIX} ...' from the YAML"
    )


# --------------------------------------------------------------------------- saving


def _scale_pixel_table() -> np.ndarray:
    """Grey level for each scale value 0..100 that the loader maps back to that value.

    With the save thresholds (free 0.2 = 51/255, occupied 0.8 = 204/255) the band between
    them spans 153 grey levels for the 99 bins of ``trunc(99 * ratio)``, so every bin
    holds a level; the one nearest the middle of its bin is taken, safe from rounding.
    Value 99 needs ``ratio == 1``, i.e. grey 51 exactly on the threshold. 0 and 100 use
    the extremes 255 and 0, as map_saver does.
    """
    grey = np.arange(256, dtype=np.uint8)
    values = pixels_to_occupancy(
        grey[None, :],
        mode="scale",
        occupied_thresh=SAVE_SCALE_OCCUPIED_THRESH,
        free_thresh=SAVE_SCALE_FREE_THRESH,
    )[0].astype(np.int64)
    occ = (255.0 - grey) / 255.0
    ratio = 99.0 * (occ - SAVE_SCALE_FREE_THRESH) / (
        SAVE_SCALE_OCCUPIED_THRESH - SAVE_SCALE_FREE_THRESH
    )
    table = np.zeros(101, dtype=np.uint8)
    for v in range(1, 100):  # 99 entries, once at import: not a hot path
        candidates = np.flatnonzero(values == v)
        if candidates.size == 0:  # pragma: no cover - guarded by the choice of thresholds
            raise RuntimeError(f"scale value {v} has no grey level")
        table[v] = candidates[np.argmin(np.abs(ratio[candidates] - (v + 0.5)))]
    table[99] = int(np.flatnonzero(values == 99)[0])
    table[0] = 255
    table[100] = 0
    return table


_SCALE_PIXEL = _scale_pixel_table()


def _yaml_float(x: float) -> str:
    """Shortest exact text of ``x`` that YAML 1.1 (PyYAML) still reads as a float."""
    text = repr(float(x))
    mantissa, e, exponent = text.partition("e")
    if e and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return text


def _yaml_string(s: str) -> str:
    try:
        if yaml.safe_load(f"image: {s}") == {"image": s}:
            return s
    except yaml.YAMLError:
        pass
    return json.dumps(s)


def _atomic_write(path: Path, payload: bytes) -> None:
    """Write ``payload`` atomically (:func:`nav_stack.outputs.write_atomic`)."""
    try:
        write_atomic(path, payload)
    except OSError as exc:
        raise MapError(f"{path}: cannot write: {exc.strerror or exc}") from None


def _grid_pixels(grid: OccupancyGrid, suffix: str) -> tuple[np.ndarray, float, float]:
    """Image (image order) and thresholds that load back to exactly ``grid.data``."""
    data = grid.data
    if grid.mode == "trinary":
        stray = ~np.isin(data, (FREE, OCCUPIED, UNKNOWN))
        if stray.any():
            raise ValueError(
                f"save_map: a trinary grid holds only 0, 100 and -1; found {int(stray.sum())} "
                "other cells (use mode='scale')"
            )
        img = np.full(data.shape, SAVE_UNKNOWN_PIXEL, dtype=np.uint8)
        img[data == FREE] = SAVE_FREE_PIXEL
        img[data == OCCUPIED] = SAVE_OCCUPIED_PIXEL
        thresholds = (SAVE_OCCUPIED_THRESH, SAVE_FREE_THRESH)
    elif grid.mode == "scale":
        if ((data < UNKNOWN) | (data > OCCUPIED)).any():
            raise ValueError("save_map: a scale grid holds values -1..100 only")
        unknown = data == UNKNOWN
        grey = _SCALE_PIXEL[np.where(unknown, 50, data).astype(np.intp)]
        if suffix == ".png":
            alpha = np.where(unknown, 0, 255).astype(np.uint8)
            img = np.stack([grey, grey, grey, alpha], axis=-1)
        elif unknown.any():
            raise ValueError(
                "save_map: unknown cells of a scale map need an alpha channel; save as .png"
            )
        else:
            img = grey
        thresholds = (SAVE_SCALE_OCCUPIED_THRESH, SAVE_SCALE_FREE_THRESH)
    else:  # raw: the bytes themselves
        img = data.view(np.uint8)
        thresholds = (SAVE_OCCUPIED_THRESH, SAVE_FREE_THRESH)
    return np.ascontiguousarray(np.flipud(img)), thresholds[0], thresholds[1]


def save_map(
    grid: OccupancyGrid,
    yaml_path: str | os.PathLike[str],
    image_name: str | None = None,
) -> Path:
    """Write ``grid`` as a map_server map (image + YAML) and return the YAML path.

    Like map_saver: trinary grids become a P5 PGM with free 254, occupied 0, unknown 205
    and thresholds 0.65 / 0.196. Scale grids use grey levels chosen to load back to the
    same values (see :func:`_scale_pixel_table`), by default in an RGBA PNG so unknown
    cells can be transparent. Raw grids store their bytes. ``image_name`` (default: the
    YAML's stem + ``.pgm``, or ``.png`` for scale) is relative to the YAML's folder;
    ``.pgm`` and ``.png`` are supported. Files are replaced atomically, the image first
    and the YAML last; the YAML records the image's size and SHA-256 in a comment line,
    so that a pair left by a save killed between the two is refused on loading.
    """
    out = Path(yaml_path)
    if image_name is None:
        image_name = out.stem + (".png" if grid.mode == "scale" else ".pgm")
    image_path = Path(image_name)
    if not image_path.is_absolute():
        image_path = out.parent / image_path
    suffix = image_path.suffix.lower()
    if suffix not in (".pgm", ".png"):
        raise ValueError(f"save_map: image must be .pgm or .png, got {image_name!r}")

    img, occupied_thresh, free_thresh = _grid_pixels(grid, suffix)
    if suffix == ".pgm":
        payload = _pgm_bytes(
            img, 255, f"CREATOR: navexec nav_stack.maps {grid.resolution:.3f} m/pix"
        )
    else:
        payload = _png_bytes(img, image_path)
    _atomic_write(image_path, payload)

    x, y, yaw = grid.origin
    text = (
        f"image: {_yaml_string(str(image_name))}\n"
        f"resolution: {_yaml_float(grid.resolution)}\n"
        f"origin: [{_yaml_float(x)}, {_yaml_float(y)}, {_yaml_float(yaw)}]\n"
        "negate: 0\n"
        f"occupied_thresh: {_yaml_float(occupied_thresh)}\n"
        f"free_thresh: {_yaml_float(free_thresh)}\n"
        f"mode: {grid.mode}\n"
        f"{IMAGE_RECORD_PREFIX} bytes={len(payload)} "
        f"sha256={hashlib.sha256(payload).hexdigest()}\n"
    )
    _atomic_write(out, text.encode("utf-8"))
    return out
