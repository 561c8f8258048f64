"""QR codes: the grammar, the geometry of mission.md, the uncertainty, the accuracy
over frames rendered by the camera twin, and ``navexec qr decode`` / ``qr make``."""

from __future__ import annotations

import json
import math
import re
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import navexec.executive.cli as cli
from navexec.executive.commands.qr_cmd import make_code_sheet, png_resolution, png_with_resolution
from navexec.hardware.camera.detector import QrDetector
from navexec.hardware.sim.camera_twin import CameraTwin
from navexec.hardware.sim.world import FloorCode
from navexec.missions import path as mission_path
from navexec.nav_stack.bounds import COORDINATE_LIMIT, HEADING_LIMIT
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D, angle_diff
from navexec.nav_stack.qr import (
    FORMAT_WORDS,
    REASON_EMPTY,
    REASON_FIELD_COUNT,
    REASON_NOT_A_NUMBER,
    REASON_NOT_FINITE,
    REASON_NOT_TEXT,
    REASON_OUT_OF_RANGE,
    REASON_UNKNOWN_FRAME,
    REASON_UNKNOWN_KIND,
    CameraModel,
    QrGeometryError,
    QrGoal,
    QrInitialPose,
    QrTextError,
    check_corners,
    code_pose_covariance,
    code_pose_in_base_link,
    measure_code,
    parse_qr_text,
    qr_modules,
    read_code,
    robot_pose_covariance,
    robot_pose_from_code,
    symbol_is_mirrored,
    try_parse_qr_text,
)

CAM = CameraModel()
S = CAM.meters_per_pixel
DATA = Path(__file__).parent / "data" / "qr"


@pytest.fixture(autouse=True)
def only_qr_command(monkeypatch: pytest.MonkeyPatch) -> None:
    """Build the CLI with the qr command alone."""
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.qr_cmd",))


def square(u: float, v: float, side: float, theta: float = 0.0) -> np.ndarray:
    """Corners (detector order) of a code centred at pixel (u, v), ``side`` px, whose
    own up is turned ``theta`` CCW (seen from above) from image up; written out from
    the screen directions, not through CameraModel."""
    h = side / 2
    up = np.array([-math.sin(theta), -math.cos(theta)])  # screen (du, dv) of the code's +x
    left = np.array([-math.cos(theta), math.sin(theta)])  # screen direction of its +y
    c = np.array([u, v])
    return np.array([c + h * (up + left), c + h * (up - left), c - h * (up + left),
                     c - h * (up - left)])  # fmt: skip


# --------------------------------------------------------------------------- grammar


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("goal 1 0 0 base_link", QrGoal(1.0, 0.0, 0.0, "base_link")),
        ("goal -2.5 3 1.5708 odom", QrGoal(-2.5, 3.0, 1.5708, "odom")),
        ("goal 0 0 -3.1 map", QrGoal(0.0, 0.0, -3.1, "map")),
        ("initial_pos 1 0 0.5", QrInitialPose(1.0, 0.0, 0.5)),
        ("  initial_pos\t+.5  2.  1e-3 \n", QrInitialPose(0.5, 2.0, 0.001)),
        ("initial_pos -0 1E2 -7.25e-1", QrInitialPose(0.0, 100.0, -0.725)),
    ],
)
def test_valid_texts_parse(text: str, expected: object) -> None:
    value = parse_qr_text(text)
    assert value == expected
    assert try_parse_qr_text(text) == (expected, None)


