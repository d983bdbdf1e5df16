"""A real :class:`~robotd.daemon.Daemon` set up for measuring, in this process or a child.

The bench drives the daemon itself, not a copy of its loop: the built-in default config (no
``/etc/robotd/robotd.toml``, so every machine measures the same thing) on ``sim://pbig``,
learning online, its tables in a temporary folder, telemetry and control on ephemeral
loopback ports, and systemd notifications switched off (a bench run under a service must not
tell systemd it is ready).
"""

from __future__ import annotations

from pathlib import Path

from robotd.bench.procfs import SIM_URL
from robotd.config import Config, with_overrides
from robotd.sdnotify import Notifier


class SilentNotifier(Notifier):
    """A notifier that never talks to systemd, whatever the environment says."""

    def __init__(self) -> None:
        super().__init__(environ={})

    @property
    def enabled(self) -> bool:
        """Never enabled."""
        return False

    def send(self, message: str) -> None:
        """Drop the notification."""


def bench_config(state_dir: Path, *, seed: int = 1) -> Config:
    """The defaults, on the simulator, with this state folder and loopback ephemeral ports."""
    return with_overrides(
        Config(),
        hal={"url": SIM_URL},
        persist={"state_dir": str(state_dir)},
        telemetry={"endpoint": "tcp://127.0.0.1:*"},
        control={"endpoint": "tcp://127.0.0.1:*"},
        run={"seed": seed, "mode": "learn"},
        log={"level": "warning"},
    )
