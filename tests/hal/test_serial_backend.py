"""The ``serial://`` backend: URLs, opening, tracing, polling, closing."""

from __future__ import annotations

import dataclasses
import logging

import pytest

from robotd.clock import SimClock
from robotd.errors import HalError
from robotd.hal import protocol as p
from robotd.hal.registry import create_hal
from robotd.hal.serial_board import SerialDrive, create_robot, link_from_url, port_of
from robotd.hal.url import HalUrl
from sim_hal.firmware import FirmwareConfig, KinematicPlant
from sim_hal.pty_link import PtyBoard, create_linked_robot


@pytest.mark.parametrize(("url", "port"), [
    ("serial:///dev/ttyUSB0", "/dev/ttyUSB0"),
    ("serial:///dev/ttyUSB0?baud=9600", "/dev/ttyUSB0"),
    ("serial://loop://", "loop://"),
    ("serial://socket://127.0.0.1:7777?baud=115200", "socket://127.0.0.1:7777"),
    ("serial://spy:///dev/ttyACM0", "spy:///dev/ttyACM0"),
])
def test_port_of(url: str, port: str) -> None:
    assert port_of(HalUrl.parse(url)) == port


@pytest.mark.parametrize(("url", "message"), [
    ("serial://", "names no serial device"),
    ("serial://ttyUSB0", "three slashes"),
    ("serial:///dev/ttyUSB0?baud=12345", "not a standard rate"),
    ("serial:///dev/ttyUSB0?baud=fast", "not an integer"),
    ("serial:///dev/ttyUSB0?bauds=9600", "unknown parameter"),
    ("serial:///dev/ttyUSB0?status_hz=-1", "outside"),
    ("serial:///dev/ttyUSB0?reply_timeout_ms=5", "outside"),
    ("serial:///dev/ttyUSB0?camera=nope://x", "no camera backend"),
    # a status every 0.5 s would fault a link whose reply time-out is 0.5 s, every time
    ("serial:///dev/ttyUSB0?status_hz=2", "give at least 4 Hz"),
    ("serial:///dev/ttyUSB0?status_hz=2&reply_timeout_ms=900", "give at least 2.2"),
])
def test_bad_urls_are_one_line_errors(url: str, message: str, settings) -> None:
    with pytest.raises(HalError, match=message):
        create_hal(url, settings)


def test_a_slow_stream_with_a_long_enough_time_out_and_polling_are_fine(settings) -> None:
    for url in ("serial:///dev/x?status_hz=2&reply_timeout_ms=1000",
                "serial:///dev/x?status_hz=0"):
        link_from_url(HalUrl.parse(url), settings)


def test_a_real_board_refuses_simulated_time(settings) -> None:
    fast = dataclasses.replace(settings, clock=SimClock())
    with pytest.raises(HalError, match="drop --fast"):
        create_hal("serial:///dev/ttyUSB0", fast)


def test_url_parameters_reach_the_link(settings) -> None:
    link = link_from_url(HalUrl.parse("serial:///dev/x?baud=57600&status_hz=25&trace=1"
                                      "&reply_timeout_ms=800"), settings)
    assert (link.baud, link.trace) == (57600, True)
    assert link.timing.status_hz == 25 and link.timing.reply_timeout_s == 0.8


def test_the_camera_comes_from_the_url_or_the_override(settings, tmp_path) -> None:
    hal = create_hal("serial:///dev/ttyUSB0", settings)
    assert type(hal.camera).__name__ == "V4l2Camera"
    assert hal.camera.device == "/dev/video0"
    hal = create_hal("serial:///dev/ttyUSB0?camera=v4l2:///dev/video2", settings)
    assert hal.camera.device == "/dev/video2"
    video = tmp_path / "run.avi"
    hal = create_hal("serial:///dev/ttyUSB0", settings, camera_url=f"file://{video}")
    assert type(hal.camera).__name__ == "FileCamera"
    assert not hal.drive.is_open  # nothing was opened by building it


def test_a_missing_device_fails_open_with_a_clear_message(settings, tmp_path, stub_camera) -> None:
    hal = create_robot(HalUrl.parse(f"serial://{tmp_path}/ttyNONE"), settings)
    hal.camera = stub_camera()
    with pytest.raises(HalError, match=r"cannot open serial port .*ttyNONE: No such file"):
        hal.open()
    assert not hal.power.is_open and not hal.drive.is_open
    hal.close()


def test_the_port_is_exclusive(linked, settings, fast_timing) -> None:
    _, board, _ = linked
    other = create_robot(HalUrl.parse(f"serial://{board.path}"), settings, timing=fast_timing)
    with pytest.raises(HalError, match="cannot open serial port"):
        other.drive.open()


