"""The motor board's serial protocol: COBS framing, CRC-16, messages (``docs/protocol.md``).

A frame on the wire is ``COBS(type, seq, payload..., crc_lo, crc_hi) 0x00``: the 0x00
delimiter never occurs inside a COBS-encoded frame, so a reader that joins mid-stream, or
that sees garbage, resynchronises at the next 0x00.  The CRC is CRC-16/CCITT-FALSE over
``type, seq, payload`` and is sent little-endian like every other field.

This module is pure (no I/O, no threads): the backend (``robotd.hal.serial_link``) and the
firmware emulator (``sim_hal.firmware``) both speak through it, so they cannot disagree.
"""

from __future__ import annotations

import dataclasses
import enum
import struct

from robotd.records import record

PROTOCOL_VERSION = 1
DELIMITER = b"\x00"
MAX_BODY_BYTES = 64  # type + seq + payload + crc; anything longer is garbage, not a frame
_HEADER = struct.Struct("<BB")
_CRC = struct.Struct("<H")


class ProtocolError(ValueError):
    """A message payload that does not decode (wrong length or a value out of range)."""


class MsgType(enum.IntEnum):
    """Message types: host -> board below 0x80, board -> host from 0x80."""

    PING = 0x01
    SET_WHEELS = 0x02
    SET_PANTILT = 0x03
    GET_STATUS = 0x04
    SET_STREAM = 0x05
    ACK = 0x80
    PONG = 0x81
    STATUS = 0x82  # the reply to GET_STATUS (seq echoes the request)
    STATUS_STREAM = 0x83  # unsolicited, at the stream rate (seq counts the board's frames)


class AckResult(enum.IntEnum):
    """What the board did with an acknowledged command."""

    OK = 0
    BAD_LENGTH = 1
    BAD_VALUE = 2
    UNKNOWN_TYPE = 3


class StatusFlags(enum.IntFlag):
    """State bits of a status report."""

    CHARGING = 0x01
    BUMPER_LEFT = 0x02
    BUMPER_RIGHT = 0x04
    WATCHDOG_STOPPED = 0x08  # the board stopped the motors: no command for its watchdog time
    STREAMING = 0x10


class BoardFaults(enum.IntFlag):
    """Fault bits the board reports about its own hardware."""

    MOTOR_OVERCURRENT = 0x01
    ENCODER = 0x02
    SERVO = 0x04
    LOW_BATTERY = 0x08
    BROWNOUT_RESET = 0x10


