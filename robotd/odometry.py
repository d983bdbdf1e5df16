"""Dead reckoning: cumulative wheel distances -> the robot's motion since the last reading.

The filters of the logical sensors need the motion in the robot's own frame (how far forward
and left it went, and how much it turned) between two ticks; the drive reports cumulative
wheel distances (see :class:`robotd.hal.Odometry`), so one :class:`OdometryIntegrator` per
daemon turns consecutive readings into :class:`Motion` steps and keeps a pose estimate.
"""

from __future__ import annotations

import math

from robotd.hal.base import Odometry
from robotd.records import record


@record(frozen=True, slots=True)
class Motion:
    """A motion step in the robot frame at its start: mm forward, mm left, degrees CCW."""

    forward_mm: float
    left_mm: float
    turn_deg: float

    @property
    def is_still(self) -> bool:
        """Whether the robot did not move (within a hundredth of a mm or degree)."""
        return abs(self.forward_mm) < 1e-2 and abs(self.left_mm) < 1e-2 and (
            abs(self.turn_deg) < 1e-2)


STILL = Motion(0.0, 0.0, 0.0)


class OdometryIntegrator:
    """Differences cumulative odometry into motion steps (arc model) and integrates a pose."""

    def __init__(self, wheel_base_mm: float) -> None:
        if wheel_base_mm <= 0:
            raise ValueError(f"wheel_base_mm must be positive, got {wheel_base_mm}")
        self.wheel_base_mm = wheel_base_mm
        self._last: Odometry | None = None
        self.x_mm = 0.0
        self.y_mm = 0.0
        self.heading_deg = 0.0

    def reset(self) -> None:
        """Forget the last reading and the pose (e.g. after the robot was picked up)."""
        self._last = None
        self.x_mm = self.y_mm = self.heading_deg = 0.0

    def step(self, reading: Odometry) -> Motion:
        """The motion since the previous reading (none for the first one)."""
        last, self._last = self._last, reading
        if last is None:
            return STILL
        d_left = reading.left_mm - last.left_mm
        d_right = reading.right_mm - last.right_mm
        if not (math.isfinite(d_left) and math.isfinite(d_right)):
            return STILL
        d_centre = (d_left + d_right) / 2.0
        d_theta = (d_right - d_left) / self.wheel_base_mm
        # The chord of the arc points half-way through the turn.
        forward = d_centre * math.cos(d_theta / 2.0)
        left = d_centre * math.sin(d_theta / 2.0)
        heading = math.radians(self.heading_deg)
        self.x_mm += forward * math.cos(heading) - left * math.sin(heading)
        self.y_mm += forward * math.sin(heading) + left * math.cos(heading)
        self.heading_deg = (self.heading_deg + math.degrees(d_theta) + 180.0) % 360.0 - 180.0
        return Motion(forward, left, math.degrees(d_theta))
