"""Fuzz tests: every input the robot takes from outside ends in a value or one clear error.

Property for each parser: the call returns a value or raises the module's documented
error type with a non-empty message, never another exception; messages stay bounded
(a YAML alias "billion laughs" must not become a gigabyte of text) and a header
claiming a huge image is refused before the pixels are allocated.

Covered here (other files already fuzz the rest: test_ld06 raw bytes into the parser,
test_qr any text into ``try_parse_qr_text``, test_maps garbage PGM bytes and YAML
text, test_config random profile data and YAML text):

* LD06: any 47 bytes into ``decode_packet``; streams of packets with a good CRC and
  arbitrary fields (angles, timestamps, speeds, distances) through the whole
  parser -> assembler -> filters pipeline.
* QR: texts built from the grammar's own words and near misses; ``read_code`` with
  any text and any corners (it never raises).
* Missions: YAML text from mission words and YAML syntax (anchors, tags, merges),
  mutated shipped missions, random bytes in a file.
* Maps: mutated map YAML, random bytes as the YAML, PGM and PNG headers claiming up
  to 10^18 pixels.
* Robot profiles and ROS parameter files: mutated shipped profile and split ROS files
  (alone and laid on the profile), random bytes in a file.
"""

from __future__ import annotations

import copy
import datetime
import json
import math
import struct
import tracemalloc
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from navexec import missions
from navexec.executive.mission import (
    STEP_SCHEMAS,
    Mission,
    MissionError,
    load_mission,
    parse_mission_text,
)
from navexec.hardware.lidar.assembler import Ld06Pipeline
from navexec.hardware.lidar.ld06 import PACKET_SIZE, Packet, PacketError, crc8, decode_packet
from navexec.nav_stack.config import RobotProfile, load_config, load_profile, parse_profile_text
from navexec.nav_stack.config.yamlio import parse_yaml, read_yaml
from navexec.nav_stack.errors import ConfigError, InputError, MapError
from navexec.nav_stack.maps import MAX_MAP_CELLS, OccupancyGrid, load_map, parse_pgm, read_map_yaml
from navexec.nav_stack.qr import (
    GOAL_FRAMES,
    REASONS,
    CameraModel,
    QrGoal,
    QrInitialPose,
    QrReading,
    QrTextError,
    parse_qr_text,
    read_code,
)

DATA = Path(__file__).resolve().parent / "data"
FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
#: Longest message a bad file may produce (every problem listed, each value shortened).
MAX_MESSAGE = 20_000


def outcome(call: Callable[[], Any], errors: type[Exception] | tuple[type[Exception], ...]):
    """``call()``'s value, or None after checking it raised one of ``errors`` with a
    non-empty, bounded message; any other exception fails the test as it is."""
    try:
        return call()
    except errors as exc:
        text = str(exc)
        assert text.strip(), f"{type(exc).__name__} without a message"
        assert len(text) < MAX_MESSAGE, f"message of {len(text)} characters"
        return None


# --------------------------------------------------------------------------- LD06


def packet_bytes(speed: int, start_cdeg: int, end_cdeg: int, ts: int,
                 dist: list[int], inten: list[int], good_crc: bool = True) -> bytes:
    """One LD06 packet with any field values (the encoder refuses implausible ones)."""
    body = struct.pack("<BBHH", 0x54, 0x2C, speed, start_cdeg)
    body += b"".join(struct.pack("<HB", d, i) for d, i in zip(dist, inten, strict=True))
    body += struct.pack("<HH", end_cdeg, ts)
    crc = crc8(body)
    return body + bytes((crc if good_crc else crc ^ 0x5A,))


u16 = st.integers(0, 0xFFFF)
twelve = st.lists(u16, min_size=12, max_size=12)
twelve_bytes = st.lists(st.integers(0, 255), min_size=12, max_size=12)


