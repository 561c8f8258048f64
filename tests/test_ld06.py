"""The LD06 packet format: CRC, decoding, encoding, the resynchronising parser, and
``navexec lidar decode``."""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import navexec.executive.cli as cli
from navexec.hardware.lidar.ld06 import (
    CRC_TABLE,
    MAX_SPAN_CDEG,
    PACKET_SIZE,
    TIMESTAMP_WRAP_MS,
    Ld06Parser,
    Packet,
    PacketError,
    crc8,
    decode_packet,
    encode_packet,
    encode_packets,
    encode_revolution,
    packet_angles_deg,
    packet_crcs,
    parse_bytes,
    wrap_timestamp_ms,
)

# The example packet of the LD06/LD19 development manual (its CRC byte is 0x50).
MANUAL = bytes.fromhex(
    "54 2C 68 08 AB 7E"  # header, 2152 deg/s, start 324.27 deg
    " E0 00 E4 DC 00 E2 D9 00 E5 D5 00 E3 D3 00 E4 D0 00 E9"  # 12 x (mm, intensity)
    " CD 00 E4 CA 00 E2 C7 00 E9 C5 00 E5 C2 00 E5 C0 00 E5"
    " BE 82 3A 1A 50"  # end 334.70 deg, 6714 ms, CRC
)
MANUAL_DISTANCES = [224, 220, 217, 213, 211, 208, 205, 202, 199, 197, 194, 192]
MANUAL_INTENSITIES = [228, 226, 229, 227, 228, 233, 228, 226, 233, 229, 229, 229]


@pytest.fixture(autouse=True)
def only_lidar_command(monkeypatch: pytest.MonkeyPatch) -> None:
    """The CLI with the lidar command alone, independent of the other modules."""
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.lidar_cmd",))


def gf2_crc(data: bytes, poly: int = 0x4D) -> int:
    """Reference CRC by polynomial long division: (M(x) * x^8) mod (x^8 + poly)."""
    value = int.from_bytes(data, "big") << 8
    divisor = (0x100 | poly) << (8 * len(data))
    for shift in range(8 * len(data), -1, -1):
        if value >> (shift + 8) & 1:
            value ^= divisor >> (8 * len(data) - shift)
    return value & 0xFF


def packet(
    start: float,
    end: float,
    dist: int | list[int] = 1000,
    ts: int = 0,
    speed: int = 3600,
    inten: int = 100,
) -> bytes:
    d = [dist] * 12 if isinstance(dist, int) else dist
    return encode_packet(speed, start, end, d, [inten] * 12, ts)


def with_crc(body: bytes) -> bytes:
    """46 bytes + their CRC: a packet with any field values, plausible or not."""
    return body[:46] + bytes((crc8(body[:46]),))


# --------------------------------------------------------------------------- CRC


def test_manual_example_crc_is_0x50() -> None:
    assert crc8(MANUAL[:46]) == 0x50 == MANUAL[46]
    assert gf2_crc(MANUAL[:46]) == 0x50
    assert packet_crcs(np.frombuffer(MANUAL, np.uint8)[None, :]).tolist() == [0x50]


def test_crc_table_spot_values_and_definition() -> None:
    # Values of the CrcTable printed with the LD06 protocol description.
    spots = {0: 0x00, 1: 0x4D, 2: 0x9A, 3: 0xD7, 4: 0x79, 8: 0xF2, 15: 0x5C, 16: 0xA9, 255: 0xA8}
    for index, value in spots.items():
        assert CRC_TABLE[index] == value
    assert [gf2_crc(bytes((b,))) for b in range(256)] == list(CRC_TABLE)


@settings(deadline=None)  # a property of the values; CI's load must not fail it
@given(st.lists(st.binary(min_size=46, max_size=46), min_size=1, max_size=20))
def test_vectorised_crc_equals_bytewise(rows: list[bytes]) -> None:
    arr = np.frombuffer(b"".join(rows), np.uint8).reshape(-1, 46)
    assert packet_crcs(arr).tolist() == [crc8(r) for r in rows] == [gf2_crc(r) for r in rows]


def test_every_single_bit_error_is_detected() -> None:
    for byte in range(2, PACKET_SIZE):
        for bit in range(8):
            bad = bytearray(MANUAL)
            bad[byte] ^= 1 << bit
            with pytest.raises(PacketError, match="CRC"):
                decode_packet(bytes(bad))
            assert Ld06Parser().feed(bytes(bad)) == []


# --------------------------------------------------------------------------- decode / encode


