"""The serial link's bookkeeping, without I/O: timing, outstanding commands, odometry, noise.

:mod:`robotd.hal.serial_link` runs the thread and the port; these small pieces hold what it
must remember between frames, each testable alone:

* :class:`CommandTracker`: commands awaiting their ACK/PONG, when to retry, when it is a fault;
* :class:`TickOdometry`: cumulative millimetres from the board's wrapping tick counters,
  rebased after a reconnect or a board restart so the daemon's odometry never jumps;
* :class:`BadFrameWindow`: a burst of bad frames within a window is a fault, a stray one not.
"""

from __future__ import annotations

import collections
import logging
import os
from dataclasses import replace

from robotd.hal import protocol as p
from robotd.records import record

log = logging.getLogger("robotd.hal.serial")


@record(frozen=True)
class LinkTiming:
    """The link's time constants (tests shorten them; the defaults suit the real board)."""

    status_hz: float = 20.0  # stream rate asked of the board; 0: poll every keepalive
    keepalive_s: float = 0.1  # wheel speeds are re-sent this often (board watchdog: 0.3 s)
    ack_timeout_s: float = 0.05  # a command not acknowledged by then is sent again ...
    retries: int = 3  # ... at most this many times
    reply_timeout_s: float = 0.5  # silence (or unacknowledged commands) this long is a fault
    backoff_min_s: float = 0.1  # first reconnect delay, doubled after each failure ...
    backoff_max_s: float = 2.0  # ... up to this
    healthy_reset_s: float = 5.0  # a link healthy this long starts its next backoff afresh
    bad_frame_limit: int = 5  # this many bad frames ...
    bad_frame_window_s: float = 1.0  # ... within this window reset the link
    read_timeout_s: float = 0.01  # a read's wait on ports select() cannot watch (loop://)
    open_wait_s: float = 1.0  # how long open() waits for the first status

    def __post_init__(self) -> None:
        if self.status_hz < 0 or self.keepalive_s <= 0 or self.reply_timeout_s <= 0:
            raise ValueError("link timing constants must be positive")
        if self.backoff_min_s <= 0 or self.backoff_max_s < self.backoff_min_s:
            raise ValueError("need 0 < backoff_min_s <= backoff_max_s")

    @property
    def stream_period_ms(self) -> int:
        """The SET_STREAM period (0: the stream is off and the link polls)."""
        return 0 if self.status_hz == 0 else round(1000 / self.status_hz)


@record(frozen=True, slots=True)
class BoardSnapshot:
    """What the devices read: the latest status and the odometry integrated from it."""

    connected: bool
    status: p.Status | None
    stamp_s: float  # daemon clock, when ``status`` arrived
    left_mm: float  # cumulative since the link was first opened, across reconnects
    right_mm: float
    pong: p.Pong | None

    def replace(self, **changes: object) -> BoardSnapshot:
        """A copy with some fields changed."""
        return replace(self, **changes)  # type: ignore[arg-type]


@record
class LinkStats:
    """Counters for diagnostics and tests."""

    frames_rx: int = 0
    frames_tx: int = 0
    bad_frames: int = 0
    crc_errors: int = 0
    retries: int = 0
    nacks: int = 0
    connects: int = 0
    failures: int = 0
    board_resets: int = 0


@record
class _Pending:
    seq: int
    frame: bytes
    deadline_s: float
    since_s: float  # when the oldest unacknowledged command of this type was first sent
    sent_s: float  # when this one went out
    superseded: tuple[int, ...] = ()  # seqs of the unanswered ones it replaced, oldest first
    tries: int = 1


#: superseded seqs remembered per command type (a keepalive every 100 ms: 0.8 s of them)
_SUPERSEDED_KEPT = 8


class CommandTracker:
    """The commands awaiting an answer: at most one per type.

    A newer command supersedes the outstanding one of its type (only the latest wheel speeds
    matter) but keeps the time the first unacknowledged one went out, so a keepalive stream
    that is never acknowledged still becomes a fault.  An answer to a superseded one (a board
    slower to answer than the keepalive period) proves the board alive: the wait then counts
    from the newest one's sending.
    """

    def __init__(self, timing: LinkTiming) -> None:
        self.timing = timing
        self._pending: dict[int, _Pending] = {}

    def clear(self) -> None:
        """Forget everything outstanding (a new connection)."""
        self._pending.clear()

    def sent(self, msg_type: int, seq: int, frame: bytes, now: float) -> None:
        """A command that expects an answer went out."""
        old = self._pending.get(msg_type)
        since = old.since_s if old is not None else now
        superseded = (*old.superseded, old.seq)[-_SUPERSEDED_KEPT:] if old is not None else ()
        self._pending[msg_type] = _Pending(seq, frame, now + self.timing.ack_timeout_s, since,
                                           now, superseded)

    def acknowledged(self, msg_type: int, seq: int) -> bool:
        """An answer arrived; True if it answers the outstanding command of its type."""
        pending = self._pending.get(msg_type)
        if pending is None:
            return False
        if pending.seq == seq:
            del self._pending[msg_type]
            return True
        if seq in pending.superseded:  # late, for one the newest replaced: the board is alive
            pending.since_s = max(pending.since_s, pending.sent_s)
            pending.superseded = pending.superseded[pending.superseded.index(seq) + 1:]
        return False

    def overdue(self, now: float) -> int | None:
        """The type of a command unanswered for ``reply_timeout_s`` (a fault), if any."""
        for msg_type, pending in self._pending.items():
            if now - pending.since_s > self.timing.reply_timeout_s:
                return msg_type
        return None

    def due_retries(self, now: float) -> list[bytes]:
        """Frames to send again now (same seq: every command is idempotent)."""
        frames = []
        for pending in self._pending.values():
            if now >= pending.deadline_s and pending.tries <= self.timing.retries:
                pending.tries += 1
                pending.deadline_s = now + self.timing.ack_timeout_s
                frames.append(pending.frame)
        return frames

    def next_deadline(self) -> float:
        """When something outstanding next needs looking at (inf: nothing)."""
        deadlines = [float("inf")]
        for pending in self._pending.values():
            deadlines.append(pending.since_s + self.timing.reply_timeout_s)
            if pending.tries <= self.timing.retries:
                deadlines.append(pending.deadline_s)
        return min(deadlines)


