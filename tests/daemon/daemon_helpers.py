"""Start a real ``robotd run`` subprocess on the simulator, find its sockets, stop it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path


@dataclass
class RunningDaemon:
    """A daemon subprocess and where its sockets are."""

    process: subprocess.Popen[str]
    state_dir: Path
    telemetry: str
    control: str

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 10.0) -> tuple[int, float]:
        """Send ``sig`` and wait; returns (exit code, seconds it took to exit)."""
        start = time.monotonic()
        self.process.send_signal(sig)
        code = self.process.wait(timeout=timeout_s)
        return code, time.monotonic() - start


def wait_for_endpoints(state_dir: Path, process: subprocess.Popen[str],
                       timeout_s: float = 30.0) -> dict[str, str]:
    """The daemon's endpoints.json once it exists (the daemon writes it when set up)."""
    path = state_dir / "endpoints.json"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            _out, err = process.communicate()
            raise AssertionError(f"daemon exited {process.returncode}: {err[-2000:]}")
        if path.exists():
            try:
                info: dict[str, str] = json.loads(path.read_text())
            except ValueError:
                pass
            else:
                if info.get("pid") == process.pid:
                    return info
        time.sleep(0.05)
    raise AssertionError("the daemon did not come up")


@contextmanager
def running_daemon(tmp_path: Path, *extra: str, env: dict[str, str] | None = None,
                   config: Path | None = None) -> Iterator[RunningDaemon]:
    """A real-time daemon on ``sim://pbig`` with ephemeral loopback ports; always stopped."""
    state_dir = tmp_path / "state"
    cmd = [sys.executable, "-m", "robotd", "run", "--hal", "sim://pbig?seed=1",
           "--state-dir", str(state_dir), "--telemetry", "tcp://127.0.0.1:*",
           "--control", "tcp://127.0.0.1:*", *extra]
    if config is not None:
        cmd += ["--config", str(config)]
    process = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=env if env is not None else clean_env())
    try:
        info = wait_for_endpoints(state_dir, process)
        yield RunningDaemon(process, state_dir, info["telemetry"], info["control"])
    finally:
        if process.poll() is None:
            process.kill()
        process.communicate(timeout=10)


def clean_env() -> dict[str, str]:
    """The environment without anything systemd would set."""
    env = dict(os.environ)
    for key in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "ROBOTD_DEBUG",
                "INVOCATION_ID", "JOURNAL_STREAM"):
        env.pop(key, None)
    return env
