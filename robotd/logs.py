"""Logging: to the journal under systemd, to stderr everywhere else, never in the tick's way.

The tick and the device threads only put a record on a bounded queue
(:class:`logging.handlers.QueueHandler`); one writer thread hands
them to the journal or stderr.  A journal
that stalls (a slow card, another service flooding it) then delays log lines, not ticks; when
the queue is full, records are dropped and counted (:func:`dropped_records`), never waited for.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import logging.handlers
import os
import queue
import sys
import threading

LEVELS = {"debug": logging.DEBUG, "info": logging.INFO, "warning": logging.WARNING,
          "error": logging.ERROR}


def _journal_handler() -> logging.Handler | None:
    # systemd sets JOURNAL_STREAM when stderr goes to the journal; INVOCATION_ID for any unit.
    if not (os.environ.get("JOURNAL_STREAM") or os.environ.get("INVOCATION_ID")):
        return None
    try:
        from systemd.journal import JournalHandler
    except ImportError:
        return None
    handler: logging.Handler = JournalHandler(SYSLOG_IDENTIFIER="robotd")
    return handler


#: records waiting for the writer thread, at most (a burst of a few thousand lines)
QUEUE_RECORDS = 10_000


class _DroppingQueueHandler(logging.handlers.QueueHandler):
    """Puts records on the writer's queue; a full queue drops them (counted), never blocks."""

    def __init__(self, records: queue.Queue[logging.LogRecord | None]) -> None:
        super().__init__(records)
        self.dropped = 0

    def enqueue(self, record: logging.LogRecord) -> None:
        try:
            self.queue.put_nowait(record)
        except queue.Full:
            self.dropped += 1


class _Writer:
    """The process's one log writer thread, and the handler that feeds it.

    (Not :class:`~logging.handlers.QueueListener`: its ``stop`` waits without a time-out for
    a writer that may be stuck in a stalled journal, which would hang the daemon's exit.)
    """

    def __init__(self) -> None:
        self.handler: _DroppingQueueHandler | None = None
        self._records: queue.Queue[logging.LogRecord | None] | None = None
        self._thread: threading.Thread | None = None

    def start(self, target: logging.Handler) -> None:
        self.stop()
        records: queue.Queue[logging.LogRecord | None] = queue.Queue(QUEUE_RECORDS)
        self._records = records
        self.handler = _DroppingQueueHandler(records)
        self._thread = threading.Thread(target=self._write, args=(records, target),
                                        name="robotd-log", daemon=True)
        self._thread.start()
        logging.getLogger().addHandler(self.handler)

    @staticmethod
    def _write(records: queue.Queue[logging.LogRecord | None], target: logging.Handler) -> None:
        while (record := records.get()) is not None:
            target.handle(record)

    def stop(self, timeout_s: float = 1.0) -> None:
        """Write out what is queued (for at most ``timeout_s``) and stop."""
        if self.handler is not None:
            logging.getLogger().removeHandler(self.handler)
            self.handler = None
        if self._records is not None and self._thread is not None:
            with contextlib.suppress(queue.Full):
                self._records.put(None, timeout=timeout_s)
            self._thread.join(timeout_s)
        self._records = self._thread = None


_WRITER = _Writer()


def dropped_records() -> int:
    """Log records dropped because the writer thread fell behind (0 normally)."""
    return _WRITER.handler.dropped if _WRITER.handler is not None else 0


def stop_logging() -> None:
    """Write out what is queued and stop the writer thread (at exit; idempotent)."""
    _WRITER.stop()


def setup_logging(level: str = "info") -> None:
    """Configure the root logger once for the daemon process."""
    stop_logging()
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    handler = _journal_handler()
    if handler is None:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter(
            "%(asctime)s %(levelname)-7s %(name)s: %(message)s", "%H:%M:%S"))
    else:
        handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
    _WRITER.start(handler)
    root.setLevel(LEVELS.get(level, logging.INFO))


atexit.register(stop_logging)