@st.composite
def ld06_packets(draw) -> bytes:
    """Mostly plausible packets (start < 360 deg, span <= 22 deg, so the parser keeps
    them) with arbitrary speeds, timestamps and distances; sometimes any field."""
    if draw(st.integers(0, 9)) == 0:
        start, end = draw(u16), draw(u16)
    else:
        start = draw(st.integers(0, 35999))
        end = (start + draw(st.integers(0, 2200))) % 36000
    return packet_bytes(draw(u16), start, end, draw(u16), draw(twelve), draw(twelve_bytes),
                        good_crc=draw(st.integers(0, 19)) > 0)


@FUZZ
@given(st.binary(min_size=0, max_size=60) | ld06_packets())
def test_decode_packet_gives_a_packet_or_a_packet_error(raw: bytes) -> None:
    packet = outcome(lambda: decode_packet(raw), PacketError)
    if packet is not None:
        assert isinstance(packet, Packet) and packet.raw == raw and len(raw) == PACKET_SIZE
        assert 0.0 <= packet.start_deg <= 655.35 and 0.0 <= packet.end_deg <= 655.35
        assert packet.distances_mm.shape == (12,) and packet.intensities.shape == (12,)
        assert np.all((packet.angles_deg >= 0.0) & (packet.angles_deg < 360.0))


_PROFILE = load_profile(missions.path("robots", "reference.yaml"))


@FUZZ
@given(
    stream=st.lists(ld06_packets() | st.binary(max_size=50), max_size=60),
    chunk=st.integers(1, 400),
    stamped=st.booleans(),
    filters=st.booleans(),
)
def test_any_packet_stream_gives_well_formed_scans(
    stream: list[bytes], chunk: int, stamped: bool, filters: bool
) -> None:
    pipe = Ld06Pipeline.from_profile(_PROFILE, filters=filters)
    data = b"".join(stream)
    scans = []
    for k, i in enumerate(range(0, len(data), chunk)):
        scans += pipe.feed(data[i : i + chunk], stamp=0.01 * k if stamped else None)
        assert pipe.assembler._count <= pipe.assembler.max_points  # a turn stays bounded
    assert pipe.stats.bytes_in == len(data)
    lo, hi = pipe.assembler.range_min, pipe.assembler.range_max
    for s in scans:
        n = len(s)
        assert s.angles.shape == s.ranges.shape == s.intensities.shape == (n,)
        assert np.all(np.isfinite(s.angles)) and np.all(np.abs(s.angles) <= math.pi)
        r = s.ranges[np.isfinite(s.ranges)]
        assert np.all((r >= lo) & (r <= hi)) and not np.any(np.isinf(s.ranges))
        assert math.isfinite(s.stamp)


# --------------------------------------------------------------------------- QR texts

number_words = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.sampled_from([
        "1e400", "-1e400", "1e-400", "nan", "NaN", "-inf", "+Infinity", "1_0", "0x10",
        "1,5", "\uff11", "\u0663", ".", "-", "+", "+.e1", "1e", "1.2.3", "--1", "9" * 5000,
        "0." + "0" * 400 + "1", ".5", "2.", "-0", "1E3", "\u22121",
    ]),
    st.text(max_size=6),
)
kind_words = st.sampled_from(["goal", "initial_pos", "Goal", "INITIAL_POS", "goal:", "", "go al"])
frame_words = st.sampled_from([*GOAL_FRAMES, "MAP", "Map", "base", "odom ", "", "world"])
spaces = st.sampled_from([" ", "  ", "\t", "\n", "\r\n", "\u00a0", "\u2003", "\x1c", "\x85"])


@st.composite
def qr_texts(draw) -> str:
    words = [draw(kind_words), *draw(st.lists(number_words, max_size=4))]
    if draw(st.booleans()):
        words.insert(min(4, len(words)), draw(frame_words))
    text = draw(spaces).join(words) if draw(st.booleans()) else " ".join(words)
    return draw(st.sampled_from(["", " ", "\t"])) + text + draw(st.sampled_from(["", "\n", " "]))