# --- CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor ---------------


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16_ccitt(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value: ``crc16_ccitt(b"123456789") == 0x29B1``)."""
    table = _CRC_TABLE
    for byte in bytes(data):
        crc = ((crc << 8) & 0xFF00) ^ table[(crc >> 8) ^ byte]
    return crc


# --- COBS -------------------------------------------------------------------------------------


def cobs_encode(data: bytes | bytearray) -> bytes:
    """Consistent Overhead Byte Stuffing: ``data`` without any 0x00 byte, one byte longer."""
    out = bytearray(b"\x00")
    code_index = 0
    code = 1
    for byte in data:
        if byte == 0:
            out[code_index] = code
            code_index = len(out)
            out.append(0)
            code = 1
            continue
        out.append(byte)
        code += 1
        if code == 0xFF:
            out[code_index] = code
            code_index = len(out)
            out.append(0)
            code = 1
    out[code_index] = code
    return bytes(out)


def cobs_decode(data: bytes | bytearray) -> bytes:
    """Undo :func:`cobs_encode`; raises :class:`ProtocolError` on a malformed block."""
    out = bytearray()
    index = 0
    length = len(data)
    while index < length:
        code = data[index]
        if code == 0:
            raise ProtocolError("COBS: zero byte inside a frame")
        end = index + code
        if end > length:
            raise ProtocolError("COBS: block runs past the end of the frame")
        block = data[index + 1:end]
        if 0 in block:
            raise ProtocolError("COBS: zero byte inside a frame")
        out += block
        index = end
        if code != 0xFF and index < length:
            out.append(0)
    return bytes(out)


# --- frames -----------------------------------------------------------------------------------


@record(frozen=True, slots=True)
class RawFrame:
    """One decoded frame: its type byte (maybe unknown), sequence number and payload."""

    msg_type: int
    seq: int
    payload: bytes


@record(frozen=True, slots=True)
class BadFrame:
    """A run of bytes between delimiters that is not a valid frame, and why."""

    reason: str  # "crc", "cobs", "short", "long"
    size: int


def encode_frame(msg_type: int, seq: int, payload: bytes = b"") -> bytes:
    """The bytes to write for one message, delimiter included."""
    body = _HEADER.pack(msg_type, seq & 0xFF) + payload
    if len(body) + _CRC.size > MAX_BODY_BYTES:
        raise ProtocolError(f"frame body of {len(body)} bytes is too long")
    return cobs_encode(body + _CRC.pack(crc16_ccitt(body))) + DELIMITER


def decode_body(encoded: bytes | bytearray) -> RawFrame | BadFrame:
    """Decode what lies between two delimiters."""
    if len(encoded) > MAX_BODY_BYTES + 2:
        return BadFrame("long", len(encoded))
    try:
        body = cobs_decode(encoded)
    except ProtocolError:
        return BadFrame("cobs", len(encoded))
    if len(body) > MAX_BODY_BYTES:  # COBS adds one byte to a body this short: 65 is too long
        return BadFrame("long", len(encoded))
    if len(body) < _HEADER.size + _CRC.size:
        return BadFrame("short", len(encoded))
    (crc,) = _CRC.unpack_from(body, len(body) - _CRC.size)
    content = body[:-_CRC.size]
    if crc16_ccitt(content) != crc:
        return BadFrame("crc", len(encoded))
    msg_type, seq = _HEADER.unpack_from(content)
    return RawFrame(msg_type, seq, bytes(content[_HEADER.size:]))


class FrameReader:
    """Splits a byte stream into frames; garbage between delimiters becomes :class:`BadFrame`.

    Bytes after the last delimiter are kept for the next :meth:`feed`.  A run without any
    delimiter longer than a frame can be is dropped as it grows, so garbage costs bounded
    memory, and is reported once as ``"long"`` when its delimiter finally arrives.
    """

    def __init__(self) -> None:
        self._pending = bytearray()
        self._overflowed = 0

    def reset(self) -> None:
        """Forget a partial frame (after a reconnect the stream starts afresh)."""
        self._pending.clear()
        self._overflowed = 0

    def feed(self, data: bytes | bytearray) -> list[RawFrame | BadFrame]:
        """Take newly read bytes; return the frames (good and bad) they completed."""
        results: list[RawFrame | BadFrame] = []
        pending = self._pending
        pending += data
        start = 0
        while True:
            end = pending.find(0, start)
            if end < 0:
                break
            chunk = pending[start:end]
            if self._overflowed:
                results.append(BadFrame("long", self._overflowed + len(chunk)))
                self._overflowed = 0
            elif chunk:  # empty runs (repeated delimiters) are legal padding
                results.append(decode_body(chunk))
            start = end + 1
        del pending[:start]
        limit = MAX_BODY_BYTES + 2
        if len(pending) > limit:
            self._overflowed += len(pending)
            pending.clear()
        return results


# --- messages ---------------------------------------------------------------------------------

_WHEELS = struct.Struct("<hh")
_PANTILT = struct.Struct("<hh")
_STREAM = struct.Struct("<H")
_ACK = struct.Struct("<BB")
_PONG = struct.Struct("<BHH")
_STATUS = struct.Struct("<IiiHhhHBBHH")

INT16_MIN, INT16_MAX = -32768, 32767


def _unpack(layout: struct.Struct, payload: bytes, what: str) -> tuple[int, ...]:
    if len(payload) != layout.size:
        raise ProtocolError(f"{what}: payload of {len(payload)} bytes, expected {layout.size}")
    return layout.unpack(payload)


def _int16(value: int, what: str) -> int:
    if not INT16_MIN <= value <= INT16_MAX:
        raise ProtocolError(f"{what} = {value} does not fit a signed 16-bit field")
    return value


@record(frozen=True, slots=True)
class SetWheels:
    """Wheel speeds, mm/s, positive forward."""

    left_mm_s: int
    right_mm_s: int

    def pack(self) -> bytes:
        """Payload bytes."""
        return _WHEELS.pack(_int16(self.left_mm_s, "left_mm_s"),
                            _int16(self.right_mm_s, "right_mm_s"))

    @classmethod
    def unpack(cls, payload: bytes) -> SetWheels:
        """Decode a payload."""
        return cls(*_unpack(_WHEELS, payload, "SET_WHEELS"))


@record(frozen=True, slots=True)
class SetPanTilt:
    """Head angles, centidegrees (pan positive left, tilt positive up)."""

    pan_cdeg: int
    tilt_cdeg: int

    def pack(self) -> bytes:
        """Payload bytes."""
        return _PANTILT.pack(_int16(self.pan_cdeg, "pan_cdeg"), _int16(self.tilt_cdeg, "tilt_cdeg"))

    @classmethod
    def unpack(cls, payload: bytes) -> SetPanTilt:
        """Decode a payload."""
        return cls(*_unpack(_PANTILT, payload, "SET_PANTILT"))


@record(frozen=True)
class SetStream:
    """Status stream period, ms; 0 turns the stream off."""

    period_ms: int

    def pack(self) -> bytes:
        """Payload bytes."""
        return _STREAM.pack(self.period_ms)

    @classmethod
    def unpack(cls, payload: bytes) -> SetStream:
        """Decode a payload."""
        return cls(*_unpack(_STREAM, payload, "SET_STREAM"))


@record(frozen=True, slots=True)
class Ack:
    """The board's answer to a command: which type it acknowledges and the result."""

    acked_type: int
    result: int

    def pack(self) -> bytes:
        """Payload bytes."""
        return _ACK.pack(self.acked_type, self.result)

    @classmethod
    def unpack(cls, payload: bytes) -> Ack:
        """Decode a payload."""
        return cls(*_unpack(_ACK, payload, "ACK"))


