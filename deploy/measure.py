"""What the deploy checks share: a child process measured by its own rusage, a clean env."""

from __future__ import annotations

import os
import resource
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path


def run_measured(argv: Sequence[str], env: dict[str, str], *,
                 log: Path | None = None) -> tuple[float, resource.struct_rusage, int, str]:
    """Run ``argv`` to completion: wall seconds, its own rusage, exit code, and its stderr.

    ``log``: send its output to that file instead of a pipe (for long runs nobody reads).
    """
    start = time.perf_counter()
    with open(log or os.devnull, "wb") as sink:
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=sink,
                                stderr=sink if log else subprocess.PIPE, env=env)
        stderr = ""
        if proc.stderr is not None:
            stderr = proc.stderr.read().decode(errors="replace")
            proc.stderr.close()
        # wait4, not proc.wait(): it gives this child's own rusage (peak RSS, CPU time).
        _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if log is not None:
        stderr = log.read_text(errors="replace")
    return time.perf_counter() - start, usage, proc.returncode, stderr


def fresh_env() -> dict[str, str]:
    """This environment without what would change a child's behaviour (PYTHON*, systemd)."""
    env = {key: value for key, value in os.environ.items()
           if not key.startswith(("PYTHON", "NOTIFY_SOCKET", "WATCHDOG_", "ROBOTD_"))}
    env["LC_ALL"] = "C.UTF-8"
    return env
