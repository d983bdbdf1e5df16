"""The ``serial://`` robot backend: the motor board (wheels, head, battery) on a serial port.

URL forms (parameters are optional)::

    serial:///dev/ttyUSB0?baud=115200&camera=v4l2:///dev/video0&trace=1&status_hz=50
    serial://spy:///dev/ttyUSB0      any pyserial URL after "serial://": spy://, loop://,
    serial://socket://127.0.0.1:7777 socket://, rfc2217:// (pyserial's serial_for_url)

The body needs a camera: ``camera=URL`` in the query (percent-encode its own ``?`` and
``&``), else the daemon's ``--camera``/``hal.camera_url`` (applied by ``create_hal``), else
``v4l2:///dev/video0``.  The three devices share one :class:`SerialLink` (one I/O thread
owns the port) and report its fault, plus the board's own fault bits that concern them.
"""

from __future__ import annotations

import dataclasses

from robotd.clock import SimClock
from robotd.errors import HalError
from robotd.hal import protocol as p
from robotd.hal.base import Drive, Odometry, PanTilt, PanTiltLimits, Power, PowerStatus
from robotd.hal.bundle import Hal
from robotd.hal.registry import HalSettings, create_camera
from robotd.hal.serial_link import BoardSnapshot, LinkTiming, SerialLink
from robotd.hal.url import HalUrl

DEFAULT_CAMERA_URL = "v4l2:///dev/video0"
DEFAULT_BAUD = 115200
# pyserial's list of standard rates (on Linux any of them works with a USB-serial bridge).
BAUD_RATES = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000,
              576000, 921600, 1000000, 1152000, 1500000, 2000000, 2500000, 3000000)
URL_PARAMS = {"baud", "camera", "trace", "status_hz", "reply_timeout_ms"}


def _board_fault(snap: BoardSnapshot, bits: dict[p.BoardFaults, str]) -> str | None:
    status = snap.status
    if status is None or not snap.connected:
        return None
    found = [text for bit, text in bits.items() if status.faults & bit]
    return "board: " + ", ".join(found) if found else None


class SerialDrive(Drive):
    """The wheels: speeds go to the link (re-sent as keepalive), odometry from its statuses."""

    name = "drive"

    def __init__(self, link: SerialLink, *, wheel_base_mm: float = 200.0,
                 max_speed_mm_s: float = 300.0) -> None:
        super().__init__(wheel_base_mm=wheel_base_mm, max_speed_mm_s=max_speed_mm_s)
        self.link = link
        self._origin_mm = (0.0, 0.0)

    def _open(self) -> None:
        self.link.acquire()
        snap = self.link.snapshot()
        self._origin_mm = (snap.left_mm, snap.right_mm)

    def _close(self) -> None:
        self.link.set_wheels(0, 0)
        self.link.release()

    def _set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> None:
        self.link.set_wheels(round(left_mm_s), round(right_mm_s))

    def _odometry(self) -> Odometry:
        snap = self.link.snapshot()
        return Odometry(snap.left_mm - self._origin_mm[0], snap.right_mm - self._origin_mm[1],
                        snap.stamp_s)

    def bumpers(self) -> tuple[bool, bool]:
        """(left, right) bumper contacts in the latest status; (False, False) before one."""
        status = self.link.snapshot().status
        if status is None:
            return False, False
        return (bool(status.flags & p.StatusFlags.BUMPER_LEFT),
                bool(status.flags & p.StatusFlags.BUMPER_RIGHT))

    @property
    def fault(self) -> str | None:
        """The link's fault, else the board's motor or encoder fault."""
        return self.link.fault or _board_fault(self.link.snapshot(), {
            p.BoardFaults.MOTOR_OVERCURRENT: "motor overcurrent",
            p.BoardFaults.ENCODER: "encoder fault"})


class SerialPanTilt(PanTilt):
    """The head's servos on the board; angles in centidegrees on the wire."""

    name = "pantilt"

    def __init__(self, link: SerialLink, *, limits: PanTiltLimits | None = None) -> None:
        super().__init__(limits=limits)
        self.link = link
        self._target_deg = (0.0, 0.0)

    def _open(self) -> None:
        self.link.acquire()

    def _close(self) -> None:
        self.link.release()

    def _set_angles(self, pan_deg: float, tilt_deg: float) -> None:
        self._target_deg = (pan_deg, tilt_deg)
        self.link.set_pantilt(round(pan_deg * 100), round(tilt_deg * 100))

    def _angles(self) -> tuple[float, float]:
        status = self.link.snapshot().status
        if status is None:
            return self._target_deg
        return status.pan_cdeg / 100.0, status.tilt_cdeg / 100.0

    @property
    def measured(self) -> bool:
        """A status from the board, on a link without a fault."""
        return self.link.fault is None and self.link.snapshot().status is not None

    @property
    def fault(self) -> str | None:
        """The link's fault, else the board's servo fault."""
        return self.link.fault or _board_fault(self.link.snapshot(), {
            p.BoardFaults.SERVO: "servo fault"})


