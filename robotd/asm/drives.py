"""Internal states: the hormone-like drives of Eq. 1.

* ``push``: constant while the box is not in the goal; satisfied (zero) once it is, until the
  next episode (a consummatory drive).
* ``battery``: rises as the battery's charge falls: zero when full, ``battery_drive_gain`` at
  ``battery_low_fraction`` of the charge and below, linear in between.
"""

from __future__ import annotations

from robotd.asm.filters import PbigGeometry
from robotd.asm.percept import Percept
from robotd.config import AsmConfig


class Drives:
    """The internal states of the two tasks."""

    names = ("push", "battery")

    def __init__(self, config: AsmConfig) -> None:
        self.config = config
        self._box_done = False

    def reset(self) -> None:
        """A new episode: the push drive is hungry again."""
        self._box_done = False

    def battery(self, charge_fraction: float) -> float:
        """The battery drive at a given charge."""
        low = self.config.battery_low_fraction
        hunger = (1.0 - charge_fraction) / (1.0 - low)
        return self.config.battery_drive_gain * min(max(hunger, 0.0), 1.0)

    def values(self, percept: Percept) -> dict[str, float]:
        """Drive name -> value now."""
        if PbigGeometry.box_in_goal(percept):
            self._box_done = True
        return {"push": 0.0 if self._box_done else self.config.push_drive,
                "battery": self.battery(percept.battery)}
