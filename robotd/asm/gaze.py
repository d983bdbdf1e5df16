"""Where the head looks while an action pattern that does not sweep runs.

With a 60 deg field of view the robot cannot see the box and the goal together most of the
time, so the head alternates between the objects the task needs, dwelling ``gaze_dwell_s`` on
each, and points at each one's most likely bearing (clamped to the head's range).  Objects
that are in view together are both refreshed, wherever the head points.
"""

from __future__ import annotations

import math

from robotd.asm.percept import Percept


class GazeController:
    """Alternate the head between objects of interest."""

    def __init__(self, *, pan_min_deg: float, pan_max_deg: float, tilt_deg: float,
                 dwell_s: float) -> None:
        self.pan_min_deg = pan_min_deg
        self.pan_max_deg = pan_max_deg
        self.tilt_deg = tilt_deg
        self.dwell_s = dwell_s
        self._index = 0
        self._since_s: float | None = None

    def reset(self) -> None:
        """Start over with the first object."""
        self._index = 0
        self._since_s = None

    def head(self, percept: Percept, objects: tuple[str, ...]) -> tuple[float, float]:
        """The (pan_deg, tilt_deg) to command now."""
        if not objects:
            return 0.0, self.tilt_deg
        if self._since_s is None:
            self._since_s = percept.now_s
        elif percept.now_s - self._since_s >= self.dwell_s:
            self._index += 1
            self._since_s = percept.now_s
        label = objects[self._index % len(objects)]
        bearing = percept.bearing_deg(label)
        if math.isnan(bearing):
            return 0.0, self.tilt_deg
        return min(max(bearing, self.pan_min_deg), self.pan_max_deg), self.tilt_deg
