"""Resolve a HAL URL to its backend, as pyserial's ``serial_for_url`` does.

One module per scheme; the registry maps the scheme to ``module:function`` and imports the
module only when the scheme is used, so ``robotd --version`` never loads OpenCV or pyserial.

Two kinds of backend:

* a *robot* backend (``sim://``, ``serial://``) gives the whole body, a :class:`Hal`;
* a *camera* backend (``v4l2://``, ``file://``, and ``sim://`` too) gives a :class:`Camera`,
  used when the configuration names a camera URL beside the robot URL.

This is the only place in ``robotd/`` that refers to ``sim_hal``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import field
from typing import TYPE_CHECKING, cast

from robotd.errors import HalError
from robotd.hal.base import Camera, PanTiltLimits
from robotd.hal.url import HalUrl
from robotd.records import record

if TYPE_CHECKING:
    from robotd.clock import Clock
    from robotd.config import Config
    from robotd.hal.bundle import Hal


@record(frozen=True)
class HalSettings:
    """What a backend needs besides its URL: the clock and the robot's physical settings."""

    clock: Clock
    camera_width_px: int = 320
    camera_height_px: int = 240
    camera_fps: float = 15.0
    camera_hfov_deg: float = 60.0
    camera_height_mm: float = 250.0  # lens above the floor
    camera_tilt_deg: float = -20.0  # the head's resting tilt
    wheel_base_mm: float = 200.0
    max_speed_mm_s: float = 300.0
    pantilt_limits: PanTiltLimits = field(default_factory=PanTiltLimits)
    battery_empty_v: float = 6.0
    battery_full_v: float = 8.4
    seed: int | None = None
    trace: bool = False  # log every protocol frame, decoded (robotd.hal.serial.trace)


def hal_settings(config: Config, clock: Clock) -> HalSettings:
    """The HAL's view of a robot's configuration."""
    pt = config.pantilt
    return HalSettings(
        clock=clock,
        camera_width_px=config.camera.width_px,
        camera_height_px=config.camera.height_px,
        camera_fps=config.camera.fps,
        camera_hfov_deg=config.camera.hfov_deg,
        camera_height_mm=config.camera.height_mm,
        camera_tilt_deg=config.camera.tilt_deg,
        wheel_base_mm=config.robot.wheel_base_mm,
        max_speed_mm_s=config.robot.max_speed_mm_s,
        pantilt_limits=PanTiltLimits(pt.pan_min_deg, pt.pan_max_deg, pt.tilt_min_deg,
                                     pt.tilt_max_deg),
        battery_empty_v=config.power.empty_v,
        battery_full_v=config.power.full_v,
        seed=config.run.seed,
        trace=config.hal.trace,
    )


RobotFactory = Callable[[HalUrl, HalSettings], "Hal"]
CameraFactory = Callable[[HalUrl, HalSettings], Camera]

ROBOT_BACKENDS: dict[str, str] = {
    "sim": "sim_hal.backend:create_robot",
    "serial": "robotd.hal.serial_board:create_robot",
}
CAMERA_BACKENDS: dict[str, str] = {
    "sim": "sim_hal.backend:create_camera",
    "v4l2": "robotd.hal.v4l2:create_camera",
    "file": "robotd.hal.file_camera:create_camera",
}


def _load(target: str) -> Callable[..., object]:
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise HalError(f"the backend module {module_name} cannot be imported: {exc}") from exc
    return cast(Callable[..., object], getattr(module, attr))


def create_hal(url: str, settings: HalSettings, *, camera_url: str | None = None) -> Hal:
    """Build (but do not open) the robot named by ``url``, with an optional camera override."""
    parsed = HalUrl.parse(url)
    target = ROBOT_BACKENDS.get(parsed.scheme)
    if target is None:
        known = ", ".join(f"{s}://" for s in sorted(ROBOT_BACKENDS))
        raise HalError(f"no robot backend for {url!r} (known: {known})")
    factory = cast(RobotFactory, _load(target))
    hal = factory(parsed, settings)
    if camera_url:
        hal.camera = create_camera(camera_url, settings)
    return hal


def create_camera(url: str, settings: HalSettings) -> Camera:
    """Build (but do not open) the camera named by ``url``."""
    parsed = HalUrl.parse(url)
    target = CAMERA_BACKENDS.get(parsed.scheme)
    if target is None:
        known = ", ".join(f"{s}://" for s in sorted(CAMERA_BACKENDS))
        raise HalError(f"no camera backend for {url!r} (known: {known})")
    factory = cast(CameraFactory, _load(target))
    return factory(parsed, settings)
