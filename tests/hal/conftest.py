"""Fixtures of the serial, firmware and camera tests: an emulated board on a real pty."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from robotd.clock import RealClock
from robotd.hal.base import Camera, Frame
from robotd.hal.bundle import Hal
from robotd.hal.registry import HalSettings
from robotd.hal.serial_link import LinkTiming
from sim_hal.firmware import KinematicPlant
from sim_hal.pty_link import PtyBoard, create_linked_robot

# The real board's constants, shortened so a fault test takes a second, not five: a 0.3 s
# silence is a fault (the board's own watchdog is 0.3 s too) and the backoff stays short.
FAST_TIMING = LinkTiming(reply_timeout_s=0.3, backoff_min_s=0.05, backoff_max_s=0.2,
                         open_wait_s=1.0)


class StubCamera(Camera):
    """A camera that always has one grey frame (the serial tests do not look at images)."""

    def __init__(self) -> None:
        super().__init__()
        self._frame = Frame(np.full((240, 320, 3), 128, np.uint8), 0.0, 1)

    def _open(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _latest(self) -> Frame | None:
        return self._frame


WaitFor = Callable[..., bool]
OUR_THREADS = ("robotd-serial", "sim-firmware", "robotd-camera")


@pytest.fixture(autouse=True)
def no_leaked_device_threads() -> Iterator[None]:
    """Our I/O threads are daemons (the suite's own check skips those): check them here."""
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 2.0
    while True:
        leaked = [t.name for t in threading.enumerate()
                  if t not in before and t.is_alive() and t.name in OUR_THREADS]
        if not leaked or time.monotonic() > deadline:
            break
        time.sleep(0.01)
    assert not leaked, f"device threads left running: {leaked}"


@pytest.fixture
def wait_for() -> WaitFor:
    """Poll ``predicate`` until it holds (True) or ``timeout_s`` passes (False)."""

    def wait(predicate: Callable[[], object], timeout_s: float = 3.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.01)
        return bool(predicate())

    return wait


@pytest.fixture
def fast_timing() -> LinkTiming:
    return FAST_TIMING


@pytest.fixture
def stub_camera() -> type[StubCamera]:
    return StubCamera


@pytest.fixture
def settings() -> HalSettings:
    return HalSettings(clock=RealClock())


def _linked(settings: HalSettings, timing: LinkTiming
            ) -> Iterator[tuple[Hal, PtyBoard, KinematicPlant]]:
    plant = KinematicPlant()
    hal, board = create_linked_robot(plant, StubCamera(), settings, timing=timing)
    hal.open()
    try:
        yield hal, board, plant
    finally:
        hal.close()
        hal.close()  # idempotent


@pytest.fixture
def linked(settings: HalSettings) -> Iterator[tuple[Hal, PtyBoard, KinematicPlant]]:
    """An open HAL whose drive, head and power talk to an emulated board over a pty."""
    yield from _linked(settings, FAST_TIMING)


@pytest.fixture
def linked_slow_to_reconnect(settings: HalSettings
                             ) -> Iterator[tuple[Hal, PtyBoard, KinematicPlant]]:
    """As ``linked``, but the link waits 0.6 s before it reconnects: a one-off fault (a burst
    of garbage) lasts long enough to be looked at, however late the test's thread runs."""
    yield from _linked(settings, dataclasses.replace(FAST_TIMING, backoff_min_s=0.6,
                                                     backoff_max_s=1.2))
