"""Tests of nav_stack.maps: map_server semantics, round trips and broken files."""

from __future__ import annotations

import hashlib
import json
import math
import re
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from navexec.nav_stack.errors import InputError, MapError
from navexec.nav_stack.maps import (
    MAX_RESOLUTION,
    MIN_RESOLUTION,
    OccupancyGrid,
    load_map,
    parse_pgm,
    parse_png,
    pixels_to_occupancy,
    read_map_yaml,
    read_pgm,
    read_png,
    save_map,
    write_pgm,
    write_png,
)

MAPS_DIR = Path(__file__).parent / "data" / "maps"
MAP_NAMES = ["depot", "smoothers_world", "tb3_sandbox", "warehouse"]


# ----------------------------------------------------------------- independent reference


def reference_pgm(path: Path) -> tuple[int, int, np.ndarray]:
    """Width, height and image-order bytes of an 8-bit P5 file, parsed independently.

    Only the layout of the test maps is handled: comment lines between the magic and
    the size, then ``maxval``, then the raster as the file's last ``w * h`` bytes.
    """
    blob = path.read_bytes()
    tokens: list[bytes] = []
    for line in blob.split(b"\n"):
        if line.startswith(b"#"):
            continue
        tokens.extend(line.split())
        if len(tokens) >= 4:
            break
    assert tokens[0] == b"P5" and tokens[3] == b"255"
    w, h = int(tokens[1]), int(tokens[2])
    raster = np.frombuffer(blob[len(blob) - w * h :], dtype=np.uint8).reshape(h, w)
    return w, h, raster


def reference_trinary(name: str) -> tuple[dict, np.ndarray]:
    """The YAML dict and the trinary grid (row 0 = bottom) computed from raw bytes."""
    meta = yaml.safe_load((MAPS_DIR / f"{name}.yaml").read_text())
    _, _, raster = reference_pgm(MAPS_DIR / meta["image"])
    p = raster.astype(np.float64)
    occ = p / 255.0 if meta.get("negate", 0) else (255.0 - p) / 255.0
    grid = np.where(
        occ > meta["occupied_thresh"], 100, np.where(occ < meta["free_thresh"], 0, -1)
    )
    return meta, grid[::-1]


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_map(
    folder: Path,
    image_bytes: bytes | None = None,
    *,
    image_file: str = "m.pgm",
    yaml_text: str | None = None,
    **keys: object,
) -> Path:
    """A map in ``folder``: ``image_file`` (if bytes are given) and ``m.yaml``.

    The YAML names ``image_file`` and map_saver's values unless ``keys`` override them
    (a key set to None is left out).
    """
    if image_bytes is not None:
        (folder / image_file).write_bytes(image_bytes)
    if yaml_text is None:
        fields = {
            "image": image_file,
            "resolution": 0.05,
            "origin": [0.0, 0.0, 0.0],
            "negate": 0,
            "occupied_thresh": 0.65,
            "free_thresh": 0.196,
        }
        fields.update(keys)
        # One key a line in this order (image is line 1, ..., free_thresh 6, mode 7).
        yaml_text = "".join(f"{k}: {json.dumps(v)}\n" for k, v in fields.items() if v is not None)
    path = folder / "m.yaml"
    path.write_text(yaml_text)
    return path


def p5(pixels: np.ndarray, maxval: int = 255) -> bytes:
    h, w = pixels.shape
    dtype = np.uint8 if maxval < 256 else np.dtype(">u2")
    return f"P5\n{w} {h}\n{maxval}\n".encode() + np.asarray(pixels).astype(dtype).tobytes()


# ----------------------------------------------------------------- the maps in tests/data


@pytest.mark.parametrize("name", MAP_NAMES)
def test_map_loads_as_map_server_does(name: str) -> None:
    meta, expected = reference_trinary(name)
    w, h, _ = reference_pgm(MAPS_DIR / meta["image"])
    grid = load_map(MAPS_DIR / f"{name}.yaml")

    assert (grid.width, grid.height) == (w, h)
    assert grid.data.dtype == np.int8 and grid.data.shape == (h, w)
    np.testing.assert_array_equal(grid.data, expected)
    assert grid.resolution == meta["resolution"]
    assert grid.origin == tuple(float(v) for v in meta["origin"])
    assert grid.mode == "trinary"
    assert grid.source == MAPS_DIR / f"{name}.yaml"
    counts = grid.counts()
    assert counts == {
        "free": int((expected == 0).sum()),
        "occupied": int((expected == 100).sum()),
        "unknown": int((expected == -1).sum()),
        "other": 0,
    }


