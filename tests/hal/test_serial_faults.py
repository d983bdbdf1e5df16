"""The faults the serial backend survives, each through the emulator on a real pty.

On each: the wheels are commanded to stop (by the board's own watchdog and by the backend),
the HAL keeps answering, the devices' ``fault`` says what is wrong, the link reconnects with
backoff, and it recovers with fresh data.
"""

from __future__ import annotations

import os
import time

import pytest

from robotd.hal.serial_board import SerialDrive


def _drive_forward(hal, board, wait_for) -> SerialDrive:
    drive = hal.drive
    assert isinstance(drive, SerialDrive)
    assert wait_for(lambda: hal.faults() == {})
    drive.set_wheel_speeds(150.0, 150.0)
    assert wait_for(lambda: board.firmware.wheel_command == (150, 150))
    return drive


def _assert_stopped_and_answering(hal, board, drive, wait_for, fault_text: str) -> None:
    assert wait_for(lambda: drive.fault is not None and fault_text in drive.fault), drive.fault
    # The backend stops commanding the wheels, and a command during the fault is dropped.
    assert drive.link.wheel_target() == (0, 0)
    drive.set_wheel_speeds(200.0, 200.0)
    assert drive.link.wheel_target() == (0, 0)
    # The board's own watchdog has stopped the motors (no wheel command for 0.3 s).
    assert wait_for(lambda: board.firmware.wheel_command == (0, 0))
    # The HAL keeps answering with the last known values; every device reports the fault.
    drive.odometry()
    hal.pantilt.angles()
    hal.power.status()
    faults = hal.faults()
    assert set(faults) >= {"drive", "pantilt", "power"}
    assert faults["drive"].startswith("serial: ") and faults["drive"].endswith("(reconnecting)")


def _assert_recovers(hal, board, drive, wait_for, connects_before: int) -> None:
    assert wait_for(lambda: drive.fault is None, 4.0), drive.fault
    assert drive.link.stats.connects > connects_before
    before = drive.odometry()
    drive.set_wheel_speeds(100.0, 100.0)
    assert wait_for(lambda: board.firmware.wheel_command == (100, 100))
    assert wait_for(lambda: drive.odometry().left_mm > before.left_mm + 5)
    assert drive.odometry().stamp_s > before.stamp_s


def test_a_healthy_link_drives_reads_odometry_head_and_battery(linked, wait_for) -> None:
    hal, board, plant = linked
    drive = _drive_forward(hal, board, wait_for)
    assert wait_for(lambda: drive.odometry().left_mm > 30)
    hal.pantilt.set_angles(45.0, -10.0)
    assert wait_for(lambda: hal.pantilt.angles() == (45.0, -10.0))
    status = hal.power.status()
    assert abs(status.voltage_v - plant.voltage_v) < 0.01 and not status.charging
    odo = drive.odometry()
    # The stream (20 Hz) is at most 50 ms old: 7.5 mm at 150 mm/s.
    assert abs(odo.left_mm - plant.distance_mm[0]) < 10
    # The keepalive keeps the board's watchdog fed while the speed does not change.
    assert wait_for(lambda: drive.link.stats.frames_tx > 12, 1.0)
    assert not board.firmware.watchdog_tripped
    assert drive.link.stats.bad_frames == 0


def test_the_device_vanishing_and_coming_back(linked, wait_for) -> None:
    hal, board, _ = linked
    drive = _drive_forward(hal, board, wait_for)
    connects = drive.link.stats.connects
    board.vanish()
    assert not os.path.exists(board.path)
    _assert_stopped_and_answering(hal, board, drive, wait_for, "serial: ")
    assert wait_for(lambda: "cannot open" in (drive.fault or ""))
    odo_during = drive.odometry()
    board.come_back()
    _assert_recovers(hal, board, drive, wait_for, connects)
    # Odometry continued from where it was, across the reconnect.
    assert drive.odometry().left_mm >= odo_during.left_mm


def test_garbage_bytes(linked_slow_to_reconnect, wait_for) -> None:
    hal, board, _ = linked_slow_to_reconnect
    drive = _drive_forward(hal, board, wait_for)
    connects = drive.link.stats.connects
    # A few stray bytes are shrugged off ...
    board.inject(b"\x55\xaa\x00")
    assert wait_for(lambda: drive.link.stats.bad_frames == 1)
    assert drive.fault is None
    # ... a burst of garbage resets the link.  (The burst goes out ahead of the board's next
    # frame; on a loaded machine a burst can straddle the link's window of bad frames, so it
    # is sent again until the link has seen one whole.)
    for _ in range(5):
        for _ in range(8):
            board.inject(os.urandom(12).replace(b"\x00", b"\x01") + b"\x00")
        if wait_for(lambda: drive.fault is not None and "garbage" in drive.fault, 1.0):
            break
    _assert_stopped_and_answering(hal, board, drive, wait_for, "garbage on the line")
    _assert_recovers(hal, board, drive, wait_for, connects)


def test_crc_errors(linked, wait_for) -> None:
    hal, board, _ = linked
    drive = _drive_forward(hal, board, wait_for)
    connects = drive.link.stats.connects
    board.corrupt_crc = True
    _assert_stopped_and_answering(hal, board, drive, wait_for, "serial: CRC errors")
    assert drive.link.stats.crc_errors >= 5
    board.corrupt_crc = False
    _assert_recovers(hal, board, drive, wait_for, connects)


