"""The inspect tool's picture: the frame with masks, blobs, centroids and bearings drawn on.

Each object's mask is tinted into the frame in the object's own colour, its chosen blob gets
its bounding box, a cross at its centroid and a label with bearing and distance; ticks along
the top edge mark the bearings every 10 degrees, so a person can check the camera model
against the room.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

from robotd.vision.detection import Detection
from robotd.vision.extract import ObjectExtractor

_TINTS = {"box": (0, 80, 255), "goal": (255, 120, 0), "charger": (0, 220, 0)}
_OTHER = (255, 0, 255)


def draw_inspection(image_bgr: npt.NDArray[np.uint8], extractor: ObjectExtractor,
                    detections: list[Detection], pan_deg: float,
                    tilt_deg: float | None = None) -> npt.NDArray[np.uint8]:
    """A copy of the frame with the extractor's last masks and ``detections`` drawn on."""
    out = image_bgr.copy()
    for label in extractor.labels:
        tint = np.array(_TINTS.get(label, _OTHER), dtype=np.float32)
        mask = extractor.mask(label) > 0
        if mask.any():
            pixels = out[mask].astype(np.float32)
            out[mask] = (0.45 * pixels + 0.55 * tint).astype(np.uint8)
    _bearing_ticks(out, extractor, pan_deg, tilt_deg)
    for det in detections:
        colour = _TINTS.get(det.label, _OTHER)
        x, y, w, h = det.bbox_px
        cv2.rectangle(out, (x, y), (x + w - 1, y + h - 1), colour, 1)
        u, v = (round(c) for c in det.centroid_px)
        cv2.drawMarker(out, (u, v), (255, 255, 255), cv2.MARKER_CROSS, 9, 2)
        cv2.drawMarker(out, (u, v), colour, cv2.MARKER_CROSS, 9, 1)
        text = f"{det.label} {det.bearing_deg:+.1f}d {det.distance_m:.2f}m"
        ty = y - 4 if y >= 14 else min(y + h + 12, out.shape[0] - 2)
        tx = min(max(x, 0), max(out.shape[1] - 8 * len(text), 0))
        # A dark box behind the text: an outline drawn thicker has other glyph advances in
        # OpenCV's Hershey fonts and smears the label over itself.
        (tw, th), baseline = cv2.getTextSize(text, cv2.FONT_HERSHEY_PLAIN, 0.8, 1)
        cv2.rectangle(out, (tx - 1, ty - th - 2), (tx + tw + 1, ty + baseline),
                      (0, 0, 0), -1)
        cv2.putText(out, text, (tx, ty), cv2.FONT_HERSHEY_PLAIN, 0.8, (255, 255, 255), 1,
                    cv2.LINE_AA)
    return out


def _bearing_ticks(out: npt.NDArray[np.uint8], extractor: ObjectExtractor, pan_deg: float,
                   tilt_deg: float | None) -> None:
    """Ticks at every 10 degrees of body bearing along the image's horizontal centre row."""
    cam = extractor.camera
    row = round(cam.cy)
    tilt = math.radians(extractor.head.tilt_deg if tilt_deg is None else tilt_deg)
    half = cam.hfov_deg / 2.0 + 5.0
    for bearing in range(-180, 181, 10):
        camera_bearing = bearing - pan_deg
        if abs(camera_bearing) > half:
            continue
        # On the centre row a tilted camera's ray has bearing atan(-x_n / cos(tilt)).
        u = round(cam.cx - cam.focal_px * math.tan(math.radians(camera_bearing))
                  * math.cos(tilt))
        if not 0 <= u < cam.width_px:
            continue
        size = 6 if bearing % 30 == 0 else 3
        cv2.line(out, (u, row - size), (u, row + size), (255, 255, 255), 1)
        if bearing % 30 == 0:
            cv2.putText(out, f"{bearing:+d}", (u - 10, row - 8), cv2.FONT_HERSHEY_PLAIN, 0.7,
                        (255, 255, 255), 1, cv2.LINE_AA)
