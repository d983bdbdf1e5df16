"""What the object extractor reports about one object in one frame (no OpenCV, no numpy)."""

from __future__ import annotations

from typing import Any

from robotd.records import record


@record(frozen=True, slots=True)
class Detection:
    """One object found in one frame.

    ``bearing_deg`` is relative to the robot body (the bearing in the camera plus the pan
    angle, corrected for the pan axis standing ahead of the robot's centre), positive to the
    left; ``distance_m`` is the horizontal distance from the robot's centre to the object's
    near side (its base under the centroid; see docs/vision.md for the model);
    ``centroid_px`` is the blob's centre of gravity (u, v) in index coordinates and
    ``bbox_px`` its bounding box (x, y, width, height).  ``confidence`` in (0, 1] is low for
    small blobs and for blobs cut by the image border (their centroid is biased inwards).
    """

    label: str
    bearing_deg: float
    distance_m: float
    area_px: int
    centroid_px: tuple[float, float]
    confidence: float
    bbox_px: tuple[int, int, int, int] = (0, 0, 0, 0)

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON/msgpack-friendly fields (rounded to what the measurement resolves)."""
        return {
            "label": self.label,
            "bearing_deg": round(self.bearing_deg, 3),
            "distance_m": round(self.distance_m, 4),
            "area_px": self.area_px,
            "centroid_px": [round(self.centroid_px[0], 2), round(self.centroid_px[1], 2)],
            "confidence": round(self.confidence, 3),
            "bbox_px": list(self.bbox_px),
        }
