"""The device contracts of the HAL: Camera, PanTilt, Drive and Power.

Each contract is small, in the manner of pyserial's ``SerialBase``: a backend implements a
handful of primitives (``_open``, ``_close`` and the device's own one or two readers and
writers) and the base class owns the lifecycle and the validation, written once.

Lifecycle (as py_trees' ``Behaviour``): ``__init__`` only stores settings and never touches a
device; ``open()`` acquires it; ``close()`` releases it and may be called any number of times.
Every tick-side method is quick and never blocks: a backend that talks to slow hardware does so
on its own thread and hands the tick the latest values.  A device fault (an unplugged cable, a
board that stopped answering) is not an exception in the tick: it shows in :attr:`Device.fault`
and the device keeps answering with its last known values (or ``None`` for frames) while the
backend reconnects.
"""

from __future__ import annotations

import abc
import math
from types import TracebackType
from typing import TYPE_CHECKING, Self

from robotd.records import record

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt


class DeviceClosedError(RuntimeError):
    """A device was used before ``open()`` or after ``close()``: a programming error."""


class Device(abc.ABC):
    """Lifecycle shared by every device: open, close (idempotent), context manager."""

    name: str = "device"

    def __init__(self) -> None:
        self._is_open = False

    @property
    def is_open(self) -> bool:
        """Whether ``open()`` succeeded and ``close()`` has not been called since."""
        return self._is_open

    def open(self) -> None:
        """Acquire the device.  Opening an open device does nothing."""
        if self._is_open:
            return
        self._open()
        self._is_open = True

    def close(self) -> None:
        """Release the device.  Idempotent: closing a closed device does nothing."""
        if not self._is_open:
            return
        self._is_open = False
        self._close()

    @property
    def fault(self) -> str | None:
        """A one-line description of the current device fault, or ``None`` when healthy."""
        return None

    def _require_open(self) -> None:
        if not self._is_open:
            raise DeviceClosedError(f"{self.name} is not open")

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @abc.abstractmethod
    def _open(self) -> None:
        """Acquire the device (backend primitive)."""

    @abc.abstractmethod
    def _close(self) -> None:
        """Release the device (backend primitive); only called when open."""


def _require_finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return value


# --- Camera -------------------------------------------------------------------------------


@record(frozen=True, slots=True)
class Frame:
    """One camera image: BGR ``uint8`` of shape (height, width, 3), its stamp and number.

    ``stamp_s`` is on the daemon's monotonic clock (the time the image was exposed, as well
    as the backend knows it); ``seq`` increases by one per frame the camera produced, so a
    consumer sees both repeated and dropped frames.  The image belongs to the camera and may
    be reused for a later frame: copy it to keep it.
    """

    image: npt.NDArray[np.uint8]
    stamp_s: float
    seq: int


class Camera(Device):
    """A colour camera: the latest frame, never waiting for a new one."""

    name = "camera"

    def __init__(self, *, width_px: int = 320, height_px: int = 240, fps: float = 15.0,
                 hfov_deg: float = 60.0) -> None:
        super().__init__()
        if width_px <= 0 or height_px <= 0:
            raise ValueError(f"camera size must be positive, got {width_px}x{height_px}")
        if not 0 < fps <= 240:
            raise ValueError(f"camera fps must be in (0, 240], got {fps}")
        if not 1 <= hfov_deg < 180:
            raise ValueError(f"camera hfov_deg must be in [1, 180), got {hfov_deg}")
        self.width_px = int(width_px)
        self.height_px = int(height_px)
        self.fps = float(fps)
        self.hfov_deg = float(hfov_deg)

    def latest(self) -> Frame | None:
        """The newest frame, or ``None`` if there has been none yet (or the camera is gone)."""
        self._require_open()
        return self._latest()

    @abc.abstractmethod
    def _latest(self) -> Frame | None:
        """Backend primitive of :meth:`latest`."""


# --- Pan/tilt head ------------------------------------------------------------------------


