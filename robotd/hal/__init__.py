"""The hardware abstraction layer: device contracts, the robot bundle, backends by URL."""

from robotd.hal.base import (
    Camera,
    Device,
    DeviceClosedError,
    Drive,
    Frame,
    Odometry,
    PanTilt,
    PanTiltLimits,
    Power,
    PowerStatus,
)
from robotd.hal.bundle import Arena, Hal, Outcome
from robotd.hal.camera_model import PinholeCamera
from robotd.hal.registry import HalSettings, create_camera, create_hal
from robotd.hal.url import HalUrl

__all__ = [
    "Arena",
    "Camera",
    "Device",
    "DeviceClosedError",
    "Drive",
    "Frame",
    "Hal",
    "HalSettings",
    "HalUrl",
    "Odometry",
    "Outcome",
    "PanTilt",
    "PanTiltLimits",
    "PinholeCamera",
    "Power",
    "PowerStatus",
    "create_camera",
    "create_hal",
]
