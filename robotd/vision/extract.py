"""Object extraction: HSV segmentation, clean-up, the largest blob per object, its bearing.

The paper's IV.C.1: "HSV representation is employed to minimize the effects of variation in
light intensity ... the center of gravity is mapped to a relative object angle and the area
... to a relative object distance".  Per frame:

1. one ``cvtColor`` to HSV (into a buffer kept between frames);
2. per object one ``inRange`` into its own mask (two and an OR for a hue range that wraps
   around 180, as red does); on 32-bit x86 (the robot's Debian OpenCV, built without SIMD)
   one lookup pass for all objects instead (:mod:`robotd.vision.hsv_lut`: the same masks);
3. clean-up (``VisionConfig.cleanup``, see docs/vision.md for the measurements behind the
   default): ``"roi"`` labels the raw mask and opens only the region of a ragged candidate
   blob (a compact one is taken as it is); ``"frame"`` opens the whole mask first; ``"none"``
   keeps ``min_area_px`` as the only guard against speckle;
4. ``connectedComponentsWithStats`` on the bounding box of the mask's pixels; the largest
   component of at least ``min_area_px`` (after the opening) is the object; its centre of
   gravity gives the bearing (the full ray through the tilted camera, plus the pan angle),
   the bottom of its base the distance (the floor point under it), or, when the base is out
   of the picture, its top edge or its area does.

Every frame-sized array is allocated once per image size; a call allocates only the small
per-blob results OpenCV returns.  The masks of the last frame stay readable through
:meth:`ObjectExtractor.mask` for the inspect tool.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, cast

import cv2
import numpy as np

from robotd.config import ColourConfig, VisionConfig
from robotd.errors import VisionInputError
from robotd.hal.camera_model import PinholeCamera
from robotd.records import record
from robotd.vision.detection import Detection
from robotd.vision.geometry import HeadGeometry
from robotd.vision.hsv_lut import LOOKUP_IS_FASTER, HsvRangeMasks

if TYPE_CHECKING:  # annotations only: numpy.typing costs ~4 ms at start
    import numpy.typing as npt

# How many of the largest raw components are tried when opening shrinks the first below the
# minimum area (a cloud of speckle that happened to touch): beyond three it is noise anyway.
_CANDIDATES = 3
# A blob filling at least this share of its bounding box is compact (a face, a panel, a
# cube's silhouette: 0.7..1); below, spurs or speckle may bias its centroid and it is opened.
_COMPACT = 0.6
# Blobs cut by the left or right border have their centroid pulled towards the image centre:
# a far less precise bearing (the filter widens its sigma by 1 / sqrt(confidence)).
_BORDER_CONFIDENCE = 0.1


@record(frozen=True)
class _ColourRange:
    """An object's HSV range as inRange bounds (two pairs when the hue wraps), and its shape."""

    label: str
    bounds: tuple[tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]], ...]
    min_area_px: int
    size_m: float
    base_height_m: float
    top_height_m: float
    depth_m: float


#: rows under a blob's base looked at for another object hiding it (a gap of a row or two
#: between the goal's panel and the box in front of it is a rendering or focus artefact)
_UNDER_ROWS = 3


def _colour_range(label: str, colour: ColourConfig) -> _ColourRange:
    def bound(h: int, s: int, v: int) -> npt.NDArray[np.uint8]:
        return np.array([h, s, v], dtype=np.uint8)

    lo_s, hi_s, lo_v, hi_v = colour.sat_min, colour.sat_max, colour.val_min, colour.val_max
    bounds: tuple[tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]], ...]
    if colour.hue_min <= colour.hue_max:
        bounds = ((bound(colour.hue_min, lo_s, lo_v), bound(colour.hue_max, hi_s, hi_v)),)
    else:  # wraps around 180: [hue_min, 179] and [0, hue_max]
        bounds = ((bound(colour.hue_min, lo_s, lo_v), bound(179, hi_s, hi_v)),
                  (bound(0, lo_s, lo_v), bound(colour.hue_max, hi_s, hi_v)))
    return _ColourRange(label, bounds, colour.min_area_px, colour.size_m, colour.base_height_m,
                        colour.top_height_m, colour.depth_m)


@record(frozen=True, slots=True)
class _Blob:
    """The chosen component of one mask, before it becomes a :class:`Detection`."""

    area_px: int
    u_px: float
    v_px: float
    bbox_px: tuple[int, int, int, int]
    fill: float  # area over bounding-box area: low for a scattered cloud
    base_px: int  # the row below the lowest part of the object in the blob's columns
    top_px: int  # the top row of its highest part there


