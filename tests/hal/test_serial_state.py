"""The serial link's bookkeeping: outstanding commands, odometry from ticks, bad-frame bursts."""

from __future__ import annotations

import pytest

from robotd.hal import protocol as p
from robotd.hal.serial_state import (
    BadFrameWindow,
    CommandTracker,
    LinkTiming,
    TickOdometry,
    board_restarted,
    reason_of,
    result_name,
    type_name,
)


def _status(left: int, right: int, *, uptime_ms: int = 1000, per_100mm: int = 200) -> p.Status:
    return p.Status(uptime_ms, left, right, per_100mm, 0, 0, 8000, 0, 0, 0, 0)


def test_odometry_accumulates_across_wrap_rebases_and_restarts() -> None:
    odo = TickOdometry()
    assert not odo.update(_status(1000, 1000))  # the first status is the baseline
    assert (odo.left_mm, odo.right_mm) == (0.0, 0.0)
    odo.update(_status(1200, 900, uptime_ms=1100))
    assert (odo.left_mm, odo.right_mm) == (100.0, -50.0)
    odo.update(_status(2**31 - 1, 900, uptime_ms=1200))
    odo.update(_status(-2**31 + 1, 900, uptime_ms=1300))  # wrapped: +2 ticks
    assert odo.left_mm == pytest.approx(100.0 + (2**31 - 1 - 1200) / 2 + 1.0)
    before = odo.left_mm
    assert odo.update(_status(10, 10, uptime_ms=5))  # restarted: a new baseline, no jump
    assert odo.left_mm == before
    odo.rebase()
    odo.update(_status(5000, 5000, uptime_ms=50))  # after a reconnect: no jump either
    assert odo.left_mm == before
    odo.update(_status(5100, 5000, uptime_ms=60, per_100mm=100))  # resolution changed
    assert odo.left_mm == before
    odo.update(_status(5200, 5000, uptime_ms=70, per_100mm=100))
    assert odo.left_mm == before + 100.0


def test_the_uptime_wrapping_after_49_days_is_not_a_restart() -> None:
    odo = TickOdometry()
    odo.update(_status(1000, 1000, uptime_ms=2**32 - 30))
    assert not odo.update(_status(1020, 1000, uptime_ms=20))  # 50 ms later, wrapped
    assert odo.left_mm == 10.0  # and the step's odometry counts
    assert odo.update(_status(1040, 1000, uptime_ms=5))  # a real restart still is one
    assert not board_restarted(2**32 - 30, 20) and board_restarted(10**6, 200)
    assert not board_restarted(100, 200)


def test_a_restart_during_an_outage_is_seen_though_the_uptime_went_on() -> None:
    odo = TickOdometry()
    odo.update(_status(1000, 1000, uptime_ms=10_000), now_s=100.0)
    odo.update(_status(1100, 1000, uptime_ms=10_050), now_s=100.05)
    # The link drops for 8 s; the board restarts 3 s before it comes back.
    odo.rebase()
    assert odo.update(_status(50, 50, uptime_ms=13_000), now_s=108.05)
    # A reconnect without a restart: the uptime went on as the host's clock did.
    odo.rebase()
    assert not odo.update(_status(60, 60, uptime_ms=16_000), now_s=111.1)
    # On a live link a late status is no restart, however late.
    assert not odo.update(_status(70, 60, uptime_ms=16_050), now_s=115.0)
    assert board_restarted(10_050, 13_000, elapsed_ms=8000.0)
    assert not board_restarted(10_050, 18_000, elapsed_ms=8000.0)


def test_commands_retry_then_become_overdue() -> None:
    timing = LinkTiming(ack_timeout_s=0.05, retries=2, reply_timeout_s=0.5)
    tracker = CommandTracker(timing)
    tracker.sent(p.MsgType.SET_PANTILT, 7, b"frame", 0.0)
    assert tracker.due_retries(0.04) == []
    assert tracker.due_retries(0.05) == [b"frame"]
    assert tracker.due_retries(0.10) == [b"frame"]
    assert tracker.due_retries(0.20) == []  # retries exhausted
    assert tracker.overdue(0.5) is None
    assert tracker.overdue(0.51) == p.MsgType.SET_PANTILT
    assert not tracker.acknowledged(p.MsgType.SET_PANTILT, 6)  # an older seq
    assert tracker.acknowledged(p.MsgType.SET_PANTILT, 7)
    assert tracker.overdue(1.0) is None and tracker.next_deadline() == float("inf")


def test_a_superseded_command_keeps_its_first_send_time() -> None:
    tracker = CommandTracker(LinkTiming(reply_timeout_s=0.5))
    for step in range(6):  # keepalives every 0.1 s that are never acknowledged
        tracker.sent(p.MsgType.SET_WHEELS, step, b"w", step * 0.1)
    assert tracker.overdue(0.55) == p.MsgType.SET_WHEELS
    assert tracker.next_deadline() == pytest.approx(0.5)


def test_a_board_slower_than_the_keepalives_is_no_fault() -> None:
    # Each command answered 0.12 s after it went out, a keepalive every 0.1 s: every answer
    # is for a command the next one has replaced, but the board is answering.
    tracker = CommandTracker(LinkTiming(reply_timeout_s=0.5))
    for step in range(30):
        now = step * 0.1
        tracker.sent(p.MsgType.SET_WHEELS, step, b"w", now)
        if step >= 2:
            assert not tracker.acknowledged(p.MsgType.SET_WHEELS, step - 2)  # late, superseded
        assert tracker.overdue(now + 0.05) is None, step
    # it stops answering: a fault 0.5 s after the newest command (sent at 2.9 s, when the
    # last answer came)
    assert tracker.overdue(2.9 + 0.45) is None
    assert tracker.overdue(2.9 + 0.51) == p.MsgType.SET_WHEELS


def test_a_burst_of_bad_frames_is_a_fault_a_stray_one_is_not() -> None:
    window = BadFrameWindow(LinkTiming(bad_frame_limit=3, bad_frame_window_s=1.0))
    assert window.add(0.0, "crc") is None
    assert window.add(1.5, "crc") is None  # the first one left the window
    assert window.add(1.6, "cobs") is None
    assert window.add(1.7, "crc") == "serial: CRC errors (reconnecting)"
    window.clear()
    for t in (2.0, 2.1):
        window.add(t, "cobs")
    assert window.add(2.2, "short") == "serial: garbage on the line (reconnecting)"


def test_names_and_reasons() -> None:
    assert type_name(2) == "SET_WHEELS" and type_name(0x42) == "type 0x42"
    assert result_name(2) == "BAD_VALUE" and result_name(9) == "result 9"
    assert reason_of(FileNotFoundError(2, "No such file or directory")) == \
        "No such file or directory"
    assert reason_of(ValueError("[Errno 9] could not: [Errno 9] Bad thing")) == "Bad thing"
    assert LinkTiming(status_hz=20).stream_period_ms == 50
    assert LinkTiming(status_hz=0).stream_period_ms == 0
    with pytest.raises(ValueError):
        LinkTiming(backoff_min_s=1.0, backoff_max_s=0.5)
