"""The ``v4l2://`` camera backend: a V4L2 device through ``cv2.VideoCapture(..., CAP_V4L2)``.

URL: ``v4l2:///dev/video0?width=320&height=240&fps=15&fourcc=MJPG`` (``v4l2://0`` names the
device by index).  Size and rate default to the configured camera's.

A capture thread owns the device: ``VideoCapture.read`` blocks until the driver has a frame
(OpenCV's V4L2 select times out only after seconds), so it never runs on the tick.  The tick's
:meth:`latest` returns the newest frame at once.  A frame older than ``stale_s`` counts as none
(the camera is reported faulty even while the capture thread sits in a blocked read), and a
device that stops delivering is released and reopened with exponential backoff.

Frames come out BGR at the configured size: a driver that picked another mode is resized.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from typing import Any

import cv2

from robotd.clock import Clock
from robotd.errors import HalError
from robotd.hal.base import Camera, Frame
from robotd.hal.registry import HalSettings
from robotd.hal.url import HalUrl
from robotd.records import record

log = logging.getLogger("robotd.hal.v4l2")

CaptureFactory = Callable[[str | int], Any]  # returns a cv2.VideoCapture-like object


@record(frozen=True)
class CaptureTiming:
    """The capture thread's time constants (tests shorten them)."""

    stale_s: float = 1.0  # no new frame for this long: a fault, and latest() gives None
    failed_reads: int = 5  # this many failed reads in a row: release and reopen
    backoff_min_s: float = 0.2
    backoff_max_s: float = 5.0


def _v4l2_capture(device: str | int) -> Any:
    return cv2.VideoCapture(device, cv2.CAP_V4L2)