@FUZZ
@given(qr_texts())
def test_grammar_like_texts_parse_or_name_their_reason(text: str) -> None:
    try:
        value = parse_qr_text(text)
    except QrTextError as exc:
        assert exc.reason in REASONS and exc.detail and str(exc)
        return
    assert isinstance(value, QrGoal | QrInitialPose)
    assert all(math.isfinite(v) for v in (value.x, value.y, value.theta))
    if isinstance(value, QrGoal):
        assert value.frame in GOAL_FRAMES
    assert parse_qr_text(value.to_text()) == value


finite = st.floats(-1e6, 1e6)
any_float = st.floats(allow_nan=True, allow_infinity=True)
corner_sets = st.one_of(
    st.none(),
    st.lists(st.lists(any_float, min_size=2, max_size=2), min_size=4, max_size=4),
    # Roughly square codes in the image, the usual case.
    st.tuples(st.floats(0, 640), st.floats(0, 480), st.floats(5, 200), st.floats(-4, 4),
              st.floats(0.7, 1.3)).map(
        lambda a: [[a[0] + a[2] * math.cos(a[3] + k * math.pi / 2) * (a[4] if k % 2 else 1),
                    a[1] + a[2] * math.sin(a[3] + k * math.pi / 2)] for k in range(4)]),
    st.lists(st.lists(finite, max_size=3), max_size=6),
    st.lists(st.one_of(st.text(max_size=3), st.none(), finite), max_size=8),
    st.just([[1e308, 1e308], [-1e308, 1e308], [-1e308, -1e308], [1e308, -1e308]]),
)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # overflow on corners of 1e308 px
@FUZZ
@given(
    text=st.text(max_size=40) | qr_texts(),
    corners=corner_sets,
    visible=st.none() | st.floats(-1, 2) | st.just(math.nan),
    mirrored=st.none() | st.booleans(),
    image_size=st.none() | st.tuples(st.integers(0, 2000), st.integers(0, 2000)),
    expected_side=st.none() | st.floats(0.01, 1.0),
)
def test_read_code_never_raises(text, corners, visible, mirrored, image_size, expected_side):
    reading = read_code(text, corners, CameraModel(), visible=visible, mirrored=mirrored,
                        image_size=image_size, expected_side=expected_side)
    assert isinstance(reading, QrReading)
    assert reading.ok == (reading.error is None)
    if reading.ok and isinstance(reading.value, QrInitialPose):
        assert all(math.isfinite(v) for v in reading.robot_in_map)
        assert np.all(np.isfinite(reading.robot_in_map_cov))
    if reading.pose_error is None and corners is not None:
        assert reading.code_in_base is not None
    json.dumps(reading.to_dict(), allow_nan=False)  # what `navexec qr decode --json` prints


# --------------------------------------------------------------------------- YAML values

huge_ints = st.sampled_from([10**400, -(10**400), 10**4299, 2**64, -(2**63) - 1])
junk_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**6), 10**6), huge_ints,
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.dates(min_value=datetime.date(1, 1, 1)), st.sampled_from(["", " ", "1e-5", "0x1F", "~"]),
)
junk_values = st.recursive(
    junk_scalars,
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.text(max_size=8) | st.integers(-3, 3), inner, max_size=4),
    max_leaves=12,
)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path to a node of ``doc`` (mappings and lists), the root included."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


def _get(doc: Any, path: tuple) -> Any:
    for k in path:
        doc = doc[k]
    return doc