def test_depot_free_thresh_makes_grey_free() -> None:
    """depot has free_thresh 0.25, so its 205 pixels (occ 0.196) are free, not unknown."""
    _, _, raster = reference_pgm(MAPS_DIR / "depot.pgm")
    assert (raster == 205).sum() > 0
    assert load_map(MAPS_DIR / "depot.yaml").counts()["unknown"] == 0


@pytest.mark.parametrize("name", MAP_NAMES)
def test_map_round_trips_through_save(name: str, tmp_path: Path) -> None:
    before = {p.name: sha(p) for p in MAPS_DIR.iterdir()}
    grid = load_map(MAPS_DIR / f"{name}.yaml")
    out = save_map(grid, tmp_path / f"{name}.yaml")
    assert out == tmp_path / f"{name}.yaml"
    again = load_map(out)

    np.testing.assert_array_equal(again.data, grid.data)
    assert again.resolution == grid.resolution
    assert again.origin == grid.origin
    assert again.mode == grid.mode
    assert {p.name: sha(p) for p in MAPS_DIR.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{name}.pgm", f"{name}.yaml"]


def test_save_writes_map_saver_values(tmp_path: Path) -> None:
    data = np.array([[0, 100, -1], [-1, 0, 0]], dtype=np.int8)  # row 0 = bottom
    grid = OccupancyGrid(data, 0.1, (1.5, -2.0, 0.25))
    save_map(grid, tmp_path / "out.yaml")

    w, h, raster = reference_pgm(tmp_path / "out.pgm")
    assert (w, h) == (3, 2)
    # The image's top row is the grid's last row.
    np.testing.assert_array_equal(raster, [[205, 254, 254], [254, 0, 205]])
    meta = yaml.safe_load((tmp_path / "out.yaml").read_text())
    assert meta == {
        "image": "out.pgm",
        "resolution": 0.1,
        "origin": [1.5, -2.0, 0.25],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
    }


def test_save_rejects_values_a_trinary_map_cannot_hold(tmp_path: Path) -> None:
    grid = OccupancyGrid(np.array([[0, 50]], dtype=np.int8), 0.05)
    with pytest.raises(ValueError, match="trinary"):
        save_map(grid, tmp_path / "x.yaml")
    assert not (tmp_path / "x.yaml").exists()


# ----------------------------------------------------------------- world <-> cell


@pytest.mark.parametrize("name", MAP_NAMES)
def test_bottom_left_pixel_is_cell_zero(name: str) -> None:
    meta, expected = reference_trinary(name)
    grid = load_map(MAPS_DIR / f"{name}.yaml")
    ox, oy, _ = (float(v) for v in meta["origin"])
    res = float(meta["resolution"])

    # The bottom-left image pixel is grid cell (0, 0), centred at origin + res / 2.
    assert not np.array_equal(expected, expected[::-1])  # so the flip is visible
    np.testing.assert_array_equal(grid.data[0], expected[0])  # from the image's last row
    np.testing.assert_allclose(grid.cell_to_world([0, 0]), [ox + res / 2, oy + res / 2])
    np.testing.assert_array_equal(grid.world_to_cell([ox + res / 2, oy + res / 2]), [0, 0])
    # The top-right image pixel is the last cell.
    top_right = [grid.width - 1, grid.height - 1]
    np.testing.assert_allclose(
        grid.cell_to_world(top_right),
        [ox + (grid.width - 0.5) * res, oy + (grid.height - 0.5) * res],
    )


def test_known_pixels_of_tb3_sandbox() -> None:
    """Image pixels (row, col) -> cell (col, 383 - row) -> world -10 + (cell + .5) * 0.05."""
    grid = load_map(MAPS_DIR / "tb3_sandbox.yaml")
    _, _, raster = reference_pgm(MAPS_DIR / "tb3_sandbox.pgm")
    # First black pixel in scan order is image (132, 178); above it is grey, and
    # image (133, 180) is white.
    assert raster[132, 178] == 0 and raster[131, 178] == 205 and raster[133, 180] == 254
    assert not (raster[:132] == 0).any()

    np.testing.assert_array_equal(grid.world_to_cell([-1.075, 2.575]), [178, 251])
    np.testing.assert_allclose(grid.cell_to_world([178, 251]), [-1.075, 2.575])
    assert grid.data[251, 178] == 100
    assert grid.data[252, 178] == -1
    assert grid.data[250, 180] == 0
    # Anywhere inside the cell maps to it; its edges belong to the next cell up / right.
    np.testing.assert_array_equal(
        grid.world_to_cell([[-1.0999, 2.5501], [-1.0501, 2.5999], [-1.0499, 2.6001]]),
        [[178, 251], [178, 251], [179, 252]],
    )


def test_world_to_cell_inverts_cell_to_world() -> None:
    rng = np.random.default_rng(7)
    for yaw in (0.0, 0.3, math.pi / 2, -2.5):
        grid = OccupancyGrid(np.zeros((40, 30), np.int8), 0.05, (1.25, -3.0, yaw))
        cells = np.stack([rng.integers(-5, 35, 500), rng.integers(-5, 45, 500)], axis=-1)
        jitter = rng.uniform(-0.49, 0.49, size=(500, 2)) * 0.05
        centres = grid.cell_to_world(cells)
        c, s = math.cos(yaw), math.sin(yaw)
        points = centres + jitter @ np.array([[c, s], [-s, c]])  # offsets in the map axes
        np.testing.assert_array_equal(grid.world_to_cell(points), cells)
        inside = grid.in_bounds(cells)
        expected = (cells[:, 0] >= 0) & (cells[:, 0] < 30) & (cells[:, 1] >= 0)
        np.testing.assert_array_equal(inside, expected & (cells[:, 1] < 40))


def test_rotated_origin_turns_the_grid() -> None:
    res = 0.5
    grid = OccupancyGrid(np.zeros((2, 3), np.int8), res, (10.0, 20.0, math.pi / 2))
    # The grid's x axis points along the map's +y, its y axis along the map's -x.
    np.testing.assert_allclose(grid.cell_to_world([0, 0]), [10.0 - 0.25, 20.0 + 0.25])
    np.testing.assert_allclose(grid.cell_to_world([2, 0]), [10.0 - 0.25, 20.0 + 1.25])
    np.testing.assert_allclose(grid.cell_to_world([0, 1]), [10.0 - 0.75, 20.0 + 0.25])
    np.testing.assert_array_equal(grid.world_to_cell([9.9, 21.1]), [2, 0])
    np.testing.assert_array_equal(grid.world_to_cell([10.1, 20.1]), [0, -1])


def test_conversions_keep_leading_shape() -> None:
    grid = OccupancyGrid(np.zeros((4, 4), np.int8), 1.0)
    cells = np.zeros((2, 3, 2), dtype=int)
    assert grid.cell_to_world(cells).shape == (2, 3, 2)
    assert grid.world_to_cell(cells).shape == (2, 3, 2)
    assert grid.in_bounds(cells).shape == (2, 3)
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        grid.world_to_cell([1.0, 2.0, 3.0])


# ----------------------------------------------------------------- PGM parsing


def test_p2_with_comments_everywhere_matches_p5(tmp_path: Path) -> None:
    pixels = np.array([[0, 128, 255], [254, 205, 1]], dtype=np.uint8)
    ascii_pgm = (
        b"P2 # plain pgm\n"
        b"#full line comment\n"
        b"3#comment right after the width\n"
        b"  2\n"
        b"# before maxval\n"
        b"255\n"
        b"0 128 255 # in the raster\n"
        b"254\t205\r\n1\n"
    )
    got, maxval = parse_pgm(ascii_pgm)
    assert maxval == 255 and got.dtype == np.uint8
    np.testing.assert_array_equal(got, pixels)

    a = load_map(write_map(tmp_path, ascii_pgm))
    (tmp_path / "m.pgm").write_bytes(p5(pixels))
    b = load_map(tmp_path / "m.yaml")
    np.testing.assert_array_equal(a.data, b.data)
    np.testing.assert_array_equal(b.data, [[0, -1, 100], [100, -1, 0]])


def test_p5_comment_between_tokens_and_after_maxval() -> None:
    raster = bytes([0, 10, 20, 30, 40, 50])
    blob = b"P5\n#a\n3#b\n#c\n2 #d\n255#e ends the header with its newline\n" + raster
    got, maxval = parse_pgm(blob)
    assert maxval == 255
    np.testing.assert_array_equal(got, [[0, 10, 20], [30, 40, 50]])
    # A raster byte that looks like whitespace right after the single separator is data.
    got, _ = parse_pgm(b"P5 2 1 255\n\n\x07")
    np.testing.assert_array_equal(got, [[10, 7]])


def test_sixteen_bit_and_small_maxval(tmp_path: Path) -> None:
    # 16-bit, big-endian: 0x0102 must read as 258, not 513.
    got, maxval = parse_pgm(b"P5 2 1 65535\n\x01\x02\xff\xfe")
    assert maxval == 65535 and got.dtype == np.uint16
    np.testing.assert_array_equal(got, [[258, 65534]])
    path = tmp_path / "w.pgm"
    write_pgm(path, np.array([[1, 60000]], dtype=np.uint16))
    assert path.read_bytes().endswith(b"\x00\x01\xea\x60")
    np.testing.assert_array_equal(read_pgm(path)[0], [[1, 60000]])

    # Samples are scaled by 255 / maxval: with maxval 15, 15 is white (free), 0 black,
    # 11 -> 187 -> occ 0.267 (unknown), 14 -> 238 -> occ 0.067 (free).
    four_bit = np.array([[15, 0, 11, 14]])
    grid = load_map(write_map(tmp_path, p5(four_bit, maxval=15)))
    np.testing.assert_array_equal(grid.data, [[0, 100, -1, 0]])
    grid16 = load_map(write_map(tmp_path, p5(four_bit * 4369, maxval=65535)))
    np.testing.assert_array_equal(grid16.data, grid.data)


# ----------------------------------------------------------------- modes


def test_scale_mode_truncates_like_map_server(tmp_path: Path) -> None:
    # occ = (255 - p) / 255; value = trunc(99 * (occ - 0.25) / 0.5) between thresholds.
    #   p = 127: occ 0.50196 -> 49.89 -> 49 (rounding would give 50)
    #   p = 191: occ 0.25098 -> 0.19 -> 0;  p = 64: occ 0.74902 -> 98.8 -> 98
    pixels = np.array([[255, 0, 127, 191, 64]])
    path = write_map(tmp_path, p5(pixels), mode="scale", occupied_thresh=0.75, free_thresh=0.25)
    grid = load_map(path)
    assert grid.mode == "scale"
    np.testing.assert_array_equal(grid.data, [[0, 100, 49, 0, 98]])
    assert grid.counts() == {"free": 2, "occupied": 1, "unknown": 0, "other": 2}


def test_negate_swaps_black_and_white(tmp_path: Path) -> None:
    pixels = np.array([[0, 255, 205]])
    normal = load_map(write_map(tmp_path, p5(pixels)))
    negated = load_map(write_map(tmp_path, p5(pixels), negate=1))
    np.testing.assert_array_equal(normal.data, [[100, 0, -1]])
    # negate: occ = p / 255, so 205 -> 0.80 is occupied.
    np.testing.assert_array_equal(negated.data, [[0, 100, 100]])


def test_raw_mode_keeps_bytes(tmp_path: Path) -> None:
    pixels = np.array([[0, 100, 101, 200, 255]])
    grid = load_map(write_map(tmp_path, p5(pixels), mode="raw"))
    np.testing.assert_array_equal(grid.data.view(np.uint8), pixels)
    np.testing.assert_array_equal(grid.data, [[0, 100, 101, -56, -1]])
    negated = load_map(write_map(tmp_path, p5(pixels), mode="raw", negate=1))
    np.testing.assert_array_equal(negated.data.view(np.uint8), 255 - pixels)


def test_alpha_channel_rules(tmp_path: Path) -> None:
    """Scale: alpha 0 between the thresholds is unknown; trinary averages alpha in."""
    bgra = np.array(
        [[[128, 128, 128, 0], [128, 128, 128, 255], [0, 0, 0, 0], [254, 254, 254, 0]]],
        dtype=np.uint8,
    )
    ok, buf = cv2.imencode(".png", bgra)
    assert ok
    scale = load_map(write_map(tmp_path, buf.tobytes(), image_file="m.png", mode="scale"))
    # 128: occ 0.498 -> ratio 0.6657 -> 65; alpha 0 only matters between the thresholds.
    np.testing.assert_array_equal(scale.data, [[-1, 65, 100, 0]])
    trinary = load_map(write_map(tmp_path, buf.tobytes(), image_file="m.png"))
    # (254 * 3 + 0) / 4 = 190.5 -> occ 0.253: no longer free once alpha is averaged in.
    np.testing.assert_array_equal(trinary.data, [[-1, -1, 100, -1]])


def test_pixels_to_occupancy_colour_mean() -> None:
    bgr = np.array([[[255, 255, 0], [0, 0, 255]]], dtype=np.uint8)  # means 170 and 85
    np.testing.assert_array_equal(pixels_to_occupancy(bgr), [[-1, 100]])
    np.testing.assert_array_equal(pixels_to_occupancy(bgr, mode="raw").view(np.uint8), [[170, 85]])


# ----------------------------------------------------------------- round trips


def test_scale_grid_with_every_value_round_trips(tmp_path: Path) -> None:
    data = np.arange(-1, 101, dtype=np.int8).reshape(6, 17)
    grid = OccupancyGrid(data, 0.025, (-3.0, 4.5, 0.1), mode="scale")
    out = save_map(grid, tmp_path / "scale.yaml")
    assert (tmp_path / "scale.png").exists()
    again = load_map(out)
    assert again.mode == "scale"
    np.testing.assert_array_equal(again.data, data)
    assert again.counts() == {"free": 1, "occupied": 1, "unknown": 1, "other": 99}


def test_scale_grid_without_unknown_can_be_pgm(tmp_path: Path) -> None:
    data = np.arange(0, 101, dtype=np.int8).reshape(1, 101)
    grid = OccupancyGrid(data, 0.05, mode="scale")
    np.testing.assert_array_equal(load_map(save_map(grid, tmp_path / "s.yaml", "s.pgm")).data, data)
    with_unknown = OccupancyGrid(np.array([[-1, 5]], np.int8), 0.05, mode="scale")
    with pytest.raises(ValueError, match="alpha"):
        save_map(with_unknown, tmp_path / "u.yaml", "u.pgm")


def test_negated_map_round_trips(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    pixels = rng.choice(np.array([0, 100, 205, 254, 255]), size=(20, 30))
    src = tmp_path / "src"
    src.mkdir()
    grid = load_map(write_map(src, p5(pixels), negate=1))
    assert grid.counts()["free"] and grid.counts()["occupied"] and grid.counts()["unknown"]
    again = load_map(save_map(grid, tmp_path / "copy.yaml"))
    np.testing.assert_array_equal(again.data, grid.data)
    assert read_map_yaml(tmp_path / "copy.yaml").negate is False


def test_raw_grid_round_trips(tmp_path: Path) -> None:
    data = np.arange(256, dtype=np.uint8).reshape(16, 16).view(np.int8)
    grid = OccupancyGrid(data, 0.05, mode="raw")
    np.testing.assert_array_equal(load_map(save_map(grid, tmp_path / "r.yaml")).data, data)


grid_values = {
    "trinary": st.sampled_from([-1, 0, 100]),
    "scale": st.integers(-1, 100),
    "raw": st.integers(-128, 127),
}


@st.composite
def grids(draw: st.DrawFn) -> OccupancyGrid:
    mode = draw(st.sampled_from(sorted(grid_values)))
    shape = draw(st.tuples(st.integers(1, 12), st.integers(1, 12)))
    data = draw(hnp.arrays(np.int8, shape, elements=grid_values[mode]))
    finite = {"allow_nan": False, "allow_infinity": False}
    resolution = draw(st.floats(MIN_RESOLUTION, MAX_RESOLUTION, **finite))
    origin = draw(st.tuples(*[st.floats(-1e6, 1e6, **finite)] * 2, st.floats(-4, 4, **finite)))
    return OccupancyGrid(data, resolution, origin, mode=mode)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid=grids(), as_png=st.booleans())
def test_random_grids_round_trip(grid: OccupancyGrid, as_png: bool) -> None:
    with tempfile.TemporaryDirectory() as folder:
        name = "g.png" if (as_png or grid.mode == "scale") else "g.pgm"
        again = load_map(save_map(grid, Path(folder) / "g.yaml", name))
    np.testing.assert_array_equal(again.data, grid.data)
    assert again.resolution == grid.resolution
    assert again.origin == grid.origin
    assert again.mode == grid.mode


# ----------------------------------------------------------------- broken files


GOOD_IMAGE = p5(np.array([[0, 255], [205, 254]]))

YAML_CASES = {
    "missing image": ({"image": None}, "missing required key 'image'"),
    "missing resolution": ({"resolution": None}, "missing required key 'resolution'"),
    "zero resolution": ({"resolution": 0},
                        "key 'resolution' (line 2): must be 0.0001..100 m per cell, got 0"),
    "negative resolution": ({"resolution": -0.05}, "must be 0.0001..100 m per cell, got -0.05"),
    "tiny resolution": ({"resolution": 1e-300}, "must be 0.0001..100 m per cell, got 1e-300"),
    "text resolution": ({"resolution": "fine"}, "key 'resolution' (line 2): must be a number"),
    "origin of 2": ({"origin": [1.0, 2.0]}, "key 'origin' (line 3): must be a list of 3 numbers"),
    "origin text": ({"origin": [1.0, "a", 0]}, "must be a list of 3 numbers [x, y, yaw]"),
    "origin scalar": ({"origin": 5}, "key 'origin' (line 3): must be a list of 3 numbers"),
    "missing origin": ({"origin": None}, "missing required key 'origin'"),
    "occupied above 1": ({"occupied_thresh": 1.5}, "key 'occupied_thresh' (line 5): must be in"),
    "free below 0": ({"free_thresh": -0.1}, "key 'free_thresh' (line 6): must be in [0, 1]"),
    "thresholds swapped": (
        {"occupied_thresh": 0.2, "free_thresh": 0.6},
        "free_thresh 0.6 >= occupied_thresh 0.2",
    ),
    "thresholds equal": ({"occupied_thresh": 0.5, "free_thresh": 0.5}, "must be below"),
    "missing threshold": ({"free_thresh": None}, "missing required key 'free_thresh'"),
    "unknown mode": ({"mode": "ternary"}, "key 'mode' (line 7): unknown mode 'ternary'"),
    "negate 2": ({"negate": 2}, "key 'negate' (line 4): must be 0 or 1, got 2"),
    "image missing": ({"image": "gone.pgm"}, "image file not found: "),
}


@pytest.mark.parametrize("case", sorted(YAML_CASES))
def test_bad_yaml_is_named(case: str, tmp_path: Path) -> None:
    keys, message = YAML_CASES[case]
    path = write_map(tmp_path, GOOD_IMAGE, **keys)
    with pytest.raises(MapError) as err:
        load_map(path)
    text = str(err.value)
    assert text.startswith(f"{path}: "), text
    assert message in text, text
    if case == "image missing":
        assert str(tmp_path / "gone.pgm") in text


def test_every_yaml_problem_is_listed(tmp_path: Path) -> None:
    path = write_map(tmp_path, GOOD_IMAGE, resolution=-1, mode="x", image=None)
    with pytest.raises(MapError, match="3 problems") as err:
        read_map_yaml(path)
    for key in ("'image'", "'resolution'", "'mode'"):
        assert key in str(err.value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("image: m.pgm\nresolution: [0.05\norigin: [0, 0, 0]\n", "line 3, column 7: YAML syntax"),
        ("image: m.pgm\n  resolution: 0.05\n", "line 2, column 13: YAML syntax error"),
        ("", "empty file"),
        ("- image: m.pgm\n", "top level must be a mapping, got list"),
        ("just text", "top level must be a mapping, got str"),
    ],
)
def test_broken_yaml_text(text: str, message: str, tmp_path: Path) -> None:
    path = write_map(tmp_path, GOOD_IMAGE, yaml_text=text)
    with pytest.raises(MapError) as err:
        read_map_yaml(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value)


