"""The ``sim://`` HAL backend: the robotd device contracts over the simulated world.

``sim://pbig?seed=3&start=1`` gives a whole robot (:func:`create_robot`), a camera alone
(:func:`create_camera`, its own world) is ``sim://pbig`` as a camera URL.  Like pyserial's
``loop://``, this fake is a real backend: the contracts' validation and clamping apply, the
motor board's 300 ms command watchdog stops the wheels, frames come at the camera's rate with
their exposure stamps and a frame counter that shows dropped frames, and nothing runs before
``open()`` (building the backend allocates nothing heavy).

URL parameters (all optional; anything else is refused with a one-line error):

=========== ======= ==============================================================
seed        0       the world's seed (else ``HalSettings.seed``, else 0)
start       1       1 or 2: the paper's Fig. 9 initial positions; 0: random
noise       3.0     camera sensor noise, standard deviation in digital numbers; 0 off
lighting    1.0     lighting variation (0: constant neutral light)
slip        1.0     wheel slip (0: ideal wheels, odometry exact)
battery     1.0     initial charge fraction
drain       1.0     time-lapse factor of the battery (drain and charge)
physics_hz  100     physics substeps per second
watchdog_ms 300     the motor board's command watchdog (0 disables it)
link        (none)  ``pty``: the body through the emulated serial board (real time only)
=========== ======= ==============================================================
"""

from __future__ import annotations

import logging
from typing import Any

from robotd.errors import HalError
from robotd.hal.base import Camera, Drive, Frame, Odometry, PanTilt, Power, PowerStatus
from robotd.hal.bundle import Hal, Outcome
from robotd.hal.camera_model import PinholeCamera
from robotd.hal.registry import HalSettings
from robotd.hal.url import HalUrl
from sim_hal.battery import BatteryParams
from sim_hal.physics import PhysicsParams
from sim_hal.session import SessionParams, SimSession
from sim_hal.world import WorldParams

log = logging.getLogger(__name__)

WORLDS = frozenset({"pbig", ""})
PARAMS = frozenset({"seed", "start", "noise", "lighting", "slip", "battery", "drain",
                    "physics_hz", "watchdog_ms"})


def session_params(url: HalUrl, settings: HalSettings) -> tuple[SessionParams, float]:
    """The session's parameters and the camera noise level from a URL; HalError if bad."""
    if url.netloc not in WORLDS or url.path not in ("", "/"):
        raise HalError(f"HAL URL {url.text!r}: unknown simulated world "
                       f"{(url.netloc + url.path)!r} (known: sim://pbig)")
    url.check_params(set(PARAMS))
    default_seed = settings.seed if settings.seed is not None else 0
    seed = url.get_int("seed", default_seed, minimum=0, maximum=2**63 - 1)
    start = url.get_int("start", 1, minimum=0, maximum=2)
    noise = url.get_float("noise", 3.0, minimum=0.0, maximum=50.0)
    lighting = url.get_float("lighting", 1.0, minimum=0.0, maximum=2.0)
    slip = url.get_float("slip", 1.0, minimum=0.0, maximum=5.0)
    battery = url.get_float("battery", 1.0, minimum=0.0, maximum=1.0)
    drain = url.get_float("drain", 1.0, minimum=0.01, maximum=1000.0)
    physics_hz = url.get_int("physics_hz", 100, minimum=20, maximum=2000)
    watchdog_ms = url.get_int("watchdog_ms", 300, minimum=0, maximum=60000)
    try:
        world = WorldParams(
            physics=PhysicsParams(wheel_base_m=settings.wheel_base_mm / 1000.0,
                                  max_speed_m_s=settings.max_speed_mm_s / 1000.0,
                                  slip=slip, dt_s=1.0 / physics_hz),
            battery=BatteryParams(empty_v=settings.battery_empty_v,
                                  full_v=settings.battery_full_v, rate=drain),
            pantilt_limits=settings.pantilt_limits,
            # The simulated head is the configured one: vision computes distances from it.
            camera_height_m=settings.camera_height_mm / 1000.0,
            default_tilt_deg=settings.camera_tilt_deg,
            lighting=lighting, start=start, initial_charge=battery)
    except ValueError as exc:
        raise HalError(f"HAL URL {url.text!r}: {exc}") from None
    return (SessionParams(world=world, seed=seed, watchdog_s=watchdog_ms / 1000.0,
                          camera_fps=settings.camera_fps), noise)


def create_robot(url: HalUrl, settings: HalSettings) -> Hal:
    """The simulated robot of ``url``: four devices and the arena over one world.

    With ``link=pty`` the body is the real ``serial://`` backend talking to the emulated board
    on a pty, which drives this world (:mod:`sim_hal.pty_robot`).
    """
    if "link" in url.params:  # before session_params(), which refuses unknown parameters
        from sim_hal.pty_robot import create_pty_robot

        return create_pty_robot(url, settings)  # checks link=pty, strips it, checks the rest
    params, noise = session_params(url, settings)
    session = SimSession(params, settings.clock)
    try:
        hal = Hal(
            url=url.text,
            camera=SimCamera(session, settings, noise_sigma=noise),
            pantilt=SimPanTilt(session, settings),
            drive=SimDrive(session, settings),
            power=SimPower(session, settings),
            arena=SimArena(session),
        )
    except ValueError as exc:
        raise HalError(f"HAL URL {url.text!r}: {exc}") from None
    return hal