@st.composite
def mutated(draw, base: Any, names: tuple[str, ...] = ()) -> Any:
    """``base`` (a YAML document) with 1 to 4 random edits: a value replaced by junk or
    by another of its type, a key deleted or added (known names or junk), a list item
    dropped or duplicated, a value wrapped in a list."""
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 4))):
        path = draw(st.sampled_from(_paths(doc)))
        node = _get(doc, path)
        action = draw(st.sampled_from(["replace", "replace", "delete", "add", "wrap", "twin"]))
        parent = _get(doc, path[:-1]) if path else None
        if action == "replace" and path:
            parent[path[-1]] = draw(junk_values)
        elif action == "delete" and path:
            del parent[path[-1]]
        elif action == "add" and isinstance(node, dict):
            key = draw(st.sampled_from(names) | st.text(max_size=8)) if names else "x"
            node[key] = draw(junk_values)
        elif action == "wrap" and path:
            parent[path[-1]] = [node]
        elif action == "twin" and isinstance(node, list) and node:
            node.insert(draw(st.integers(0, len(node))), draw(st.sampled_from(node)))
        elif action == "twin" and isinstance(node, float | int) and path:
            # (twinned again and again an int would outgrow what YAML can write out)
            big = (node * 10**6 if abs(node) < 10**60 else node) if isinstance(node, int) \
                else node * 1e6
            parent[path[-1]] = draw(st.sampled_from([0, -node, big, str(node)]))
    return doc


def dump(doc: Any) -> str:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


def _bomb(levels: int, name: str = "x") -> str:
    """A YAML "billion laughs": alias ``*l{levels}`` stands for 10**levels items."""
    lines = [f"l0: &l0 [{', '.join([name] * 10)}]"]
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]" for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


YAML_TROUBLE = [
    "a: 2001-02-30\n",  # a date that does not exist: PyYAML raises ValueError
    "a: !!int abc\n",
    "a: !!float ''\n",  # IndexError inside PyYAML
    "a: !!bool maybe\n",  # KeyError inside PyYAML
    "a: !!timestamp 2001-13-01\n",
    "a: " + "9" * 4301 + "\n",  # above Python's int string limit
    "a: " + "[" * 3000 + "]" * 3000 + "\n",  # too deep
    "a: !!python/object:os.system {}\n",
    "a: &x [*x]\n",
    "\ufeffa: [\x00]\n",
]


# --------------------------------------------------------------------------- missions

MISSION_FILES = sorted(missions.ROOT.glob("*.yaml"))
MISSION_DOCS = [yaml.safe_load(p.read_text()) for p in MISSION_FILES]
MISSION_NAMES = ("mission", "steps", "recovery", "seed", "max_time", "world", "robot", "params",
                 "description", *STEP_SCHEMAS,
                 *{k for schema in STEP_SCHEMAS.values() for k in schema},
                 "behaviours", "budget", "wait_time", "clear_radius")

mission_tokens = st.sampled_from([
    "mission: ", "steps:", "\n", "\n  ", "\n    ", "- ", "{", "}", "[", "]", ", ", ": ",
    "localise_qr", "qr_tour", "goto", "waypoints", "repeat", "wait", "pose", "poses",
    "timeout", "times", "duration", "frame", "map", "recovery", "behaviours", "budget",
    "spin_90", "1", "-1", "0.5", "1e400", ".nan", "null", "true", "'x'", "&a ", "*a",
    "!!int ", "!!str ", "!!timestamp ", "<<: *a", "? ", "#", "|", ">", "\t", "%YAML 1.1",
    "---", "...", "2001-02-30", "9" * 500,
])


@FUZZ
@given(st.lists(mission_tokens | st.text(max_size=4), max_size=40).map("".join))
def test_mission_text_gives_a_mission_or_a_mission_error(text: str) -> None:
    m = outcome(lambda: parse_mission_text(text, check_files=False), MissionError)
    if m is not None:
        check_mission(m)


def check_mission(m: Mission) -> None:
    """What the tree builder relies on in a mission that validated."""
    assert isinstance(m.name, str) and m.name.strip()
    assert m.steps and all(s.kind in STEP_SCHEMAS for s in m.steps)
    assert math.isfinite(m.max_time) and m.max_time > 0 and m.seed >= 0
    assert m.recovery.budget >= 0

    def numbers(v: Any):
        if isinstance(v, bool):
            return
        if isinstance(v, int | float):
            yield v
        elif isinstance(v, list | tuple):
            for x in v:
                yield from numbers(x)

    stack = list(m.steps)
    while stack:
        s = stack.pop()
        stack.extend(s.steps)
        for v in s.options.values():
            assert all(math.isfinite(x) for x in numbers(v)), s


