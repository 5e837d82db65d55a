"""The Robotino 3/4 I/O board's serial protocol: frames, tags, typed payloads (no I/O).

The facts are in docs/robotino.md, section 3.

Frame on the wire::

    0xAA | escape( len_lo len_hi | body | ck_lo ck_hi )

- ``len`` is the number of body bytes (u16 little-endian); the body is a sequence of
  tags ``id (u8), payload length (u8), payload``.
- checksum: s = (len_lo + len_hi + sum(body)) mod 65536, ck = (0x10000 - s) & 0xFFFF,
  so s + ck = 0 mod 65536.
- escaping (everything after the start byte): each 0xAA or 0x55 is sent as 0x55
  followed by the byte XOR 0x20. A raw 0xAA therefore only ever starts a frame.
- all numbers little-endian, floats IEEE-754 32-bit; a body we send stays under
  :data:`MAX_BODY` (128) bytes.

:func:`encode_frame` refuses the board's power, reset and bootloader tags
(:data:`FORBIDDEN_TAGS`) whatever the caller asks; :class:`FrameDecoder` turns a byte
stream into frames, resynchronising after garbage and counting what it dropped.
"""

from __future__ import annotations

import enum
import struct
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

START = 0xAA
ESCAPE = 0x55
ESCAPE_XOR = 0x20
MAX_BODY = 128  # a body we send is shorter than this (docs/robotino.md, section 3)
MAX_RECEIVED_BODY = 1024  # a longer announced body is garbage, not a frame


class ProtocolError(ValueError):
    """A frame, tag or payload that does not follow the protocol (the message says which)."""


class ForbiddenTagError(ProtocolError):
    """An attempt to encode one of the board's power, reset or bootloader tags."""


class TagId(enum.IntEnum):
    """Tag ids (docs/robotino.md, section 3). PC -> board first, then board -> PC."""

    GET_HW_VERSION = 1
    GET_SW_VERSION = 3
    GET_DISTANCE_SENSOR_READINGS = 5
    SET_MOTOR_SPEED = 9
    GET_BUMPER = 36
    SET_MOTOR_ON = 47
    GET_ALL_MOTOR_READINGS = 52
    SET_EMERGENCY_BUMPER = 57

    HW_VERSION = 2
    SW_VERSION = 4
    DISTANCE_SENSOR_READINGS = 6
    BUMPER = 37
    POWER_BUTTON = 39
    ALL_MOTOR_READINGS = 53
    POWER_SOURCE_READINGS = 65
    INFO = 250
    WARNING = 251
    ERROR = 252


#: Power, reset and bootloader tags: never sent to the board (docs/robotino.md, section 3).
FORBIDDEN_TAGS: frozenset[int] = frozenset({40, 45, 48, 49, 59, 60, 73, 76})

#: The requests (tags without payload that ask the board for an answer).
REQUESTS: frozenset[int] = frozenset(
    {
        TagId.GET_HW_VERSION,
        TagId.GET_SW_VERSION,
        TagId.GET_DISTANCE_SENSOR_READINGS,
        TagId.GET_BUMPER,
        TagId.GET_ALL_MOTOR_READINGS,
    }
)


class Tag(NamedTuple):
    """One tag: its id (0-255, a :class:`TagId` where known) and its payload."""

    id: int
    payload: bytes = b""


def tag_name(tag_id: int) -> str:
    """``"SET_MOTOR_SPEED (9)"`` for a known id, ``"tag 200"`` for another."""
    try:
        return f"{TagId(tag_id).name} ({tag_id})"
    except ValueError:
        return f"tag {tag_id}"


# -- frames -------------------------------------------------------------------------


def checksum(data: bytes) -> int:
    """(0x10000 - sum(data)) & 0xFFFF, with ``data`` = the two length bytes and the body."""
    return (0x10000 - (sum(data) & 0xFFFF)) & 0xFFFF


def escape(data: bytes) -> bytes:
    """Every 0xAA or 0x55 of ``data`` as 0x55, byte ^ 0x20."""
    out = bytearray()
    for byte in data:
        if byte in (START, ESCAPE):
            out += bytes((ESCAPE, byte ^ ESCAPE_XOR))
        else:
            out.append(byte)
    return bytes(out)