class V4l2Camera(Camera):
    """A V4L2 camera read on its own thread; see the module docstring."""

    def __init__(self, device: str | int, *, clock: Clock, width_px: int = 320,
                 height_px: int = 240, fps: float = 15.0, hfov_deg: float = 60.0,
                 fourcc: str | None = None, timing: CaptureTiming | None = None,
                 capture_factory: CaptureFactory | None = None) -> None:
        super().__init__(width_px=width_px, height_px=height_px, fps=fps, hfov_deg=hfov_deg)
        if fourcc is not None and len(fourcc) != 4:
            raise ValueError(f"fourcc must be 4 characters, got {fourcc!r}")
        self.device = device
        self.fourcc = fourcc
        self.timing = timing or CaptureTiming()
        self._clock = clock
        self._factory = capture_factory or _v4l2_capture
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._cap: Any = None
        self._frame: Frame | None = None
        self._seq = 0
        self._fault: str | None = None
        self._backoff_s = self.timing.backoff_min_s
        self.reconnects = 0

    def _open(self) -> None:
        if isinstance(self.device, str) and not os.path.exists(self.device):
            raise HalError(f"cannot open camera {self.device}: no such device")
        cap = self._try_open()
        if cap is None:
            raise HalError(f"cannot open camera {self.device} (busy, or not a V4L2 capture "
                           "device)")
        self._cap = cap
        self._fault = None
        self._frame = None
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="robotd-camera", daemon=True)
        self._thread.start()

    def _close(self) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            # A read blocked in the driver cannot be interrupted: the thread is a daemon and
            # releases the device itself when the read returns.
            thread.join(timeout=2.0)
        if thread is None or not thread.is_alive():
            self._release()

    @property
    def fault(self) -> str | None:
        """The capture thread's fault, or a stale picture, or ``None``."""
        thread = self._thread
        if thread is not None and not thread.is_alive() and not self._stop.is_set():
            return f"camera {self.device}: the capture thread stopped (restart robotd)"
        with self._lock:
            if self._fault is not None:
                return self._fault
            frame = self._frame
        if not self._is_open:
            return None
        if frame is not None and self._clock.monotonic() - frame.stamp_s > self.timing.stale_s:
            return f"no frame for {self.timing.stale_s:g} s"
        return None

    def _latest(self) -> Frame | None:
        with self._lock:
            frame = self._frame
            if self._fault is not None:
                return None
        if frame is not None and self._clock.monotonic() - frame.stamp_s > self.timing.stale_s:
            return None
        return frame

    # --- the capture thread -----------------------------------------------------------------

    def _try_open(self) -> Any:
        cap = self._factory(self.device)
        if not cap.isOpened():
            cap.release()
            return None
        self._configure(cap)
        return cap

    def _configure(self, cap: Any) -> None:
        if self.fourcc:
            cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*self.fourcc))
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width_px)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height_px)
        cap.set(cv2.CAP_PROP_FPS, self.fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # the newest frame, not one from a queue

    def _run(self) -> None:
        failures = 0
        while not self._stop.is_set():
            if self._cap is None:
                self._reconnect()
                continue
            try:
                ok, image = self._cap.read()
                if self._stop.is_set():
                    break
                if ok and image is not None:
                    failures = 0
                    self._publish(image)
                    continue
            except Exception as exc:  # cv2.error from a driver, a bad frame: reconnect
                reason = f"camera {self.device}: {type(exc).__name__}: {exc} (reconnecting)"
                if reason != self._fault:
                    log.exception("camera %s: unexpected error", self.device)
                failures = 0
                self._lost(reason)
                continue
            failures += 1
            if failures >= self.timing.failed_reads:
                failures = 0
                self._lost("device lost (reconnecting)")
            else:
                self._stop.wait(0.01)
        self._release()

    def _publish(self, image: Any) -> None:
        height, width = image.shape[:2]
        if (width, height) != (self.width_px, self.height_px):
            image = cv2.resize(image, (self.width_px, self.height_px),
                               interpolation=cv2.INTER_AREA)
        self._seq += 1
        frame = Frame(image, self._clock.monotonic(), self._seq)
        with self._lock:
            self._frame = frame
            recovered = self._fault is not None
            self._fault = None
        if recovered:
            log.info("camera %s is back", self.device)
        self._backoff_s = self.timing.backoff_min_s

    def _lost(self, reason: str) -> None:
        with self._lock:
            changed = self._fault != reason
            self._fault = reason
        if changed:
            log.warning("%s", reason)
        self._release()

    def _reconnect(self) -> None:
        if self._stop.wait(self._backoff_s):
            return
        self._backoff_s = min(self._backoff_s * 2, self.timing.backoff_max_s)
        try:
            cap = self._try_open()
        except Exception as exc:  # a driver error while probing must not kill the thread
            log.debug("reopening camera %s failed: %s", self.device, exc)
            cap = None
        if cap is None:
            with self._lock:
                self._fault = f"cannot open {self.device} (reconnecting)"
            return
        self.reconnects += 1
        self._cap = cap

    def _release(self) -> None:
        cap, self._cap = self._cap, None
        if cap is not None:
            try:
                cap.release()
            except Exception:  # releasing a vanished device may fail; it is gone either way
                log.debug("releasing camera %s failed", self.device, exc_info=True)


def device_of(url: HalUrl) -> str | int:
    """The device path (or index) a ``v4l2://`` URL names."""
    if url.netloc:
        if url.netloc.isdigit() and not url.path:
            return int(url.netloc)
        raise HalError(f"HAL URL {url.text!r}: expected v4l2:///dev/videoN or v4l2://N")
    if not url.path or url.path == "/":
        raise HalError(f"HAL URL {url.text!r} names no device (expected v4l2:///dev/video0)")
    return url.path


def create_camera(url: HalUrl, settings: HalSettings) -> V4l2Camera:
    """The registry's factory for ``v4l2://``."""
    url.check_params({"width", "height", "fps", "fourcc"})
    fourcc = url.params.get("fourcc")
    if fourcc is not None and (len(fourcc) != 4 or not fourcc.isascii()):
        raise HalError(f"HAL URL {url.text!r}: fourcc={fourcc!r} must be 4 ASCII characters")
    return V4l2Camera(
        device_of(url), clock=settings.clock,
        width_px=url.get_int("width", settings.camera_width_px, minimum=16, maximum=4096),
        height_px=url.get_int("height", settings.camera_height_px, minimum=16, maximum=4096),
        fps=url.get_float("fps", settings.camera_fps, minimum=0.1, maximum=240.0),
        hfov_deg=settings.camera_hfov_deg, fourcc=fourcc)
