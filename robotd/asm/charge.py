"""The action patterns of the battery-charging task (paper IV.E), hand-coded.

The plan experiment assumes its action patterns learned, so these are fixed rules over the
charger's discrete state ``(charger bearing state, charger band)``:

=====================  ========================================================
pattern                reward state
=====================  ========================================================
``search-charger``     the charger is known (the head sweeps, then the robot turns)
``approach-charger``   the charger at touching distance, or charging
``dock``               charging (it creeps onto the dock, straight at the charger)
=====================  ========================================================

Docking ends the charging task's sequence: the plan then rests on the dock (no pattern runs,
so nothing gives up after ``pattern_step_limit`` primitives) until the battery reads
``charged_fraction`` (:mod:`robotd.asm.plans`).  The simulator charges a robot whose centre
is on the dock plate facing the panel within 35 deg; ``dock`` steers finely, so it arrives
nearly square.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import TYPE_CHECKING, Any, cast

from robotd.asm.pattern import ActionPattern, HandPattern
from robotd.asm.percept import Percept
from robotd.asm.search import SearchPattern
from robotd.config import AsmConfig

if TYPE_CHECKING:
    from robotd.asm.pbig import SteeringRules

UNKNOWN_INDEX = -1


def charger_state(p: Percept) -> tuple[int, int]:
    """``(charger bearing state, charger band)``, -1 for what is not known."""
    bearing = p.bearing_state("charger")
    band = p.band("charger")
    return (UNKNOWN_INDEX if bearing is None else bearing,
            UNKNOWN_INDEX if band is None else band)


class ChargeRules:
    """Head for the charger, then creep onto its dock."""

    def __init__(self, steering: SteeringRules) -> None:
        self.steering = steering

    def approach(self, p: Percept, state: Hashable) -> str:
        """Head for the charger."""
        bearing = cast(tuple[int, ...], state)[0]
        if bearing == UNKNOWN_INDEX:
            return "turnL"
        return self.steering.steer(self.steering.angle(bearing))

    def dock(self, p: Percept, state: Hashable) -> str:
        """Creep onto the dock, straight at the charger; keep still while charging."""
        if p.charging:
            return "stop"
        bearing = cast(tuple[int, ...], state)[0]
        if bearing == UNKNOWN_INDEX:
            return "moveF"
        return self.steering.steer(self.steering.angle(bearing), fine=True)


def charge_patterns(config: AsmConfig, steering: SteeringRules,
                    search_kw: dict[str, Any]) -> dict[str, ActionPattern]:
    """The charging task's patterns by name."""
    rules = ChargeRules(steering)
    return {
        "search-charger": SearchPattern("search-charger", ("charger",), **search_kw),
        "approach-charger": HandPattern(
            "approach-charger", charger_state,
            lambda p: p.charging or (p.known("charger") and p.band("charger") == 0),
            rules.approach),
        "dock": HandPattern("dock", charger_state, lambda p: p.charging, rules.dock),
    }
