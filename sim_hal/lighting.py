"""The lab's lighting: drawn once per episode, drifting slowly within it.

Three effects that a colour-segmentation pipeline must survive, as under a real lab's lamps and
windows: an overall brightness that differs between episodes and breathes slowly within one (a
cloud, a flickering tube), a colour cast (warm or cold light) that drifts too, and the
direction of the main light, which shades each face of the box and the walls differently.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from robotd.records import record

if TYPE_CHECKING:
    import numpy as np


@record(frozen=True)
class Lighting:
    """One episode's light (the defaults are the neutral light of ``lighting=0``)."""

    brightness: float = 1.0  # overall gain
    breathing: float = 0.0  # relative amplitude of the slow brightness change
    breathing_period_s: float = 40.0
    breathing_phase_rad: float = 0.0
    warmth: float = 0.0  # colour cast: + reddens, - blues (relative gain change)
    warmth_drift: float = 0.0
    warmth_period_s: float = 70.0
    warmth_phase_rad: float = 0.0
    light_azimuth_rad: float = math.radians(225.0)  # where the main light comes from
    light_elevation_rad: float = math.radians(50.0)
    ambient: float = 0.55  # share of the light that falls on every face alike

    def gains_bgr(self, time_s: float) -> tuple[float, float, float]:
        """The per-channel gains (blue, green, red) at ``time_s``."""
        level = self.brightness * (1.0 + self.breathing * math.sin(
            2.0 * math.pi * time_s / self.breathing_period_s + self.breathing_phase_rad))
        warmth = self.warmth + self.warmth_drift * math.sin(
            2.0 * math.pi * time_s / self.warmth_period_s + self.warmth_phase_rad)
        return level * (1.0 - warmth), level, level * (1.0 + warmth)

    def shade(self, normal_x: float, normal_y: float, normal_z: float) -> float:
        """Lambertian shading of a face with this outward unit normal (1 = fully lit)."""
        ce = math.cos(self.light_elevation_rad)
        lx = ce * math.cos(self.light_azimuth_rad)
        ly = ce * math.sin(self.light_azimuth_rad)
        lz = math.sin(self.light_elevation_rad)
        lambert = max(normal_x * lx + normal_y * ly + normal_z * lz, 0.0)
        top = self.ambient + (1.0 - self.ambient) * lz  # the floor's level: our reference
        return (self.ambient + (1.0 - self.ambient) * lambert) / top


def draw_lighting(rng: np.random.Generator, amount: float) -> Lighting:
    """An episode's light; ``amount`` 0 is the neutral light, 1 the default variation."""
    values = rng.random(8)
    if amount <= 0.0:
        return Lighting()
    return Lighting(
        brightness=1.0 + amount * 0.18 * (2.0 * float(values[0]) - 1.0),
        breathing=amount * 0.06 * float(values[1]),
        breathing_period_s=20.0 + 60.0 * float(values[2]),
        breathing_phase_rad=2.0 * math.pi * float(values[3]),
        warmth=amount * 0.07 * (2.0 * float(values[4]) - 1.0),
        warmth_drift=amount * 0.03,
        warmth_phase_rad=2.0 * math.pi * float(values[5]),
        light_azimuth_rad=2.0 * math.pi * float(values[6]),
        light_elevation_rad=math.radians(35.0 + 40.0 * float(values[7])),
    )
