"""The ``file://`` camera backend: replay a recorded video, paced by the daemon's clock.

URL: ``file:///path/run.avi?loop=1&fps=15``.  ``fps`` defaults to the file's own rate (and to
the configured camera rate if the file does not say).  A still image (``scene.png``) is one
frame, decoded once, at the configured camera rate.  Without ``loop`` the camera reports
``end of recording`` after the last frame and returns no more frames.

Frame *n* is shown from ``start + n / fps`` on the daemon's clock, so a replay in a ``--fast``
run (simulated time) shows the same frames at the same ticks as one in real time.  That is
why there is no capture thread here: :meth:`latest` decodes the (at most few) frames due since
the last call; decoding a 320x240 frame costs well under a millisecond, a local file never
stalls like a device, and frames the tick skipped are only grabbed, not decoded.  Frames
come out BGR at the configured size (resized if the recording has another).
"""

from __future__ import annotations

import math
import os
from typing import Any
from urllib.parse import unquote

import cv2

from robotd.clock import Clock
from robotd.errors import HalError
from robotd.hal.base import Camera, Frame
from robotd.hal.registry import HalSettings
from robotd.hal.url import HalUrl

MAX_CATCH_UP_FRAMES = 30  # after a longer stall the replay skips ahead instead of grabbing


class FileCamera(Camera):
    """A video file replayed as a camera; see the module docstring."""

    def __init__(self, path: str, *, clock: Clock, loop: bool = False, fps: float | None = None,
                 width_px: int = 320, height_px: int = 240, default_fps: float = 15.0,
                 hfov_deg: float = 60.0) -> None:
        super().__init__(width_px=width_px, height_px=height_px, fps=fps or default_fps,
                         hfov_deg=hfov_deg)
        self.path = path
        self.loop = loop
        self._fps_override = fps
        self._default_fps = default_fps
        self._clock = clock
        # A still image (a photo, not a video), decoded once: a large one takes a second to
        # decode, and looping it must not cost that per frame.
        self._still: Any = None
        self._cap: Any = None
        self._start_s = 0.0
        self._index = -1  # index (in the timeline) of the frame now in self._frame
        self._file_index = -1  # index within the file of the frame last read
        self._frame: Frame | None = None
        self._ended = False
        self._fault: str | None = None
        self.frame_count = 0

    def _open(self) -> None:
        if not os.path.isfile(self.path):
            why = "a folder, not a video file" if os.path.isdir(self.path) else "no such file"
            raise HalError(f"cannot open camera recording {self.path}: {why}")
        self._still = None
        if cv2.haveImageReader(self.path):
            image = cv2.imread(self.path, cv2.IMREAD_COLOR)
            if image is None:
                raise HalError(f"cannot open camera recording {self.path}: an image OpenCV "
                               "cannot decode")
            # One picture, shown as frames at the camera's rate (an image has none of its own).
            self._still = self._fit(image)
            self.fps = self._fps_override or self._default_fps
            self.frame_count = 1
        else:
            cap = self._open_capture()
            file_fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
            if self._fps_override is None and math.isfinite(file_fps) and 0 < file_fps <= 240:
                self.fps = file_fps
            self.frame_count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            self._cap = cap
        self._index = -1
        self._file_index = -1
        self._ended = False
        self._fault = None
        self._start_s = self._clock.monotonic()
        if not self._advance_to(0, decode=True):
            self._release()
            raise HalError(f"camera recording {self.path} has no readable frames")

    def _open_capture(self) -> Any:
        cap = cv2.VideoCapture(self.path)
        if not cap.isOpened():
            cap.release()
            raise HalError(f"cannot open camera recording {self.path}: not a video OpenCV "
                           "can decode")
        return cap

    def _close(self) -> None:
        self._release()
        self._frame = None

    def _release(self) -> None:
        cap, self._cap = self._cap, None
        if cap is not None:
            cap.release()

    @property
    def fault(self) -> str | None:
        """``end of recording`` once a non-looping replay is over."""
        return self._fault

    def _latest(self) -> Frame | None:
        if self._ended:
            return None
        # The epsilon keeps 0.3 s * 10 fps on frame 3, not on 2.999...
        due = math.floor((self._clock.monotonic() - self._start_s) * self.fps + 1e-6)
        if due > self._index + MAX_CATCH_UP_FRAMES:
            # A long stall: move the timeline instead of grabbing a backlog on the tick.
            self._start_s += (due - self._index - 1) / self.fps
            due = self._index + 1
        if due > self._index:
            self._advance_to(due, decode=True)
        return None if self._ended else self._frame

    def _advance_to(self, index: int, *, decode: bool) -> bool:
        """Read frames until the one of timeline ``index``; False at the end of the replay."""
        while self._index < index:
            last = self._index + 1 == index
            if not self._read_next(decode=decode and last):
                return False
            self._index += 1
        return True

    def _read_next(self, *, decode: bool) -> bool:
        if self._still is not None:  # the same picture as a new frame, if it loops
            if self._file_index >= 0 and not self.loop:
                self._ended = True
                self._fault = "end of recording (a still image is one frame: ?loop=1 repeats it)"
                return False
            self._file_index = 0
            self._frame = Frame(self._still, self._start_s + (self._index + 1) / self.fps,
                                self._index + 1)
            return True
        cap = self._cap
        ok = cap.grab()
        if not ok and self.loop and self._file_index >= 0:
            self._release()
            self._cap = cap = self._open_capture()
            self._file_index = -1
            ok = cap.grab()
        if not ok:
            self._ended = True
            self._fault = "end of recording"
            return False
        self._file_index += 1
        if decode:
            ok, image = cap.retrieve()
            if not ok or image is None:
                self._ended = True
                self._fault = "recording is corrupt"
                return False
            self._frame = Frame(self._fit(image), self._start_s + (self._index + 1) / self.fps,
                                self._index + 1)
        return True

    def _fit(self, image: Any) -> Any:
        height, width = image.shape[:2]
        if (width, height) == (self.width_px, self.height_px):
            return image
        return cv2.resize(image, (self.width_px, self.height_px), interpolation=cv2.INTER_AREA)


def create_camera(url: HalUrl, settings: HalSettings) -> FileCamera:
    """The registry's factory for ``file://``."""
    url.check_params({"loop", "fps"})
    if url.netloc and url.netloc != "localhost":
        raise HalError(f"HAL URL {url.text!r}: expected file:///absolute/path (three slashes)")
    if not url.path or url.path.endswith("/"):
        raise HalError(f"HAL URL {url.text!r} names no file")
    fps = url.get_float("fps", 0.0, minimum=0.0, maximum=240.0)
    return FileCamera(unquote(url.path), clock=settings.clock, loop=url.get_bool("loop", False),
                      fps=fps or None, width_px=settings.camera_width_px,
                      height_px=settings.camera_height_px, default_fps=settings.camera_fps,
                      hfov_deg=settings.camera_hfov_deg)
