"""Fixtures shared by the whole suite.

Every test that starts a process or a socket cleans it up; the ``no_leaked_threads`` check
fails a test that leaves a non-daemon thread running (as python-zeroconf's suite does).
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True)
def no_leaked_threads() -> Iterator[None]:
    """Fail a test that leaves a thread of its own running."""
    before = set(threading.enumerate())
    yield
    leaked = [t for t in threading.enumerate()
              if t not in before and t.is_alive() and not t.daemon]
    for thread in leaked:
        thread.join(timeout=2.0)
    still = [t.name for t in leaked if t.is_alive()]
    assert not still, f"threads left running: {still}"


@pytest.fixture
def robotd_cmd() -> list[str]:
    """The command line that runs this checkout's ``robotd`` in a subprocess."""
    return [sys.executable, "-m", "robotd"]


@pytest.fixture
def subprocess_env() -> dict[str, str]:
    """An environment for robotd subprocesses: no systemd, no debug tracebacks."""
    env = dict(os.environ)
    for key in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "ROBOTD_DEBUG",
                "INVOCATION_ID", "JOURNAL_STREAM"):
        env.pop(key, None)
    return env
