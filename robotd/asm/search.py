"""The hand-designed ``search`` pattern (as in the paper): sweep the head, then turn.

The wheels stand still while the head sweeps from side to side through its range at
``[asm] search_pan_speed_deg_s``; the logical sensors pick the objects up as they pass
through the field of view.  If a whole sweep finds nothing, the robot turns on the spot by
about a half turn and sweeps again.  The pattern is done (its reward state) when every target
object is known.
"""

from __future__ import annotations

from collections.abc import Hashable

from robotd.asm.pattern import ActionPattern
from robotd.asm.percept import Percept


class SearchPattern(ActionPattern):
    """Look around for ``targets`` until every one of them is known."""

    def __init__(self, name: str, targets: tuple[str, ...], *, pan_min_deg: float,
                 pan_max_deg: float, tilt_deg: float, pan_speed_deg_s: float,
                 turn_primitive: str = "turnL", turn_steps: int = 6) -> None:
        super().__init__(name, self._state, self._reached)
        self.targets = targets
        self.pan_min_deg = pan_min_deg
        self.pan_max_deg = pan_max_deg
        self.tilt_deg = tilt_deg
        self.pan_speed_deg_s = pan_speed_deg_s
        self.turn_primitive = turn_primitive
        self.turn_steps = turn_steps
        self.reset()

    def reset(self) -> None:
        """Start a fresh sweep next time."""
        self._sweep_start_s: float | None = None
        self._turns_left = 0

    def _state(self, percept: Percept) -> Hashable:
        return tuple(percept.known(t) for t in self.targets)

    def _reached(self, percept: Percept) -> bool:
        return percept.known(*self.targets)

    def _sweep_s(self) -> float:
        # Out to one limit, across to the other, back to the centre.
        span = self.pan_max_deg - self.pan_min_deg
        return (span + span / 2 + max(self.pan_max_deg, -self.pan_min_deg)) / self.pan_speed_deg_s

    def choose(self, percept: Percept, state: Hashable, explore: bool) -> str:
        """Stand still while sweeping; turn once a sweep has found nothing."""
        if self._turns_left > 0:
            self._turns_left -= 1
            if self._turns_left == 0:
                self._sweep_start_s = None
            return self.turn_primitive
        if self._sweep_start_s is None:
            self._sweep_start_s = percept.now_s
        if percept.now_s - self._sweep_start_s >= self._sweep_s():
            self._turns_left = self.turn_steps - 1
            return self.turn_primitive
        return "stop"

    def head(self, percept: Percept) -> tuple[float, float] | None:
        """The sweep: left limit, right limit, back to the centre (a triangle wave)."""
        if self._sweep_start_s is None or self._turns_left > 0:
            return 0.0, self.tilt_deg
        travelled = (percept.now_s - self._sweep_start_s) * self.pan_speed_deg_s
        hi, lo = self.pan_max_deg, self.pan_min_deg
        if travelled <= hi:
            pan = travelled
        elif travelled <= hi + (hi - lo):
            pan = hi - (travelled - hi)
        else:
            pan = min(0.0, lo + (travelled - hi - (hi - lo)))
        return pan, self.tilt_deg