def test_missing_yaml_file(tmp_path: Path) -> None:
    with pytest.raises(MapError, match="map file not found"):
        load_map(tmp_path / "none.yaml")
    with pytest.raises(MapError, match="is a directory"):
        load_map(tmp_path)


def test_yaml_variants_map_server_accepts(tmp_path: Path) -> None:
    text = (
        "image: m.pgm\nresolution: 5e-2\norigin: [-1, 2, 0]\nnegate: '0'\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    meta = read_map_yaml(write_map(tmp_path, GOOD_IMAGE, yaml_text=text))
    assert meta.resolution == 0.05 and meta.origin == (-1.0, 2.0, 0.0)
    assert meta.negate is False and meta.mode == "trinary"
    assert meta.image == tmp_path / "m.pgm"


def test_absolute_image_path(tmp_path: Path) -> None:
    (tmp_path / "img").mkdir()
    image = tmp_path / "img" / "a.pgm"
    image.write_bytes(GOOD_IMAGE)
    grid = load_map(write_map(tmp_path, image=str(image)))
    np.testing.assert_array_equal(grid.data, [[-1, 0], [100, 0]])


PGM_CASES = {
    "bad magic": (b"P6\n2 2\n255\n" + bytes(12), "bad magic b'P6'"),
    "not an image": (b"hello", "bad magic b'he'"),
    "empty": (b"", "bad magic b''"),
    "maxval zero": (b"P5\n2 2\n0\n" + bytes(4), "bad maxval 0: must be 1..65535"),
    "maxval too big": (b"P5\n2 2\n70000\n" + bytes(8), "bad maxval 70000"),
    "truncated": (b"P5\n4 3\n255\n" + bytes(7), "truncated pixel data: expected 12 bytes"),
    "truncated 16 bit": (b"P5\n2 2\n1000\n" + bytes(5), "expected 8 bytes (2 x 2 x 2), found 5"),
    "no data": (b"P5\n4 3\n255", "expected 12 bytes (4 x 3 x 1), found 0"),
    "header ends": (b"P5\n4 # width\n", "bad header: file ends before height"),
    "header text": (b"P5\nfour 3\n255\n", "expected width (a decimal number) at byte 3"),
    "glued magic": (b"P54 3\n255\n", "expected whitespace after the magic number at byte 2"),
    "negative": (b"P5\n-4 3\n255\n", "expected width (a decimal number)"),
    "zero width": (b"P5\n0 3\n255\n", "empty image (0 x 3 pixels)"),
    "huge width": (b"P5\n" + b"9" * 5000 + b" 3\n255\n", "width b'99999"),
    "junk after maxval": (b"P5\n1 1\n255x" + bytes(1), "expected whitespace after maxval"),
    "above maxval": (b"P5\n2 1\n100\n\x05\x65", "pixel value 101 at row 0, column 1 exceeds"),
    "plain truncated": (b"P2\n3 2\n255\n1 2 3\n4\n", "expected 6 samples (3 x 2), found 4"),
    "plain not a number": (b"P2\n2 1\n255\n1 x2\n", "sample 1 (row 0, column 1) is not a number"),
    "plain above maxval": (b"P2\n2 1\n255\n1 256\n", "pixel value 256 at row 0, column 1"),
    "plain huge sample": (b"P2\n1 1\n65535\n123456\n", "is not a number in 0..65535"),
}


@pytest.mark.parametrize("case", sorted(PGM_CASES))
def test_broken_pgm_is_named(case: str, tmp_path: Path) -> None:
    blob, message = PGM_CASES[case]
    path = write_map(tmp_path, blob)
    with pytest.raises(MapError) as err:
        load_map(path)
    text = str(err.value)
    assert text.startswith(f"{tmp_path / 'm.pgm'}: "), text
    assert message in text, text
    assert f"(image of map {path})" in text


def test_undecodable_png_is_named(tmp_path: Path) -> None:
    path = write_map(tmp_path, b"\x89PNG\r\n\x1a\n broken", image_file="m.png")
    with pytest.raises(MapError, match=re.escape(f"{tmp_path / 'm.png'}: cannot decode image")):
        load_map(path)


def test_map_error_is_input_error() -> None:
    with pytest.raises(InputError):
        parse_pgm(b"junk")


@settings(max_examples=300, deadline=None)
@given(blob=st.binary(max_size=200))
def test_garbage_bytes_raise_only_map_error(blob: bytes) -> None:
    try:
        pixels, maxval = parse_pgm(blob)
    except MapError:
        return
    assert blob[:2] in (b"P5", b"P2") and pixels.ndim == 2 and 1 <= maxval <= 65535


header_token = st.one_of(
    st.integers(0, 70000).map(lambda n: str(n).encode()),
    st.sampled_from([b"#c\n", b" ", b"\n", b"\r", b"\t", b"#", b"-1", b"x", b"99999999999"]),
)


@settings(max_examples=400, deadline=None)
@given(
    magic=st.sampled_from([b"P5", b"P2"]),
    header=st.lists(header_token, max_size=8).map(b" ".join),
    raster=st.binary(max_size=64),
)
def test_garbage_after_magic_raises_only_map_error(
    magic: bytes, header: bytes, raster: bytes
) -> None:
    try:
        pixels, maxval = parse_pgm(magic + b" " + header + raster)
    except MapError:
        return
    assert 1 <= maxval <= 65535
    assert pixels.ndim == 2 and pixels.size > 0 and int(pixels.max()) <= maxval


@settings(max_examples=200, deadline=None)
@given(text=st.text(max_size=120))
def test_garbage_yaml_raises_only_map_error(text: str) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "m.yaml"
        path.write_text(text, encoding="utf-8")
        try:
            read_map_yaml(path)
        except MapError as exc:
            assert str(path) in str(exc)


# ----------------------------------------------------------------- PNG


def test_png_round_trip_keeps_pixels_and_cells(tmp_path: Path) -> None:
    """write_png / read_png give the pixels back; the map means what its PGM means."""
    rng = np.random.default_rng(7)
    pixels = rng.choice(np.array([0, 205, 254, 100, 17], np.uint8), size=(37, 53))
    out = write_png(tmp_path / "m.png", pixels)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob("*.tmp*"))  # written through a temporary name
    np.testing.assert_array_equal(read_png(out), pixels)
    write_pgm(tmp_path / "m.pgm", pixels)
    for negate in (0, 1):
        from_png = load_map(write_map(tmp_path, None, image_file="m.png", negate=negate))
        from_pgm = load_map(write_map(tmp_path, None, image_file="m.pgm", negate=negate))
        np.testing.assert_array_equal(from_png.data, from_pgm.data)
        assert set(np.unique(from_png.data)) <= {-1, 0, 100}
    # the top row of the image is the map's last row, as for a PGM
    grid = load_map(write_map(tmp_path, None, image_file="m.png"))
    np.testing.assert_array_equal(grid.data[-1], pixels_to_occupancy(pixels[:1])[0])


