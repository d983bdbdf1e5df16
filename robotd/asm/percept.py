"""The ASM's view of one tick: each object's logical-sensor state, the battery, the arena.

Built once per tick from the daemon's :class:`~robotd.asm.types.Observation`; perception
filters, pattern states and reward states all read this one object, so they agree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from robotd.asm.types import Observation
from robotd.records import record
from robotd.vision.statespace import ObjectState


@record(frozen=True, slots=True)
class Percept:
    """What the robot perceives now (and, on the simulator, whether the task is done)."""

    now_s: float
    objects: Mapping[str, ObjectState]
    battery: float
    charging: bool
    pan_deg: float = 0.0
    box_in_goal: bool | None = None  # the arena's verdict on the simulator, None elsewhere
    bumpers: tuple[bool, bool] = (False, False)  # the front bumper's (left, right) switches

    @classmethod
    def from_observation(cls, obs: Observation) -> Percept:
        """The percept of an observation from the daemon."""
        objects = {label: state for label, state in obs.states.items()
                   if isinstance(state, ObjectState)}
        verdict = obs.extra.get("box_in_goal")
        left, right = obs.extra.get("bumpers", (False, False))
        return cls(obs.now_s, objects, obs.battery, obs.charging, obs.pan_deg,
                   None if verdict is None else bool(verdict), (bool(left), bool(right)))

    @property
    def bumped(self) -> bool:
        """Whether the front bumper is pressed."""
        return self.bumpers[0] or self.bumpers[1]

    def get(self, label: str) -> ObjectState | None:
        """The state of one object, or None if the sensors have no such object."""
        return self.objects.get(label)

    def known(self, *labels: str) -> bool:
        """Whether every object named has a known bearing."""
        for label in labels:
            state = self.objects.get(label)
            if state is None or state.bearing_state is None or state.bearing_deg is None:
                return False
        return True

    def bearing_deg(self, label: str) -> float:
        """The most likely bearing of a known object (NaN when not known)."""
        state = self.objects.get(label)
        if state is None or state.bearing_deg is None:
            return math.nan
        return state.bearing_deg

    def distance_m(self, label: str) -> float:
        """The most likely distance of an object (NaN when not known)."""
        state = self.objects.get(label)
        if state is None or state.distance_m is None:
            return math.nan
        return state.distance_m

    def band(self, label: str) -> int | None:
        """The distance band index of an object (0 is the nearest), None when not known."""
        state = self.objects.get(label)
        return None if state is None else state.distance_band

    def bearing_state(self, label: str) -> int | None:
        """The discrete bearing state of an object, None when not known."""
        state = self.objects.get(label)
        return None if state is None else state.bearing_state


def angle_diff_deg(a_deg: float, b_deg: float) -> float:
    """``a - b`` wrapped to [-180, 180)."""
    return (a_deg - b_deg + 180.0) % 360.0 - 180.0