def encode_body(tags: Iterable[Tag | tuple[int, bytes]]) -> bytes:
    """The body of ``tags``: id, payload length, payload for each, in order.

    Raises :class:`ForbiddenTagError` for a tag of :data:`FORBIDDEN_TAGS`, and
    :class:`ProtocolError` for an id or payload that does not fit a byte.
    """
    body = bytearray()
    for tag_id, payload in tags:
        if not isinstance(tag_id, int) or not 0 <= tag_id <= 255:
            raise ProtocolError(f"tag id {tag_id!r} is not a byte (0-255)")
        if tag_id in FORBIDDEN_TAGS:
            raise ForbiddenTagError(
                f"refusing to encode {tag_name(tag_id)}: the board's power, reset and "
                f"bootloader tags {sorted(FORBIDDEN_TAGS)} are never sent"
            )
        payload = bytes(payload)
        if len(payload) > 255:
            raise ProtocolError(
                f"{tag_name(tag_id)} payload has {len(payload)} bytes; at most 255 fit"
            )
        body += bytes((tag_id, len(payload))) + payload
    return bytes(body)


def encode_frame(tags: Iterable[Tag | tuple[int, bytes]]) -> bytes:
    """The escaped frame carrying ``tags`` (module docstring).

    Raises :class:`ForbiddenTagError` for a forbidden tag and :class:`ProtocolError`
    when the body would reach :data:`MAX_BODY` bytes.
    """
    body = encode_body(tags)
    if len(body) >= MAX_BODY:
        raise ProtocolError(f"frame body of {len(body)} bytes; it must stay under {MAX_BODY}")
    head = struct.pack("<H", len(body)) + body
    return bytes((START,)) + escape(head + struct.pack("<H", checksum(head)))


def parse_tags(body: bytes) -> list[Tag]:
    """The tags of a frame body; every tag kept (unknown ids too), each skipped by its
    length byte. Raises :class:`ProtocolError` when a tag runs past the body's end."""
    tags: list[Tag] = []
    i = 0
    while i < len(body):
        if i + 2 > len(body):
            raise ProtocolError(f"tag header cut off at body byte {i} of {len(body)}")
        tag_id, length = body[i], body[i + 1]
        end = i + 2 + length
        if end > len(body):
            raise ProtocolError(
                f"{tag_name(tag_id)} at body byte {i} announces {length} payload bytes; "
                f"only {len(body) - i - 2} left"
            )
        tags.append(Tag(tag_id, bytes(body[i + 2 : end])))
        i = end
    return tags


@dataclass(frozen=True)
class Frame:
    """A received frame that passed the checksum: its body and the body's tags."""

    body: bytes
    tags: tuple[Tag, ...]

    def first(self, tag_id: int) -> Tag | None:
        """The first tag with this id, or None."""
        return next((t for t in self.tags if t.id == tag_id), None)


