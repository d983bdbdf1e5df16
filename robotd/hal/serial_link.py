"""The motor board link: one I/O thread owns the serial port, the devices read its state.

The thread waits for bytes (select on the tty and a wake pipe the tick writes to), parses
frames, re-sends the wheel speeds every ``keepalive_s`` (the board stops the motors when it
hears nothing for its watchdog time), retries commands that were not acknowledged, and when
the device vanishes, stops answering or the line turns to garbage, it reports a fault, stops
the wheels, closes the port and reopens it with exponential backoff.  The tick never waits
for any of this: :meth:`SerialLink.snapshot` hands it the latest state under a lock.

Timing is real time (``time.monotonic``): a tty cannot run on simulated time.  Stamps handed
to the daemon are on the daemon's clock.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import select
import termios
import threading
import time
from collections.abc import Callable
from typing import Any

import serial

from robotd.clock import Clock
from robotd.errors import HalError
from robotd.hal import protocol as p
from robotd.hal.serial_state import (
    BadFrameWindow,
    BoardSnapshot,
    CommandTracker,
    LinkStats,
    LinkTiming,
    TickOdometry,
    reason_of,
    result_name,
    type_name,
)
from robotd.records import record

__all__ = ["BoardSnapshot", "LinkStats", "LinkTiming", "SerialFactory", "SerialLink"]

log = logging.getLogger("robotd.hal.serial")
trace_log = logging.getLogger("robotd.hal.serial.trace")

SerialFactory = Callable[[], Any]  # returns an open pyserial-like port


@record
class _Targets:
    wheels: tuple[int, int] = (0, 0)
    wheels_dirty: bool = False
    pantilt: tuple[int, int] | None = None
    pantilt_dirty: bool = False


class SerialLink:
    """The shared connection to the motor board; opened by its first user, closed by its last."""

    def __init__(self, port_url: str, *, baud: int, clock: Clock, timing: LinkTiming | None = None,
                 trace: bool = False, serial_factory: SerialFactory | None = None) -> None:
        self.port_url = port_url
        self.baud = baud
        self.timing = timing or LinkTiming()
        self.trace = trace
        self.stats = LinkStats()
        self._clock = clock
        self._factory = serial_factory or self._open_pyserial
        self._lock = threading.Lock()
        self._users = 0
        self._stop = threading.Event()
        self._first_status = threading.Event()
        self._thread: threading.Thread | None = None
        self._port: Any = None
        self._reader = p.FrameReader()
        self._seq = 0
        self._pending = CommandTracker(self.timing)
        self._odometry = TickOdometry()
        self._bad_frames = BadFrameWindow(self.timing)
        self._targets = _Targets()
        self._fault: str | None = "serial: not connected yet"
        self._handshaken = False
        self._snapshot = BoardSnapshot(False, None, clock.monotonic(), 0.0, 0.0, None)
        self._last_rx_s = 0.0
        self._bad_since_rx = 0  # bad frames since the last good one
        self._last_status_s = 0.0
        self._next_stream_fix_s = 0.0
        self._connected_s = 0.0
        self._next_keepalive_s = 0.0
        self._backoff_s = self.timing.backoff_min_s
        self._next_attempt_s = 0.0
        self._port_fd: int | None = None
        self._wake_r = self._wake_w = -1  # the tick's wake-up pipe, while open

    # --- lifecycle (called by the devices) ------------------------------------------------

    def acquire(self) -> None:
        """Open the port (first user only); a port that cannot be opened raises HalError."""
        with self._lock:
            self._users += 1
            if self._users > 1:
                return
        self._first_status.clear()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        try:
            self._connect(time.monotonic())
        except (serial.SerialException, OSError, ValueError) as exc:
            with self._lock:
                self._users -= 1
            self._close_wake_pipe()
            raise HalError(f"cannot open serial port {self.port_url}: {reason_of(exc)}") from exc
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="robotd-serial", daemon=True)
        self._thread.start()
        # Wait (briefly) for the first status so the first tick has data; a silent board is
        # not an error here: it shows as a fault while the link keeps trying.
        self._first_status.wait(self.timing.open_wait_s)

    def release(self) -> None:
        """Stop the wheels and close the port once the last user is gone."""
        with self._lock:
            self._users -= 1
            if self._users > 0:
                return
            self._users = 0
        self._stop.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_wake_pipe()

    def _close_wake_pipe(self) -> None:
        with self._lock:
            fds, self._wake_r, self._wake_w = (self._wake_r, self._wake_w), -1, -1
        for fd in fds:
            if fd >= 0:
                os.close(fd)

    # --- tick side: never blocks ------------------------------------------------------------

    @property
    def fault(self) -> str | None:
        """The link's current fault, or ``None`` when the board answers."""
        thread = self._thread
        if thread is not None and not thread.is_alive() and not self._stop.is_set():
            # Nothing should get past _run's guard; if something does, the snapshot is frozen
            # and must not pass for a healthy robot.
            return "serial: the I/O thread stopped (restart robotd)"
        with self._lock:
            return self._fault

    def snapshot(self) -> BoardSnapshot:
        """The latest board state."""
        with self._lock:
            return self._snapshot

    def set_wheels(self, left_mm_s: int, right_mm_s: int) -> None:
        """Ask for wheel speeds; dropped (the wheels stay stopped) while the link is down."""
        with self._lock:
            if not self._handshaken:
                return
            if self._targets.wheels == (left_mm_s, right_mm_s):
                return
            self._targets.wheels = (left_mm_s, right_mm_s)
            self._targets.wheels_dirty = True
        self._wake()

    def set_pantilt(self, pan_cdeg: int, tilt_cdeg: int) -> None:
        """Ask for head angles; kept and re-sent after a reconnect."""
        with self._lock:
            if self._targets.pantilt == (pan_cdeg, tilt_cdeg):
                return
            self._targets.pantilt = (pan_cdeg, tilt_cdeg)
            self._targets.pantilt_dirty = True
        self._wake()

    def wheel_target(self) -> tuple[int, int]:
        """The wheel speeds the link is currently sending."""
        with self._lock:
            return self._targets.wheels

    # --- the I/O thread ---------------------------------------------------------------------

    def _open_pyserial(self) -> Any:
        port = serial.serial_for_url(self.port_url, baudrate=self.baud,
                                     timeout=self.timing.read_timeout_s, write_timeout=0.2,
                                     exclusive=True)
        _refuse_other_openers(port)
        return port

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            if self._port is None:
                if now < self._next_attempt_s:
                    self._stop.wait(min(self._next_attempt_s - now, 0.05))
                    continue
                try:
                    self._connect(now)
                except (serial.SerialException, OSError, ValueError) as exc:
                    self._fail(f"serial: cannot open {self.port_url}: {reason_of(exc)} "
                               "(reconnecting)", now, stop_wheels=False)
                except Exception as exc:  # as below: the thread must live on
                    log.exception("serial link: unexpected error opening %s", self.port_url)
                    self._fail(f"serial: cannot open {self.port_url}: internal error, "
                               f"{type(exc).__name__}: {exc} (reconnecting)", now,
                               stop_wheels=False)
                continue
            try:
                self._service()
            except (serial.SerialException, OSError) as exc:
                log.debug("serial I/O error: %s", exc)
                self._fail(_lost_reason(exc), time.monotonic(), stop_wheels=False)
            except Exception as exc:  # a bug here must not leave a frozen, "healthy" board
                reason = f"serial: internal error, {type(exc).__name__}: {exc} (reconnecting)"
                if reason != self._fault:
                    log.exception("serial link: unexpected error")
                self._fail(reason, time.monotonic())
        self._shutdown()

    def _connect(self, now: float) -> None:
        port = self._factory()
        self._port = port
        self._port_fd = _selectable_fd(port)
        try:
            self._start_handshake(now)
        except BaseException:
            self._port = None
            port.close()
            raise

    def _start_handshake(self, now: float) -> None:
        with contextlib.suppress(serial.SerialException, OSError, AttributeError):
            self._port.reset_input_buffer()  # stale bytes from before a reconnect
        self._reader.reset()
        self._pending.clear()
        self._bad_frames.clear()
        self._last_rx_s = now
        self._bad_since_rx = 0
        with self._lock:
            self._handshaken = False
            self._targets.wheels = (0, 0)
        self._send(p.MsgType.PING, b"", now)

    def _service(self) -> None:
        port = self._port
        if self._port_fd is not None:
            # Event-driven: sleep until the port has bytes, the tick changed a target (the
            # wake pipe), or the next deadline; a fixed 10 ms poll costs ~10x the CPU.
            now = time.monotonic()
            timeout_s = min(max(self._next_deadline(now) - now, 0.0), 0.1)
            ready, _, _ = select.select([self._port_fd, self._wake_r], [], [], timeout_s)
            if self._wake_r in ready:
                with contextlib.suppress(BlockingIOError):
                    os.read(self._wake_r, 512)
            # A readable port with nothing waiting has hung up: read(1) raises for that.
            data = (port.read(port.in_waiting or 1) if self._port_fd in ready else b"")
        else:  # loop://, socket:// and the like: poll with the port's short read timeout
            data = port.read(port.in_waiting or 1)
        now = time.monotonic()
        if data:
            for item in self._reader.feed(data):
                if isinstance(item, p.BadFrame):
                    self._bad_frame(item, now)
                else:
                    self._handle(item, now)
                if self._port is None:
                    return
        self._check_timeouts(now)
        if self._port is not None and self._handshaken:
            self._send_due(now)

    def _next_deadline(self, now: float) -> float:
        timing = self.timing
        deadlines = [self._last_rx_s + timing.reply_timeout_s, self._pending.next_deadline()]
        if self._handshaken:
            deadlines.append(self._next_keepalive_s)
            deadlines.append(self._last_status_s + timing.reply_timeout_s)
            if timing.status_hz > 0:
                deadlines.append(max(self._last_status_s + 3.0 / timing.status_hz,
                                     self._next_stream_fix_s))
        with self._lock:
            if self._targets.wheels_dirty or self._targets.pantilt_dirty:
                return now
        return min(deadlines)

    def _wake(self) -> None:
        """Wake the I/O thread from the tick (a changed target goes out at once)."""
        if self._wake_w >= 0:
            with contextlib.suppress(BlockingIOError, OSError):
                os.write(self._wake_w, b"!")

    def _handle(self, frame: p.RawFrame, now: float) -> None:
        self.stats.frames_rx += 1
        self._last_rx_s = now
        self._bad_since_rx = 0
        if self.trace:
            trace_log.info("rx %s", p.describe(frame))
        try:
            if frame.msg_type in (p.MsgType.STATUS, p.MsgType.STATUS_STREAM):
                self._on_status(p.Status.unpack(frame.payload), now)
            elif frame.msg_type == p.MsgType.ACK:
                ack = p.Ack.unpack(frame.payload)
                self._pending.acknowledged(ack.acked_type, frame.seq)
                if ack.result != p.AckResult.OK:
                    self.stats.nacks += 1
                    log.warning("board refused %s: %s", type_name(ack.acked_type),
                                result_name(ack.result))
            elif frame.msg_type == p.MsgType.PONG:
                self._on_pong(p.Pong.unpack(frame.payload), frame.seq, now)
            else:
                log.debug("ignoring frame of type 0x%02x", frame.msg_type)
        except p.ProtocolError as exc:
            self._bad_frame(p.BadFrame(f"payload: {exc}", len(frame.payload)), now)

    def _on_pong(self, pong: p.Pong, seq: int, now: float) -> None:
        if not self._pending.acknowledged(p.MsgType.PING, seq) or self._handshaken:
            return
        if pong.protocol_version != p.PROTOCOL_VERSION:
            self._fail(f"serial: board speaks protocol v{pong.protocol_version}, expected "
                       f"v{p.PROTOCOL_VERSION} (reconnecting)", now)
            return
        period_ms = self.timing.stream_period_ms
        self._send(p.MsgType.SET_STREAM, p.SetStream(period_ms).pack(), now)
        self._send(p.MsgType.SET_WHEELS, p.SetWheels(0, 0).pack(), now)
        self._next_keepalive_s = now + self.timing.keepalive_s
        if period_ms == 0:
            self._send(p.MsgType.GET_STATUS, b"", now)
        with self._lock:
            self._handshaken = True
            self._odometry.rebase()
            self._targets.wheels = (0, 0)
            self._targets.wheels_dirty = False
            self._targets.pantilt_dirty = self._targets.pantilt is not None
            self._snapshot = self._snapshot.replace(pong=pong)
        self._connected_s = now
        self._last_status_s = now
        self.stats.connects += 1

    def _on_status(self, status: p.Status, now: float) -> None:
        self._last_status_s = now
        with self._lock:  # no logging under the lock the tick takes (a stalled journal)
            restarted = self._odometry.update(status, now)
            if restarted:
                self.stats.board_resets += 1
            odo = self._odometry
            self._snapshot = BoardSnapshot(self._handshaken, status, self._clock.monotonic(),
                                           odo.left_mm, odo.right_mm, self._snapshot.pong)
            recovered = self._handshaken and self._fault is not None
            if recovered:
                self._fault = None
        if restarted:
            log.warning("the motor board restarted (its uptime says so)")
        if recovered:
            log.info("serial: link to %s is up", self.port_url)
        self._first_status.set()

    def _bad_frame(self, bad: p.BadFrame, now: float) -> None:
        self.stats.bad_frames += 1
        self._bad_since_rx += 1
        if bad.reason == "crc":
            self.stats.crc_errors += 1
        if self.trace:
            trace_log.info("rx bad frame (%s, %d bytes)", bad.reason, bad.size)
        fault = self._bad_frames.add(now, bad.reason)
        if fault is not None:
            self._fail(fault, now)

    def _check_timeouts(self, now: float) -> None:
        timing = self.timing
        if now - self._last_rx_s > timing.reply_timeout_s:
            if self._bad_since_rx:  # it answers, but nothing arrives intact
                # (No count in it: a fault string stays the same while the fault lasts.)
                self._fail(f"serial: no valid reply for {timing.reply_timeout_s:g} s (only "
                           "bad frames: a noisy line, or the wrong baud?) (reconnecting)", now)
            else:
                self._fail(f"serial: no reply for {timing.reply_timeout_s:g} s "
                           "(reconnecting)", now)
            return
        if self._handshaken:
            status_age_s = now - self._last_status_s
            if status_age_s > timing.reply_timeout_s:
                self._fail(f"serial: no status for {timing.reply_timeout_s:g} s "
                           "(reconnecting)", now)
                return
            if (timing.status_hz > 0 and status_age_s > 3.0 / timing.status_hz
                    and now >= self._next_stream_fix_s):
                # The board answers but does not stream: it restarted (its stream is off
                # after a reset).  Asking again is cheaper than a reconnect.
                self._next_stream_fix_s = now + timing.keepalive_s
                self._send(p.MsgType.SET_STREAM,
                           p.SetStream(timing.stream_period_ms).pack(), now)
        overdue = self._pending.overdue(now)
        if overdue is not None:
            self._fail(f"serial: {type_name(overdue)} not acknowledged for "
                       f"{timing.reply_timeout_s:g} s (reconnecting)", now)
            return
        for frame in self._pending.due_retries(now):
            self.stats.retries += 1
            self._write(frame)

    def _send_due(self, now: float) -> None:
        with self._lock:
            targets = self._targets
            wheels = targets.wheels if (targets.wheels_dirty or
                                        now >= self._next_keepalive_s) else None
            targets.wheels_dirty = False
            pantilt = targets.pantilt if targets.pantilt_dirty else None
            targets.pantilt_dirty = False
        if wheels is not None:
            self._send(p.MsgType.SET_WHEELS, p.SetWheels(*wheels).pack(), now)
            if self.timing.status_hz == 0:
                self._send(p.MsgType.GET_STATUS, b"", now)
            self._next_keepalive_s = now + self.timing.keepalive_s
        if pantilt is not None:
            self._send(p.MsgType.SET_PANTILT, p.SetPanTilt(*pantilt).pack(), now)

    def _send(self, msg_type: p.MsgType, payload: bytes, now: float) -> None:
        self._seq = (self._seq + 1) & 0xFF
        frame = p.encode_frame(msg_type, self._seq, payload)
        if msg_type != p.MsgType.GET_STATUS:  # answered by a STATUS, not an ACK
            self._pending.sent(msg_type, self._seq, frame, now)
        if self.trace:
            trace_log.info("tx %s", p.describe(p.RawFrame(msg_type, self._seq, payload)))
        self._write(frame)

    def _write(self, frame: bytes) -> None:
        self._port.write(frame)
        self.stats.frames_tx += 1

    def _fail(self, reason: str, now: float, *, stop_wheels: bool = True) -> None:
        """Report ``reason``, stop the wheels, drop the port and schedule a reconnect."""
        self.stats.failures += 1
        with self._lock:
            changed = self._fault != reason
            self._fault = reason
            self._handshaken = False
            self._targets.wheels = (0, 0)
            self._snapshot = self._snapshot.replace(connected=False)
        if changed:
            log.warning("%s", reason)
        if self._port is not None:
            if stop_wheels:
                self._best_effort_stop()
            with contextlib.suppress(serial.SerialException, OSError):
                self._port.close()
            self._port = None
        if self._connected_s and now - self._connected_s >= self.timing.healthy_reset_s:
            self._backoff_s = self.timing.backoff_min_s
        self._connected_s = 0.0
        self._next_attempt_s = now + self._backoff_s
        self._backoff_s = min(self._backoff_s * 2, self.timing.backoff_max_s)

    def _best_effort_stop(self) -> None:
        # The board's watchdog stops the motors anyway; this only makes it sooner.
        self._seq = (self._seq + 1) & 0xFF
        with contextlib.suppress(serial.SerialException, OSError):
            self._port.write(p.encode_frame(p.MsgType.SET_WHEELS, self._seq,
                                            p.SetWheels(0, 0).pack()))

    def _shutdown(self) -> None:
        if self._port is not None:
            self._best_effort_stop()
            with contextlib.suppress(serial.SerialException, OSError):
                self._port.close()
            self._port = None
        with self._lock:
            self._handshaken = False
            self._fault = "serial: closed"
            self._snapshot = self._snapshot.replace(connected=False)


def _refuse_other_openers(port: Any) -> None:
    """TIOCEXCL: no other (unprivileged) process opens the tty while robotd has it.

    pyserial's ``exclusive`` is an advisory lock, which ``cat`` or a serial console ignore,
    and then steal the board's replies.
    """
    try:
        fd = port.fileno()
    except (AttributeError, OSError, serial.SerialException):
        return  # loop://, socket:// and the like
    if os.isatty(fd):
        with contextlib.suppress(OSError):
            fcntl.ioctl(fd, termios.TIOCEXCL)


def _lost_reason(exc: BaseException) -> str:
    """The fault string of an I/O error on an open port."""
    if "returned no data" in str(exc):  # readable, yet nothing there: a second reader won
        return "serial: the port returned no data (another process reading it?) (reconnecting)"
    return "serial: device lost (reconnecting)"


def _selectable_fd(port: Any) -> int | None:
    """The port's file descriptor when select() works on it (a tty), else ``None``."""
    if not isinstance(port, serial.Serial):  # loop://, socket://, ... are not plain ttys
        return None
    try:
        fd = port.fileno()
    except (serial.SerialException, OSError, AttributeError):
        return None
    return fd if isinstance(fd, int) else None

