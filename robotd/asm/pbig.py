"""The action patterns of the push-box-into-goal task (charging's are in asm.charge).

Four patterns for PBIG (paper IV.D): ``search`` (hand-designed, :mod:`robotd.asm.search`),
and ``move-to-the-position``, ``turn`` and ``push``, learned (or hand-coded, for comparison).

The learned patterns read the sensory state ``(gamma, delta, box band)``: the box's and the
goal's bearing states (11 each, as the paper's Fig. 7; -1 when not known) and the box's
distance band (0 touching, 1 near, 2 far; -1 not known).  Their self-generated reward states:

=========================  =========================================================
pattern                    reward state
=========================  =========================================================
``move-to-the-position``   in position: the box on the line of sight to the goal,
                           nearer than it and within reach (PF ``in_position``)
``turn``                   facing: in position with the box straight ahead (``facing``)
``push``                   the box is in the goal (``box_in_goal``)
``search``                 the box and the goal are both known
=========================  =========================================================

The hand-coded rules map the same discrete states to actions, case by case, through each
state's representative bearing (the middle of its sector).
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any, cast

from robotd.asm.charge import charge_patterns
from robotd.asm.filters import PbigGeometry
from robotd.asm.pattern import ActionPattern, HandPattern, LearnedPattern
from robotd.asm.percept import Percept
from robotd.asm.search import SearchPattern
from robotd.config import AsmConfig
from robotd.learn.base import TabularLearner
from robotd.vision.statespace import BearingStates

UNKNOWN_INDEX = -1

LEARNED_PBIG = ("move-to-the-position", "turn", "push")
PBIG_PATTERNS = ("search", *LEARNED_PBIG)
CHARGE_PATTERNS = ("search-charger", "approach-charger", "dock")


def pbig_state(p: Percept) -> tuple[int, int, int]:
    """``(gamma, delta, box band)``, -1 for what is not known."""
    gamma = p.bearing_state("box")
    delta = p.bearing_state("goal")
    band = p.band("box")
    return (UNKNOWN_INDEX if gamma is None else gamma,
            UNKNOWN_INDEX if delta is None else delta,
            UNKNOWN_INDEX if band is None else band)


class SteeringRules:
    """Case-by-case rules from discrete bearing states to primitive actions."""

    def __init__(self, bearings: BearingStates) -> None:
        self.bearings = bearings
        self._middle = [self._representative(i) for i in range(bearings.size)]

    def _representative(self, index: int) -> float:
        low, high = self.bearings.bounds_deg(index)
        if index == self.bearings.centre_index:
            return 0.0
        if high >= 180.0:
            return 120.0
        if low <= -180.0:
            return -120.0
        return (low + high) / 2.0

    def angle(self, index: int) -> float:
        """The representative bearing of a state, degrees."""
        return self._middle[index]

    @staticmethod
    def steer(aim_deg: float, *, fine: bool = False) -> str:
        """The primitive that heads toward a bearing."""
        straight = 4.0 if fine else 6.0
        left = aim_deg > 0
        size = abs(aim_deg)
        if size <= straight:
            return "moveF"
        if size <= 20.0:
            return "moveFFL" if left else "moveFFR"
        if size <= 45.0:
            return "moveFL" if left else "moveFR"
        return "turnL" if left else "turnR"

    # The rules read only the discrete state, as a learned table would.

    def move_to_position(self, p: Percept, state: Hashable) -> str:
        """Head for the line behind the box: off the box's bearing, away from the goal's."""
        gamma, delta, band = cast(tuple[int, int, int], state)
        if UNKNOWN_INDEX in (gamma, delta):
            return "turnL"
        box, goal = self.angle(gamma), self.angle(delta)
        gain = 2.0 if band == 2 else 3.0
        offset = max(-90.0, min(90.0, gain * (goal - box)))
        return self.steer(box - offset)

    def turn(self, p: Percept, state: Hashable) -> str:
        """Turn on the spot toward the box."""
        gamma = cast(tuple[int, ...], state)[0]
        if gamma == UNKNOWN_INDEX:
            return "turnL"
        return "turnL" if self.angle(gamma) > 0 else "turnR"

    def push(self, p: Percept, state: Hashable) -> str:
        """Drive into the box, steering to keep it on the line to the goal."""
        gamma, delta, _band = cast(tuple[int, int, int], state)
        if gamma == UNKNOWN_INDEX:
            return "moveF"
        box = self.angle(gamma)
        goal = box if delta == UNKNOWN_INDEX else self.angle(delta)
        return self.steer(box - 0.7 * (goal - box), fine=True)


def build_patterns(config: AsmConfig, bearings: BearingStates, *, pan_min_deg: float,
                   pan_max_deg: float, tilt_deg: float,
                   learners: dict[str, TabularLearner] | None,
                   repertoires: dict[str, tuple[int, ...]] | None = None,
                   geo: PbigGeometry | None = None) -> dict[str, ActionPattern]:
    """Every action pattern by name; ``learners`` None means hand-coded PBIG patterns.

    ``repertoires`` gives each learned pattern's primitive indices (default: all of them).
    """
    geo = geo or PbigGeometry(config)
    rules = SteeringRules(bearings)
    search_kw: dict[str, Any] = {"pan_min_deg": pan_min_deg, "pan_max_deg": pan_max_deg,
                                 "tilt_deg": tilt_deg,
                                 "pan_speed_deg_s": config.search_pan_speed_deg_s}
    reward = {
        "move-to-the-position": geo.aligned,
        "turn": geo.facing,
        "push": geo.box_in_goal,
    }
    hand_rule = {
        "move-to-the-position": rules.move_to_position,
        "turn": rules.turn,
        "push": rules.push,
    }
    patterns: dict[str, ActionPattern] = {
        "search": SearchPattern("search", ("box", "goal"), **search_kw),
        **charge_patterns(config, rules, search_kw),
    }
    for name in LEARNED_PBIG:
        if learners is None:
            patterns[name] = HandPattern(name, pbig_state, reward[name], hand_rule[name])
        else:
            actions = None if repertoires is None else repertoires.get(name)
            patterns[name] = LearnedPattern(name, pbig_state, reward[name], learners[name],
                                            actions)
    return patterns