def test_manual_example_packet_decodes_to_documented_fields() -> None:
    p = decode_packet(MANUAL)
    assert p.speed_dps == 2152
    assert p.start_deg == pytest.approx(324.27)
    assert p.end_deg == pytest.approx(334.70)
    assert p.timestamp_ms == 6714
    assert p.distances_mm.tolist() == MANUAL_DISTANCES
    assert p.intensities.tolist() == MANUAL_INTENSITIES
    assert p.crc == 0x50
    step = (334.70 - 324.27) / 11
    assert p.angles_deg == pytest.approx(324.27 + step * np.arange(12))
    packets, stats = parse_bytes(MANUAL)
    assert packets == [p] and stats.packets == 1 and stats.bytes_skipped == 0


def test_manual_example_encodes_to_its_bytes() -> None:
    raw = encode_packet(2152, 324.27, 334.70, MANUAL_DISTANCES, MANUAL_INTENSITIES, 6714)
    assert raw == MANUAL


def test_decode_packet_names_the_problem() -> None:
    with pytest.raises(PacketError, match="47 bytes"):
        decode_packet(MANUAL[:40])
    with pytest.raises(PacketError, match="header"):
        decode_packet(b"\x55" + MANUAL[1:])


@settings(max_examples=200)
@given(
    speed=st.integers(0, 0xFFFF),
    start=st.integers(0, 35999),
    end=st.integers(0, 35999),
    ts=st.integers(0, 0xFFFF),
    dist=st.lists(st.integers(0, 0xFFFF), min_size=12, max_size=12),
    inten=st.lists(st.integers(0, 0xFF), min_size=12, max_size=12),
)
def test_encode_decode_round_trip(speed, start, end, ts, dist, inten) -> None:
    raw = encode_packet(speed, start / 100, end / 100, dist, inten, ts)
    assert len(raw) == PACKET_SIZE and raw[:2] == b"\x54\x2c"
    p = decode_packet(raw)
    assert (p.speed_dps, p.timestamp_ms) == (speed, ts)
    assert (round(p.start_deg * 100), round(p.end_deg * 100)) == (start, end)
    assert p.distances_mm.tolist() == dist and p.intensities.tolist() == inten
    again = encode_packet(
        p.speed_dps, p.start_deg, p.end_deg, p.distances_mm, p.intensities, p.timestamp_ms
    )
    assert again == raw


