"""systemd integration: READY/WATCHDOG/STATUS/STOPPING notifications, as a no-op elsewhere.

Uses systemd-python's ``systemd.daemon.notify`` (the ``systemd`` extra; Debian's
python3-systemd on the robot).  Without systemd-python, or when not started by systemd (no
``NOTIFY_SOCKET``), every call does nothing, so the daemon runs the same on a laptop.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable

log = logging.getLogger(__name__)


def _load_notify() -> Callable[[str], object] | None:
    if not os.environ.get("NOTIFY_SOCKET"):
        return None
    try:
        from systemd import daemon as sd_daemon
    except ImportError:
        log.warning("NOTIFY_SOCKET is set but systemd-python is not installed "
                    "(apt install python3-systemd): systemd will not see READY=1")
        return None
    return sd_daemon.notify  # type: ignore[no-any-return]


class Notifier:
    """sd_notify messages, and the watchdog interval systemd asked for."""

    def __init__(self, environ: dict[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        self._notify = _load_notify()
        self.watchdog_interval_s: float | None = None
        usec = env.get("WATCHDOG_USEC")
        pid = env.get("WATCHDOG_PID")
        if usec and (not pid or pid == str(os.getpid())):
            try:
                value = int(usec)
            except ValueError:
                log.warning("ignoring malformed WATCHDOG_USEC=%r", usec)
            else:
                if value > 0:
                    # Ping at half the timeout, as sd_watchdog_enabled(3) recommends.
                    self.watchdog_interval_s = value / 2e6

    @property
    def enabled(self) -> bool:
        """Whether notifications go anywhere."""
        return self._notify is not None

    def send(self, message: str) -> None:
        """Send one notification (``READY=1``, ``STATUS=...``); failures are logged, not raised."""
        if self._notify is None:
            return
        try:
            self._notify(message)
        except OSError as exc:
            log.warning("sd_notify(%s) failed: %s", message.split("=", 1)[0], exc)

    def ready(self, status: str) -> None:
        """Tell systemd the daemon is up."""
        self.send(f"READY=1\nSTATUS={status}")

    def watchdog(self) -> None:
        """Keep the service's watchdog from firing."""
        self.send("WATCHDOG=1")

    def status(self, status: str) -> None:
        """A free-form status line (``systemctl status`` shows it)."""
        self.send(f"STATUS={status}")

    def stopping(self) -> None:
        """Tell systemd the daemon is shutting down."""
        self.send("STOPPING=1")
