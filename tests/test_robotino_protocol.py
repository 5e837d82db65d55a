"""The I/O board's serial protocol and the omnidrive kinematics (../shared/specs/robotino.md
sections 2 and 3): worked examples byte for byte, properties with hypothesis."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotapp.common.types import Pose2D, Velocity
from robotapp.drivers.robotino.kinematics import (
    ROBOTINO2,
    ROBOTINO3,
    Odometry,
    body_velocity,
    integrate,
    motor_speeds,
)
from robotapp.drivers.robotino.serial_protocol import (
    FORBIDDEN_TAGS,
    ForbiddenTagError,
    FrameDecoder,
    MotorReadings,
    PowerReadings,
    ProtocolError,
    Tag,
    TagId,
    checksum,
    decode_all_motor_readings,
    decode_power_source_readings,
    decode_set_motor_speed,
    encode_all_motor_readings,
    encode_frame,
    encode_power_source_readings,
    encode_text,
    escape,
    parse_reply,
    parse_tags,
    request,
    set_emergency_bumper,
    set_motor_speed,
)

# -- strategies ----------------------------------------------------------------------

# payload bytes biased towards the two bytes that must be escaped
byte = st.one_of(st.sampled_from([0xAA, 0x55, 0x00, 0xFF, 0x8A, 0x75]), st.integers(0, 255))
payloads = st.lists(byte, max_size=18).map(bytes)
tag_ids = st.integers(0, 255).filter(lambda i: i not in FORBIDDEN_TAGS)
tags = st.builds(Tag, tag_ids, payloads)
tag_lists = st.lists(tags, max_size=6)  # at most 6 x 20 = 120 body bytes: under 128
# garbage that cannot start a frame (no raw 0xAA)
clean_garbage = st.lists(st.integers(0, 255).filter(lambda b: b != 0xAA), max_size=12).map(bytes)


def split(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts})
    return [data[a:b] for a, b in zip([0, *points], [*points, len(data)], strict=True)]


def feed_all(decoder: FrameDecoder, chunks: list[bytes]) -> list[tuple[Tag, ...]]:
    return [frame.tags for chunk in chunks for frame in decoder.feed(chunk)]


def frame_with_checksum(body: bytes, ck: int) -> bytes:
    head = struct.pack("<H", len(body)) + body
    return b"\xaa" + escape(head + struct.pack("<H", ck))


# -- the spec's worked examples ----------------------------------------------------------


def test_get_hw_version_is_byte_for_byte_the_spec_example() -> None:
    assert encode_frame([request(TagId.GET_HW_VERSION)]) == bytes.fromhex("AA 02 00 01 00 FD FF")


def test_set_motor_speed_motor_0_1000_rpm_is_byte_for_byte_the_spec_example() -> None:
    frame = encode_frame([set_motor_speed(0, 1000)])
    assert frame == bytes.fromhex("AA 05 00 09 03 00 E8 03 04 FF")


def test_the_worked_examples_decode_back() -> None:
    decoder = FrameDecoder()
    frames = decoder.feed(bytes.fromhex("AA 02 00 01 00 FD FF AA 05 00 09 03 00 E8 03 04 FF"))
    assert [f.tags for f in frames] == [
        (Tag(TagId.GET_HW_VERSION, b""),),
        (Tag(TagId.SET_MOTOR_SPEED, bytes.fromhex("00 E8 03")),),
    ]
    assert decode_set_motor_speed(frames[1].tags[0].payload) == (0, 1000)
    assert not decoder.dropped


def test_escaping_covers_length_body_and_checksum() -> None:
    # a body of 0xAA bytes: length 0xAA needs escaping in the length field too
    body_tag = Tag(7, bytes([0xAA] * 100) + bytes([0x55] * 68))
    with pytest.raises(ProtocolError, match="under 128"):
        encode_frame([body_tag])
    frame = encode_frame([Tag(7, bytes([0xAA, 0x55]))])
    assert frame == bytes.fromhex("AA 04 00 07 02 55 8A 55 75") + struct.pack(
        "<H", checksum(bytes.fromhex("04 00 07 02 AA 55"))
    )
    assert frame.count(0xAA) == 1  # only the start byte is a raw 0xAA
    # a checksum that itself holds 0x55 / 0xAA is escaped: find one and check
    for i in range(256):
        f = encode_frame([Tag(8, bytes([i]))])
        ck = checksum(bytes([2, 0, 8, 1, i]))
        if 0xAA in struct.pack("<H", ck) or 0x55 in struct.pack("<H", ck):
            assert f.count(0xAA) == 1
            assert FrameDecoder().feed(f)[0].tags == (Tag(8, bytes([i])),)
            break
    else:  # pragma: no cover - there is such a byte
        raise AssertionError("no checksum with 0xAA/0x55 found")


def test_checksum_makes_the_sum_zero() -> None:
    data = bytes.fromhex("05 00 09 03 00 E8 03")
    assert (sum(data) + checksum(data)) % 65536 == 0
    assert checksum(b"") == 0


# -- round trips ---------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(tag_lists)
def test_any_tag_list_round_trips(tag_list: list[Tag]) -> None:
    frame = encode_frame(tag_list)
    assert frame[0] == 0xAA and frame.count(0xAA) == 1
    (decoded,) = FrameDecoder().feed(frame)
    assert list(decoded.tags) == tag_list


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(clean_garbage, tag_lists), min_size=1, max_size=5),
    st.lists(st.integers(0, 10_000), max_size=12),
)
def test_frames_split_anyhow_with_garbage_between_all_come_back(
    items: list[tuple[bytes, list[Tag]]], cuts: list[int]
) -> None:
    stream = b"".join(garbage + encode_frame(t) for garbage, t in items)
    decoder = FrameDecoder()
    got = feed_all(decoder, split(stream, cuts))
    assert got == [tuple(t) for _, t in items]
    assert decoder.dropped["garbage_bytes"] == sum(len(g) for g, _ in items)
    assert decoder.frames == len(items)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(tag_lists, min_size=1, max_size=4),
    st.lists(st.lists(byte, max_size=8).map(bytes), min_size=4, max_size=4),
    st.lists(st.integers(0, 10_000), max_size=8),
)
def test_garbage_with_raw_start_bytes_never_costs_a_good_frame(
    frames: list[list[Tag]], garbage: list[bytes], cuts: list[int]
) -> None:
    """Garbage may hold 0xAA (a false start): each real frame's 0xAA resyncs, so every real
    frame still comes back, in order (a false start can itself look like a frame)."""
    stream = b"".join(g + encode_frame(t) for g, t in zip(garbage, frames, strict=False))
    got = feed_all(FrameDecoder(), split(stream, cuts))
    wanted = [tuple(t) for t in frames]
    it = iter(got)
    assert all(any(g == w for g in it) for w in wanted), (got, wanted)


@settings(max_examples=200, deadline=None)
@given(tag_lists, tag_lists, st.integers(1, 10_000), st.lists(st.integers(0, 500), max_size=4))
def test_a_truncated_frame_is_skipped_and_the_next_good_frame_kept(
    first: list[Tag], second: list[Tag], cut: int, cuts: list[int]
) -> None:
    whole = encode_frame(first)
    truncated = whole[: 1 + cut % (len(whole) - 1)]  # at least the start byte, never all
    decoder = FrameDecoder()
    got = feed_all(decoder, split(truncated + encode_frame(second), cuts))
    assert got == [tuple(second)]
    assert decoder.dropped["truncated"] == 1


@settings(max_examples=200, deadline=None)
@given(tag_lists, tag_lists, st.integers(1, 65535))
def test_a_bad_checksum_is_skipped_and_the_next_good_frame_kept(
    first: list[Tag], second: list[Tag], delta: int
) -> None:
    body = b"".join(bytes((t.id, len(t.payload))) + t.payload for t in first)
    head = struct.pack("<H", len(body)) + body
    bad = frame_with_checksum(body, (checksum(head) + delta) & 0xFFFF)
    decoder = FrameDecoder()
    got = feed_all(decoder, [bad + encode_frame(second)])
    assert got == [tuple(second)]
    assert decoder.dropped["bad_checksum"] == 1
    assert decoder.rejected == 1


def test_bad_escape_bad_length_and_bad_tags_are_dropped_and_counted() -> None:
    good = encode_frame([request(TagId.GET_BUMPER)])
    bad_escape = bytes.fromhex("AA 02 00 55 01")  # 0x55 0x01: 0x01 ^ 0x20 is no escaped byte
    bad_length = bytes.fromhex("AA FF FF 01 02")  # 65535 body bytes announced
    body = bytes((36, 5, 1))  # a tag announcing 5 bytes with 1 left
    bad_tags = frame_with_checksum(body, checksum(struct.pack("<H", len(body)) + body))
    decoder = FrameDecoder()
    got = feed_all(decoder, [bad_escape, good, bad_length, good, bad_tags, good])
    assert got == [(Tag(TagId.GET_BUMPER, b""),)] * 3
    assert decoder.dropped["bad_escape"] == 1
    assert decoder.dropped["bad_length"] == 1
    assert decoder.dropped["bad_tags"] == 1
    with pytest.raises(ProtocolError, match="announces 5 payload bytes; only 1 left"):
        parse_tags(body)


# -- tags -----------------------------------------------------------------------------------


def test_unknown_tags_are_skipped_by_their_length_byte() -> None:
    # the unknown tag's payload looks like an ALL_MOTOR_READINGS header and a BUMPER tag:
    # it must be skipped by its length, not scanned
    fake_inside = bytes((TagId.ALL_MOTOR_READINGS, 40, TagId.BUMPER, 1, 1))
    frame = encode_frame(
        [
            Tag(200, fake_inside),
            Tag(TagId.BUMPER, b"\x00"),
            Tag(201, b""),
            Tag(TagId.POWER_BUTTON, b"\x01"),
        ]
    )
    (decoded,) = FrameDecoder().feed(frame)
    reply = parse_reply(decoded)
    assert reply.unknown == [200, 201]
    assert reply.bumper is False
    assert reply.power_button is True
    assert reply.motors is None
    assert reply.problems == []


def test_a_known_tag_with_a_bad_payload_is_skipped_not_the_frame() -> None:
    (decoded,) = FrameDecoder().feed(
        encode_frame([Tag(TagId.ALL_MOTOR_READINGS, b"\x00" * 7), Tag(TagId.BUMPER, b"\x01")])
    )
    reply = parse_reply(decoded)
    assert reply.motors is None and reply.bumper is True
    assert reply.problems == ["ALL_MOTOR_READINGS (53) payload has 7 bytes, expected 40"]


@settings(max_examples=100, deadline=None)
@given(
    st.tuples(*[st.integers(-32768, 32767)] * 4),
    st.tuples(*[st.integers(-(2**31), 2**31 - 1)] * 4),
    st.tuples(*[st.floats(-100, 100, width=32)] * 4),
)
def test_all_motor_readings_round_trip(speeds, positions, currents) -> None:
    readings = MotorReadings(speeds, positions, currents)
    tag = encode_all_motor_readings(readings)
    assert len(tag.payload) == 40
    assert decode_all_motor_readings(tag.payload) == readings


def test_typed_board_answers() -> None:
    power = PowerReadings(24.0, 1.5, True, 2, 1, False, 123456)
    frame = encode_frame(
        [
            encode_text(TagId.HW_VERSION, "3.0.0"),
            encode_text(TagId.SW_VERSION, "2.1.0"),
            encode_power_source_readings(power),
            encode_text(TagId.INFO, "hello"),
            encode_text(TagId.WARNING, "battery"),
            encode_text(TagId.ERROR, "motor 2"),
        ]
    )
    reply = parse_reply(FrameDecoder().feed(frame)[0])
    assert (reply.hw_version, reply.sw_version) == ("3.0.0", "2.1.0")
    assert reply.power == power
    assert reply.messages == [("info", "hello"), ("warning", "battery"), ("error", "motor 2")]
    with pytest.raises(ProtocolError, match=r"POWER_SOURCE_READINGS .* 3 bytes, expected 16"):
        decode_power_source_readings(b"abc")


def test_command_encoders() -> None:
    assert set_motor_speed(2, -1000) == Tag(TagId.SET_MOTOR_SPEED, bytes.fromhex("02 18 FC"))
    assert set_emergency_bumper(True) == Tag(57, b"\x01")
    assert set_emergency_bumper(False) == Tag(57, b"\x00")
    assert request(TagId.GET_ALL_MOTOR_READINGS) == Tag(52, b"")
    with pytest.raises(ProtocolError, match="motor 4 is not 0-3"):
        set_motor_speed(4, 0)
    with pytest.raises(ProtocolError, match="rpm 40000 does not fit"):
        set_motor_speed(0, 40000)
    with pytest.raises(ProtocolError, match="not a request"):
        request(TagId.SET_MOTOR_SPEED)


@pytest.mark.parametrize("tag_id", sorted(FORBIDDEN_TAGS))
def test_forbidden_tags_are_refused(tag_id: int) -> None:
    assert sorted(FORBIDDEN_TAGS) == [40, 45, 48, 49, 59, 60, 73, 76]
    with pytest.raises(ForbiddenTagError, match=f"refusing to encode tag {tag_id}"):
        encode_frame([request(TagId.GET_BUMPER), Tag(tag_id, b"\x01")])
    with pytest.raises(ForbiddenTagError):
        encode_frame([(tag_id, b"")])


# -- kinematics ------------------------------------------------------------------------------


def test_kinematic_constants() -> None:
    assert math.isclose(ROBOTINO3.k, 60 * 32 / (2 * math.pi * 0.060))
    assert round(ROBOTINO3.k) == 5093  # the spec's "about 5093 motor rpm per m/s"
    assert (ROBOTINO2.rb, ROBOTINO2.rw, ROBOTINO2.gear) == (0.132, 0.040, 16.0)
    m0, m1, m2 = motor_speeds(0.1, 0.0, 0.0)
    k = ROBOTINO3.k
    assert math.isclose(m0, -k * 0.1 * math.sqrt(3) / 2)
    assert m1 == 0.0
    assert math.isclose(m2, k * 0.1 * math.sqrt(3) / 2)
    assert all(math.isclose(m, k * 0.175 * 0.5) for m in motor_speeds(0.0, 0.0, 0.5))


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-0.5, 0.5),
    st.floats(-0.5, 0.5),
    st.floats(-2.0, 2.0),
    st.sampled_from([ROBOTINO3, ROBOTINO2]),
)
def test_forward_and_inverse_round_trip(vx: float, vy: float, omega: float, geometry) -> None:
    speeds = motor_speeds(vx, vy, omega, geometry)
    # a clamped command comes out at max_rpm up to rounding: only unclamped ones round-trip
    if max(abs(m) for m in speeds) < geometry.max_rpm * (1.0 - 1e-6):
        back = body_velocity(*speeds, geometry)
        assert math.isclose(back.vx, vx, abs_tol=1e-9)
        assert math.isclose(back.vy, vy, abs_tol=1e-9)
        assert math.isclose(back.omega, omega, abs_tol=1e-9)


@settings(max_examples=300, deadline=None)
@given(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0), st.floats(-20.0, 20.0))
def test_the_clamp_scales_all_motors_together_keeping_the_direction(
    vx: float, vy: float, omega: float
) -> None:
    speeds = motor_speeds(vx, vy, omega)
    assert max(abs(m) for m in speeds) <= 3000.0 + 1e-9
    raw = [ROBOTINO3.k * (d * vx + e * vy + 0.175 * omega) for d, e in
           ((-math.sqrt(3) / 2, 0.5), (0.0, -1.0), (math.sqrt(3) / 2, 0.5))]  # fmt: skip
    peak = max(abs(m) for m in raw)
    if peak <= 3000.0:
        assert all(math.isclose(a, b, abs_tol=1e-9) for a, b in zip(speeds, raw, strict=True))
        return
    assert math.isclose(max(abs(m) for m in speeds), 3000.0)
    scale = 3000.0 / peak
    back = body_velocity(*speeds)
    # the commanded direction kept: the same velocity, scaled by one factor < 1
    assert math.isclose(back.vx, vx * scale, abs_tol=1e-9)
    assert math.isclose(back.vy, vy * scale, abs_tol=1e-9)
    assert math.isclose(back.omega, omega * scale, abs_tol=1e-9)


def test_a_large_command_is_clamped_to_3000_rpm_in_its_direction() -> None:
    speeds = motor_speeds(2.0, 0.0, 0.0)  # 2 m/s: 8821 rpm on motors 0 and 2 unclamped
    assert speeds[0] == pytest.approx(-3000.0) and speeds[2] == pytest.approx(3000.0)
    back = body_velocity(*speeds)
    assert back.vy == pytest.approx(0.0, abs=1e-12) and back.omega == pytest.approx(0.0)
    assert back.vx == pytest.approx(2.0 * 3000.0 / (ROBOTINO3.k * math.sqrt(3) / 2 * 2.0))
    assert motor_speeds(math.nan, 0.0, 0.0) == (0.0, 0.0, 0.0)


def test_odometry_turns_first_then_steps_in_the_new_heading() -> None:
    pose = integrate(Pose2D(), Velocity(1.0, 0.0, math.pi / 2), 1.0)
    assert pose.yaw == pytest.approx(math.pi / 2)
    assert pose.x == pytest.approx(0.0, abs=1e-12) and pose.y == pytest.approx(1.0)


def test_odometry_integrates_a_full_circle_and_drops_gaps_over_one_second() -> None:
    odo = Odometry()
    v = Velocity(0.25, 0.0, 0.5)
    dt = 0.01
    steps = round(2 * math.pi / 0.5 / dt)
    for i in range(steps + 1):
        odo.update(i * dt, v)
    # radius 0.5 m; the one-step scheme's error is O(dt): under 1 cm after one lap
    assert math.hypot(odo.pose.x, odo.pose.y) < 0.01
    before = odo.pose
    odo.update(steps * dt + 1.5, v)  # a 1.5 s gap: not integrated
    assert odo.pose == before and odo.gaps == 1
    odo.update(steps * dt + 1.6, Velocity(1.0, 0.0, 0.0))
    assert odo.pose != before
