"""Suggest an object's HSV range from a region of a frame that shows it.

A person draws a rectangle around the object (``--roi x,y,w,h``); the rectangle usually holds
some background too.  The object's pixels are taken to be the dominant *coloured* hue cluster
in it: the peak of the circular hue histogram of the pixels saturated enough to have a hue,
and every such pixel within ``_HUE_CLUSTER`` of it.  The suggested range spans their 1st to
99th percentiles with a margin, so that light a little dimmer or warmer than in the picture
still passes; then the range is tried on the whole frame, so the person sees what else in
the picture would be taken for the object.
"""

from __future__ import annotations

import json
import re
from typing import Any, cast

import cv2
import numpy as np
import numpy.typing as npt

from robotd.errors import UsageError, VisionInputError
from robotd.records import record

_MIN_SAT = 100  # below this a pixel is greyish: tinted walls and floors under warm light
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")  # a TOML key that needs no quotes
_HUE_CLUSTER = 25  # hue units (of 180) around the peak that count as the object
_HUE_MARGIN = 4
_MIN_PIXELS = 20


@record(frozen=True, slots=True)
class Suggestion:
    """A suggested HSV range and how well it separates the object in this frame."""

    hue_min: int
    hue_max: int
    sat_min: int
    sat_max: int
    val_min: int
    val_max: int
    pixels: int  # object pixels found in the ROI
    coverage: float  # share of the ROI's object pixels inside the range
    outside_pixels: int  # pixels in range in blobs that do not reach into the ROI
    outside_blob_px: int  # the largest blob of those
    spill_pixels: int = 0  # pixels in range outside the ROI, of blobs that reach into it
    roi_px: int = 0  # the ROI's area

    def ranges(self) -> dict[str, int]:
        """The config keys and values."""
        return {"hue_min": self.hue_min, "hue_max": self.hue_max, "sat_min": self.sat_min,
                "sat_max": self.sat_max, "val_min": self.val_min, "val_max": self.val_max}

    def as_dict(self, label: str) -> dict[str, Any]:
        """Plain fields for ``--json``."""
        return {"object": label, "range": self.ranges(), "pixels": self.pixels,
                "coverage": round(self.coverage, 4), "outside_pixels": self.outside_pixels,
                "outside_largest_blob_px": self.outside_blob_px,
                "spill_pixels": self.spill_pixels}

    def toml(self, label: str, note: str = "") -> str:
        """The ``[vision.objects.LABEL]`` table to paste into the config, with comments."""
        lines = []
        if note:
            lines.append(f"# {note}")
        lines.append(f"# {self.pixels} object pixels in the ROI, {self.coverage:.1%} of them "
                     "inside this range")
        lines.append(f"# outside the ROI: {self.outside_pixels} pixels in range, largest blob "
                     f"{self.outside_blob_px} px")
        lines.append(f"# beyond the ROI, joined to what is in it: {self.spill_pixels} pixels")
        if self.outside_blob_px >= _MIN_PIXELS:
            lines.append("# WARNING: something else in this frame falls in the range; raise "
                         "sat_min/val_min or narrow the hue, or raise min_area_px above it")
        if self.spill_pixels > 2 * self.roi_px:
            lines.append("# WARNING: the range's blob reaching into the ROI spreads over more "
                         "than twice the ROI's area beyond it: the background around the "
                         "object matches too; draw the ROI tight around the object")
        # A bare TOML key is ASCII letters, digits, _ and -; any other label is quoted.
        key = label if _BARE_KEY.fullmatch(label) else json.dumps(label, ensure_ascii=False)
        lines.append(f"[vision.objects.{key}]")
        lines.extend(f"{key} = {value}" for key, value in self.ranges().items())
        return "\n".join(lines) + "\n"


def parse_roi(text: str, width: int, height: int) -> tuple[int, int, int, int]:
    """``x,y,w,h`` in pixels, checked against the image size."""
    parts = text.split(",")
    try:
        x, y, w, h = (int(p.strip()) for p in parts)
    except ValueError:
        raise UsageError(f"--roi {text!r}: expected four integers x,y,w,h") from None
    if w <= 0 or h <= 0:
        raise UsageError(f"--roi {text!r}: width and height must be positive")
    if x < 0 or y < 0 or x + w > width or y + h > height:
        raise UsageError(f"--roi {text!r}: outside the {width}x{height} image")
    return x, y, w, h