class ObjectExtractor:
    """Finds each configured object's largest blob in a BGR frame (one detection per object).

    ``camera`` is the image geometry (the frames must have its size); ``camera_height_mm``,
    ``tilt_deg`` (the head's tilt when :meth:`detect` is not told another) and
    ``VisionConfig.head_forward_mm`` place the camera on the robot for the bearing and the
    floor-distance model.
    """

    def __init__(self, vision: VisionConfig, camera: PinholeCamera, *,
                 camera_height_mm: float = 250.0, tilt_deg: float = -20.0) -> None:
        self.vision = vision
        self.camera = camera
        if vision.opencv_threads > 0:
            cv2.setNumThreads(vision.opencv_threads)  # process-wide: set once, here
        cv2.ipp.setUseIPP(vision.opencv_ipp)  # process-wide too (a no-op where built without)
        self.head = HeadGeometry(camera, height_m=camera_height_mm / 1000.0, tilt_deg=tilt_deg,
                                 forward_m=vision.head_forward_mm / 1000.0)
        self._ranges = tuple(_colour_range(label, colour)
                             for label, colour in vision.objects.items())
        self._index = {r.label: i for i, r in enumerate(self._ranges)}
        k = vision.open_kernel_px
        self._kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k)) if k > 1 else None
        self._pad = k
        h, w = camera.height_px, camera.width_px
        n = len(self._ranges)
        # Allocated once: the frame is always the camera's size (detect refuses others).
        self._hsv = np.empty((h, w, 3), dtype=np.uint8)
        self._raw = np.empty((n, h, w), dtype=np.uint8)
        self._opened = np.empty((n, h, w), dtype=np.uint8) if vision.cleanup == "frame" else None
        self._wrap = np.empty((h, w), dtype=np.uint8)
        self._lookup = (HsvRangeMasks([r.bounds for r in self._ranges], (h, w))
                        if LOOKUP_IS_FASTER else None)
        self._labels_flat = np.empty(h * w, dtype=np.int32)
        # Scratch for the region of one blob (reshaped views of it, never reallocated).
        self._roi_a = np.empty(h * w, dtype=np.bool_)
        self._roi_b = np.empty(h * w, dtype=np.uint8)
        self._has_frame = False
        self._blobs: dict[str, _Blob | None] = {}

    @property
    def labels(self) -> tuple[str, ...]:
        """The object labels, in the configuration's order."""
        return tuple(r.label for r in self._ranges)

    def check_image(self, image_bgr: object) -> npt.NDArray[np.uint8]:
        """The image as a BGR uint8 array of the camera's size, or a VisionInputError."""
        cam = self.camera
        if not isinstance(image_bgr, np.ndarray):
            raise VisionInputError(f"a frame must be a numpy array, got {type(image_bgr).__name__}")
        if image_bgr.dtype != np.uint8:
            raise VisionInputError(f"a frame must be 8-bit (uint8), got {image_bgr.dtype}")
        if image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
            raise VisionInputError(
                f"a frame must be a colour (BGR) image of shape (height, width, 3), got shape "
                f"{image_bgr.shape}")
        height, width = image_bgr.shape[:2]
        if (width, height) != (cam.width_px, cam.height_px):
            raise VisionInputError(
                f"the image is {width}x{height} but the camera is configured as "
                f"{cam.width_px}x{cam.height_px} ([camera] width_px, height_px)")
        return cast("npt.NDArray[np.uint8]", image_bgr)

    def detect(self, image_bgr: npt.NDArray[np.uint8], pan_deg: float = 0.0, *,
               tilt_deg: float | None = None) -> list[Detection]:
        """The detections in one frame, at most one per object, in the configuration's order.

        ``pan_deg`` (positive left) and ``tilt_deg`` (default: the constructor's) are the head's
        angles when the frame was exposed.
        """
        image = self.check_image(image_bgr)
        cv2.cvtColor(image, cv2.COLOR_BGR2HSV, dst=self._hsv)
        if self._lookup is not None:
            self._lookup.fill(self._hsv, self._raw)
        masks = [self._segment(i, colour) for i, colour in enumerate(self._ranges)]
        self._has_frame = True
        detections: list[Detection] = []
        for i, colour in enumerate(self._ranges):
            blob = self._largest_blob(masks[i], colour.min_area_px)
            self._blobs[colour.label] = blob
            if blob is not None:
                hidden = self._base_hidden(blob, masks, i)
                detections.append(self._detection(colour, blob, pan_deg, tilt_deg, hidden))
        return detections

    @staticmethod
    def _base_hidden(blob: _Blob, masks: list[npt.NDArray[np.uint8]], own: int) -> bool:
        """Whether another object's pixels lie right under the blob: its base is hidden.

        (The box in front of the goal's panel cuts the panel off at the box's top edge, and
        that edge is not the panel's base.)
        """
        x, _, w, _ = blob.bbox_px
        rows = slice(blob.base_px, blob.base_px + _UNDER_ROWS)
        # An object, not speckle: a few stray pixels of another colour (sensor noise) under
        # the base would switch the distance model and swing the distance by 2-4x.
        enough = max(3, (_UNDER_ROWS * w) // 8)
        return any(k != own and cv2.countNonZero(mask[rows, x:x + w]) >= enough
                   for k, mask in enumerate(masks))

    def mask(self, label: str) -> npt.NDArray[np.uint8]:
        """The last frame's mask of ``label`` (255 inside the colour range), as labelled.

        A view of the extractor's buffer: valid until the next :meth:`detect`.
        """
        if not self._has_frame:
            raise RuntimeError("no frame has been processed yet")
        i = self._index[label]
        masks = self._opened if self._opened is not None else self._raw
        return cast("npt.NDArray[np.uint8]", masks[i])

    def blob_bbox(self, label: str) -> tuple[int, int, int, int] | None:
        """The bounding box (x, y, w, h) of the last frame's chosen blob of ``label``."""
        blob = self._blobs.get(label)
        return None if blob is None else blob.bbox_px

    # --- the steps -----------------------------------------------------------------------------

    def _segment(self, i: int, colour: _ColourRange) -> npt.NDArray[np.uint8]:
        raw: npt.NDArray[np.uint8] = self._raw[i]
        if self._lookup is None:  # else the lookup pass has filled every object's mask
            (lo, hi), *rest = colour.bounds
            cv2.inRange(self._hsv, lo, hi, dst=raw)
            for lo2, hi2 in rest:
                cv2.inRange(self._hsv, lo2, hi2, dst=self._wrap)
                cv2.bitwise_or(raw, self._wrap, dst=raw)
        if self._opened is None:
            return raw
        opened: npt.NDArray[np.uint8] = self._opened[i]
        if self._kernel is not None:
            cv2.morphologyEx(raw, cv2.MORPH_OPEN, self._kernel, dst=opened)
        else:
            np.copyto(opened, raw)
        return opened

    def _largest_blob(self, mask: npt.NDArray[np.uint8], min_area_px: int) -> _Blob | None:
        if cv2.countNonZero(mask) < min_area_px:
            return None  # not enough pixels for any blob to pass (and the usual empty mask)
        # Label only the bounding box of the mask's pixels: the same components as the whole
        # frame, at a fraction of the cost when the object is small.
        rx, ry, rw, rh = cv2.boundingRect(mask)
        labels = self._labels_flat[: rw * rh].reshape(rh, rw)
        return self._label_region(mask, labels, min_area_px, rx, ry)

    def _label_region(self, mask: npt.NDArray[np.uint8], labels: npt.NDArray[np.int32],
                      min_area_px: int, rx: int, ry: int) -> _Blob | None:
        rh, rw = labels.shape
        count, _, cc_stats, cc_centroids = cv2.connectedComponentsWithStats(
            mask[ry:ry + rh, rx:rx + rw], labels=labels, connectivity=8, ltype=cv2.CV_32S)
        if count <= 1:
            return None
        # Plain lists: a few components, and numpy's per-call cost exceeds the arithmetic.
        stats: list[list[int]] = cast("npt.NDArray[np.int32]", cc_stats)[1:].tolist()
        centroids: list[list[float]] = cast("npt.NDArray[np.float64]", cc_centroids)[1:].tolist()
        order = sorted(range(count - 1), key=lambda k: -stats[k][4])[:_CANDIDATES]
        opening = self.vision.cleanup == "roi" and self._kernel is not None
        for k in order:
            x, y, w, h, area = stats[k]
            if area < min_area_px:
                return None
            fill = area / float(w * h)
            bbox = (rx + x, ry + y, w, h)
            if opening and fill < _COMPACT:
                # Spurs, attached speckle or a ragged edge: open the blob's own region.
                opened = self._opened_blob(labels, k + 1, stat=stats[k],
                                           min_area_px=min_area_px, rx=rx, ry=ry)
                if opened is None:
                    continue  # a cloud of speckle: the next largest may be the object
                blob = opened
            else:
                u, v = centroids[k]
                blob = _Blob(area, rx + u, ry + v, bbox, fill, ry + y + h, ry + y)
            base, top = _extent(stats, min_area_px, blob.bbox_px, rx, ry)
            return _Blob(blob.area_px, blob.u_px, blob.v_px, blob.bbox_px, blob.fill,
                         max(base, blob.base_px), min(top, blob.top_px))
        return None

    def _opened_blob(self, labels: npt.NDArray[np.int32], label: int, *,
                     stat: list[int], min_area_px: int, rx: int, ry: int) -> _Blob | None:
        """Open the region of one component and measure what is left of it.

        ``labels`` covers the frame region at (rx, ry); the result is in frame coordinates.
        """
        assert self._kernel is not None
        pad = self._pad
        height, width = labels.shape
        x0, y0 = max(int(stat[0]) - pad, 0), max(int(stat[1]) - pad, 0)
        x1 = min(int(stat[0]) + int(stat[2]) + pad, width)
        y1 = min(int(stat[1]) + int(stat[3]) + pad, height)
        h, w = y1 - y0, x1 - x0
        inside = self._roi_a[: h * w].reshape(h, w)
        opened = self._roi_b[: h * w].reshape(h, w)
        np.equal(labels[y0:y1, x0:x1], label, out=inside)
        region = inside.view(np.uint8)  # 0/1: erosion, dilation and moments need no 255
        cv2.morphologyEx(region, cv2.MORPH_OPEN, self._kernel, dst=opened,
                         borderType=cv2.BORDER_REPLICATE)
        moments = cv2.moments(opened, binaryImage=True)
        area = moments["m00"]
        if area < min_area_px:
            return None
        bx, by, bw, bh = cv2.boundingRect(opened)
        x0 += rx
        y0 += ry
        return _Blob(round(area), x0 + moments["m10"] / area, y0 + moments["m01"] / area,
                     (x0 + bx, y0 + by, bw, bh), area / float(bw * bh), y0 + by + bh, y0 + by)

    def _detection(self, colour: _ColourRange, blob: _Blob, pan_deg: float,
                   tilt_deg: float | None, base_hidden: bool) -> Detection:
        head, cam = self.head, self.camera
        x, _, w, _ = blob.bbox_px
        head_bearing = head.bearing_deg(blob.u_px, blob.v_px, tilt_deg)
        distance = self._distance_m(colour, blob, tilt_deg, base_hidden)
        bearing, distance = head.to_body(head_bearing, distance, pan_deg)
        confidence = 1.0 - math.exp(-blob.area_px / (2.0 * colour.min_area_px))
        confidence *= min(1.0, blob.fill / 0.5)
        if x <= 0 or x + w >= cam.width_px:
            confidence *= _BORDER_CONFIDENCE
        return Detection(
            label=colour.label,
            bearing_deg=wrap_deg(bearing),
            distance_m=distance,
            area_px=blob.area_px,
            centroid_px=(blob.u_px, blob.v_px),
            confidence=max(confidence, 1e-3),
            bbox_px=blob.bbox_px,
        )

    def _distance_m(self, colour: _ColourRange, blob: _Blob, tilt_deg: float | None,
                    base_hidden: bool) -> float:
        """Distance from the pan axis to the object's near side (docs/vision.md, "distance").

        In order of trust: the floor (or ``base_height_m``) plane under the object's lowest
        edge; the plane of its top edge (``top_height_m``) when its base is out of the picture
        (touching the robot); its apparent size when both are.
        """
        head = self.head
        u = blob.u_px
        if blob.base_px < self.camera.height_px and not base_hidden:
            distance = head.plane_range_m(u, blob.base_px - 0.5, colour.base_height_m, tilt_deg)
            if distance is not None:
                return distance
        top = blob.top_px
        if colour.top_height_m > 0 and top > 0:
            distance = head.plane_range_m(u, top - 0.5, colour.top_height_m, tilt_deg)
            if distance is not None:
                if head.height_m > colour.top_height_m:
                    # Looking down on the top face: its highest row is the far edge.
                    distance = max(distance - colour.depth_m, 0.0)
                return distance
        return self.camera.focal_px * colour.size_m / math.sqrt(blob.area_px)


def _extent(stats: list[list[int]], min_area_px: int, bbox: tuple[int, int, int, int],
            rx: int, ry: int) -> tuple[int, int]:
    """(row below the lowest, top row of the highest) part over or under ``bbox``.

    An object can fall apart into parts stacked in the image -- the goal's panel on the wall
    and its patch on the floor -- and its distance is that of the lowest one.  Parts smaller
    than the minimum area are speckle and do not count.
    """
    x, y, w, h = bbox
    base, top = y + h, y
    for px, py, pw, ph, area in stats:
        if area >= min_area_px and rx + px < x + w and rx + px + pw > x:
            base = max(base, ry + py + ph)
            top = min(top, ry + py)
    return base, top


def wrap_deg(angle_deg: float) -> float:
    """An angle in degrees wrapped to [-180, 180)."""
    return (angle_deg + 180.0) % 360.0 - 180.0