@FUZZ
@given(st.data())
def test_mutated_missions_give_a_mission_or_a_mission_error(data) -> None:
    base = data.draw(st.sampled_from(MISSION_DOCS))
    text = dump(data.draw(mutated(base, MISSION_NAMES)))
    m = outcome(lambda: parse_mission_text(text, base=missions.ROOT), MissionError)
    if m is not None:
        check_mission(m)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@FEW
@given(
    head=st.sampled_from([b"", b"mission: m\nsteps: [wait: {duration: 1}]\n", b"\xef\xbb\xbf"]),
    blob=st.binary(max_size=200),
)
def test_mission_file_of_any_bytes(scratch: Path, head: bytes, blob: bytes) -> None:
    path = scratch / "mission.yaml"
    path.write_bytes(head + blob)
    m = outcome(lambda: load_mission(path, check_files=False), MissionError)
    if m is not None:
        check_mission(m)


@pytest.mark.parametrize("text", YAML_TROUBLE)
def test_yaml_trouble_in_a_mission_is_a_mission_error(text: str) -> None:
    with pytest.raises(MissionError) as err:
        parse_mission_text(text, check_files=False)
    assert len(str(err.value)) < 1000


def test_huge_numbers_in_a_mission_are_named() -> None:
    body = "mission: m\nsteps:\n  - wait: {duration: DUR}\nseed: SEED\nmax_time: 1" + "0" * 400
    text = body.replace("DUR", "1" + "0" * 400).replace("SEED", "9" * 4000)
    with pytest.raises(MissionError) as err:
        parse_mission_text(text, check_files=False)
    problems = err.value.problems
    assert any(p.startswith("max_time: is too large") for p in problems), problems
    assert any(p.startswith("steps[0].wait.duration: is too large") for p in problems), problems


def test_alias_bomb_in_a_mission_gives_a_short_message() -> None:
    text = _bomb(6) + "mission: *l6\nsteps:\n  - goto: {pose: *l6, frame: *l6}\n  - *l6\n"
    with pytest.raises(MissionError) as err:
        parse_mission_text(text, check_files=False)
    assert len(str(err.value)) < 3000  # 10**6 items behind the aliases


@pytest.mark.parametrize("name", ["a\x00b", "x" * 5000, "/" + "d/" * 3000])
def test_unusable_file_names_in_a_mission_are_named(name: str) -> None:
    quoted = json.dumps(name)
    text = f"mission: m\nsteps: [wait: {{duration: 1}}]\nworld: {quoted}\nparams: [{quoted}]\n"
    with pytest.raises(MissionError) as err:
        parse_mission_text(text)
    assert all(p.startswith(("world:", "params[0]:")) for p in err.value.problems)
    assert len(str(err.value)) < 1000


# --------------------------------------------------------------------------- maps