@pytest.mark.parametrize(
    ("text", "reason", "fragment"),
    [
        ("", REASON_EMPTY, "empty"),
        ("  \t\n", REASON_EMPTY, "empty"),
        ("goto 1 0 0 map", REASON_UNKNOWN_KIND, "unknown kind 'goto'"),
        ("Goal 1 0 0 map", REASON_UNKNOWN_KIND, "did you mean 'goal'"),
        ("INITIAL_POS 1 0 0", REASON_UNKNOWN_KIND, "did you mean 'initial_pos'"),
        ("goal 1 0 0", REASON_FIELD_COUNT, "goal takes 4 (X Y TH FRAME), got 3"),
        ("goal 1 0 0 map extra", REASON_FIELD_COUNT, "goal takes 4 (X Y TH FRAME), got 5"),
        ("goal", REASON_FIELD_COUNT, "got 0"),
        ("initial_pos 1 0", REASON_FIELD_COUNT, "initial_pos takes 3 (X Y TH), got 2"),
        ("initial_pos 1 0 0 map", REASON_FIELD_COUNT, "got 4"),
        ("initial_pos nan 0 0", REASON_NOT_FINITE, "X is 'nan'"),
        ("initial_pos 0 NaN 0", REASON_NOT_FINITE, "Y is 'NaN'"),
        ("initial_pos 0 0 inf", REASON_NOT_FINITE, "TH is 'inf'"),
        ("goal -inf 0 0 map", REASON_NOT_FINITE, "X is '-inf'"),
        ("goal 0 Infinity 0 map", REASON_NOT_FINITE, "Y is 'Infinity'"),
        ("initial_pos 1e400 0 0", REASON_NOT_FINITE, "overflows"),
        ("initial_pos 0 -1e309 0", REASON_NOT_FINITE, "overflows"),
        ("initial_pos 0x10 0 0", REASON_NOT_A_NUMBER, "hexadecimal"),
        ("initial_pos 1,5 0 0", REASON_NOT_A_NUMBER, "decimal point"),
        ("initial_pos 1_0 0 0", REASON_NOT_A_NUMBER, "X is '1_0'"),
        ("initial_pos 0 abc 0", REASON_NOT_A_NUMBER, "Y is 'abc'"),
        ("initial_pos 0 0 \u0661", REASON_NOT_A_NUMBER, "TH is"),  # an Arabic-Indic one
        ("initial_pos 1e 0 0", REASON_NOT_A_NUMBER, "X is '1e'"),
        ("initial_pos 1.2.3 0 0", REASON_NOT_A_NUMBER, "not a number"),
        ("initial_pos --1 0 0", REASON_NOT_A_NUMBER, "not a number"),
        ("goal 1 0 0 world", REASON_UNKNOWN_FRAME, "unknown frame 'world'"),
        ("goal 1 0 0 MAP", REASON_UNKNOWN_FRAME, "did you mean 'map'"),
        ("goal 1 0 0 /map", REASON_UNKNOWN_FRAME, "base_link, odom, map"),
    ],
)
def test_malformed_texts_are_rejected_with_their_reason(
    text: str, reason: str, fragment: str
) -> None:
    with pytest.raises(QrTextError) as info:
        parse_qr_text(text)
    assert info.value.reason == reason
    assert fragment in info.value.detail
    assert isinstance(info.value, InputError)  # so the CLI turns it into exit 2
    value, why = try_parse_qr_text(text)
    assert value is None and why == info.value.detail


def test_non_text_is_rejected() -> None:
    with pytest.raises(QrTextError) as info:
        parse_qr_text(b"goal 1 0 0 map")  # type: ignore[arg-type]
    assert info.value.reason == REASON_NOT_TEXT


finite = st.floats(-COORDINATE_LIMIT, COORDINATE_LIMIT)
heading = st.floats(-HEADING_LIMIT, HEADING_LIMIT)


@given(x=finite, y=finite, th=heading, frame=st.sampled_from(["base_link", "odom", "map"]))
def test_canonical_texts_round_trip(x: float, y: float, th: float, frame: str) -> None:
    goal = QrGoal(x, y, th, frame)
    assert parse_qr_text(goal.to_text()) == goal
    init = QrInitialPose(x, y, th)
    assert parse_qr_text(init.to_text()) == init


@settings(max_examples=300)
@given(st.text())
def test_any_text_parses_or_is_rejected_with_a_reason(text: str) -> None:
    value, why = try_parse_qr_text(text)
    assert (value is None) != (why is None)
    if value is not None:
        assert all(math.isfinite(v) for v in (value.x, value.y, value.theta))
        assert abs(value.x) <= COORDINATE_LIMIT and abs(value.y) <= COORDINATE_LIMIT
        assert abs(value.theta) <= HEADING_LIMIT