@record(frozen=True)
class Pong:
    """The reply to PING: protocol and firmware versions and the board's motor watchdog."""

    protocol_version: int
    firmware_version: int
    watchdog_ms: int

    def pack(self) -> bytes:
        """Payload bytes."""
        return _PONG.pack(self.protocol_version, self.firmware_version, self.watchdog_ms)

    @classmethod
    def unpack(cls, payload: bytes) -> Pong:
        """Decode a payload."""
        return cls(*_unpack(_PONG, payload, "PONG"))


@record(frozen=True, slots=True)
class Status:
    """One status report of the board (both STATUS and STATUS_STREAM carry it)."""

    uptime_ms: int  # u32, wraps after 49 days; a jump backwards means the board restarted
    left_ticks: int  # cumulative encoder ticks since the board started, i32, wraps
    right_ticks: int
    ticks_per_100mm: int
    pan_cdeg: int  # measured head angles
    tilt_cdeg: int
    battery_mv: int
    flags: int  # StatusFlags
    faults: int  # BoardFaults
    command_age_ms: int  # since the last valid command, saturating at 65535
    rx_errors: int  # bad frames the board received, u16, wraps

    def pack(self) -> bytes:
        """Payload bytes."""
        return _STATUS.pack(self.uptime_ms & 0xFFFFFFFF, self.left_ticks, self.right_ticks,
                            self.ticks_per_100mm, self.pan_cdeg, self.tilt_cdeg,
                            self.battery_mv, self.flags, self.faults,
                            min(self.command_age_ms, 0xFFFF), self.rx_errors & 0xFFFF)

    @classmethod
    def unpack(cls, payload: bytes) -> Status:
        """Decode a payload; a zero ticks_per_100mm is refused (it would divide by zero)."""
        status = cls(*_unpack(_STATUS, payload, "STATUS"))
        if status.ticks_per_100mm == 0:
            raise ProtocolError("STATUS: ticks_per_100mm is 0")
        return status

    @property
    def ticks_per_mm(self) -> float:
        """Encoder resolution."""
        return self.ticks_per_100mm / 100.0


def int32_delta(new: int, old: int) -> int:
    """``new - old`` for cumulative signed 32-bit counters that may have wrapped."""
    return ((new - old + 0x80000000) & 0xFFFFFFFF) - 0x80000000


def describe(frame: RawFrame) -> str:
    """A one-line human reading of a frame, for the ``trace`` log."""
    try:
        name = MsgType(frame.msg_type).name
    except ValueError:
        return f"type=0x{frame.msg_type:02x} seq={frame.seq} payload={frame.payload.hex(' ')}"
    decoders: dict[int, type[SetWheels | SetPanTilt | SetStream | Ack | Pong | Status]] = {
        MsgType.SET_WHEELS: SetWheels, MsgType.SET_PANTILT: SetPanTilt,
        MsgType.SET_STREAM: SetStream, MsgType.ACK: Ack, MsgType.PONG: Pong,
        MsgType.STATUS: Status, MsgType.STATUS_STREAM: Status,
    }
    decoder = decoders.get(frame.msg_type)
    if decoder is None:
        return f"{name} seq={frame.seq}"
    try:
        message = decoder.unpack(frame.payload)
    except ProtocolError as exc:
        return f"{name} seq={frame.seq} undecodable: {exc}"
    fields = " ".join(f"{f.name}={getattr(message, f.name)}" for f in dataclasses.fields(message))
    return f"{name} seq={frame.seq} {fields}"