def create_camera(url: HalUrl, settings: HalSettings) -> Camera:
    """A simulated camera alone, looking at its own world (a robot that never moves)."""
    params, noise = session_params(url, settings)
    try:
        return SimCamera(SimSession(params, settings.clock), settings, noise_sigma=noise)
    except ValueError as exc:
        raise HalError(f"HAL URL {url.text!r}: {exc}") from None


class SimCamera(Camera):
    """The head's camera: renders a frame only when one is due and somebody asks for it."""

    def __init__(self, session: SimSession, settings: HalSettings, *,
                 noise_sigma: float = 3.0) -> None:
        super().__init__(width_px=settings.camera_width_px, height_px=settings.camera_height_px,
                         fps=settings.camera_fps, hfov_deg=settings.camera_hfov_deg)
        self._session = session
        self._noise_sigma = noise_sigma
        self._renderer: Any = None  # sim_hal.render.Renderer, built (with OpenCV) on open
        self._last: Frame | None = None

    def _open(self) -> None:
        # OpenCV is imported only once a camera opens (hal check of the drive alone needs none).
        from sim_hal.render import Renderer, RenderParams

        self._renderer = Renderer(PinholeCamera(self.width_px, self.height_px, self.hfov_deg),
                                  RenderParams(noise_sigma=self._noise_sigma))
        self._session.acquire()
        self._session.start_camera()
        self._last = None

    def _close(self) -> None:
        self._session.stop_camera()
        self._session.release()
        self._renderer = None
        self._last = None

    def _latest(self) -> Frame | None:
        shot = self._session.take_snapshot()
        if shot is not None:
            seq, stamp_s, scene = shot
            self._last = Frame(self._renderer.render(scene), stamp_s, seq)
        return self._last


class SimPanTilt(PanTilt):
    """The head's servos: they slew to the target at their rate."""

    def __init__(self, session: SimSession, settings: HalSettings) -> None:
        super().__init__(limits=settings.pantilt_limits)
        self._session = session
        self._trace = settings.trace

    def _open(self) -> None:
        self._session.acquire()

    def _close(self) -> None:
        self._session.release()

    def _set_angles(self, pan_deg: float, tilt_deg: float) -> None:
        self._session.sync()
        if self._trace:
            log.debug("sim pantilt <- pan %.1f tilt %.1f", pan_deg, tilt_deg)
        self._session.world.set_head_target(pan_deg, tilt_deg)

    def _angles(self) -> tuple[float, float]:
        self._session.sync()
        return self._session.world.head_angles_deg()


class SimDrive(Drive):
    """The wheels: commands with the board's watchdog; odometry from the encoders."""

    def __init__(self, session: SimSession, settings: HalSettings) -> None:
        super().__init__(wheel_base_mm=settings.wheel_base_mm,
                         max_speed_mm_s=settings.max_speed_mm_s)
        self._session = session
        self._trace = settings.trace
        self._zero_mm = (0.0, 0.0)

    def _open(self) -> None:
        self._session.acquire()
        self._session.sync()
        self._zero_mm = self._session.encoders_mm()

    def _close(self) -> None:
        self._session.command_wheels(0.0, 0.0)
        self._session.release()

    def _set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> None:
        if self._trace:
            log.debug("sim drive <- left %.1f right %.1f mm/s", left_mm_s, right_mm_s)
        self._session.command_wheels(left_mm_s, right_mm_s)

    def _odometry(self) -> Odometry:
        now = self._session.sync()
        left, right = self._session.encoders_mm()
        return Odometry(left - self._zero_mm[0], right - self._zero_mm[1], now)

    def _bumpers(self) -> tuple[bool, bool]:
        # The switches close when the robot presses on something that does not give way (a
        # wall, a jammed box); pushing a free box is not a bump.
        self._session.sync()
        world = self._session.world
        return world.bumper_sides if world.bumper else (False, False)


class SimPower(Power):
    """The battery monitor."""

    def __init__(self, session: SimSession, settings: HalSettings) -> None:
        super().__init__(empty_v=settings.battery_empty_v, full_v=settings.battery_full_v)
        self._session = session

    def _open(self) -> None:
        self._session.acquire()

    def _close(self) -> None:
        self._session.release()

    def _status(self) -> PowerStatus:
        now = self._session.sync()
        world = self._session.world
        return PowerStatus(world.battery_voltage_v, world.charging, now)


class SimArena:
    """The lab assistant: episode outcomes, resets and the true state."""

    def __init__(self, session: SimSession) -> None:
        self._session = session

    def outcome(self) -> Outcome | None:
        """How the current episode ended, or ``None`` while it runs."""
        self._session.sync()
        return self._session.world.outcome()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """A new episode (see :meth:`sim_hal.world.World.reset` for the options)."""
        self._session.reset_episode(seed, options)

    def ground_truth(self) -> dict[str, Any]:
        """The world's true state, stamped on the daemon's clock."""
        now = self._session.sync()
        truth = self._session.world.ground_truth()
        truth["stamp_s"] = now
        return truth
