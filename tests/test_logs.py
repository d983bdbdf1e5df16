"""Logging never waits for its writer: a stalled journal delays lines, not the caller."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator

import pytest

from robotd import logs


class StalledHandler(logging.Handler):
    """A journal that hangs until released."""

    def __init__(self) -> None:
        super().__init__()
        self.unblock = threading.Event()
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.unblock.wait(10.0)
        self.lines.append(self.format(record))


@pytest.fixture
def stalled(monkeypatch: pytest.MonkeyPatch) -> Iterator[StalledHandler]:
    handler = StalledHandler()
    monkeypatch.setattr(logs, "_journal_handler", lambda: handler)
    monkeypatch.setattr(logs, "QUEUE_RECORDS", 50)
    root = logging.getLogger()
    saved_handlers, saved_level = list(root.handlers), root.level
    logs.setup_logging("info")
    try:
        yield handler
    finally:
        handler.unblock.set()
        logs.stop_logging()
        for h in saved_handlers:
            root.addHandler(h)
        root.setLevel(saved_level)


def test_a_stalled_writer_does_not_block_the_caller_and_a_full_queue_drops(
        stalled: StalledHandler) -> None:
    log = logging.getLogger("robotd.test")
    started = time.perf_counter()
    for i in range(200):
        log.warning("line %d", i)
    assert time.perf_counter() - started < 0.5  # the writer is stuck on the first line
    assert logs.dropped_records() >= 200 - 50 - 1
    stalled.unblock.set()
    logs.stop_logging()  # writes out what was queued
    assert stalled.lines[0] == "robotd.test: line 0"
    assert 50 <= len(stalled.lines) <= 51
