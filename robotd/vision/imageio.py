"""Reading and writing the image files of the vision tools, with clear errors.

A setup tool is given whatever file a person has at hand: a camera snapshot, a screenshot, a
greyscale print, a truncated download, a directory.  Each problem becomes one
:class:`~robotd.errors.VisionInputError` line naming the file; writing never replaces the
input image and never leaves a half-written output behind.
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from robotd.errors import UsageError, VisionInputError

_MAX_BYTES = 64 * 1024 * 1024  # far beyond any camera frame: refuse before decoding


def _quiet_opencv() -> None:
    # OpenCV's own warnings (e.g. from a corrupt JPEG) would add lines to our one-line error.
    logging = getattr(getattr(cv2, "utils", None), "logging", None)
    set_level = getattr(cv2, "setLogLevel", None) or getattr(logging, "setLogLevel", None)
    if set_level is not None:
        set_level(0)  # LOG_LEVEL_SILENT


def read_bgr(path: str | os.PathLike[str]) -> npt.NDArray[np.uint8]:
    """The colour image in ``path`` as BGR uint8 (an alpha channel is dropped)."""
    where = Path(path)
    try:
        if where.is_dir():
            raise VisionInputError(f"{where}: is a directory, not an image file")
        mode = where.stat().st_mode
        if not stat.S_ISREG(mode):  # a FIFO would block, /dev/zero never end
            raise VisionInputError(f"{where}: not a regular file, not an image file")
        # Opened without blocking (it could have become a FIFO since), read at most the limit.
        fd = os.open(where, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(fd, "rb") as stream:
            if not stat.S_ISREG(os.fstat(stream.fileno()).st_mode):
                raise VisionInputError(f"{where}: not a regular file, not an image file")
            data = stream.read(_MAX_BYTES + 1)
        if len(data) > _MAX_BYTES:
            raise VisionInputError(f"{where}: over {_MAX_BYTES} bytes is too large for a "
                                   "camera image")
    except OSError as exc:
        raise VisionInputError(f"{where}: cannot read: {exc.strerror or exc}") from None
    if not data:
        raise VisionInputError(f"{where}: the file is empty")
    _quiet_opencv()
    try:
        image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        image = None
    if image is None:
        raise VisionInputError(f"{where}: not an image file OpenCV can read (PNG, JPEG, BMP...)")
    if image.dtype != np.uint8:
        raise VisionInputError(f"{where}: a {image.dtype} image; a camera frame is 8-bit")
    if image.ndim == 2 or image.shape[2] in (1, 2):
        raise VisionInputError(f"{where}: a greyscale image; the colour segmentation needs a "
                               "colour (BGR) camera frame")
    if image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    elif image.shape[2] != 3:
        raise VisionInputError(f"{where}: an image with {image.shape[2]} channels")
    bgr = np.ascontiguousarray(image, dtype=np.uint8)
    b, g, r = bgr[..., 0], bgr[..., 1], bgr[..., 2]
    if np.array_equal(b, g) and np.array_equal(g, r):
        raise VisionInputError(f"{where}: every pixel is grey: a greyscale picture saved as "
                               "colour has no hue to segment")
    return bgr


def write_image(path: str | os.PathLike[str], image: npt.NDArray[np.uint8], *,
                keep: str | os.PathLike[str] | None = None) -> Path:
    """Write ``image`` atomically; refuses to overwrite ``keep`` (the input image)."""
    where = Path(path)
    if keep is not None and where.exists():
        try:
            same = os.path.samefile(where, keep)
        except OSError:
            same = False
        if same:
            raise UsageError(f"{where}: the output would overwrite the input image")
    suffix = where.suffix.lower() or ".png"
    try:
        ok, encoded = cv2.imencode(suffix, image)
    except cv2.error:
        ok = False
    if not ok:
        raise UsageError(f"{where}: cannot write {suffix!r} images (use .png or .jpg)")
    folder = where.parent if str(where.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{where.name}.", dir=folder)
    except OSError as exc:
        raise VisionInputError(f"{where}: cannot write: {exc.strerror or exc}") from None
    try:
        # mkstemp makes the file 0600; an image is no secret: the mode open() would give it
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as out:
            out.write(encoded.tobytes())
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, where)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise VisionInputError(f"{where}: cannot write: {exc.strerror or exc}") from None
    return where
