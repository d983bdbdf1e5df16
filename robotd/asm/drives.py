"""Internal states (IS): the hormone-like drives of Eq. 1 (paper IV.E).

* ``push``: the box-pushing drive, constant (``[asm] push_drive``) while the box is not in the
  goal, and zero from the moment it is until the next episode: a consummatory drive, so that
  a goal verdict that flickers (the box's belief on the real robot) cannot re-arm the task.
* ``battery``: rises as the battery voltage falls.  It reads the charge fraction the HAL
  derives from the terminal voltage (:meth:`robotd.hal.base.Power.charge_fraction`), linear
  from zero at a full battery to ``battery_drive_gain`` at ``battery_low_fraction`` and below:

      IS_battery = gain * clamp((1 - charge) / (1 - low), 0, 1)

  The terminal voltage sags under load and rises on the charger (the simulator's pack reads
  about 0.05-0.1 lower while driving and 0.14 higher while charging): the drive follows the
  voltage as the paper's does, and the inhibition between the SBMs (Eq. 1) supplies the
  hysteresis that keeps those jumps from flipping the task (docs/asm.md has the numbers).
"""

from __future__ import annotations

from robotd.asm.percept import Percept
from robotd.config import AsmConfig


class Drives:
    """The internal states of the two tasks."""

    names = ("push", "battery")

    def __init__(self, config: AsmConfig) -> None:
        self.push_drive = config.push_drive
        self.gain = config.battery_drive_gain
        self._slope = config.battery_drive_gain / (1.0 - config.battery_low_fraction)
        self._box_done = False
        self._values = {"push": self.push_drive, "battery": 0.0}

    def reset(self) -> None:
        """A new episode: the push drive is hungry again."""
        self._box_done = False

    def battery(self, charge_fraction: float) -> float:
        """The battery drive at a given charge fraction."""
        drive = (1.0 - charge_fraction) * self._slope
        return 0.0 if drive < 0.0 else self.gain if drive > self.gain else drive

    def push(self, box_in_goal: bool) -> float:
        """The push drive, given whether the box is in the goal now."""
        if box_in_goal:
            self._box_done = True
        return 0.0 if self._box_done else self.push_drive

    def values(self, percept: Percept, box_in_goal: bool) -> dict[str, float]:
        """Drive name -> value now (the same dict each call: read it before the next)."""
        values = self._values
        values["push"] = self.push(box_in_goal)
        values["battery"] = self.battery(percept.battery)
        return values