@record(frozen=True)
class PanTiltLimits:
    """Mechanical range of the head, degrees (pan positive to the left, tilt positive up)."""

    pan_min_deg: float = -90.0
    pan_max_deg: float = 90.0
    tilt_min_deg: float = -45.0
    tilt_max_deg: float = 20.0

    def __post_init__(self) -> None:
        if not self.pan_min_deg < self.pan_max_deg:
            raise ValueError("pan_min_deg must be below pan_max_deg")
        if not self.tilt_min_deg < self.tilt_max_deg:
            raise ValueError("tilt_min_deg must be below tilt_max_deg")

    def clamp(self, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
        """The nearest reachable (pan, tilt) to the one asked for."""
        return (min(max(pan_deg, self.pan_min_deg), self.pan_max_deg),
                min(max(tilt_deg, self.tilt_min_deg), self.tilt_max_deg))


class PanTilt(Device):
    """The camera head: commanded angles are clamped to its limits; measured angles lag."""

    name = "pantilt"

    def __init__(self, *, limits: PanTiltLimits | None = None) -> None:
        super().__init__()
        self.limits = limits or PanTiltLimits()

    def set_angles(self, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
        """Command the head; returns the (clamped) target actually sent."""
        self._require_open()
        pan = _require_finite("pan_deg", pan_deg)
        tilt = _require_finite("tilt_deg", tilt_deg)
        target = self.limits.clamp(pan, tilt)
        self._set_angles(*target)
        return target

    def angles(self) -> tuple[float, float]:
        """The measured (pan_deg, tilt_deg)."""
        self._require_open()
        return self._angles()

    @property
    def measured(self) -> bool:
        """Whether :meth:`angles` is a measurement now.

        A backend that has none (a board that has not answered) returns the commanded target
        instead, which a check must not take for the head having moved.
        """
        return True

    @abc.abstractmethod
    def _set_angles(self, pan_deg: float, tilt_deg: float) -> None:
        """Backend primitive; the angles are finite and within the limits."""

    @abc.abstractmethod
    def _angles(self) -> tuple[float, float]:
        """Backend primitive of :meth:`angles`."""


# --- Differential drive -------------------------------------------------------------------


@record(frozen=True, slots=True)
class Odometry:
    """Cumulative distance each wheel has rolled since ``open()``, millimetres, and its stamp.

    Cumulative (not per-read deltas) so that a reader that skips a tick loses nothing; the
    daemon differences consecutive readings.
    """

    left_mm: float
    right_mm: float
    stamp_s: float


class Drive(Device):
    """Two differential wheels: speed commands in, odometry out."""

    name = "drive"

    def __init__(self, *, wheel_base_mm: float = 200.0, max_speed_mm_s: float = 300.0) -> None:
        super().__init__()
        if wheel_base_mm <= 0:
            raise ValueError(f"wheel_base_mm must be positive, got {wheel_base_mm}")
        if max_speed_mm_s <= 0:
            raise ValueError(f"max_speed_mm_s must be positive, got {max_speed_mm_s}")
        self.wheel_base_mm = float(wheel_base_mm)
        self.max_speed_mm_s = float(max_speed_mm_s)

    def set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> tuple[float, float]:
        """Command wheel speeds (clamped to +-max_speed_mm_s); returns what was sent."""
        self._require_open()
        limit = self.max_speed_mm_s
        left = min(max(_require_finite("left_mm_s", left_mm_s), -limit), limit)
        right = min(max(_require_finite("right_mm_s", right_mm_s), -limit), limit)
        self._set_wheel_speeds(left, right)
        return left, right

    def stop(self) -> None:
        """Command both wheels to zero speed.  Safe to call on a closed device."""
        if self._is_open:
            self._set_wheel_speeds(0.0, 0.0)

    def odometry(self) -> Odometry:
        """The cumulative wheel distances."""
        self._require_open()
        return self._odometry()

    def bumpers(self) -> tuple[bool, bool]:
        """The front bumper's (left, right) switches; (False, False) on a drive without one."""
        self._require_open()
        return self._bumpers()

    def _bumpers(self) -> tuple[bool, bool]:
        """Backend primitive of :meth:`bumpers` (optional)."""
        return False, False

    @abc.abstractmethod
    def _set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> None:
        """Backend primitive; speeds are finite and within the limit."""

    @abc.abstractmethod
    def _odometry(self) -> Odometry:
        """Backend primitive of :meth:`odometry`."""


# --- Power --------------------------------------------------------------------------------


@record(frozen=True, slots=True)
class PowerStatus:
    """Battery voltage, whether it is charging, and when it was measured."""

    voltage_v: float
    charging: bool
    stamp_s: float


class Power(Device):
    """The battery monitor."""

    name = "power"

    def __init__(self, *, empty_v: float = 6.0, full_v: float = 8.4) -> None:
        super().__init__()
        if not 0 < empty_v < full_v:
            raise ValueError(f"need 0 < empty_v < full_v, got {empty_v}, {full_v}")
        self.empty_v = float(empty_v)
        self.full_v = float(full_v)

    def status(self) -> PowerStatus:
        """The latest battery reading."""
        self._require_open()
        return self._status()

    def charge_fraction(self, status: PowerStatus) -> float:
        """Map a voltage onto 0 (empty) .. 1 (full), linearly: good enough for a drive."""
        span = self.full_v - self.empty_v
        return min(max((status.voltage_v - self.empty_v) / span, 0.0), 1.0)

    @abc.abstractmethod
    def _status(self) -> PowerStatus:
        """Backend primitive of :meth:`status`."""