@pytest.mark.parametrize(("text", "field"), [
    ("goal 1e308 0 0 map", "goal x is 1e+308 m"),
    ("goal 0 -1e308 0 base_link", "goal y is -1e+308 m"),
    ("initial_pos 1e308 1e308 0", "initial_pos x is 1e+308 m"),
    ("goal 10000.5 0 0 odom", "goal x is 10000.5 m"),
    ("goal 1 2 1e300 map", "goal heading is 1e+300 rad"),
])
def test_out_of_range_numbers_are_rejected_naming_the_field(text: str, field: str) -> None:
    with pytest.raises(QrTextError) as info:
        parse_qr_text(text)
    assert info.value.reason == REASON_OUT_OF_RANGE
    assert field in info.value.detail and "allowed range" in info.value.detail


def test_a_heading_in_degrees_gets_a_hint() -> None:
    value, why = try_parse_qr_text("goal 1 2 90 map")
    assert value is None and "90 degrees is 1.5708 rad" in why


# --------------------------------------------------------------------------- geometry


def test_camera_model_from_the_reference_profile() -> None:
    cam = CameraModel.from_profile(load_profile(mission_path("robots", "reference.yaml")))
    assert cam == CameraModel(640, 480, 0.0008125, 320.0, 258.0)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"width": 0}, "width must be a positive integer"),
        ({"height": 480.0}, "height must be a positive integer"),
        ({"meters_per_pixel": -1.0}, "meters_per_pixel"),
        ({"axis_u": float("nan")}, "axis_u must be a finite number"),
    ],
)
def test_camera_model_rejects_bad_values(kwargs: dict, fragment: str) -> None:
    with pytest.raises(InputError, match=fragment):
        CameraModel(**kwargs)


def test_pixel_formula_of_mission_md() -> None:
    # x = (258 - v)·s, y = (320 - u)·s
    np.testing.assert_allclose(CAM.pixel_to_base([0.0, 0.0]), [258 * S, 320 * S])
    np.testing.assert_allclose(CAM.pixel_to_base([640.0, 480.0]), [-222 * S, -320 * S])
    np.testing.assert_allclose(CAM.pixel_to_base([320.0, 258.0]), [0.0, 0.0])


@given(st.lists(st.floats(-2000, 2000), min_size=2, max_size=2))
def test_pixel_and_base_maps_are_inverse(uv: list[float]) -> None:
    np.testing.assert_allclose(CAM.base_to_pixel(CAM.pixel_to_base(uv)), uv, atol=1e-9)


def test_code_at_the_axis_facing_image_up_is_the_origin() -> None:
    pose = code_pose_in_base_link(square(320, 258, 74), CAM)
    assert pose.as_array() == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)


def test_code_left_in_the_image_is_plus_y_and_up_is_plus_x() -> None:
    left = code_pose_in_base_link(square(220, 258, 74), CAM)
    assert left.as_array() == pytest.approx([0.0, 100 * S, 0.0], abs=1e-12)
    up = code_pose_in_base_link(square(320, 158, 74), CAM)
    assert up.as_array() == pytest.approx([100 * S, 0.0, 0.0], abs=1e-12)


def test_code_facing_image_left_has_heading_plus_half_pi() -> None:
    # Written out by hand: its top edge is on the screen's left, its top-left corner at
    # the bottom-left of the screen, and the order is still clockwise on screen.
    h = 37.0
    corners = [(320 - h, 258 + h), (320 - h, 258 - h), (320 + h, 258 - h), (320 + h, 258 + h)]
    assert code_pose_in_base_link(corners, CAM).theta == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(corners, square(320, 258, 2 * h, math.pi / 2), atol=1e-9)