def test_a_silent_board_opens_with_a_fault_not_an_exception(settings, wait_for,
                                                            fast_timing) -> None:
    board = PtyBoard(KinematicPlant())
    board.mute = True
    with board:
        drive = create_robot(HalUrl.parse(f"serial://{board.path}"), settings,
                             timing=fast_timing).drive
        drive.open()
        try:
            assert drive.fault is not None
            assert wait_for(lambda: drive.fault == "serial: no reply for 0.3 s (reconnecting)")
            assert drive.odometry().left_mm == 0.0
        finally:
            drive.close()


def test_closing_stops_the_wheels_and_is_idempotent(settings, wait_for, fast_timing,
                                                    stub_camera) -> None:
    plant = KinematicPlant()
    hal, board = create_linked_robot(plant, stub_camera(), settings, timing=fast_timing)
    hal.open()
    hal.drive.set_wheel_speeds(120.0, -120.0)
    assert wait_for(lambda: board.firmware.wheel_command == (120, -120))
    firmware = board.firmware
    hal.close()
    assert firmware.wheel_command == (0, 0) and not firmware.watchdog_tripped  # told, not timed out
    hal.close()
    assert board.pty_name == ""


def test_trace_logs_every_frame(settings, wait_for, caplog, fast_timing) -> None:
    caplog.set_level(logging.INFO, logger="robotd.hal.serial.trace")
    with PtyBoard(KinematicPlant()) as board:
        drive = create_robot(HalUrl.parse(f"serial://{board.path}?trace=1"), settings,
                             timing=fast_timing).drive
        with drive:
            drive.set_wheel_speeds(10.0, 20.0)
            assert wait_for(lambda: any("SET_WHEELS" in r.message and "left_mm_s=10" in
                                        r.message for r in caplog.records))
    messages = [r.message for r in caplog.records]
    assert any(m.startswith("tx PING seq=") for m in messages)
    assert any(m.startswith("rx PONG seq=") for m in messages)
    assert any(m.startswith("rx STATUS_STREAM seq=") for m in messages)


def test_polled_status_when_the_stream_is_off(settings, wait_for, fast_timing) -> None:
    with PtyBoard(KinematicPlant()) as board:
        drive = create_robot(HalUrl.parse(f"serial://{board.path}?status_hz=0"), settings,
                             timing=fast_timing).drive
        assert isinstance(drive, SerialDrive)
        with drive:
            assert not board.firmware.streaming
            drive.set_wheel_speeds(100.0, 100.0)
            assert wait_for(lambda: drive.odometry().left_mm > 10)
            assert drive.fault is None


def test_a_board_of_another_protocol_version_is_a_fault(settings, wait_for, fast_timing) -> None:
    config = FirmwareConfig(protocol_version=p.PROTOCOL_VERSION + 1)
    with PtyBoard(KinematicPlant(), config=config) as board:
        drive = create_robot(HalUrl.parse(f"serial://{board.path}"), settings,
                             timing=fast_timing).drive
        with drive:
            expected = f"protocol v{p.PROTOCOL_VERSION + 1}"
            assert wait_for(lambda: expected in (drive.fault or ""))


def test_board_fault_bits_reach_the_devices(linked, wait_for) -> None:
    hal, _, plant = linked
    assert wait_for(lambda: hal.faults() == {})
    plant.voltage_v = 6.0
    assert wait_for(lambda: hal.power.fault == "board: low battery")
    assert hal.drive.fault is None
    plant.bumper_contacts = (True, False)
    assert wait_for(lambda: hal.drive.bumpers() == (True, False))


def test_ports_select_cannot_watch_fall_back_to_polling(settings, wait_for, fast_timing,
                                                       monkeypatch, tmp_path) -> None:
    monkeypatch.setattr("robotd.hal.serial_link._selectable_fd", lambda port: None)
    # A stable link, as udev gives the real board: the pty that comes back may have another
    # number (the parallel tests make ptys too).
    with PtyBoard(KinematicPlant(), link_path=tmp_path / "ttyROBOT") as board:
        drive = create_robot(HalUrl.parse(f"serial://{board.path}"), settings,
                             timing=fast_timing).drive
        with drive:
            drive.set_wheel_speeds(80.0, 80.0)
            assert wait_for(lambda: board.firmware.wheel_command == (80, 80))
            assert wait_for(lambda: drive.odometry().left_mm > 5)
            board.vanish()
            assert wait_for(lambda: drive.fault is not None)
            board.come_back()
            assert wait_for(lambda: drive.fault is None)


def test_loop_url_opens_through_serial_for_url(settings, wait_for, fast_timing) -> None:
    # loop:// echoes the host's own commands: frames arrive, but nothing answers the PING.
    # The whole pyserial URL path (and the polled reading) is exercised.
    drive = create_robot(HalUrl.parse("serial://loop://"), settings, timing=fast_timing).drive
    with drive:
        assert wait_for(lambda: drive.fault == "serial: PING not acknowledged for 0.3 s "
                                               "(reconnecting)")
        assert drive.link.stats.frames_rx > 0