MAP_DOC = {"image": "m.pgm", "resolution": 0.05, "origin": [-10.0, -10.0, 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
MAP_NAMES = tuple(MAP_DOC)
PGM = b"P5\n# a 4 x 3 map\n4 3\n255\n" + bytes([0, 205, 254, 255] * 3)


@pytest.fixture(scope="module")
def map_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("map")
    (d / "m.pgm").write_bytes(PGM)
    return d


def check_grid(grid: OccupancyGrid) -> None:
    assert grid.data.dtype == np.int8 and grid.data.ndim == 2 and grid.data.size > 0
    assert math.isfinite(grid.resolution) and grid.resolution > 0
    assert all(math.isfinite(v) for v in grid.origin)


@FUZZ
@given(st.data())
def test_mutated_map_yaml_gives_a_grid_or_a_map_error(map_dir: Path, data) -> None:
    path = map_dir / "m.yaml"
    path.write_text(dump(data.draw(mutated(MAP_DOC, MAP_NAMES))), encoding="utf-8")
    grid = outcome(lambda: load_map(path), MapError)
    if grid is not None:
        check_grid(grid)


@FEW
@given(blob=st.binary(max_size=200), head=st.sampled_from([b"", b"image: m.pgm\n", b"\xff\xfe"]))
def test_map_yaml_of_any_bytes(map_dir: Path, blob: bytes, head: bytes) -> None:
    path = map_dir / "b.yaml"
    path.write_bytes(head + blob)
    outcome(lambda: read_map_yaml(path), MapError)


@pytest.mark.parametrize("text", YAML_TROUBLE)
def test_yaml_trouble_in_a_map_is_a_map_error(map_dir: Path, text: str) -> None:
    path = map_dir / "t.yaml"
    doc = {k: v for k, v in MAP_DOC.items() if k != "resolution"}
    path.write_text(dump(doc) + text.replace("a:", "resolution:"), encoding="utf-8")
    with pytest.raises(MapError) as err:
        read_map_yaml(path)
    assert str(err.value).startswith(str(path)) and len(str(err.value)) < 1000


def test_huge_and_bomb_values_in_a_map_yaml_are_named(map_dir: Path) -> None:
    path = map_dir / "h.yaml"
    doc = dump({**MAP_DOC, "resolution": 10**400, "origin": "ORIGIN"})
    path.write_text(_bomb(6) + doc.replace("ORIGIN", "*l6"), encoding="utf-8")
    with pytest.raises(MapError) as err:
        read_map_yaml(path)
    text = str(err.value)
    assert "key 'resolution'" in text and "key 'origin'" in text and len(text) < 1000


@pytest.mark.parametrize("name", ["a\x00b.pgm", "x" * 5000 + ".pgm"])
def test_unusable_image_names_in_a_map_yaml_are_named(map_dir: Path, name: str) -> None:
    path = map_dir / "n.yaml"
    path.write_text(dump({**MAP_DOC, "image": name}), encoding="utf-8")
    with pytest.raises(MapError, match=r"key 'image' \(line \d\): (not a usable|image file not)"
                       ) as err:
        read_map_yaml(path)
    assert len(str(err.value)) < 1000


def _peak_bytes(call: Callable[[], Any]) -> int:
    """Peak Python/numpy memory allocated while ``call`` runs (it must raise MapError)."""
    tracemalloc.start()
    try:
        with pytest.raises(MapError):
            call()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@FUZZ
@given(
    magic=st.sampled_from([b"P5", b"P2"]),
    width=st.integers(1, 999_999_999),
    height=st.integers(1, 999_999_999),
    maxval=st.sampled_from([1, 255, 256, 65535]),
    raster=st.binary(max_size=64),
)
def test_pgm_header_claims_are_checked_before_allocating(magic, width, height, maxval, raster):
    blob = magic + b"\n%d %d\n%d\n" % (width, height, maxval) + raster
    try:
        pixels, got = parse_pgm(blob)
    except MapError as exc:
        if width * height > MAX_MAP_CELLS:
            assert "too large" in str(exc)
        return
    assert pixels.shape == (height, width) and got == maxval


def test_a_pgm_claiming_a_billion_pixels_allocates_nothing_big() -> None:
    for blob in (b"P5\n40000 25000\n255\n" + bytes(100), b"P2 31623 31623 255 1 2 3"):
        assert _peak_bytes(lambda b=blob: parse_pgm(b)) < 1_000_000


def _png(width: int, height: int) -> bytes:
    """A PNG of one grey row whose header claims ``width`` x ``height`` (CRCs right)."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(
            ">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    rows = zlib.compress(b"\x00" + b"\xff" * min(width, 64))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", rows)
            + chunk(b"IEND", b""))


def test_a_png_claiming_a_billion_pixels_is_refused_unread(map_dir: Path) -> None:
    (map_dir / "big.png").write_bytes(_png(31623, 31623))
    path = map_dir / "big.yaml"
    path.write_text(dump({**MAP_DOC, "image": "big.png"}), encoding="utf-8")
    with pytest.raises(MapError, match="too large: 31623 x 31623 pixels"):
        load_map(path)
    _, buf = cv2.imencode(".png", np.full((3, 4), 254, np.uint8))
    (map_dir / "small.png").write_bytes(buf.tobytes())
    path.write_text(dump({**MAP_DOC, "image": "small.png"}), encoding="utf-8")
    assert load_map(path).data.shape == (3, 4)


@FEW
@given(
    head=st.sampled_from([b"\x89PNG\r\n\x1a\n", b"BM", b"\xff\xd8\xff", b"", b"P5 2 2 255 "]),
    blob=st.binary(max_size=120),
)
def test_any_image_bytes_give_a_grid_or_a_map_error(map_dir: Path, head: bytes, blob: bytes):
    (map_dir / "any.img").write_bytes(head + blob)
    path = map_dir / "any.yaml"
    path.write_text(dump({**MAP_DOC, "image": "any.img"}), encoding="utf-8")
    grid = outcome(lambda: load_map(path), MapError)
    if grid is not None:
        check_grid(grid)


# --------------------------------------------------------------------------- profiles

PROFILE_FILE = missions.path("robots", "reference.yaml")
PROFILE_DOC = yaml.safe_load(PROFILE_FILE.read_text())
ROS_FILES = sorted((DATA / "ros_params").glob("*.yaml"))
ROS_DOCS = [yaml.safe_load(p.read_text()) for p in ROS_FILES]
PROFILE_NAMES = tuple(sorted({str(k) for p in _paths(PROFILE_DOC) for k in p[-1:]}))


def check_profile(profile: RobotProfile) -> None:
    assert isinstance(profile, RobotProfile)
    json.dumps(profile.to_dict(), allow_nan=False, default=str)
    assert all(isinstance(w, str) and w for w in profile.warnings)


@FEW
@given(st.data())
def test_mutated_profile_gives_a_profile_or_a_config_error(scratch: Path, data) -> None:
    path = scratch / "robot.yaml"
    path.write_text(dump(data.draw(mutated(PROFILE_DOC, PROFILE_NAMES))), encoding="utf-8")
    profile = outcome(lambda: load_profile(path), ConfigError)
    if profile is not None:
        check_profile(profile)


@FEW
@given(st.data())
def test_mutated_ros_files_alone_and_on_the_profile(scratch: Path, data) -> None:
    i = data.draw(st.integers(0, len(ROS_FILES) - 1))
    names = tuple(str(k) for p in _paths(ROS_DOCS[i]) for k in p[-1:])
    doc = data.draw(mutated(ROS_DOCS[i], names))
    path = scratch / ROS_FILES[i].name  # the file name can tell the section
    path.write_text(dump(doc), encoding="utf-8")
    for files in ([path], [PROFILE_FILE, path]):
        profile = outcome(lambda f=files: load_config(f), ConfigError)
        if profile is not None:
            check_profile(profile)


@FEW
@given(
    head=st.sampled_from([b"", b"robot:\n  name: r\n", b"DWAPlannerROS:\n  sim_time: "]),
    blob=st.binary(max_size=200),
)
def test_profile_file_of_any_bytes(scratch: Path, head: bytes, blob: bytes) -> None:
    path = scratch / "bytes.yaml"
    path.write_bytes(head + blob)
    for call in (lambda: load_profile(path), lambda: read_yaml(path)):
        value = outcome(call, ConfigError)
        if isinstance(value, RobotProfile):
            check_profile(value)


@pytest.mark.parametrize("text", YAML_TROUBLE)
def test_yaml_trouble_in_a_profile_is_a_config_error(text: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_profile_text(text.replace("a:", "robot:"))
    assert err.value.problems and len(str(err.value)) < 1000
    if "9999" in text or "2001-02-30" in text or ("!!" in text and "python" not in text):
        assert "line 1" in str(err.value)  # the value that PyYAML could not build


def test_yaml_errors_are_config_errors_and_input_errors() -> None:
    for text in YAML_TROUBLE:
        if "*x" in text:
            assert parse_yaml(text, "<t>")[0]["a"][0][0][0] is not None  # recursive data
            continue
        with pytest.raises(InputError):
            parse_yaml(text, "<t>")
