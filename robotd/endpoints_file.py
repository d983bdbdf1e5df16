"""A running daemon's ``endpoints.json``: where its sockets are, for clients on its machine.

The daemon writes ``{"pid", "telemetry", "control", "robot"}`` into its state directory once
its sockets are bound (an ephemeral port filled in) and removes it when it stops.  A daemon
that was killed had no chance to: the pid says whether the file is current.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from robotd.errors import UsageError

ENDPOINTS_NAME = "endpoints.json"


def running(pid: int) -> bool:
    """Whether process ``pid`` exists on this machine."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # it exists, another user's (EPERM)
    return True


def endpoint_of(state_dir: str, socket: str) -> str:
    """The ``socket`` ("telemetry", "control") endpoint of the daemon running on ``state_dir``.

    UsageError, one line, when no daemon is running there or the file does not say.
    """
    path = Path(state_dir) / ENDPOINTS_NAME
    try:
        info = json.loads(path.read_text())
        found, pid = info.get(socket), info.get("pid")
    except FileNotFoundError:
        raise UsageError(f"{path}: not there; is a daemon running on {state_dir}? "
                         "(or give the endpoint)") from None
    except (OSError, ValueError, AttributeError) as exc:
        raise UsageError(f"{path}: unreadable ({exc}); give the endpoint") from None
    if not isinstance(found, str) or not found:
        raise UsageError(f"{path}: names no {socket} endpoint; give the endpoint")
    if isinstance(pid, int) and not isinstance(pid, bool) and not running(pid):
        # A daemon killed (SIGKILL, a power cut) had no chance to remove the file.
        raise UsageError(f"no daemon is running on {state_dir}: {path} names pid {pid}, "
                         "which has ended (the file is left from a daemon that was killed)")
    return found
