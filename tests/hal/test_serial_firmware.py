"""The firmware emulator's logic, driven directly (no pty): the board's side of the protocol."""

from __future__ import annotations

from robotd.hal import protocol as p
from sim_hal.firmware import Firmware, KinematicPlant


def _send(fw: Firmware, msg_type: int, seq: int, payload: bytes, now_s: float) -> list[p.RawFrame]:
    out = fw.receive(p.encode_frame(msg_type, seq, payload), now_s)
    frames = p.FrameReader().feed(out)
    assert all(isinstance(f, p.RawFrame) for f in frames)
    return [f for f in frames if isinstance(f, p.RawFrame)]


def test_ping_answers_pong_with_versions_and_watchdog() -> None:
    fw = Firmware(KinematicPlant())
    (pong,) = _send(fw, p.MsgType.PING, 17, b"", 0.0)
    assert (pong.msg_type, pong.seq) == (p.MsgType.PONG, 17)
    assert p.Pong.unpack(pong.payload) == p.Pong(p.PROTOCOL_VERSION, 0x0100, 300)


def test_commands_are_acknowledged_with_their_seq_and_result() -> None:
    fw = Firmware(KinematicPlant())
    (ack,) = _send(fw, p.MsgType.SET_WHEELS, 3, p.SetWheels(100, 100).pack(), 0.0)
    assert (ack.msg_type, ack.seq) == (p.MsgType.ACK, 3)
    assert p.Ack.unpack(ack.payload) == p.Ack(p.MsgType.SET_WHEELS, p.AckResult.OK)
    (ack,) = _send(fw, p.MsgType.SET_WHEELS, 4, p.SetWheels(5000, 0).pack(), 0.0)
    assert p.Ack.unpack(ack.payload).result == p.AckResult.BAD_VALUE
    (ack,) = _send(fw, p.MsgType.SET_PANTILT, 5, p.SetPanTilt(9500, 0).pack(), 0.0)
    assert p.Ack.unpack(ack.payload).result == p.AckResult.BAD_VALUE
    (ack,) = _send(fw, p.MsgType.SET_PANTILT, 6, b"\x01", 0.0)
    assert p.Ack.unpack(ack.payload).result == p.AckResult.BAD_LENGTH
    (ack,) = _send(fw, 0x33, 7, b"", 0.0)
    assert p.Ack.unpack(ack.payload) == p.Ack(0x33, p.AckResult.UNKNOWN_TYPE)


def test_the_watchdog_stops_the_motors_300_ms_after_the_last_wheel_command() -> None:
    plant = KinematicPlant()
    fw = Firmware(plant)
    _send(fw, p.MsgType.SET_WHEELS, 1, p.SetWheels(200, 200).pack(), 0.0)
    fw.poll(0.29)
    assert fw.wheel_command == (200, 200) and not fw.watchdog_tripped
    fw.poll(0.31)
    assert fw.watchdog_tripped and fw.wheel_command == (0, 0)
    for step in range(1, 50):  # the plant coasts to a stop
        fw.poll(0.31 + step * 0.02)
    assert plant.speed_mm_s == (0.0, 0.0)
    status = p.Status.unpack(_send(fw, p.MsgType.GET_STATUS, 9, b"", 1.3)[0].payload)
    assert status.flags & p.StatusFlags.WATCHDOG_STOPPED
    assert status.command_age_ms == 1300


def test_a_ping_does_not_feed_the_motor_watchdog() -> None:
    fw = Firmware(KinematicPlant())
    _send(fw, p.MsgType.SET_WHEELS, 1, p.SetWheels(100, 100).pack(), 0.0)
    for i in range(1, 5):
        _send(fw, p.MsgType.PING, 1 + i, b"", i * 0.1)
        fw.poll(i * 0.1)
    assert fw.watchdog_tripped


def test_the_stream_sends_status_at_its_period_and_counts_its_own_seq() -> None:
    fw = Firmware(KinematicPlant())
    _send(fw, p.MsgType.SET_STREAM, 1, p.SetStream(20).pack(), 0.0)
    reader = p.FrameReader()
    frames = []
    for ms in range(0, 201, 5):
        frames += reader.feed(fw.poll(ms / 1000))
    assert len(frames) == 11  # t = 0, 20, ..., 200 ms
    assert all(isinstance(f, p.RawFrame) and f.msg_type == p.MsgType.STATUS_STREAM
               for f in frames)
    assert [f.seq for f in frames if isinstance(f, p.RawFrame)] == list(range(1, 12))
    _send(fw, p.MsgType.SET_STREAM, 2, p.SetStream(0).pack(), 0.2)
    assert fw.poll(0.5) == b""


def test_encoder_ticks_follow_the_wheels() -> None:
    plant = KinematicPlant(accel_mm_s2=1e9)  # no ramp: exact distances
    fw = Firmware(plant)
    _send(fw, p.MsgType.SET_WHEELS, 1, p.SetWheels(100, -50).pack(), 0.0)
    for ms in range(10, 201, 10):
        fw.poll(ms / 1000)
    status = fw.status(0.2)
    assert status.left_ticks == 40 and status.right_ticks == -20  # 20 mm, -10 mm at 2/mm


def test_mute_and_corrupt_crc_faults() -> None:
    fw = Firmware(KinematicPlant())
    fw.mute = True
    assert fw.receive(p.encode_frame(p.MsgType.PING, 1), 0.0) == b""
    fw.mute = False
    fw.corrupt_crc = True
    out = fw.receive(p.encode_frame(p.MsgType.PING, 2), 0.0)
    assert p.FrameReader().feed(out) == [p.BadFrame("crc", len(out) - 1)]


def test_bad_frames_are_counted_in_the_status() -> None:
    fw = Firmware(KinematicPlant())
    fw.receive(b"\x01\x02\x03\x00\xff\x00", 0.0)
    assert fw.status(0.0).rx_errors == 2