def test_save_map_as_png_round_trips_a_trinary_grid(tmp_path: Path) -> None:
    data = np.full((20, 30), -1, np.int8)
    data[2:18, 3:27] = 0
    data[5, 4:20] = 100
    grid = OccupancyGrid(data, 0.05, (-1.5, 2.0, 0.0))
    out = save_map(grid, tmp_path / "t.yaml", "t.png")
    pixels = read_png(tmp_path / "t.png")  # 8-bit grey, map_saver's levels
    assert set(np.unique(pixels)) == {0, 205, 254}
    np.testing.assert_array_equal(load_map(out).data, data)
    save_map(grid, tmp_path / "t_pgm.yaml")
    np.testing.assert_array_equal(load_map(tmp_path / "t_pgm.yaml").data, data)
    assert (tmp_path / "t.png").stat().st_size < (tmp_path / "t_pgm.pgm").stat().st_size


def test_write_png_refuses_bad_pixels(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="2-D"):
        write_png(tmp_path / "a.png", np.zeros((3, 4, 3), np.uint8))
    with pytest.raises(ValueError, match=re.escape("0..255")):
        write_png(tmp_path / "a.png", np.full((3, 4), 300))
    with pytest.raises(MapError, match="cannot write"):
        write_png(tmp_path / "missing" / "a.png", np.zeros((3, 4), np.uint8))