class SerialPower(Power):
    """The battery monitor on the board."""

    name = "power"

    def __init__(self, link: SerialLink, *, empty_v: float = 6.0, full_v: float = 8.4) -> None:
        super().__init__(empty_v=empty_v, full_v=full_v)
        self.link = link

    def _open(self) -> None:
        self.link.acquire()

    def _close(self) -> None:
        self.link.release()

    def _status(self) -> PowerStatus:
        snap = self.link.snapshot()
        if snap.status is None:
            return PowerStatus(0.0, False, snap.stamp_s)
        return PowerStatus(snap.status.battery_mv / 1000.0,
                           bool(snap.status.flags & p.StatusFlags.CHARGING), snap.stamp_s)

    @property
    def fault(self) -> str | None:
        """The link's fault, else the board's low-battery or brown-out flag."""
        return self.link.fault or _board_fault(self.link.snapshot(), {
            p.BoardFaults.LOW_BATTERY: "low battery",
            p.BoardFaults.BROWNOUT_RESET: "brown-out reset"})


def port_of(url: HalUrl) -> str:
    """The device path or pyserial URL a ``serial://`` URL names."""
    if url.netloc:  # serial://loop:// or serial://socket://host:port: a pyserial URL
        rest = url.text.split("://", 1)[1]
        port = rest.split("?", 1)[0]
        if "://" not in port:
            raise HalError(f"HAL URL {url.text!r}: expected serial:///dev/ttyX (three "
                           "slashes) or serial://<pyserial URL>")
        return port
    if not url.path or url.path == "/":
        raise HalError(f"HAL URL {url.text!r} names no serial device "
                       "(expected e.g. serial:///dev/ttyUSB0)")
    return url.path


def link_from_url(url: HalUrl, settings: HalSettings,
                  timing: LinkTiming | None = None) -> SerialLink:
    """The (unopened) link a ``serial://`` URL describes."""
    url.check_params(URL_PARAMS)
    baud = url.get_int("baud", DEFAULT_BAUD)
    if baud not in BAUD_RATES:
        raise HalError(f"HAL URL {url.text!r}: baud={baud} is not a standard rate "
                       f"(e.g. 115200)")
    base = timing or LinkTiming()
    status_hz = url.get_float("status_hz", base.status_hz, minimum=0.0, maximum=200.0)
    reply_ms = url.get_int("reply_timeout_ms", round(base.reply_timeout_s * 1000),
                           minimum=100, maximum=10000)
    reply_s = reply_ms / 1000.0
    if 0 < status_hz < 2.0 / reply_s:
        # The link declares a fault when no status came for the reply time-out: a slower
        # stream would fault between two statuses, every time.
        raise HalError(f"HAL URL {url.text!r}: status_hz={status_hz:g} sends a status every "
                       f"{1 / status_hz:g} s, slower than the reply time-out of {reply_s:g} s "
                       f"allows: give at least {2.0 / reply_s:g} Hz, a longer "
                       f"reply_timeout_ms, or status_hz=0 (poll)")
    timing = dataclasses.replace(base, status_hz=status_hz, reply_timeout_s=reply_s)
    return SerialLink(port_of(url), baud=baud, clock=settings.clock, timing=timing,
                      trace=url.get_bool("trace", settings.trace))


def create_robot(url: HalUrl, settings: HalSettings, *,
                 timing: LinkTiming | None = None) -> Hal:
    """The registry's factory for ``serial://``: the board's three devices and a camera."""
    if isinstance(settings.clock, SimClock):
        raise HalError(f"HAL URL {url.text!r}: a real board runs in real time; it cannot run "
                       "on simulated time (drop --fast)")
    link = link_from_url(url, settings, timing)
    camera = create_camera(url.get_str("camera", DEFAULT_CAMERA_URL), settings)
    return Hal(
        url=url.text,
        camera=camera,
        pantilt=SerialPanTilt(link, limits=settings.pantilt_limits),
        drive=SerialDrive(link, wheel_base_mm=settings.wheel_base_mm,
                          max_speed_mm_s=settings.max_speed_mm_s),
        power=SerialPower(link, empty_v=settings.battery_empty_v,
                          full_v=settings.battery_full_v),
        link_stats=lambda: dataclasses.asdict(link.stats),
    )