def suggest(image_bgr: npt.NDArray[np.uint8], roi: tuple[int, int, int, int]) -> Suggestion:
    """The HSV range of the dominant colour in ``roi`` (see the module docstring)."""
    x, y, w, h = roi
    hsv = cast("npt.NDArray[np.uint8]", cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV))
    patch = hsv[y:y + h, x:x + w].reshape(-1, 3).astype(np.int32)
    coloured = patch[patch[:, 1] >= _MIN_SAT]
    if len(coloured) < _MIN_PIXELS:
        raise VisionInputError(
            f"the ROI {x},{y},{w},{h} holds only {len(coloured)} coloured pixels "
            f"(saturation >= {_MIN_SAT}): draw it around the object")
    histogram = np.bincount(coloured[:, 0], minlength=180).astype(np.float64)
    # Smooth circularly so that a peak split between neighbouring hues is one peak.
    smooth = sum(np.roll(histogram, k) for k in range(-3, 4))
    peak = int(np.argmax(smooth))
    offset = (coloured[:, 0] - peak + 90) % 180 - 90  # hue relative to the peak, -90..89
    members = coloured[np.abs(offset) <= _HUE_CLUSTER]
    if len(members) < _MIN_PIXELS:  # pragma: no cover - the peak's own bin has pixels
        raise VisionInputError(f"the ROI {x},{y},{w},{h} holds no dominant colour")
    rel = offset[np.abs(offset) <= _HUE_CLUSTER]
    lo = int(np.floor(np.percentile(rel, 1))) - _HUE_MARGIN
    hi = int(np.ceil(np.percentile(rel, 99))) + _HUE_MARGIN
    hue_min, hue_max = (peak + lo) % 180, (peak + hi) % 180
    sat_min = max(int(np.percentile(members[:, 1], 1) * 0.8), _MIN_SAT * 4 // 5)
    val_min = max(int(np.percentile(members[:, 2], 1) * 0.7), 20)
    suggestion = _evaluate(hsv, roi, (hue_min, hue_max, sat_min, val_min), members)
    return suggestion


def _evaluate(hsv: npt.NDArray[np.uint8], roi: tuple[int, int, int, int],
              bounds: tuple[int, int, int, int], members: npt.NDArray[np.int32]) -> Suggestion:
    hue_min, hue_max, sat_min, val_min = bounds
    if hue_min <= hue_max:
        mask = cv2.inRange(hsv, (hue_min, sat_min, val_min), (hue_max, 255, 255))
    else:
        mask = cv2.bitwise_or(cv2.inRange(hsv, (hue_min, sat_min, val_min), (179, 255, 255)),
                              cv2.inRange(hsv, (0, sat_min, val_min), (hue_max, 255, 255)))
    hue = members[:, 0]
    in_hue = ((hue >= hue_min) & (hue <= hue_max) if hue_min <= hue_max
              else (hue >= hue_min) | (hue <= hue_max))
    inside = in_hue & (members[:, 1] >= sat_min) & (members[:, 2] >= val_min)
    # What else would be taken for the object: the blobs in range that do not reach into
    # the ROI (those that do are the object itself, also where it extends beyond the ROI).
    x, y, w, h = roi
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    # intp: label values index ``stats`` below (the stubs type the result as any number)
    ours = np.unique(labels[y:y + h, x:x + w]).astype(np.intp)
    others = np.setdiff1d(np.arange(1, count), ours).astype(np.intp)
    areas = stats[others, cv2.CC_STAT_AREA] if others.size else np.zeros(0, np.int32)
    outside = int(areas.sum())
    largest = int(areas.max()) if areas.size else 0
    ours = ours[ours > 0]
    in_roi = int(np.count_nonzero(labels[y:y + h, x:x + w]))
    spill = int(stats[ours, cv2.CC_STAT_AREA].sum()) - in_roi if ours.size else 0
    return Suggestion(hue_min, hue_max, sat_min, 255, val_min, 255, len(members),
                      float(inside.mean()), outside, largest, spill, w * h)
