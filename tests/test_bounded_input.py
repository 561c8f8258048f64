"""Bounded input (safety issue, "Bounded input"): every input file has a size limit by
kind (nav_stack.inputs), special files are refused without blocking, gzip is limited by
its decompressed size, and a map whose image does not match its YAML is refused.

The command line is run as a real process with its address space capped
(:data:`MEMORY_CAP`) and a timeout, so that an unbounded reader fails quickly (a
``MemoryError`` traceback, a timeout) instead of taking the machine's memory or hanging.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
NAVEXEC = Path(sys.executable).parent / "navexec"
CSAIL = ROOT / "tests" / "data" / "radish" / "csail-corrected-first40.log.gz"
MEMORY_CAP = 3 * 2**30  # bytes of address space for each process started here
QUICK = 30.0  # s: a refusal must come within this (it takes ~2 s: the imports)

# The limits as the messages print them (nav_stack.inputs.LIMITS).
YAML_LIMIT = "4 MiB (4194304 bytes)"
MAP_YAML_LIMIT = "1 MiB (1048576 bytes)"
MAP_IMAGE_LIMIT = "382 MiB (401048576 bytes)"
CARMEN_LIMIT = "1 GiB (1073741824 bytes)"
CARMEN_LINE_LIMIT = "4 MiB (4194304 bytes)"
TRAJECTORY_LIMIT = "64 MiB (67108864 bytes)"
QR_LIMIT = "64 MiB (67108864 bytes)"
LIDAR_LIMIT = "1 GiB (1073741824 bytes)"
YAML_KIND = "YAML file (mission, world, robot profile or ROS parameters)"

_CARMEN_SCRIPT = """
import sys
from navexec.hardware.logs.carmen import carmen_info, read_carmen
from navexec.hardware.logs.errors import LogError
for read in (read_carmen, carmen_info):
    try:
        read(sys.argv[1])
    except LogError as exc:
        print(exc)
    else:
        print("read without an error")
        sys.exit(0)