@pytest.mark.parametrize("theta", [-3.0, -2.0, -0.7, 0.1, 1.0, 2.5, 3.1])
def test_rotated_codes_give_their_heading(theta: float) -> None:
    pose = code_pose_in_base_link(square(300, 200, 80, theta), CAM)
    assert pose.x == pytest.approx(58 * S) and pose.y == pytest.approx(20 * S)
    assert angle_diff(pose.theta, theta) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("code_in_map", "code_in_base"),
    [
        (Pose2D(1.0, 0.0, 0.5), Pose2D(0.0, 0.0, 0.0)),
        (Pose2D(2.0, -1.0, 0.0), Pose2D(0.05, 0.02, 0.0)),
        (Pose2D(-3.0, 4.0, 2.0), Pose2D(0.03, -0.04, 0.7)),
        (Pose2D(0.5, 0.5, -2.8), Pose2D(-0.06, 0.01, -1.2)),
    ],
)
def test_robot_pose_from_code_matches_the_closed_form(
    code_in_map: Pose2D, code_in_base: Pose2D
) -> None:
    robot = robot_pose_from_code(code_in_map, code_in_base)
    th = code_in_map.theta - code_in_base.theta
    c, s = math.cos(th), math.sin(th)
    x = code_in_map.x - (c * code_in_base.x - s * code_in_base.y)
    y = code_in_map.y - (s * code_in_base.x + c * code_in_base.y)
    assert robot.x == pytest.approx(x) and robot.y == pytest.approx(y)
    assert angle_diff(robot.theta, th) == pytest.approx(0.0, abs=1e-12)
    # and the robot, seen from map, sees the code where it is
    back = robot.compose(code_in_base)
    assert back.x == pytest.approx(code_in_map.x) and back.y == pytest.approx(code_in_map.y)


def test_the_first_robots_unrotated_offset_is_wrong_when_not_facing_map_x() -> None:
    code_in_base = Pose2D(0.05, 0.02, 0.0)
    for heading, should_match in ((0.0, True), (1.0, False)):
        code_in_map = Pose2D(2.0, 1.0, heading)
        robot = robot_pose_from_code(code_in_map, code_in_base)
        naive = (code_in_map.x - code_in_base.x, code_in_map.y - code_in_base.y)
        same = math.isclose(robot.x, naive[0]) and math.isclose(robot.y, naive[1])
        assert same is should_match


# --------------------------------------------------------------------------- uncertainty


def test_square_code_covariance_has_the_closed_form() -> None:
    side, sigma = 74.0, 0.5
    cov = code_pose_covariance(square(310, 250, side, 0.4), CAM, sigma)
    assert np.sqrt(np.diag(cov)) == pytest.approx([S * sigma / 2, S * sigma / 2, sigma / side])
    assert cov[0, 2] == pytest.approx(0.0, abs=1e-15) and cov[1, 2] == pytest.approx(0.0, abs=1e-15)
    # bigger codes give better headings
    big = code_pose_covariance(square(310, 250, 2 * side, 0.4), CAM, sigma)
    assert big[2, 2] == pytest.approx(cov[2, 2] / 4)


def test_code_covariance_matches_monte_carlo() -> None:
    rng = np.random.default_rng(7)
    corners, sigma = square(300, 240, 60, 1.1), 0.8
    samples = np.array([
        code_pose_in_base_link(corners + rng.normal(0, sigma, (4, 2)), CAM).as_array()
        for _ in range(4000)
    ])  # fmt: skip
    empirical = np.cov(samples.T)
    analytic = code_pose_covariance(corners, CAM, sigma)
    np.testing.assert_allclose(np.diag(empirical), np.diag(analytic), rtol=0.1)


def test_robot_covariance_uses_the_jacobian_of_the_composition() -> None:
    code_in_map, code_in_base = Pose2D(1.0, 2.0, 0.7), Pose2D(0.04, -0.03, -0.5)
    cov_b = np.diag([1e-6, 4e-6, 1e-4])
    cov_m = np.diag([1e-4, 2e-4, 1e-3])

    def f(m: np.ndarray, b: np.ndarray) -> np.ndarray:
        return robot_pose_from_code(Pose2D.from_array(m), Pose2D.from_array(b)).as_array()

    m0, b0, eps = code_in_map.as_array(), code_in_base.as_array(), 1e-7
    steps = eps * np.eye(3)
    Jb = np.column_stack([(f(m0, b0 + d) - f(m0, b0 - d)) / (2 * eps) for d in steps])
    Jm = np.column_stack([(f(m0 + d, b0) - f(m0 - d, b0)) / (2 * eps) for d in steps])
    expected = Jb @ cov_b @ Jb.T + Jm @ cov_m @ Jm.T
    got = robot_pose_covariance(code_in_map, code_in_base, cov_b, cov_m)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-14)


