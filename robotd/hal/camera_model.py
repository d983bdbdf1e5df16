"""The pinhole camera model shared by the vision pipeline and the simulated camera.

Conventions (OpenCV's): the camera frame has x to the right, y down and z along the optical
axis; pixel coordinates are *index* coordinates, so the centre of the top-left pixel is (0, 0)
and the principal point of a W x H image is ((W - 1) / 2, (H - 1) / 2), which is where
``cv2.moments`` centroids and ``cv2.fillPoly`` vertices live too.

Angles follow the robot's convention: a bearing is positive to the left (counter-clockwise
seen from above), so an object right of the image centre has a negative bearing.
"""

from __future__ import annotations

import math

from robotd.records import record


@record(frozen=True)
class PinholeCamera:
    """An ideal pinhole camera with square pixels, given by its size and horizontal FOV."""

    width_px: int = 320
    height_px: int = 240
    hfov_deg: float = 60.0

    def __post_init__(self) -> None:
        if self.width_px <= 0 or self.height_px <= 0:
            raise ValueError(f"image size must be positive, got {self.width_px}x{self.height_px}")
        if not 1.0 <= self.hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must be in [1, 180), got {self.hfov_deg}")

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (the same along x and y)."""
        return (self.width_px / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def cx(self) -> float:
        """Principal point, x (index coordinates)."""
        return (self.width_px - 1) / 2.0

    @property
    def cy(self) -> float:
        """Principal point, y (index coordinates)."""
        return (self.height_px - 1) / 2.0

    @property
    def vfov_deg(self) -> float:
        """The vertical field of view implied by the aspect ratio."""
        return math.degrees(2.0 * math.atan((self.height_px / 2.0) / self.focal_px))

    def bearing_deg(self, u_px: float) -> float:
        """Bearing of image column ``u_px`` from the optical axis, positive to the left."""
        return math.degrees(math.atan2(self.cx - u_px, self.focal_px))

    def elevation_deg(self, v_px: float) -> float:
        """Elevation of image row ``v_px`` above the optical axis, positive up."""
        return math.degrees(math.atan2(self.cy - v_px, self.focal_px))

    def column_for_bearing(self, bearing_deg: float) -> float:
        """Image column at which a bearing (within the field of view) appears."""
        return self.cx - self.focal_px * math.tan(math.radians(bearing_deg))

    def project(self, x: float, y: float, z: float) -> tuple[float, float] | None:
        """Pixel (u, v) of a point in the camera frame, or ``None`` if it is behind the camera."""
        if z <= 1e-9:
            return None
        f = self.focal_px
        return self.cx + f * x / z, self.cy + f * y / z

    def in_view(self, bearing_deg: float, margin_deg: float = 0.0) -> bool:
        """Whether a bearing relative to the optical axis lies inside the horizontal FOV."""
        return abs(bearing_deg) <= self.hfov_deg / 2.0 - margin_deg