def test_a_board_whose_every_reply_is_damaged_is_not_called_silent(linked, wait_for) -> None:
    hal, board, _ = linked
    drive = _drive_forward(hal, board, wait_for)
    board.mute = True  # nothing at all for a moment: the link drops ...
    assert wait_for(lambda: "no reply" in (drive.fault or ""))
    board.corrupt_crc = True  # ... and reconnects to a board whose replies all fail their CRC
    board.mute = False
    assert wait_for(lambda: "no valid reply" in (drive.fault or "")
                    or "CRC errors" in (drive.fault or "")), drive.fault
    board.corrupt_crc = False
    assert wait_for(lambda: drive.fault is None, 4.0)


def test_a_board_that_stops_answering(linked, wait_for) -> None:
    hal, board, _ = linked
    drive = _drive_forward(hal, board, wait_for)
    connects = drive.link.stats.connects
    board.mute = True
    _assert_stopped_and_answering(hal, board, drive, wait_for, "serial: no reply for 0.3 s")
    failures = drive.link.stats.failures
    # While it stays silent the link keeps trying, with growing delays (capped at 0.2 s here).
    assert wait_for(lambda: drive.link.stats.failures >= failures + 2, 3.0)
    board.mute = False
    _assert_recovers(hal, board, drive, wait_for, connects)


def test_the_board_restarting_rebases_odometry(linked, wait_for) -> None:
    hal, board, _ = linked
    drive = _drive_forward(hal, board, wait_for)
    assert wait_for(lambda: drive.odometry().left_mm > 20)
    before = drive.odometry().left_mm
    with board.lock:
        board.firmware.reboot(board.firmware._last_step_s)
    assert wait_for(lambda: drive.link.stats.board_resets == 1)
    # No jump backwards: the host's cumulative odometry goes on from where it was.
    assert drive.odometry().left_mm >= before


def test_tick_side_calls_never_block_through_a_fault_cycle(linked, wait_for) -> None:
    hal, board, _ = linked
    drive = _drive_forward(hal, board, wait_for)
    took_s: list[float] = []

    def tick() -> None:
        started = time.perf_counter()
        drive.set_wheel_speeds(100.0, 100.0)
        drive.odometry()
        hal.pantilt.set_angles(10.0, 0.0)
        hal.pantilt.angles()
        hal.power.status()
        hal.faults()
        took_s.append(time.perf_counter() - started)

    def run_ticks(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            tick()
            time.sleep(0.01)

    run_ticks(0.2)
    board.mute = True
    run_ticks(0.5)
    board.mute = False
    board.vanish()
    run_ticks(0.4)
    board.come_back()
    assert wait_for(lambda: (tick(), drive.fault is None)[1])
    # A call that waited for the device would wait a read timeout or a reconnect (0.1 s and
    # more), and so would every call through the fault: nearly all must be quick, and none
    # that long.  (A few slow ones are the shared machine's scheduling, not the link.)
    took_s.sort()
    assert took_s[int(len(took_s) * 0.95)] < 0.005, f"p95 {took_s[int(len(took_s) * 0.95)]}"
    assert took_s[-1] < 0.1, f"a tick-side call took {took_s[-1] * 1000:.1f} ms"


def test_an_internal_error_in_the_io_thread_is_a_fault_and_the_link_recovers(
        linked, wait_for, monkeypatch) -> None:
    hal, board, _ = linked
    drive = _drive_forward(hal, board, wait_for)
    link = drive.link
    connects = link.stats.connects
    real_handle = link._handle
    failed = []

    def handle_once_broken(item, now):  # a bug met once, in the middle of the I/O
        if not failed:
            failed.append(item)
            raise KeyError("a bug")
        real_handle(item, now)

    monkeypatch.setattr(link, "_handle", handle_once_broken)
    _assert_stopped_and_answering(hal, board, drive, wait_for, "serial: internal error, KeyError")
    assert link._thread is not None and link._thread.is_alive()
    _assert_recovers(hal, board, drive, wait_for, connects)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_dead_io_thread_is_a_fault_not_a_frozen_healthy_board(linked, wait_for,
                                                                monkeypatch) -> None:
    hal, board, _ = linked
    drive = _drive_forward(hal, board, wait_for)
    link = drive.link
    thread = link._thread
    assert thread is not None
    # Past every guard (here: the guard's own fault handling breaks), the thread ends.
    monkeypatch.setattr(link, "_service", lambda: (_ for _ in ()).throw(KeyboardInterrupt()))
    assert wait_for(lambda: not thread.is_alive())
    assert drive.fault == "serial: the I/O thread stopped (restart robotd)"
    assert hal.faults()["drive"] == drive.fault


def test_no_other_process_opens_the_tty_while_the_link_has_it(linked, tmp_path) -> None:
    import errno
    import subprocess
    import sys

    if os.geteuid() != 0:
        pytest.skip("needs root to try the open as another user")
    _, board, _ = linked
    tty = os.path.realpath(board.path)
    os.chmod(tty, 0o666)  # so that only TIOCEXCL can refuse "nobody"
    code = ("import os, sys\n"
            "os.setgid(65534); os.setuid(65534)\n"
            "try:\n"
            f"    os.close(os.open({tty!r}, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK))\n"
            "except OSError as exc:\n"
            "    sys.exit(exc.errno)\n")
    result = subprocess.run([sys.executable, "-c", code], check=False, timeout=30)
    assert result.returncode == errno.EBUSY  # a plain reader is kept out


def test_a_port_that_reads_nothing_says_another_reader_may_have_it() -> None:
    import serial

    from robotd.hal.serial_link import _lost_reason

    exc = serial.SerialException("device reports readiness to read but returned no data "
                                 "(device disconnected or multiple access on port?)")
    assert "another process reading it?" in _lost_reason(exc)
    assert _lost_reason(OSError(5, "EIO")) == "serial: device lost (reconnecting)"