# --------------------------------------------------------------------------- plausibility


@pytest.mark.parametrize(
    ("corners", "fragment"),
    [
        (square(320, 258, 74)[[0, 2, 1, 3]], "self-intersecting"),
        (square(320, 258, 74)[::-1], "mirrored"),
        (np.array([[280, 240], [360, 240], [360, 280], [280, 280]]), "not square"),
        (np.array([[280, 240], [360, 240], [400, 320], [320, 320]]), "not square"),
        (square(320, 258, 12), "too small"),
        (square(20, 258, 74), "outside the image"),
        (np.full((4, 2), np.nan), "NaN"),
        (np.zeros((3, 2)), "4 (u, v) pixel pairs"),
        (np.array([[280, 240], [360, 240], [320, 250], [280, 320]]), "not convex"),
    ],
)
def test_implausible_corners_are_rejected(corners: np.ndarray, fragment: str) -> None:
    why = check_corners(corners, CAM)
    assert why is not None and fragment in why
    with pytest.raises(QrGeometryError, match=re.escape(fragment)):
        measure_code(corners, CAM)


def test_plausible_corners_pass_and_size_is_checked() -> None:
    corners = square(300, 250, 74, 0.9)
    assert check_corners(corners, CAM) is None
    assert check_corners(corners, CAM, expected_side=74 * S) is None
    assert "wrong size" in check_corners(corners, CAM, expected_side=0.1)
    m = measure_code(corners, CAM)
    assert m.side == pytest.approx(74 * S)


# --------------------------------------------------------------------------- mirrored


def test_format_words_are_the_standard_bch_code() -> None:
    assert len(set(FORMAT_WORDS.tolist())) == 32
    # error correction L with mask 0, from the QR specification's table
    assert 0b111011111000100 in FORMAT_WORDS
    dist = [bin(int(a) ^ int(b)).count("1") for i, a in enumerate(FORMAT_WORDS)
            for b in FORMAT_WORDS[i + 1 :]]  # fmt: skip
    assert min(dist) == 7  # BCH(15, 5) corrects 3 bit errors


@pytest.mark.parametrize("text", ["goal 1 0 0 base_link", "initial_pos 1 0 0.5", "x" * 90])
@pytest.mark.parametrize("ecc", ["L", "M", "Q", "H"])
def test_symbol_orientation_from_format_information(text: str, ecc: str) -> None:
    modules = qr_modules(text, ecc)
    assert symbol_is_mirrored(modules) is False
    assert symbol_is_mirrored(modules.T) is True
    # a code mirrored left-right, turned the way the detector orients it (its
    # right-angle finder top-left), is the transpose
    assert symbol_is_mirrored(np.rot90(np.fliplr(modules))) is True


def test_non_symbols_have_no_orientation() -> None:
    assert symbol_is_mirrored(np.zeros((22, 22), np.uint8)) is None
    assert symbol_is_mirrored(np.zeros((25, 20), np.uint8)) is None


# --------------------------------------------------------------------------- readings


def test_goal_code_needs_only_its_text() -> None:
    r = read_code("goal 1 0 0 base_link", square(320, 258, 74)[::-1], CAM)
    assert r.ok and r.kind == "goal" and r.code_in_base is None
    assert "mirrored" in r.pose_error
    assert r.to_dict()["goal"] == [1.0, 0.0, 0.0, "base_link"]


@pytest.mark.parametrize(
    ("kwargs", "fragment", "flag"),
    [
        ({"mirrored": True}, "mirrored", "mirrored"),
        ({"visible": 0.6}, "partly hidden: only 60 %", "partly_hidden"),
        ({"image_size": (924, 1428)}, "not a 640x480 camera frame", None),
    ],
)
def test_initial_pos_without_a_trustworthy_pose_is_an_error(
    kwargs: dict, fragment: str, flag: str | None
) -> None:
    r = read_code("initial_pos 1 2 0.3", square(320, 258, 74), CAM, **kwargs)
    assert not r.ok and r.robot_in_map is None
    assert fragment in r.error
    if flag:
        assert flag in r.flags