#: a 32-bit millisecond uptime wraps every 49.7 days: a step back of which the modular step
#: forward is at most this is that wrap, not a board restart
UPTIME_WRAP_WINDOW_MS = 60_000


#: how much less than the host's elapsed time across a reconnect a board's uptime may advance
#: (the last status's lateness, the reconnect's) before the board must have restarted meanwhile
UPTIME_SLACK_MS = 1000


def board_restarted(last_uptime_ms: int, uptime_ms: int, elapsed_ms: float | None = None
                    ) -> bool:
    """Whether a board's uptime going from ``last`` to ``uptime_ms`` means it restarted.

    Its uptime went back (but for the 32-bit wrap); or, given the host's ``elapsed_ms``
    between the two statuses, it advanced by clearly less than that: a board that restarted
    while the link was down has been up for at most the outage, whatever its uptime.
    """
    advanced_ms = (uptime_ms - last_uptime_ms) % (1 << 32)
    wrapped = advanced_ms <= UPTIME_WRAP_WINDOW_MS
    if uptime_ms < last_uptime_ms and not wrapped:
        return True
    return elapsed_ms is not None and advanced_ms < elapsed_ms - UPTIME_SLACK_MS


class TickOdometry:
    """Cumulative wheel distances from the board's cumulative, wrapping, restartable ticks."""

    def __init__(self) -> None:
        self.left_mm = 0.0
        self.right_mm = 0.0
        self._last: p.Status | None = None
        self._last_s: float | None = None  # host time the last status arrived
        self._rebase = True

    def rebase(self) -> None:
        """The next status is a new baseline (after a reconnect the counters may differ)."""
        self._rebase = True

    def update(self, status: p.Status, now_s: float | None = None) -> bool:
        """Take a status (arrived at host time ``now_s``); True if the board restarted."""
        last = self._last
        # Across a reconnect only: on a live link a stalled host (or reader) delivers late
        # statuses whose uptimes advanced less than the host's clock, and that is no restart.
        elapsed_ms = (None if now_s is None or self._last_s is None or not self._rebase
                      else (now_s - self._last_s) * 1000.0)
        restarted = last is not None and board_restarted(last.uptime_ms, status.uptime_ms,
                                                         elapsed_ms)
        self._last_s = now_s
        if not (self._rebase or restarted or last is None
                or last.ticks_per_100mm != status.ticks_per_100mm):
            per_mm = status.ticks_per_mm
            self.left_mm += p.int32_delta(status.left_ticks, last.left_ticks) / per_mm
            self.right_mm += p.int32_delta(status.right_ticks, last.right_ticks) / per_mm
        self._rebase = False
        self._last = status
        return restarted


class BadFrameWindow:
    """Counts bad frames in a sliding window; a burst becomes a fault description."""

    def __init__(self, timing: LinkTiming) -> None:
        self.timing = timing
        self._times: collections.deque[tuple[float, str]] = collections.deque()

    def clear(self) -> None:
        """Start counting afresh."""
        self._times.clear()

    def add(self, now: float, reason: str) -> str | None:
        """One bad frame; returns the fault when the burst is over the limit."""
        window = self._times
        window.append((now, reason))
        while window and window[0][0] < now - self.timing.bad_frame_window_s:
            window.popleft()
        if len(window) < self.timing.bad_frame_limit:
            return None
        crc = sum(1 for _, why in window if why == "crc")
        what = "CRC errors" if crc * 2 >= len(window) else "garbage on the line"
        return f"serial: {what} (reconnecting)"


def reason_of(exc: BaseException) -> str:
    """A short reason for an OS or pyserial error."""
    if isinstance(exc, OSError) and isinstance(exc.errno, int) and exc.errno > 0:
        return os.strerror(exc.errno)  # pyserial nests the OSError's text in its own
    text = str(exc)
    # pyserial wraps OSError as "[Errno 2] could not open port X: [Errno 2] No such file ..."
    return text.rsplit("] ", 1)[-1] if "] " in text else text


def type_name(msg_type: int) -> str:
    """``SET_WHEELS`` for 0x02, ``type 0x42`` for an unknown one."""
    try:
        return p.MsgType(msg_type).name
    except ValueError:
        return f"type 0x{msg_type:02x}"


def result_name(result: int) -> str:
    """``BAD_VALUE`` for 2, ``result 9`` for an unknown one."""
    try:
        return p.AckResult(result).name
    except ValueError:
        return f"result {result}"