@settings(max_examples=50)
@given(
    n=st.integers(0, 6),
    speed=st.integers(0, 0xFFFF),
    seed=st.integers(0, 2**32 - 1),
)
def test_encode_packets_is_encode_packet_for_each(n, speed, seed) -> None:
    rng = np.random.default_rng(seed)
    start, end = rng.integers(0, 72000, n), rng.integers(0, 72000, n)  # beyond 360 too
    dist, inten = rng.integers(0, 0x10000, (n, 12)), rng.integers(0, 0x100, (n, 12))
    ts = rng.integers(0, 0x10000, n)
    one_by_one = b"".join(
        encode_packet(speed, start[k] / 100, end[k] / 100, dist[k], inten[k], int(ts[k]))
        for k in range(n)
    )
    assert encode_packets(speed, start, end, dist, inten, ts) == one_by_one
    with pytest.raises(ValueError, match="distances_mm"):
        encode_packets(speed, [0], [0], [[70000] * 12], [[0] * 12], [0])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"distances_mm": [1] * 11}, "12 distances"),
        ({"distances_mm": [70000] * 12}, "distances_mm"),
        ({"intensities": [256] * 12}, "intensities"),
        ({"timestamp_ms": 70000}, "timestamp_ms"),
        ({"speed_dps": -1}, "speed_dps"),
        ({"start_deg": float("nan")}, "start_deg"),
    ],
)
def test_encode_rejects_out_of_range_fields(kwargs: dict, match: str) -> None:
    args = {
        "speed_dps": 3600,
        "start_deg": 10.0,
        "end_deg": 18.0,
        "distances_mm": [500] * 12,
        "intensities": [9] * 12,
        "timestamp_ms": 5,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        encode_packet(**args)


def test_angles_are_spread_across_the_360_wrap() -> None:
    p = decode_packet(packet(355.0, 5.0))
    a = p.angles_deg
    step = 10.0 / 11
    expected = np.mod(355.0 + step * np.arange(12), 360.0)
    assert a == pytest.approx(expected)
    assert a[0] == pytest.approx(355.0) and a[-1] == pytest.approx(5.0)
    assert np.all((a >= 0) & (a < 360))
    assert p.span_deg == pytest.approx(10.0)
    # Vectorised form: one row per packet.
    rows = packet_angles_deg([355.0, 10.0], [5.0, 20.0])
    assert rows.shape == (2, 12) and rows[0] == pytest.approx(expected)


def test_encoder_takes_angles_modulo_360() -> None:
    assert decode_packet(packet(365.5, 372.0)).start_deg == pytest.approx(5.5)
    assert decode_packet(packet(359.999, 7.0)).start_deg == 0.0


def test_timestamp_wrap_helper_follows_the_sensor_counter() -> None:
    assert TIMESTAMP_WRAP_MS == 30000
    assert wrap_timestamp_ms(29999.7) == 29999
    assert wrap_timestamp_ms(30000.0) == 0
    assert wrap_timestamp_ms(61234.9) == 1234


# --------------------------------------------------------------------------- parser


def test_implausible_spans_are_dropped_and_counted() -> None:
    good1, good2 = packet(100.0, 108.0), packet(108.7, 116.7)
    wide = packet(10.0, 50.0)  # 40 degrees for 12 points
    backwards = packet(100.0, 99.99)  # a 359.99 degree "span"
    edge_ok = packet(200.0, 200.0 + MAX_SPAN_CDEG / 100)  # step exactly 2 degrees
    edge_bad = packet(200.0, 200.0 + MAX_SPAN_CDEG / 100 + 0.01)
    parser = Ld06Parser()
    out = parser.feed(good1 + wide + backwards + edge_ok + edge_bad + good2)
    assert [p.raw for p in out] == [good1, edge_ok, good2]
    s = parser.stats
    assert s.implausible == 3 and s.bad_crc == 0 and s.packets == 3
    assert s.bytes_skipped == 3 * PACKET_SIZE


def test_angles_beyond_360_are_implausible() -> None:
    body = bytearray(packet(10.0, 18.0))
    body[4:6] = (36000).to_bytes(2, "little")  # start angle 360.00 is not a raw angle
    parser = Ld06Parser()
    assert parser.feed(with_crc(bytes(body))) == []
    assert parser.implausible == 1


def test_garbage_between_packets_is_skipped_and_counted() -> None:
    a, b, c = packet(0.0, 8.0, ts=1), packet(8.7, 16.7, ts=3), packet(17.4, 25.4, ts=5)
    stream = b"\x00\x11" + a + b"\x54\x00junk\x2c" + b + bytes(100) + c + b"\x54"
    parser = Ld06Parser()
    out = parser.feed(stream)
    assert [p.raw for p in out] == [a, b, c]
    s = parser.stats
    assert (s.packets, s.bad_crc, s.implausible) == (3, 0, 0)
    assert s.bytes_skipped == 2 + 7 + 100
    assert s.pending == 1  # the trailing 0x54 may start the next packet


def test_bad_crc_costs_one_packet_only() -> None:
    pk = [packet(10.0 * k, 10.0 * k + 8.0, dist=300 + k) for k in range(3)]
    bad = bytearray(pk[1])
    bad[20] ^= 0xFF
    parser = Ld06Parser()
    out = parser.feed(pk[0] + bytes(bad) + pk[2])
    assert [p.raw for p in out] == [pk[0], pk[2]]
    assert parser.bad_crc == 1 and parser.bytes_skipped == PACKET_SIZE


def test_short_packet_then_resync() -> None:
    good = packet(50.0, 58.0)
    parser = Ld06Parser()
    out = parser.feed(MANUAL[:20] + good)
    assert [p.raw for p in out] == [good]
    assert parser.bad_crc == 1 and parser.bytes_skipped == 20


def test_header_bytes_inside_a_payload_do_not_confuse_the_parser() -> None:
    # 11348 mm = 0x2C54: every distance is "54 2C" on the wire.
    pk = [packet(10.0 * k, 10.0 * k + 8.0, dist=0x2C54, ts=k) for k in range(5)]
    parser = Ld06Parser()
    assert [p.raw for p in parser.feed(b"".join(pk))] == pk
    assert parser.bad_crc == 0
    # Damage one: the search walks through its payload's fake headers and finds the next.
    bad = bytearray(pk[1])
    bad[2] ^= 0x01
    parser = Ld06Parser()
    out = parser.feed(pk[0] + bytes(bad) + b"".join(pk[2:]))
    assert [p.raw for p in out] == [pk[0], *pk[2:]]
    assert parser.bad_crc >= 1 and parser.bytes_skipped == PACKET_SIZE


def test_byte_by_byte_feeding_equals_one_feed() -> None:
    stream = b"zz" + encode_revolution(np.arange(240) * 10 + 100) + b"\x54\x2c\x01" + MANUAL
    whole = Ld06Parser()
    ref = whole.feed(stream)
    trickle = Ld06Parser()
    got: list[Packet] = []
    for i in range(len(stream)):
        got += trickle.feed(stream[i : i + 1])
    assert got == ref and len(ref) == 21
    assert trickle.stats == whole.stats


def test_buffer_stays_bounded_on_noise() -> None:
    rng = np.random.default_rng(7)
    parser = Ld06Parser()
    for _ in range(50):
        chunk = rng.integers(0, 256, 2000, dtype=np.uint8).tobytes()
        chunk = chunk.replace(b"\x55", b"\x54\x2c")  # plenty of header candidates
        parser.feed(chunk)
        s = parser.stats
        assert s.pending <= PACKET_SIZE - 1
        assert s.bytes_in == PACKET_SIZE * s.packets + s.bytes_skipped + s.pending
    assert parser.bad_crc > 100


def test_large_feed_is_processed_in_slices() -> None:
    rev = encode_revolution(np.full(456, 800.0))
    data = rev * 100  # 178 600 bytes, more than one internal slice
    packets, stats = parse_bytes(data)
    assert len(packets) == 3800 and stats.bytes_skipped == 0 and stats.pending == 0


def test_reset_drops_the_held_bytes() -> None:
    parser = Ld06Parser()
    parser.feed(MANUAL[:30])
    parser.reset()
    assert parser.feed(MANUAL[30:]) == []
    assert parser.pending == 0 and parser.bytes_skipped == PACKET_SIZE


def test_encode_revolution_layout() -> None:
    n = 456
    raw = encode_revolution(np.arange(n) + 100, speed_dps=3600, timestamp_ms=29990)
    packets, _ = parse_bytes(raw)
    assert len(packets) == n // 12
    angles = np.concatenate([p.angles_deg for p in packets])
    assert angles == pytest.approx(360.0 * np.arange(n) / n, abs=0.006)
    assert np.concatenate([p.distances_mm for p in packets]).tolist() == list(range(100, 556))
    stamps = [p.timestamp_ms for p in packets]
    assert stamps[0] == 29990 and stamps[-1] < 100  # wrapped like the sensor's counter
    with pytest.raises(ValueError, match="multiple of 12"):
        encode_revolution(np.ones(100))


# --------------------------------------------------------------------------- corruption


def _clean_stream(seed: int, count: int) -> list[bytes]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        start = (k * 8.7) % 360.0
        dist = rng.integers(0, 0xFFFF, 12)
        out.append(encode_packet(3600, start, start + 8.0, dist, rng.integers(0, 256, 12), k))
    return out


corruption = st.lists(
    st.tuples(
        st.sampled_from(["flip", "insert", "delete", "truncate", "garbage"]),
        st.floats(0.0, 1.0),
        st.integers(0, 255),
        st.integers(1, 60),
    ),
    min_size=1,
    max_size=8,
)


def _corrupt(middle: bytearray, ops: list, rng: np.random.Generator) -> bytearray:
    for kind, where, value, size in ops:
        i = min(int(where * len(middle)), max(len(middle) - 1, 0))
        if kind == "flip" and middle:
            middle[i] ^= value or 0x01
        elif kind == "insert":
            middle[i:i] = bytes((value,))
        elif kind == "delete":
            del middle[i : i + size]
        elif kind == "truncate":
            del middle[i:]
        elif kind == "garbage":
            middle[i:i] = bytes([0x54, 0x2C]) + rng.integers(0, 256, size, np.uint8).tobytes()
    return middle


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**16),
    ops=corruption,
    chunk=st.integers(1, 200),
    n_prefix=st.integers(0, 3),
    n_suffix=st.integers(2, 5),
)
def test_corruption_never_raises_never_yields_bad_packets_and_resyncs(
    seed: int, ops: list, chunk: int, n_prefix: int, n_suffix: int
) -> None:
    rng = np.random.default_rng(seed)
    packets = _clean_stream(seed, n_prefix + 3 + n_suffix)
    prefix, middle, suffix = (
        packets[:n_prefix],
        packets[n_prefix : n_prefix + 3],
        packets[n_prefix + 3 :],
    )
    damaged = _corrupt(bytearray(b"".join(middle)), ops, rng)
    stream = b"".join(prefix) + bytes(damaged) + b"".join(suffix)

    parser = Ld06Parser()
    out: list[Packet] = []
    for i in range(0, len(stream), chunk):
        out += parser.feed(stream[i : i + chunk])

    for p in out:  # every packet is a real one: header, CRC, and its fields re-encode
        assert p.raw[:2] == b"\x54\x2c" and crc8(p.raw[:46]) == p.raw[46]
        assert (
            encode_packet(
                p.speed_dps, p.start_deg, p.end_deg, p.distances_mm, p.intensities, p.timestamp_ms
            )
            == p.raw
        )
    raws = [p.raw for p in out]
    assert raws[:n_prefix] == prefix
    # Back in sync within one packet of clean data: all clean packets but the first.
    assert raws[len(raws) - (n_suffix - 1) :] == suffix[1:]
    s = parser.stats
    assert s.bytes_in == len(stream) == PACKET_SIZE * s.packets + s.bytes_skipped + s.pending


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=600), st.integers(1, 64))
def test_arbitrary_bytes_never_raise(data: bytes, chunk: int) -> None:
    parser = Ld06Parser()
    for i in range(0, len(data), chunk):
        for p in parser.feed(data[i : i + chunk]):
            assert crc8(p.raw[:46]) == p.raw[46]
    assert parser.stats.pending < PACKET_SIZE