def test_malformed_text_reading_names_the_reason() -> None:
    r = read_code("initial_pos 1 2", square(320, 258, 74), CAM)
    assert not r.ok and r.kind is None
    assert "wrong number of fields" in r.error
    assert r.code_in_base is not None  # the code itself was still measured


def test_initial_pos_reading_gives_robot_pose_and_std() -> None:
    r = read_code("initial_pos 1 2 0.3", square(320, 258, 74), CAM, sigma_px=0.5)
    assert r.ok
    assert r.robot_in_map.as_array() == pytest.approx([1.0, 2.0, 0.3])
    d = r.to_dict()
    assert d["robot_in_map_std"][2] == pytest.approx(0.5 / 74, rel=1e-4)
    json.dumps(d)  # JSON-ready


# --------------------------------------------------------------------------- twin accuracy


def random_view(rng: np.random.Generator) -> tuple[str, Pose2D, Pose2D]:
    """An initial_pos code somewhere in map (its text to the mm and mrad, as people
    write them) and a robot pose that sees it fully in the free window."""
    x, y, th = rng.uniform(-8, 8), rng.uniform(-8, 8), rng.uniform(-math.pi, math.pi)
    text = f"initial_pos {x:.3f} {y:.3f} {th:.3f}"
    code_in_map = parse_qr_text(text).pose
    u, v = rng.uniform(225, 415), rng.uniform(185, 325)  # quiet zone inside the window
    code_in_base = Pose2D((258 - v) * S, (320 - u) * S, rng.uniform(-math.pi, math.pi))
    return text, code_in_map, code_in_map.compose(code_in_base.inverse())


def test_robot_pose_from_twin_frames_is_within_5mm_and_1_5deg() -> None:
    """The acceptance test: 50 seeded random poses, every one decoded and accurate."""
    rng = np.random.default_rng(2024)
    detector = QrDetector()
    worst_mm = worst_deg = 0.0
    for i in range(50):
        text, code_in_map, robot = random_view(rng)
        twin = CameraTwin([FloorCode(text, code_in_map, 0.060)], CAM, seed=i)
        found = detector.detect(twin.render(robot))
        assert len(found) == 1, f"pose {i}: {len(found)} codes decoded ({detector.stats})"
        reading = found[0].read(CAM)
        assert reading.ok, f"pose {i}: {reading.error}"
        est = reading.robot_in_map
        err = np.array([est.x - robot.x, est.y - robot.y, angle_diff(est.theta, robot.theta)])
        worst_mm = max(worst_mm, 1000 * math.hypot(err[0], err[1]))
        worst_deg = max(worst_deg, math.degrees(abs(err[2])))
        # the reported uncertainty is not over-confident
        std = np.sqrt(np.diag(reading.robot_in_map_cov))
        assert np.all(np.abs(err) <= 6 * std + 1e-5), f"pose {i}: error {err}, std {std}"
    assert worst_mm <= 5.0
    assert worst_deg <= 1.5


# --------------------------------------------------------------------------- CLI


def twin_frame(tmp_path: Path, texts_and_poses: list[tuple[str, Pose2D]], robot: Pose2D,
               name: str = "frame.png", mirror: bool = False) -> Path:  # fmt: skip
    codes = [FloorCode(t, p, 0.060) for t, p in texts_and_poses]
    img = CameraTwin(codes, CAM, seed=3, color=True).render(robot)
    if mirror:
        img = np.ascontiguousarray(img[:, ::-1])
    out = tmp_path / name
    cv2.imwrite(str(out), img)
    return out


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict]:
    rc = cli.main(["qr", "decode", *argv, "--json"])
    return rc, json.loads(capsys.readouterr().out)