@dataclass
class FrameDecoder:
    """Turns a byte stream into frames: :meth:`feed` any chunks, get whole frames back.

    Rules: bytes before a 0xAA are garbage (counted in ``dropped["garbage_bytes"]``);
    a raw 0xAA always starts a new frame, so a frame cut off by it is dropped
    ("truncated") and the next one is still read; a frame is also dropped for a bad
    escape ("bad_escape": 0x55 not followed by 0x8A or 0x75), an announced body
    over ``max_body`` bytes ("bad_length"), a checksum mismatch ("bad_checksum"), or
    tags that run past the body ("bad_tags"). ``frames`` counts frames delivered;
    ``rejected`` counts frames dropped after they were complete (checksum or tags).
    """

    max_body: int = MAX_RECEIVED_BODY
    dropped: Counter[str] = field(default_factory=Counter)
    frames: int = 0
    rejected: int = 0
    _in_frame: bool = False
    _escaped: bool = False
    _buf: bytearray = field(default_factory=bytearray)
    _needed: int = 0

    def feed(self, data: bytes) -> list[Frame]:
        """Decode ``data`` (any chunk of the stream); the frames completed by it, in order."""
        out: list[Frame] = []
        for byte in data:
            if byte == START:
                if self._in_frame:
                    self.dropped["truncated"] += 1
                self._start()
                continue
            if not self._in_frame:
                self.dropped["garbage_bytes"] += 1
                continue
            if self._escaped:
                self._escaped = False
                byte ^= ESCAPE_XOR
                if byte not in (START, ESCAPE):
                    self._drop("bad_escape")
                    continue
            elif byte == ESCAPE:
                self._escaped = True
                continue
            self._buf.append(byte)
            if len(self._buf) == 2:
                length = self._buf[0] | self._buf[1] << 8
                if length > self.max_body:
                    self._drop("bad_length")
                    continue
                self._needed = 2 + length + 2
            if self._needed and len(self._buf) == self._needed:
                frame = self._finish()
                if frame is not None:
                    out.append(frame)
        return out

    @property
    def pending(self) -> bool:
        """True while a frame has started and not ended."""
        return self._in_frame

    def _start(self) -> None:
        self._in_frame = True
        self._escaped = False
        self._buf = bytearray()
        self._needed = 0

    def _drop(self, reason: str) -> None:
        self.dropped[reason] += 1
        self._in_frame = False
        self._escaped = False
        self._buf = bytearray()
        self._needed = 0

    def _finish(self) -> Frame | None:
        head, tail = bytes(self._buf[:-2]), self._buf[-2:]
        self._in_frame = False
        self._buf = bytearray()
        self._needed = 0
        if (sum(head) + (tail[0] | tail[1] << 8)) & 0xFFFF != 0:
            self.dropped["bad_checksum"] += 1
            self.rejected += 1
            return None
        body = head[2:]
        try:
            tags = parse_tags(body)
        except ProtocolError:
            self.dropped["bad_tags"] += 1
            self.rejected += 1
            return None
        self.frames += 1
        return Frame(body, tuple(tags))


# -- requests and commands (PC -> board) ---------------------------------------------


def request(tag_id: int) -> Tag:
    """A GET_* request tag (no payload). Raises ProtocolError for an id that is not one."""
    if tag_id not in REQUESTS:
        raise ProtocolError(f"{tag_name(tag_id)} is not a request tag")
    return Tag(tag_id, b"")


def set_motor_speed(motor: int, rpm: int) -> Tag:
    """SET_MOTOR_SPEED: u8 motor (0-3), i16 motor-shaft rpm."""
    if not 0 <= motor <= 3:
        raise ProtocolError(f"SET_MOTOR_SPEED motor {motor} is not 0-3")
    if not -32768 <= rpm <= 32767:
        raise ProtocolError(f"SET_MOTOR_SPEED rpm {rpm} does not fit an i16")
    return Tag(TagId.SET_MOTOR_SPEED, struct.pack("<Bh", motor, rpm))


def set_emergency_bumper(on: bool) -> Tag:
    """SET_EMERGENCY_BUMPER: u8, 1 = the board stops the motors itself on bumper contact."""
    return Tag(TagId.SET_EMERGENCY_BUMPER, bytes((1 if on else 0,)))


def decode_set_motor_speed(payload: bytes) -> tuple[int, int]:
    """(motor, rpm) of a SET_MOTOR_SPEED payload (what the board reads)."""
    _expect(TagId.SET_MOTOR_SPEED, payload, 3)
    motor, rpm = struct.unpack("<Bh", payload)
    return motor, rpm


# -- answers (board -> PC) -------------------------------------------------------------


@dataclass(frozen=True)
class MotorReadings:
    """ALL_MOTOR_READINGS: per motor 0-3 the speed (rpm), position (ticks), current (A)."""

    speeds_rpm: tuple[int, int, int, int]
    positions: tuple[int, int, int, int]
    currents_a: tuple[float, float, float, float]


_MOTORS = struct.Struct("<4h4i4f")


@dataclass(frozen=True)
class PowerReadings:
    """POWER_SOURCE_READINGS: battery voltage and current, external power, chargers,
    battery type, battery low, and the board's counter."""

    voltage: float
    current: float
    ext_power: bool
    chargers: int
    battery_type: int
    battery_low: bool
    counter: int


_POWER = struct.Struct("<ffBBBBI")


