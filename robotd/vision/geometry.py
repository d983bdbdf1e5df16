"""Where a pixel looks: the pinhole camera on a tilted head, seen from the robot body.

:class:`robotd.hal.camera_model.PinholeCamera` gives the image geometry (the same one the
simulator renders with); this adds the head: the camera's optical centre sits ``height_m``
above the floor on the pan axis, ``forward_m`` ahead of the robot's centre, tilted by
``tilt_deg`` (negative looks down).  Because the camera is tilted, the horizontal bearing of
a pixel depends on its row as well as its column (at 20 deg down, a pixel in a bottom corner
is 6 deg further out than the column alone says), so bearings are computed from the full ray.

Head frame: x forward, y left, z up.  Camera frame (OpenCV): x right, y down, z optical axis.
Pure Python (no numpy): it runs a few times per frame, on blob centroids only.
"""

from __future__ import annotations

import math

from robotd.hal.camera_model import PinholeCamera
from robotd.records import record

# A ray must climb or fall at least this steeply (its z component over its length) for its
# intersection with a horizontal plane to be trusted: near the horizon one pixel spans metres.
_MIN_SLOPE = 0.02


@record(frozen=True)
class HeadGeometry:
    """The camera model plus where the camera is on the robot."""

    camera: PinholeCamera
    height_m: float = 0.25
    tilt_deg: float = -20.0
    forward_m: float = 0.0

    def __post_init__(self) -> None:
        if not 0 < self.height_m <= 2.0:
            raise ValueError(f"camera height must be in (0, 2] m, got {self.height_m}")
        if not -90 <= self.tilt_deg <= 90:
            raise ValueError(f"tilt must be in [-90, 90] deg, got {self.tilt_deg}")

    def ray(self, u_px: float, v_px: float, tilt_deg: float | None = None
            ) -> tuple[float, float, float]:
        """Direction (x forward, y left, z up) in the head frame of the ray through (u, v)."""
        cam = self.camera
        f = cam.focal_px
        x_n = (u_px - cam.cx) / f
        y_n = (v_px - cam.cy) / f
        tau = math.radians(self.tilt_deg if tilt_deg is None else tilt_deg)
        cos_t, sin_t = math.cos(tau), math.sin(tau)
        # optical axis (cos t, 0, sin t), image right (0, -1, 0), image down (sin t, 0, -cos t)
        return cos_t + y_n * sin_t, -x_n, sin_t - y_n * cos_t

    def bearing_deg(self, u_px: float, v_px: float, tilt_deg: float | None = None) -> float:
        """Horizontal bearing of pixel (u, v) from the head's forward axis, positive left."""
        x, y, _ = self.ray(u_px, v_px, tilt_deg)
        return math.degrees(math.atan2(y, x))

    def plane_point_m(self, u_px: float, v_px: float, plane_z_m: float = 0.0,
                      tilt_deg: float | None = None) -> tuple[float, float] | None:
        """Where the ray through (u, v) meets the horizontal plane ``plane_z_m`` above the floor.

        Head frame (x, y) metres; ``None`` when the ray runs away from the plane or too close
        to parallel with it for the distance to be trusted (near the horizon one pixel spans
        metres).
        """
        x, y, z = self.ray(u_px, v_px, tilt_deg)
        rise = plane_z_m - self.height_m
        norm = math.sqrt(x * x + y * y + z * z)
        if abs(z) < _MIN_SLOPE * norm or z * rise <= 0.0:
            return None
        t = rise / z
        return t * x, t * y

    def plane_range_m(self, u_px: float, v_px: float, plane_z_m: float = 0.0,
                      tilt_deg: float | None = None) -> float | None:
        """Horizontal distance from the pan axis to the point of that plane seen at (u, v)."""
        point = self.plane_point_m(u_px, v_px, plane_z_m, tilt_deg)
        if point is None:
            return None
        return math.hypot(*point)

    def ground_range_m(self, u_px: float, v_px: float, tilt_deg: float | None = None
                       ) -> float | None:
        """Horizontal distance from the pan axis to the floor point seen at (u, v)."""
        return self.plane_range_m(u_px, v_px, 0.0, tilt_deg)

    def nearest_floor_m(self, tilt_deg: float | None = None) -> float | None:
        """The distance at which the floor enters the picture (its bottom row, centre column)."""
        cam = self.camera
        return self.ground_range_m(cam.cx, cam.height_px - 0.5, tilt_deg)

    def to_body(self, bearing_deg: float, range_m: float, pan_deg: float
                ) -> tuple[float, float]:
        """(bearing_deg, range_m) from the head (panned by ``pan_deg``) to the robot body."""
        if self.forward_m == 0.0:
            return bearing_deg + pan_deg, range_m
        angle = math.radians(bearing_deg + pan_deg)
        x = self.forward_m + range_m * math.cos(angle)
        y = range_m * math.sin(angle)
        return math.degrees(math.atan2(y, x)), math.hypot(x, y)