def test_decode_initial_pos_frame(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code_in_map = Pose2D(1.5, -2.0, 0.8)
    robot = code_in_map.compose(Pose2D(0.03, -0.02, 2.0).inverse())
    frame = twin_frame(tmp_path, [("initial_pos 1.5 -2 0.8", code_in_map)], robot)
    rc, out = run_json(capsys, str(frame))
    assert rc == 0
    assert out["text"] == "initial_pos 1.5 -2 0.8" and out["kind"] == "initial_pos"
    assert out["error"] is None and out["goal"] is None and out["mirrored"] is False
    assert len(out["corners"]) == 4
    assert out["code_in_base_link"] == pytest.approx([0.03, -0.02, 2.0], abs=1e-3)
    x, y, th = out["robot_in_map"]
    assert math.hypot(x - robot.x, y - robot.y) < 0.005
    assert abs(angle_diff(th, robot.theta)) < math.radians(1.5)
    assert len(out["codes"]) == 1 and out["image"] == str(frame)


def test_decode_goal_frame(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frame = twin_frame(tmp_path, [("goal 2 1 -1.57 map", Pose2D(0.0, 0.0, 0.0))],
                       Pose2D(-0.01, 0.02, 0.3))  # fmt: skip
    rc, out = run_json(capsys, str(frame))
    assert rc == 0
    assert out["kind"] == "goal" and out["goal"] == [2.0, 1.0, -1.57, "map"]
    assert out["robot_in_map"] is None and out["code_in_base_link"] is not None


def test_decode_several_codes_lists_them_all(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    codes = [
        ("goal 1 2 0 bad_frame", Pose2D(0.05, 0.09, 0.3)),
        ("initial_pos 0.04 -0.08 -1", Pose2D(0.04, -0.08, -1.0)),
        ("goal 3 0 0 odom", Pose2D(-0.05, 0.0, 2.0)),
    ]
    rc, out = run_json(capsys, str(twin_frame(tmp_path, codes, Pose2D())))
    assert rc == 0
    assert sorted(c["text"] for c in out["codes"]) == sorted(t for t, _ in codes)
    bad = next(c for c in out["codes"] if c["text"].endswith("bad_frame"))
    assert "unknown frame" in bad["error"]
    assert out["error"] is None  # the first valid one is the top-level object


def test_decode_malformed_code_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frame = twin_frame(tmp_path, [("initial_pos 1 nan 0", Pose2D())], Pose2D())
    rc, out = run_json(capsys, str(frame))
    assert rc == 1
    assert out["text"] == "initial_pos 1 nan 0" and out["kind"] is None
    assert "NaN or infinite" in out["error"]


def test_decode_mirrored_frame_gives_no_robot_pose(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frame = twin_frame(tmp_path, [("initial_pos 0 0 0", Pose2D(0.01, 0.02, 0.5))], Pose2D(),
                       mirror=True)  # fmt: skip
    rc, out = run_json(capsys, str(frame))
    assert rc == 1
    assert out["mirrored"] is True and "mirrored" in out["flags"]
    assert out["robot_in_map"] is None and "mirrored" in out["error"]


@pytest.mark.parametrize("name", ["err_1106.png", "err_402.png"])
def test_decode_fixture_frames_without_codes(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, out = run_json(capsys, str(DATA / name))
    assert rc == 1
    assert out["codes"] == [] and "no QR code found" in out["error"]


def test_decode_text_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frame = twin_frame(tmp_path, [("initial_pos 1 0 0.5", Pose2D(1.0, 0.0, 0.5))],
                       Pose2D(1.0, 0.0, 0.5))  # fmt: skip
    assert cli.main(["qr", "decode", str(frame)]) == 0
    out = capsys.readouterr().out
    assert "'initial_pos 1 0 0.5'" in out and "[map]" in out and "status      ok" in out


def test_decode_uses_the_profiles_camera(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frame = twin_frame(tmp_path, [("goal 1 0 0 map", Pose2D(0.0, 0.0, 0.0))], Pose2D())
    profile = tmp_path / "robot.yaml"
    profile.write_text("camera:\n  robot_axis_pixel: [300, 238]\n")
    rc, out = run_json(capsys, str(frame), "--robot", str(profile))
    assert rc == 0
    # the axis moved 20 px left and 20 px up: the code is now behind and right of it
    assert out["code_in_base_link"][:2] == pytest.approx([-20 * S, -20 * S], abs=3e-4)
    profile.write_text("camera:\n  meters_per_pixel: -1\n")
    assert cli.main(["qr", "decode", str(frame), "--robot", str(profile)]) == 2
    assert "meters_per_pixel" in capsys.readouterr().err


def test_decode_with_expected_code_size(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frame = twin_frame(tmp_path, [("initial_pos 0 0 0", Pose2D())], Pose2D())
    rc, out = run_json(capsys, str(frame), "--code-size-mm", "60")
    assert rc == 0
    rc, out = run_json(capsys, str(frame), "--code-size-mm", "100")
    assert rc == 1 and "wrong size" in out["error"] and out["robot_in_map"] is None


def test_qr_without_subcommand_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["qr"]) == 2
    assert "decode" in capsys.readouterr().err


def test_decode_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["qr", "decode", str(tmp_path / "missing.png")]) == 2
    assert "no such image file" in capsys.readouterr().err
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    assert cli.main(["qr", "decode", str(junk)]) == 2
    assert "cannot read it as an image" in capsys.readouterr().err


def test_make_prints_at_the_requested_size(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "code.png"
    assert cli.main(["qr", "make", "initial_pos 1 0 0.5", str(out), "--size-mm", "60"]) == 0
    assert "wrote" in capsys.readouterr().out
    blob = out.read_bytes()
    ppm_x, ppm_y, unit = png_resolution(blob)
    assert unit == 1 and ppm_x == ppm_y
    img = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    found = QrDetector().detect(img)
    assert [d.text for d in found] == ["initial_pos 1 0 0.5"]
    c = found[0].corners
    side_mm = np.mean(np.hypot(*(np.roll(c, -1, axis=0) - c).T)) / ppm_x * 1000
    assert side_mm == pytest.approx(60.0, rel=0.01)
    # the code's up is the image's up, and the arrow is drawn above the code
    assert code_pose_in_base_link(c, CAM).theta == pytest.approx(0.0, abs=0.01)
    top = int(c[:, 1].min())
    assert (img[: top - 4 * int(ppm_x * 0.0024)] < 128).any()


def test_make_sheet_size_is_exact() -> None:
    sheet, ppm, info = make_code_sheet("goal 1 0 0 base_link", size_mm=45.0, dpi=600)
    assert info["size_mm"] == pytest.approx(45.0, abs=0.005)
    row, col, side = info["symbol_px"]
    symbol = sheet[row : row + side, col : col + side]
    assert (symbol[:7 * info["px_per_module"], :7 * info["px_per_module"]] < 128).any()
    assert side / ppm * 1000 == pytest.approx(45.0, abs=0.005)


def test_make_refuses_malformed_text_unless_forced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bad.png"
    assert cli.main(["qr", "make", "goal 1 0 0 world", str(out)]) == 2
    assert "unknown frame" in capsys.readouterr().err and not out.exists()
    assert cli.main(["qr", "make", "goal 1 0 0 world", str(out), "--force"]) == 0
    assert out.exists()


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--size-mm", "0"], "--size-mm"),
        (["--dpi", "nan"], "--dpi"),
    ],
)
def test_make_bad_options_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], fragment: str
) -> None:
    assert cli.main(["qr", "make", "goal 1 0 0 map", str(tmp_path / "a.png"), *args]) == 2
    assert fragment in capsys.readouterr().err


def test_make_needs_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["qr", "make", "goal 1 0 0 map", str(tmp_path / "a.jpg")]) == 2
    assert ".png" in capsys.readouterr().err


def test_phys_chunk_is_replaced_not_duplicated() -> None:
    _, enc = cv2.imencode(".png", np.zeros((4, 4), np.uint8))
    once = png_with_resolution(enc.tobytes(), 1000)
    twice = png_with_resolution(once, 2000)
    assert twice.count(b"pHYs") == 1 and png_resolution(twice) == (2000, 2000, 1)
    # chunk CRCs stay valid: OpenCV still reads it
    assert cv2.imdecode(np.frombuffer(twice, np.uint8), cv2.IMREAD_GRAYSCALE).shape == (4, 4)
    assert struct.unpack(">I", twice[8:12])[0] == 13  # IHDR still first
