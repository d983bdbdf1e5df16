"""robotd.crash: faulthandler on for the daemon and the bench, unless already on."""

from __future__ import annotations

import os
import subprocess
import sys

_CHILD = """
import faulthandler
from robotd.crash import enable_crash_tracebacks
before = faulthandler.is_enabled()
enable_crash_tracebacks()
print(before, faulthandler.is_enabled())
"""


def _run(*flags: str) -> str:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONFAULTHANDLER"}
    return subprocess.run([sys.executable, *flags, "-c", _CHILD], capture_output=True,
                          text=True, timeout=30, check=True, env=env).stdout.strip()


def test_it_turns_faulthandler_on() -> None:
    assert _run() == "False True"


def test_it_leaves_an_enabled_faulthandler_as_it_is() -> None:
    assert _run("-X", "faulthandler") == "True True"