sys.exit(2)
"""


LAB_MAP = Path(__file__).resolve().parents[1] / "missions" / "worlds" / "lab" / "lab_map.yaml"


def _cap_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def _run(cmd: list[str], timeout: float) -> tuple[int, str, float]:
    """(exit code, stdout + stderr, seconds) of ``cmd``; a timeout fails the test."""
    start = time.monotonic()
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, preexec_fn=_cap_memory,
            stdin=subprocess.DEVNULL, cwd=ROOT,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{' '.join(cmd[-4:])}: still running after {timeout:.0f} s (blocked?)")
    return proc.returncode, proc.stdout + proc.stderr, time.monotonic() - start


def navexec(*args: object, timeout: float = 60.0) -> tuple[int, str, float]:
    """Run the real ``navexec`` command line."""
    cmd = [str(NAVEXEC)] if NAVEXEC.exists() else [sys.executable, "-m", "navexec.executive.cli"]
    return _run([*cmd, *(str(a) for a in args)], timeout)


def carmen(path: Path | str, timeout: float = 60.0) -> tuple[int, str, float]:
    """read_carmen and carmen_info of ``path`` in a process of their own."""
    return _run([sys.executable, "-c", _CARMEN_SCRIPT, str(path)], timeout)


def assert_refused(result: tuple[int, str, float], *words: str, within: float = QUICK) -> None:
    code, out, seconds = result
    assert code == 2, out
    assert "Traceback" not in out and "MemoryError" not in out, out
    for word in words:
        assert word in out, f"{word!r} not in:\n{out}"
    assert seconds < within, f"took {seconds:.1f} s"


def map_yaml(folder: Path, image: Path | str, name: str = "m.yaml") -> Path:
    path = folder / name
    path.write_text(
        f"image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return path


def sparse(path: Path, size: int, head: bytes = b"") -> Path:
    """A file of ``size`` bytes that takes no disk space (``head``, then a hole)."""
    path.write_bytes(head)
    os.truncate(path, size)
    return path


# --------------------------------------------------------------------------- /dev/zero


@pytest.mark.parametrize(
    "args",
    [
        ["validate", "/dev/zero"],  # a mission
        ["run", "--world", "/dev/zero", "--quiet"],  # a world
        ["config", "check", "/dev/zero"],  # a robot profile
        ["run", "--params", "/dev/zero", "--quiet"],  # ROS parameters over the profile
        ["config", "check", ROOT / "missions" / "robots" / "reference.yaml", "/dev/zero"],
    ],
    ids=["mission", "world", "profile", "params", "config-params"],
)
def test_dev_zero_as_a_yaml_file_exits_2_naming_the_limit(args: list[object]) -> None:
    assert_refused(navexec(*args), "/dev/zero", "character device", YAML_KIND, YAML_LIMIT)


def test_dev_zero_as_a_map_yaml_or_image_exits_2(tmp_path: Path) -> None:
    assert_refused(navexec("map", "info", "/dev/zero"), "/dev/zero", "map YAML file",
                   MAP_YAML_LIMIT)
    yaml_path = map_yaml(tmp_path, "/dev/zero")
    assert_refused(navexec("map", "info", yaml_path), "/dev/zero", "character device",
                   "map image (PGM/PNG)", MAP_IMAGE_LIMIT)
    (tmp_path / "zero.pgm").symlink_to("/dev/zero")
    assert_refused(navexec("plan", "--map", map_yaml(tmp_path, "zero.pgm", "z.yaml"),
                           "--start", 0, 0, 0, "--goal", 1, 1, 0),
                   "zero.pgm", "character device", "map image (PGM/PNG)", MAP_IMAGE_LIMIT)


def test_dev_zero_as_a_carmen_log_is_refused(tmp_path: Path) -> None:
    assert_refused(carmen("/dev/zero"), "/dev/zero", "character device", "CARMEN log",
                   CARMEN_LIMIT)
    (tmp_path / "zero.log.gz").symlink_to("/dev/zero")
    assert_refused(carmen(tmp_path / "zero.log.gz"), "zero.log.gz", "CARMEN log",
                   CARMEN_LIMIT)


def test_dev_zero_as_a_trajectory_image_or_capture_exits_2(tmp_path: Path) -> None:
    assert_refused(navexec("map", "eval", "/dev/zero", "/dev/zero"), "/dev/zero",
                   "trajectory file", TRAJECTORY_LIMIT)
    assert_refused(navexec("qr", "decode", "/dev/zero"), "/dev/zero", "QR camera image",
                   QR_LIMIT)
    assert_refused(navexec("lidar", "decode", "/dev/zero"), "/dev/zero", "lidar capture",
                   LIDAR_LIMIT)


# --------------------------------------------------------------------------- FIFOs


@pytest.mark.parametrize(
    ("name", "args", "words"),
    [
        ("m.yaml", ["validate", "{fifo}"], [YAML_KIND, YAML_LIMIT]),
        ("w.yaml", ["run", "--world", "{fifo}", "--quiet"], [YAML_KIND, YAML_LIMIT]),
        ("p.yaml", ["config", "check", "{fifo}"], [YAML_KIND, YAML_LIMIT]),
        ("map.yaml", ["map", "info", "{fifo}"], ["map YAML file", MAP_YAML_LIMIT]),
        ("map.pgm", ["map", "info", "{yaml}"], ["map image (PGM/PNG)", MAP_IMAGE_LIMIT]),
        ("est.txt", ["map", "eval", "{fifo}", "{fifo}"], ["trajectory file", TRAJECTORY_LIMIT]),
        ("frame.png", ["qr", "decode", "{fifo}"], ["QR camera image", QR_LIMIT]),
        ("capture.bin", ["lidar", "decode", "{fifo}"], ["lidar capture", LIDAR_LIMIT]),
        ("run.bag", ["log", "info", "{fifo}"], ["ROS bag file", "64 GiB"]),
        ("run.bag", ["log", "repair", "{fifo}"], ["ROS bag file", "64 GiB"]),
        ("run.mcap", ["localise", "--map", str(LAB_MAP), "--log", "{fifo}"],
         ["ROS bag file", "64 GiB"]),
    ],
    ids=["mission", "world", "profile", "map-yaml", "map-image", "trajectory", "qr", "lidar",
         "bag-info", "bag-repair", "bag-localise"],
)
def test_a_fifo_is_refused_without_blocking(
    tmp_path: Path, name: str, args: list[str], words: list[str]
) -> None:
    fifo = tmp_path / name
    os.mkfifo(fifo)
    yaml_path = map_yaml(tmp_path, fifo.name, "fifo_map.yaml")
    argv = [a.format(fifo=fifo, yaml=yaml_path) for a in args]
    assert_refused(navexec(*argv, timeout=QUICK), "FIFO", *words)


def test_a_fifo_as_a_carmen_log_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "drive.log"
    os.mkfifo(fifo)
    assert_refused(carmen(fifo, timeout=QUICK), "FIFO", "CARMEN log", CARMEN_LIMIT)


def test_a_fifo_swapped_in_after_the_check_does_not_block(tmp_path: Path) -> None:
    """The stat saw a regular file; by the open the path is a FIFO (O_NONBLOCK, fstat)."""
    fifo = tmp_path / "swapped.yaml"
    os.mkfifo(fifo)
    script = (
        "import os, sys\n"
        "import nav_stack.inputs as inputs\n"
        "inputs.check_input_file = lambda path, kind: None  # the check before the swap\n"
        "try:\n"
        "    inputs.read_input_bytes(sys.argv[1], 'yaml')\n"
        "except inputs.InputLimitError as exc:\n"
        "    print(exc)\n"
        "    sys.exit(2)\n"
    )
    assert_refused(_run([sys.executable, "-c", script, str(fifo)], QUICK), "FIFO",
                   YAML_LIMIT)


# --------------------------------------------------------------------------- gzip bombs


def _gzip_bomb(path: Path, chunk: bytes, total: int) -> Path:
    """``total`` bytes of ``chunk`` repeated, as a gzip file of identical members
    (compressed once, written ``total / len(chunk)`` times: built in milliseconds)."""
    packer = zlib.compressobj(9, zlib.DEFLATED, 31)  # wbits 31: a gzip member
    member = packer.compress(chunk) + packer.flush()
    with path.open("wb") as fh:
        for _ in range(total // len(chunk)):
            fh.write(member)
    return path


def test_a_gzip_bomb_is_refused_by_its_decompressed_size(tmp_path: Path) -> None:
    # 2 GiB of blank lines (64 KiB each) in ~2 MB: lines are short, the total is not.
    line = b" " * 65535 + b"\n"
    bomb = _gzip_bomb(tmp_path / "bomb.log.gz", line * 256, 2 * 2**30)
    assert bomb.stat().st_size < 4 * 2**20
    assert_refused(navexec("log", "info", bomb, timeout=180), "bomb.log.gz", "decompress",
                   "CARMEN log", CARMEN_LIMIT, within=180)


def test_a_gzip_bomb_of_zeros_is_refused_by_the_line_limit(tmp_path: Path) -> None:
    bomb = _gzip_bomb(tmp_path / "zeros.log.gz", bytes(16 * 2**20), 2 * 2**30)
    assert_refused(navexec("log", "info", bomb), "zeros.log.gz", "line 1",
                   "CARMEN log line", CARMEN_LINE_LIMIT)
    assert_refused(carmen(bomb), "zeros.log.gz", "CARMEN log line", CARMEN_LINE_LIMIT)


# --------------------------------------------------------------------------- oversize


def test_oversize_regular_files_are_refused(tmp_path: Path) -> None:
    world = sparse(tmp_path / "world.yaml", 5 * 2**30, b"map: lab_map.yaml\n")
    assert_refused(navexec("run", "--world", world, "--quiet"), "world.yaml", "5 GiB",
                   YAML_KIND, YAML_LIMIT)
    profile = sparse(tmp_path / "robot.yaml", 4 * 2**20 + 1)
    assert_refused(navexec("config", "check", profile), "robot.yaml", YAML_LIMIT)
    sparse(tmp_path / "big.pgm", 2**30, b"P5\n10000 10000\n255\n")
    assert_refused(navexec("map", "info", map_yaml(tmp_path, "big.pgm")), "big.pgm", "1 GiB",
                   "map image (PGM/PNG)", MAP_IMAGE_LIMIT)
    log = sparse(tmp_path / "drive.log", 2 * 2**30)
    assert_refused(navexec("log", "info", log), "drive.log", "2 GiB", "CARMEN log",
                   CARMEN_LIMIT)
    trajectory = sparse(tmp_path / "est.txt", 2**30)
    assert_refused(navexec("map", "eval", trajectory, trajectory), "est.txt",
                   "trajectory file", TRAJECTORY_LIMIT)
    frame = sparse(tmp_path / "frame.png", 100 * 2**20, b"\x89PNG\r\n\x1a\n")
    assert_refused(navexec("qr", "decode", frame), "frame.png", "100 MiB", "QR camera image",
                   QR_LIMIT)
    capture = sparse(tmp_path / "capture.bin", 2 * 2**30)
    assert_refused(navexec("lidar", "decode", capture), "capture.bin", "2 GiB",
                   "lidar capture", LIDAR_LIMIT)


def test_a_png_bomb_is_refused_before_it_is_decoded(tmp_path: Path) -> None:
    """A 10000 x 10000 grey PNG (100 MB of pixels) in well under 1 MB."""
    width = height = 10000

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return len(data).to_bytes(4, "big") + body + zlib.crc32(body).to_bytes(4, "big")

    packer = zlib.compressobj(9)
    row = bytes(1 + width)  # filter byte 0, then black pixels
    idat = b"".join(packer.compress(row) for _ in range(height)) + packer.flush()
    ihdr = width.to_bytes(4, "big") + height.to_bytes(4, "big") + bytes([8, 0, 0, 0, 0])
    png = tmp_path / "bomb.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat)
                    + chunk(b"IEND", b""))
    assert png.stat().st_size < 2**20
    assert_refused(navexec("qr", "decode", png), "bomb.png", "10000 x 10000", "64000000 pixels",
                   "QR camera image")


# --------------------------------------------------------------------------- in process


def test_the_limits_are_one_documented_table() -> None:
    import navexec.nav_stack.inputs as inputs
    import navexec.nav_stack.maps as maps

    assert set(inputs.LIMITS) == {"yaml", "map_yaml", "map_image", "carmen_log",
                                  "carmen_line", "trajectory", "relations", "qr_image",
                                  "lidar_capture", "bag"}
    for key, kind in inputs.LIMITS.items():
        assert f"``{key}``" in inputs.__doc__ and kind.key == key and kind.limit > 0
    assert inputs.LIMITS["yaml"].limit == 4 * 2**20
    assert inputs.LIMITS["map_image"].limit == 4 * maps.MAX_MAP_CELLS + 2**20
    assert maps.MAX_MAP_CELLS is inputs.MAX_MAP_CELLS
    assert inputs.limit_text("map_image") == MAP_IMAGE_LIMIT


def test_a_file_that_grows_while_read_is_still_bounded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import navexec.nav_stack.inputs as inputs

    kind = inputs.InputKind("test", "test file", 100)
    path = tmp_path / "growing.txt"
    path.write_bytes(b"x" * 50)
    assert inputs.read_input_bytes(path, kind) == b"x" * 50
    path.write_bytes(b"x" * 5000)  # it grew after the checks saw 50 bytes
    real_fstat = os.fstat

    def fstat_before_growth(fd: int) -> os.stat_result:
        st = list(real_fstat(fd))
        st[6] = 50  # st_size
        return os.stat_result(st)

    monkeypatch.setattr(inputs, "check_input_file", lambda p, k: None)
    monkeypatch.setattr(inputs.os, "fstat", fstat_before_growth)
    with pytest.raises(inputs.InputLimitError, match=r"grew past the limit of 100 bytes"):
        inputs.read_input_bytes(path, kind)
    stream = inputs.open_input(path, kind)
    with stream, pytest.raises(inputs.InputLimitError, match="test file"):
        stream.read()


def test_open_decompressed_counts_the_decompressed_bytes(tmp_path: Path) -> None:
    import gzip

    import navexec.nav_stack.inputs as inputs

    kind = inputs.InputKind("test", "test log", 10_000)
    small = tmp_path / "small.gz"
    small.write_bytes(gzip.compress(b"a\n" * 5000))  # exactly the limit
    with inputs.open_decompressed(small, kind) as fh:
        assert fh.read() == b"a\n" * 5000
    big = tmp_path / "big.gz"
    big.write_bytes(gzip.compress(b"a\n" * 5001))
    with inputs.open_decompressed(big, kind) as fh, pytest.raises(
        inputs.InputLimitError, match=r"big\.gz: decompresses to more than the limit of "
        r"9\.77 KiB \(10000 bytes\) for a test log"
    ):
        fh.read()
    plain = tmp_path / "plain.log"
    plain.write_bytes(b"b\n" * 10)
    with inputs.open_decompressed(plain, kind) as fh:
        assert fh.read() == b"b\n" * 10


def _grid(value: int) -> object:
    from navexec.nav_stack.maps import OCCUPIED, OccupancyGrid

    data = np.zeros((20, 30), dtype=np.int8)
    data[value % 20, :] = OCCUPIED
    return OccupancyGrid(data, 0.05, (0.0, 0.0, 0.0))


def test_a_map_save_killed_between_its_renames_is_detected(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import navexec.nav_stack.maps as maps
    from navexec.nav_stack.errors import MapError

    out = tmp_path / "site.yaml"
    maps.save_map(_grid(3), out)
    assert maps.load_map(out).data[3, 0] == maps.OCCUPIED
    real_write = maps._atomic_write

    def killed_before_the_yaml(path: Path, payload: bytes) -> None:
        if path.suffix == ".yaml":
            raise KeyboardInterrupt  # the kill: the image is already renamed
        real_write(path, payload)

    monkeypatch.setattr(maps, "_atomic_write", killed_before_the_yaml)
    with pytest.raises(KeyboardInterrupt):
        maps.save_map(_grid(7), out)
    monkeypatch.undo()
    with pytest.raises(MapError) as err:
        maps.load_map(out)
    msg = str(err.value)
    assert "site.pgm" in msg and "site.yaml" in msg
    assert "does not belong to this YAML" in msg and "interrupted map build" in msg
    maps.save_map(_grid(7), out)  # a complete save makes the pair whole again
    assert maps.load_map(out).data[7, 0] == maps.OCCUPIED


def test_an_interrupted_map_build_is_detected_by_map_info(tmp_path: Path) -> None:
    import yaml

    out = tmp_path / "built.yaml"
    code, text, _ = navexec("map", "build", CSAIL, "--poses", "truth", "--limit", "5",
                            "--out", out, timeout=180)
    assert code == 0, text
    old_yaml = out.read_text()
    assert "# navexec-image: bytes=" in old_yaml
    assert set(yaml.safe_load(old_yaml)) == {  # map_server's keys only: the record is a comment
        "image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"}
    code, text, _ = navexec("map", "info", out)
    assert code == 0, text
    code, text, _ = navexec("map", "build", CSAIL, "--poses", "truth", "--limit", "25",
                            "--out", out, timeout=180)
    assert code == 0, text
    out.write_text(old_yaml)  # the new PGM under the old YAML, as a kill between the renames
    assert_refused(navexec("map", "info", out), "built.pgm", "built.yaml",
                   "does not belong to this YAML", "interrupted map build")

    from navexec.nav_stack.errors import MapError
    from navexec.nav_stack.maps import load_map

    with pytest.raises(MapError, match="interrupted map build"):
        load_map(out)


def test_image_size_reads_png_and_jpeg_headers() -> None:
    import cv2

    from navexec.nav_stack.inputs import image_size

    frame = np.zeros((48, 64, 3), dtype=np.uint8)
    for ext in (".png", ".jpg"):
        ok, buf = cv2.imencode(ext, frame)
        assert ok and image_size(buf.tobytes()) == (64, 48), ext
    assert image_size(b"P5\n64 48\n255\n") is None
    assert image_size(b"\xff\xd8\xff") is None  # a truncated JPEG: no size, no error