# --------------------------------------------------------------------------- CLI decode


def _capture(tmp_path: Path) -> tuple[Path, list[bytes]]:
    pk = [
        packet(20.0 * k, 20.0 * k + 8.0, dist=[100 * k + i for i in range(12)], ts=k)
        for k in range(3)
    ]
    bad = bytearray(packet(300.0, 308.0))
    bad[30] ^= 0x40
    data = (
        b"\x00\x01\x02" + pk[0] + b"noise" + bytes(bad) + pk[1] + b"\xff" * 10 + pk[2] + MANUAL[:9]
    )
    path = tmp_path / "capture.bin"
    path.write_bytes(data)
    return path, pk


def test_cli_decode_prints_packets_and_counts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = _capture(tmp_path)
    rc = cli.main(["lidar", "decode", str(path)])
    lines = capsys.readouterr().out.splitlines()
    assert rc == 0
    objs = [json.loads(line) for line in lines]
    assert len(objs) == 4
    for k, obj in enumerate(objs[:3]):
        assert set(obj) == {"speed_dps", "start_deg", "end_deg", "timestamp_ms", "points"}
        assert obj["start_deg"] == pytest.approx(20.0 * k)
        assert obj["timestamp_ms"] == k and obj["speed_dps"] == 3600
        assert [pt["distance_mm"] for pt in obj["points"]] == [100 * k + i for i in range(12)]
        assert all(set(pt) == {"angle_deg", "distance_mm", "intensity"} for pt in obj["points"])
        assert obj["points"][-1]["angle_deg"] == pytest.approx(20.0 * k + 8.0)
    # skipped: 3 + 5 (noise) + 47 (bad CRC) + 10 + 9 (the cut-off packet at the end)
    assert objs[3] == {"packets": 3, "bad_crc": 1, "implausible": 0, "bytes_skipped": 74}