def _expect(tag_id: int, payload: bytes, size: int) -> None:
    if len(payload) != size:
        raise ProtocolError(f"{tag_name(tag_id)} payload has {len(payload)} bytes, expected {size}")


def decode_text(payload: bytes) -> str:
    """HW_VERSION, SW_VERSION, INFO, WARNING, ERROR: ASCII text (a non-ASCII byte shows
    as U+FFFD, trailing NULs removed)."""
    return payload.decode("ascii", errors="replace").rstrip("\x00")


def encode_text(tag_id: int, text: str) -> Tag:
    """A text tag (the board's versions and messages), cut to 255 bytes."""
    return Tag(tag_id, text.encode("ascii", errors="replace")[:255])


def decode_all_motor_readings(payload: bytes) -> MotorReadings:
    """ALL_MOTOR_READINGS: 4 x i16 rpm, 4 x i32 ticks, 4 x f32 A (40 bytes)."""
    _expect(TagId.ALL_MOTOR_READINGS, payload, _MOTORS.size)
    values = _MOTORS.unpack(payload)
    return MotorReadings(values[0:4], values[4:8], values[8:12])


def encode_all_motor_readings(readings: MotorReadings) -> Tag:
    return Tag(
        TagId.ALL_MOTOR_READINGS,
        _MOTORS.pack(*readings.speeds_rpm, *readings.positions, *readings.currents_a),
    )


def decode_flag(tag_id: int, payload: bytes) -> bool:
    """BUMPER, POWER_BUTTON: u8, non-zero = true."""
    _expect(tag_id, payload, 1)
    return payload[0] != 0


def decode_power_source_readings(payload: bytes) -> PowerReadings:
    """POWER_SOURCE_READINGS: f32 V, f32 A, u8 ext power, u8 chargers, u8 battery type,
    u8 low, u32 counter (16 bytes)."""
    _expect(TagId.POWER_SOURCE_READINGS, payload, _POWER.size)
    v, a, ext, chargers, battery_type, low, counter = _POWER.unpack(payload)
    return PowerReadings(v, a, ext != 0, chargers, battery_type, low != 0, counter)


def encode_power_source_readings(power: PowerReadings) -> Tag:
    return Tag(
        TagId.POWER_SOURCE_READINGS,
        _POWER.pack(
            power.voltage,
            power.current,
            int(power.ext_power),
            power.chargers,
            power.battery_type,
            int(power.battery_low),
            power.counter,
        ),
    )


MESSAGE_LEVELS = {TagId.INFO: "info", TagId.WARNING: "warning", TagId.ERROR: "error"}


@dataclass
class Reply:
    """What one frame from the board says, typed. A field stays None when the frame did
    not carry its tag; ``unknown`` lists the ids skipped; ``problems`` the known tags
    whose payload could not be read (each skipped, the rest of the frame kept)."""

    hw_version: str | None = None
    sw_version: str | None = None
    motors: MotorReadings | None = None
    bumper: bool | None = None
    power: PowerReadings | None = None
    power_button: bool | None = None
    messages: list[tuple[str, str]] = field(default_factory=list)  # (level, text)
    unknown: list[int] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def parse_reply(frame: Frame) -> Reply:
    """The typed content of a frame from the board (:class:`Reply`)."""
    reply = Reply()
    for tag_id, payload in frame.tags:
        try:
            if tag_id == TagId.HW_VERSION:
                reply.hw_version = decode_text(payload)
            elif tag_id == TagId.SW_VERSION:
                reply.sw_version = decode_text(payload)
            elif tag_id == TagId.ALL_MOTOR_READINGS:
                reply.motors = decode_all_motor_readings(payload)
            elif tag_id == TagId.BUMPER:
                reply.bumper = decode_flag(tag_id, payload)
            elif tag_id == TagId.POWER_SOURCE_READINGS:
                reply.power = decode_power_source_readings(payload)
            elif tag_id == TagId.POWER_BUTTON:
                reply.power_button = decode_flag(tag_id, payload)
            elif tag_id in MESSAGE_LEVELS:
                reply.messages.append((MESSAGE_LEVELS[TagId(tag_id)], decode_text(payload)))
            else:
                reply.unknown.append(tag_id)
        except ProtocolError as exc:
            reply.problems.append(str(exc))
    return reply
