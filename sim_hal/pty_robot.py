"""``sim://pbig?link=pty``: the simulated robot with its body behind the emulated board.

The camera and the arena are the simulator's own (:mod:`sim_hal.backend`); the drive, head and
power are the *real* ``serial://`` backend, talking through pyserial on a real pty to
:class:`~sim_hal.firmware.Firmware`, whose plant is the same simulated world.  So
``robotd run --hal "sim://pbig?link=pty"`` runs the whole daemon through the serial path:
framing, CRC, acknowledgements, keepalives, the board's watchdog, in real time.

Why in one process: the camera must see the world the board drives.  Two processes would need
a second channel for frames (or a second world kept in step); in one process both read one
:class:`~sim_hal.session.SimSession`.  The session is advanced by whoever looks at it (the
emulator's thread every few milliseconds, the camera on the tick), so here it takes a lock.
Its own motor watchdog is not used: the board's firmware has one.

Real time only: a tty cannot run on simulated time, so ``--fast`` is refused.
"""

from __future__ import annotations

import threading
from typing import Any

from robotd.clock import Clock, SimClock
from robotd.errors import HalError
from robotd.hal.bundle import Hal, Outcome
from robotd.hal.registry import HalSettings
from robotd.hal.serial_link import LinkTiming
from robotd.hal.url import HalUrl
from sim_hal.backend import SimArena, SimCamera, session_params
from sim_hal.pty_link import create_linked_robot
from sim_hal.session import SessionParams, SimSession
from sim_hal.world import SceneState


class LockedSession(SimSession):
    """A :class:`SimSession` that two threads may advance (the board's and the daemon's)."""

    def __init__(self, params: SessionParams, clock: Clock) -> None:
        super().__init__(params, clock)
        self.lock = threading.RLock()

    def sync(self) -> float:
        """Advance to now, under the lock."""
        with self.lock:
            return super().sync()

    def take_snapshot(self) -> tuple[int, float, SceneState] | None:
        """The newest exposure, under the lock (rendering it happens outside)."""
        with self.lock:
            return super().take_snapshot()

    def start_camera(self) -> None:
        """Exposures from now on."""
        with self.lock:
            super().start_camera()

    def stop_camera(self) -> None:
        """No more exposures."""
        with self.lock:
            super().stop_camera()

    def reset_episode(self, seed: int | None, options: dict[str, object] | None) -> None:
        """A new episode, under the lock."""
        with self.lock:
            super().reset_episode(seed, options)

    def encoders_mm(self) -> tuple[float, float]:
        """Wheel distances across episodes, under the lock."""
        with self.lock:
            return super().encoders_mm()


class SessionPlant:
    """The firmware's :class:`~sim_hal.firmware.Plant` over a locked simulator session."""

    def __init__(self, session: LockedSession) -> None:
        self.session = session

    def set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> None:
        """Motor set-points (from now: the world is advanced to now first)."""
        with self.session.lock:
            self.session.sync()
            self.session.world.set_wheel_speeds(left_mm_s, right_mm_s)

    def set_pan_tilt(self, pan_deg: float, tilt_deg: float) -> None:
        """Servo set-points."""
        with self.session.lock:
            self.session.sync()
            self.session.world.set_head_target(pan_deg, tilt_deg)

    def step(self, dt_s: float) -> None:
        """Advance the world to the clock's now (the session keeps its own time)."""
        self.session.sync()

    def wheel_distances_mm(self) -> tuple[float, float]:
        """Encoder distances, continuous across episodes."""
        return self.session.encoders_mm()

    def pan_tilt_deg(self) -> tuple[float, float]:
        """Measured head angles."""
        with self.session.lock:
            return self.session.world.head_angles_deg()

    def battery_v(self) -> float:
        """Battery voltage."""
        with self.session.lock:
            return self.session.world.battery_voltage_v

    def charging(self) -> bool:
        """On the dock."""
        with self.session.lock:
            return self.session.world.charging

    def bumpers(self) -> tuple[bool, bool]:
        """The front bumper's two switches."""
        with self.session.lock:
            return self.session.world.bumper_sides


class LockedArena(SimArena):
    """The simulator's arena, each call under the session's lock."""

    def __init__(self, session: LockedSession) -> None:
        super().__init__(session)
        self._lock = session.lock

    def outcome(self) -> Outcome | None:
        """How the episode ended, or ``None``."""
        with self._lock:
            return super().outcome()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """A new episode."""
        with self._lock:
            super().reset(seed=seed, options=options)

    def ground_truth(self) -> dict[str, Any]:
        """The world's true state."""
        with self._lock:
            return super().ground_truth()


def create_pty_robot(url: HalUrl, settings: HalSettings, *,
                     timing: LinkTiming | None = None) -> Hal:
    """The robot of ``sim://...?link=pty`` (the other parameters are the simulator's)."""
    url.get_str("link", "pty", choices={"pty"})
    if isinstance(settings.clock, SimClock):
        raise HalError(f"HAL URL {url.text!r}: link=pty runs in real time through a real "
                       "tty; it cannot run on simulated time (drop --fast)")
    sim_url = HalUrl(url.text, url.scheme, url.netloc, url.path,
                     {k: v for k, v in url.params.items() if k != "link"})
    params, noise = session_params(sim_url, settings)
    session = LockedSession(params, settings.clock)
    try:
        camera = SimCamera(session, settings, noise_sigma=noise)
    except ValueError as exc:
        raise HalError(f"HAL URL {url.text!r}: {exc}") from None
    hal, _ = create_linked_robot(SessionPlant(session), camera, settings, url_text=url.text,
                                 arena=LockedArena(session), timing=timing)
    return hal


def create_robot(url: HalUrl, settings: HalSettings) -> Hal:
    """The registry's factory signature, for the ``sim://`` backend's ``link=pty`` hook."""
    return create_pty_robot(url, settings)