def test_cli_decode_reads_stdin(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(b"xx" + MANUAL)))
    rc = cli.main(["lidar", "decode", "-"])
    lines = capsys.readouterr().out.splitlines()
    assert rc == 0
    first = json.loads(lines[0])
    assert first["speed_dps"] == 2152 and first["timestamp_ms"] == 6714
    assert [p["intensity"] for p in first["points"]] == MANUAL_INTENSITIES
    assert json.loads(lines[1])["bytes_skipped"] == 2


def test_cli_decode_without_packets_fails(tmp_path: Path, capsys) -> None:
    path = tmp_path / "noise.bin"
    path.write_bytes(b"\x54\x2c" + bytes(200))
    assert cli.main(["lidar", "decode", str(path)]) == 1
    last = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert last["packets"] == 0 and last["bad_crc"] == 1 and last["bytes_skipped"] == 202


def test_cli_decode_unreadable_file_is_bad_input(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "nope.bin"
    assert cli.main(["lidar", "decode", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err
    assert cli.main(["lidar", "decode", str(tmp_path)]) == 2  # a directory


# --------------------------------------------------------------------------- bench


def test_bench_entries_parse_one_revolution() -> None:
    import navexec.executive.bench_lidar  # noqa: F401  # noqa: F401  (registers the entries)
    from navexec.executive import bench

    reg = bench.registry()
    parse = bench.run_entry(reg["ld06.parse"], quick=True)
    assert parse.extra == {"packets": 38, "bytes": 38 * PACKET_SIZE}
    pipe = bench.run_entry(reg["ld06.pipeline"], quick=True)
    assert pipe.extra == {"scans": 1, "points": 456}
