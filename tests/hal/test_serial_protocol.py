"""The motor board protocol: CRC, COBS, frames and messages, byte for byte."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from robotd.hal import protocol as p


def test_crc_matches_the_ccitt_false_check_value() -> None:
    assert p.crc16_ccitt(b"123456789") == 0x29B1
    assert p.crc16_ccitt(b"") == 0xFFFF


@given(st.binary(max_size=600))
def test_cobs_round_trips_and_never_emits_a_zero(data: bytes) -> None:
    encoded = p.cobs_encode(data)
    assert 0 not in encoded
    assert len(encoded) <= len(data) + 1 + len(data) // 254 + 1
    assert p.cobs_decode(encoded) == data


def test_cobs_known_vectors() -> None:
    # From the COBS paper / Wikipedia's examples.
    assert p.cobs_encode(b"\x00") == b"\x01\x01"
    assert p.cobs_encode(b"\x00\x00") == b"\x01\x01\x01"
    assert p.cobs_encode(b"\x11\x22\x00\x33") == b"\x03\x11\x22\x02\x33"
    assert p.cobs_encode(b"\x11\x00\x00\x00") == b"\x02\x11\x01\x01\x01"


@pytest.mark.parametrize("bad", [b"\x05\x11", b"\x02\x00", b"\x00"])
def test_cobs_rejects_malformed_blocks(bad: bytes) -> None:
    with pytest.raises(p.ProtocolError):
        p.cobs_decode(bad)


def test_a_set_wheels_frame_is_byte_exact() -> None:
    # The example of docs/protocol.md: SET_WHEELS seq 5, left 100, right -100.
    frame = p.encode_frame(p.MsgType.SET_WHEELS, 5, p.SetWheels(100, -100).pack())
    assert frame.hex(" ") == "04 02 05 64 05 9c ff 52 76 00"


@given(st.integers(0, 255), st.integers(0, 255), st.binary(max_size=60))
def test_frames_round_trip_through_the_reader(msg_type: int, seq: int, payload: bytes) -> None:
    frame = p.encode_frame(msg_type, seq, payload)
    reader = p.FrameReader()
    # Byte by byte: a frame split across reads is reassembled.
    results = [r for byte in frame for r in reader.feed(bytes([byte]))]
    assert results == [p.RawFrame(msg_type, seq, payload)]


def test_the_reader_resynchronises_after_garbage_and_reports_it() -> None:
    good = p.encode_frame(p.MsgType.PING, 1)
    reader = p.FrameReader()
    results = reader.feed(b"\x13\x37\x00" + good + b"\x00\x00" + good)
    assert results[0] == p.BadFrame("cobs", 2)
    assert results[1:] == [p.RawFrame(p.MsgType.PING, 1, b"")] * 2


def test_a_flipped_bit_is_a_crc_error() -> None:
    frame = bytearray(p.encode_frame(p.MsgType.SET_WHEELS, 9, p.SetWheels(0x1111, 0x2222).pack()))
    frame[3] ^= 0x01
    (result,) = p.FrameReader().feed(bytes(frame))
    assert isinstance(result, p.BadFrame)
    assert result.reason == "crc"


def test_an_endless_run_without_delimiter_costs_bounded_memory() -> None:
    reader = p.FrameReader()
    for _ in range(100):
        assert reader.feed(b"\x55" * 1000) == []
    assert len(reader._pending) <= p.MAX_BODY_BYTES + 2
    (result,) = reader.feed(b"\x00")
    assert result == p.BadFrame("long", 100_000)
    assert reader.feed(p.encode_frame(p.MsgType.PING, 3)) == [p.RawFrame(1, 3, b"")]


def test_short_frames_are_bad() -> None:
    assert p.FrameReader().feed(b"\x02\x01\x00") == [p.BadFrame("short", 2)]


def test_encode_refuses_an_oversized_frame() -> None:
    with pytest.raises(p.ProtocolError):
        p.encode_frame(p.MsgType.PING, 0, bytes(100))


def test_the_largest_payload_decodes_and_one_byte_more_does_not() -> None:
    # 60 payload bytes is the protocol's limit both ways: what encode refuses, decode refuses.
    largest = p.encode_frame(p.MsgType.PING, 1, bytes(range(1, 61)))
    assert p.FrameReader().feed(largest) == [p.RawFrame(p.MsgType.PING, 1, bytes(range(1, 61)))]
    body = bytes([p.MsgType.PING, 1, *range(1, 62)])  # 61 payload bytes, built by hand
    too_long = p.cobs_encode(body + p.crc16_ccitt(body).to_bytes(2, "little")) + p.DELIMITER
    [bad] = p.FrameReader().feed(too_long)
    assert isinstance(bad, p.BadFrame) and bad.reason == "long"


def test_status_round_trips_with_explicit_widths() -> None:
    status = p.Status(uptime_ms=123456, left_ticks=-5, right_ticks=2**31 - 1,
                      ticks_per_100mm=200, pan_cdeg=-9000, tilt_cdeg=2000, battery_mv=8123,
                      flags=int(p.StatusFlags.CHARGING | p.StatusFlags.WATCHDOG_STOPPED),
                      faults=int(p.BoardFaults.LOW_BATTERY), command_age_ms=70000,
                      rx_errors=3)
    payload = status.pack()
    assert len(payload) == 26
    decoded = p.Status.unpack(payload)
    assert decoded.command_age_ms == 0xFFFF  # saturates
    assert decoded.left_ticks == -5 and decoded.right_ticks == 2**31 - 1
    assert decoded.ticks_per_mm == 2.0


def test_messages_refuse_wrong_lengths_and_values() -> None:
    with pytest.raises(p.ProtocolError):
        p.SetWheels.unpack(b"\x00\x00\x00")
    with pytest.raises(p.ProtocolError):
        p.SetWheels(40000, 0).pack()
    with pytest.raises(p.ProtocolError):
        p.Status.unpack(p.Status(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack())  # 0 ticks per mm
    assert p.Pong.unpack(p.Pong(1, 0x0100, 300).pack()) == p.Pong(1, 256, 300)
    assert p.Ack.unpack(p.Ack(2, 0).pack()) == p.Ack(2, 0)
    assert p.SetStream.unpack(p.SetStream(20).pack()) == p.SetStream(20)
    assert p.SetPanTilt.unpack(p.SetPanTilt(-1, 1).pack()) == p.SetPanTilt(-1, 1)


def test_int32_delta_handles_wrap_around() -> None:
    assert p.int32_delta(5, 3) == 2
    assert p.int32_delta(-2**31, 2**31 - 1) == 1
    assert p.int32_delta(2**31 - 1, -2**31) == -1


def test_describe_reads_frames_for_the_trace() -> None:
    text = p.describe(p.RawFrame(p.MsgType.SET_WHEELS, 4, p.SetWheels(10, -10).pack()))
    assert text == "SET_WHEELS seq=4 left_mm_s=10 right_mm_s=-10"
    assert p.describe(p.RawFrame(0x42, 1, b"\x01")) == "type=0x42 seq=1 payload=01"
    assert "undecodable" in p.describe(p.RawFrame(p.MsgType.ACK, 1, b""))
    assert p.describe(p.RawFrame(p.MsgType.PING, 7, b"")) == "PING seq=7"
    pong = p.RawFrame(p.MsgType.PONG, 8, p.Pong(1, 3, 300).pack())
    assert p.describe(pong) == "PONG seq=8 protocol_version=1 firmware_version=3 watchdog_ms=300"