@pytest.mark.parametrize(("blob", "message"), [
    (b"", "not a PNG file"),
    (b"P5 2 2 255\n....", "not a PNG file"),
    (b"\x89PNG\r\n\x1a\n broken", "corrupt PNG: no image header"),
])
def test_broken_png_is_named(tmp_path: Path, blob: bytes, message: str) -> None:
    path = tmp_path / "m.png"
    path.write_bytes(blob)
    with pytest.raises(MapError) as err:
        read_png(path)
    assert str(err.value).startswith(f"{path}: "), err.value
    assert message in str(err.value)


def test_truncated_and_damaged_png_are_named(tmp_path: Path) -> None:
    ok, buf = cv2.imencode(".png", np.tile(np.arange(64, dtype=np.uint8), (40, 1)))
    assert ok
    blob = buf.tobytes()
    damaged = bytearray(blob)
    damaged[45] ^= 0xFF  # inside the compressed pixels
    for name, data in (("cut.png", blob[: len(blob) // 2]), ("bad.png", bytes(damaged))):
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(MapError, match=re.escape(f"{path}: corrupt PNG")):
            read_png(path)
        # load_map names the image and the map it belongs to
        yaml_path = write_map(tmp_path, None, image_file=name)
        with pytest.raises(MapError, match=re.escape(f"{path}: cannot decode image")):
            load_map(yaml_path)


@pytest.mark.parametrize(("image", "kind"), [
    (np.zeros((4, 5, 3), np.uint8), "RGB"),
    (np.zeros((4, 5, 4), np.uint8), "RGBA"),
    (np.zeros((4, 5), np.uint16), "16 bit"),
])
def test_non_grayscale_png_is_refused_by_read_png(tmp_path: Path, image: np.ndarray,
                                                  kind: str) -> None:
    ok, buf = cv2.imencode(".png", image)
    assert ok
    path = tmp_path / "c.png"
    path.write_bytes(buf.tobytes())
    with pytest.raises(MapError, match=re.escape(f"{path}: not an 8-bit grayscale PNG")) as err:
        read_png(path)
    assert kind in str(err.value)
    # map_server reads such images (channels averaged): load_map still does
    load_map(write_map(tmp_path, None, image_file="c.png"))


def test_png_header_too_large_is_refused_before_decoding() -> None:
    blob = (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + (200_000).to_bytes(4, "big")
            + (200_000).to_bytes(4, "big") + b"\x08\x00\x00\x00\x00" + b"\x00" * 8)
    with pytest.raises(MapError, match="image too large"):
        parse_png(blob, "big.png")
