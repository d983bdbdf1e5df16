"""``v4l2://``: the capture thread, reconnect with backoff and fault reporting, on a fake
``cv2.VideoCapture`` (there is no camera hardware here)."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest

from robotd.clock import RealClock
from robotd.errors import HalError
from robotd.hal.registry import HalSettings, create_camera
from robotd.hal.v4l2 import CaptureTiming, V4l2Camera

# Shortened so a vanish-and-return test takes a fraction of a second.
TIMING = CaptureTiming(stale_s=0.3, failed_reads=3, backoff_min_s=0.02, backoff_max_s=0.1)


class FakeDevice:
    """What the fake captures share: is the camera plugged in, does a read hang."""

    def __init__(self, size=(320, 240)) -> None:
        self.present = True
        self.size = size
        self.opens = 0
        self.open_times: list[float] = []
        self.releases = 0
        self.hang = threading.Event()
        self.unhang = threading.Event()
        self.last_props: dict[int, float] = {}
        self.raise_once: Exception | None = None

    def capture(self, device):
        return FakeCapture(self)


class FakeCapture:
    def __init__(self, dev: FakeDevice) -> None:
        self.dev = dev
        dev.opens += 1
        dev.open_times.append(time.monotonic())
        self.opened = dev.present
        self.count = 0

    def isOpened(self) -> bool:
        return self.opened

    def set(self, prop: int, value: float) -> bool:
        self.dev.last_props[prop] = value
        return True

    def read(self):
        if self.dev.hang.is_set():
            self.dev.unhang.wait(5.0)
        time.sleep(0.005)
        if self.dev.raise_once is not None:
            exc, self.dev.raise_once = self.dev.raise_once, None
            raise exc
        if not (self.opened and self.dev.present):
            return False, None
        self.count += 1
        width, height = self.dev.size
        return True, np.full((height, width, 3), self.count % 256, np.uint8)

    def release(self) -> None:
        self.opened = False
        self.dev.releases += 1


@pytest.fixture
def device_path(tmp_path):
    path = tmp_path / "video0"
    path.touch()  # the backend checks that the device node exists
    return str(path)


def _camera(device_path: str, dev: FakeDevice, **kwargs) -> V4l2Camera:
    return V4l2Camera(device_path, clock=RealClock(), timing=TIMING,
                      capture_factory=dev.capture, **kwargs)


def test_frames_arrive_without_blocking_and_the_device_is_configured(device_path,
                                                                     wait_for) -> None:
    dev = FakeDevice()
    with _camera(device_path, dev, fourcc="MJPG", fps=30.0) as camera:
        assert wait_for(lambda: camera.latest() is not None)
        first = camera.latest()
        assert wait_for(lambda: camera.latest().seq > first.seq)
        started = time.perf_counter()
        for _ in range(100):
            camera.latest()
        assert (time.perf_counter() - started) / 100 < 0.001  # never waits for the device
        assert camera.fault is None
    assert dev.last_props[cv2.CAP_PROP_FRAME_WIDTH] == 320
    assert dev.last_props[cv2.CAP_PROP_FRAME_HEIGHT] == 240
    assert dev.last_props[cv2.CAP_PROP_FPS] == 30.0
    assert dev.last_props[cv2.CAP_PROP_FOURCC] == cv2.VideoWriter.fourcc(*"MJPG")
    assert dev.releases == 1


def test_a_driver_that_picks_another_size_is_resized(device_path, wait_for) -> None:
    dev = FakeDevice(size=(640, 480))
    with _camera(device_path, dev) as camera:
        assert wait_for(lambda: camera.latest() is not None)
        assert camera.latest().image.shape == (240, 320, 3)


def test_the_camera_vanishing_and_coming_back(device_path, wait_for) -> None:
    dev = FakeDevice()
    with _camera(device_path, dev) as camera:
        assert wait_for(lambda: camera.latest() is not None)
        seq_before = camera.latest().seq
        dev.present = False
        assert wait_for(lambda: camera.fault is not None)
        assert camera.latest() is None  # no stale picture handed out as if it were live
        assert wait_for(lambda: camera.fault == f"cannot open {device_path} "
                                                "(reconnecting)")
        # Reopen attempts back off: 20 ms, 40 ms, 80 ms, then 100 ms apart.
        assert wait_for(lambda: len(dev.open_times) >= 5)
        gaps = np.diff(dev.open_times[1:5])
        assert gaps[-1] > gaps[0] * 1.5
        dev.present = True
        assert wait_for(lambda: camera.fault is None and camera.latest() is not None)
        assert camera.latest().seq > seq_before
        assert camera.reconnects == 1


def test_a_driver_error_in_a_read_is_a_fault_and_the_camera_comes_back(device_path,
                                                                      wait_for) -> None:
    dev = FakeDevice()
    with _camera(device_path, dev) as camera:
        assert wait_for(lambda: camera.latest() is not None)
        dev.raise_once = cv2.error("driver hiccup")
        assert wait_for(lambda: camera.reconnects == 1)  # the thread lived on, and reopened
        assert wait_for(lambda: camera.fault is None and camera.latest() is not None)
        assert dev.releases >= 1


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_capture_thread_that_died_is_a_fault(device_path, wait_for) -> None:
    dev = FakeDevice()
    with _camera(device_path, dev) as camera:
        assert wait_for(lambda: camera.latest() is not None)
        thread = camera._thread
        assert thread is not None

        def broken_lost(reason: str) -> None:  # a bug past every guard in the loop
            raise RuntimeError(reason)

        camera._lost = broken_lost  # type: ignore[method-assign]
        dev.raise_once = ValueError("boom")
        assert wait_for(lambda: not thread.is_alive())
        assert camera.fault == (f"camera {device_path}: the capture thread stopped "
                                "(restart robotd)")


def test_a_read_that_hangs_shows_as_a_stale_camera(device_path, wait_for) -> None:
    dev = FakeDevice()
    with _camera(device_path, dev) as camera:
        assert wait_for(lambda: camera.latest() is not None)
        dev.hang.set()
        assert wait_for(lambda: camera.fault == "no frame for 0.3 s")
        assert camera.latest() is None
        dev.hang.clear()
        dev.unhang.set()
        assert wait_for(lambda: camera.fault is None and camera.latest() is not None)


def test_opening_a_missing_or_unusable_device_is_a_clear_error(tmp_path, device_path) -> None:
    with pytest.raises(HalError, match="no such device"):
        _camera(str(tmp_path / "video9"), FakeDevice()).open()
    dev = FakeDevice()
    dev.present = False
    camera = _camera(device_path, dev)
    with pytest.raises(HalError, match="cannot open camera"):
        camera.open()
    assert not camera.is_open
    camera.close()


def test_urls(device_path) -> None:
    settings = HalSettings(clock=RealClock())
    camera = create_camera("v4l2:///dev/video1?width=640&height=480&fps=30&fourcc=MJPG",
                           settings)
    assert (camera.device, camera.width_px, camera.height_px, camera.fps, camera.fourcc) == (
        "/dev/video1", 640, 480, 30.0, "MJPG")
    assert create_camera("v4l2://2", settings).device == 2
    defaults = create_camera("v4l2:///dev/video0", settings)
    assert (defaults.width_px, defaults.height_px, defaults.fps) == (320, 240, 15.0)
    for bad, message in [("v4l2://", "names no device"), ("v4l2://cam", "v4l2:///dev/videoN"),
                         ("v4l2:///dev/video0?fourcc=MJPEG", "4 ASCII"),
                         ("v4l2:///dev/video0?width=8", "outside"),
                         ("v4l2:///dev/video0?res=hd", "unknown parameter")]:
        with pytest.raises(HalError, match=message):
            create_camera(bad, settings)
