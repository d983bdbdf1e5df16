"""The robot's body as one object: the four devices, opened and closed together.

A :class:`Hal` also carries, only on the simulator, an :class:`Arena`: the lab assistant who
sees the whole playground, says how an episode ended and puts the box back.  The daemon uses
it to run learning episodes on the simulator; on the real robot it is ``None`` and the robot
relies on its own self-generated rewards alone, as in the paper.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable
from typing import Any, Protocol

from robotd.errors import HalError
from robotd.hal.base import Camera, Device, Drive, PanTilt, Power
from robotd.records import record

log = logging.getLogger(__name__)


class Outcome(enum.Enum):
    """How an episode of the push-box-into-goal task ended."""

    SUCCESS = "success"  # the box is in the goal
    ESCAPE = "escape"  # the robot or the box left the playground: a failure, as in the paper
    TIMEOUT = "timeout"


class Arena(Protocol):
    """Episode control of a simulated world (absent on the real robot)."""

    def outcome(self) -> Outcome | None:
        """How the current episode ended, or ``None`` while it runs (time-outs excluded)."""
        ...

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Start a new episode (Gymnasium style: a seed re-seeds the world's one RNG)."""
        ...

    def ground_truth(self) -> dict[str, Any]:
        """The true poses (robot, box, goal, dock), for tests, telemetry and experiments."""
        ...


@record
class Hal:
    """The four devices of one robot, and the simulator's arena if there is one."""

    url: str
    camera: Camera
    pantilt: PanTilt
    drive: Drive
    power: Power
    arena: Arena | None = None
    #: the backend's link counters (``serial://``: frames, CRC errors, retries, board
    #: restarts ...), for the ``health`` topic; None where there is no link to count
    link_stats: Callable[[], dict[str, int]] | None = None

    def devices(self) -> tuple[Device, ...]:
        """The devices in the order they are opened (closed in reverse)."""
        return (self.power, self.drive, self.pantilt, self.camera)

    def open(self) -> None:
        """Open every device; if one fails, close those already open and raise HalError."""
        opened: list[Device] = []
        for device in self.devices():
            try:
                device.open()
            except HalError:
                self._close_all(opened)
                raise
            except OSError as exc:
                self._close_all(opened)
                raise HalError(f"cannot open {device.name} of {self.url}: {exc}") from exc
            opened.append(device)

    def close(self) -> None:
        """Stop the wheels, then close every device.  Idempotent."""
        try:
            self.drive.stop()
        except Exception:  # closing must go on: the wheels are stopped by the board's watchdog
            log.exception("could not stop the wheels while closing")
        self._close_all(list(self.devices()))

    @staticmethod
    def _close_all(devices: list[Device]) -> None:
        for device in reversed(devices):
            try:
                device.close()
            except Exception:
                log.exception("closing %s failed", device.name)

    def faults(self) -> dict[str, str]:
        """Device name -> fault description, for every device that reports one."""
        found: dict[str, str] = {}
        for device in self.devices():
            fault = device.fault
            if fault is not None:
                found[device.name] = fault
        return found

    def __enter__(self) -> Hal:
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
