"""The action patterns of the push-box-into-goal task (charging's are in asm.charge).

Four patterns for PBIG (paper IV.D): ``search`` (hand-designed, :mod:`robotd.asm.search`),
and ``move-to-the-position``, ``turn`` and ``push``, learned (or hand-coded, for comparison).

The learned patterns read discrete states built from the logical sensors: gamma, the box's
bearing state (11, as the paper's Fig. 7), phi, the sector of the goal's bearing relative to
the box's (delta - gamma, 11 sectors of ``[asm] phi_edges_deg``, finer near 0: the robot is
behind the box when phi is 0), and distance bands (0 touching, 1 near, 2 far); -1 stands for
"not known".  Each pattern reads what its job needs:

=========================  =====================================
pattern                    sensory state
=========================  =====================================
``move-to-the-position``   ``(gamma, phi, box band)``, 7 coarser sectors each
``turn``                   ``(gamma,)``
``push``                   ``(gamma, phi, goal band)``
=========================  =====================================

Their self-generated reward states:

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
from robotd.asm.pattern import ActionPattern, HandPattern, LearnedPattern, Mirror
from robotd.asm.percept import Percept, angle_diff_deg
from robotd.asm.search import SearchPattern
from robotd.config import LEARNED_PATTERNS, AsmConfig
from robotd.learn.base import TabularLearner
from robotd.vision.statespace import BearingStates

UNKNOWN_INDEX = -1

LEARNED_PBIG = LEARNED_PATTERNS  # the config checks repertoires against these names
PBIG_PATTERNS = ("search", *LEARNED_PBIG)
CHARGE_PATTERNS = ("search-charger", "approach-charger", "dock")


def _index(value: int | None) -> int:
    return UNKNOWN_INDEX if value is None else value


class PbigStates:
    """The sensory states of the learned PBIG patterns (see the module doc)."""

    def __init__(self, bearings: BearingStates, phi: BearingStates,
                 move_bearings: BearingStates | None = None,
                 move_phi: BearingStates | None = None) -> None:
        self.bearings = bearings
        self.phi = phi
        self.move_bearings = move_bearings or bearings
        self.move_phi = move_phi or phi

    def phi_index(self, p: Percept, sectors: BearingStates | None = None) -> int:
        """The sector of the goal's bearing relative to the box's, -1 if either is unknown."""
        if not p.known("box", "goal"):
            return UNKNOWN_INDEX
        sectors = sectors or self.phi
        return sectors.index(angle_diff_deg(p.bearing_deg("goal"), p.bearing_deg("box")))

    def move_to(self, p: Percept) -> tuple[int, int, int]:
        """``(gamma, phi, box band)`` in move-to-the-position's coarser sectors."""
        gamma = (UNKNOWN_INDEX if not p.known("box")
                 else self.move_bearings.index(p.bearing_deg("box")))
        return (gamma, self.phi_index(p, self.move_phi), _index(p.band("box")))

    def turn(self, p: Percept) -> tuple[int]:
        """``(gamma,)``: turning on the spot changes nothing else."""
        return (_index(p.bearing_state("box")),)

    def push(self, p: Percept) -> tuple[int, int, int]:
        """``(gamma, phi, goal band)``: the goal's band is the push's progress."""
        return (_index(p.bearing_state("box")), self.phi_index(p), _index(p.band("goal")))

    def mirror_move_to(self, state: Hashable) -> tuple[int, int, int]:
        """The mirror image of a :meth:`move_to` state (the band stays)."""
        gamma, phi, band = cast(tuple[int, int, int], state)
        return (self.move_bearings.mirror(gamma), self.move_phi.mirror(phi), band)

    def mirror_turn(self, state: Hashable) -> tuple[int]:
        """The mirror image of a :meth:`turn` state."""
        return (self.bearings.mirror(cast(tuple[int], state)[0]),)

    def mirror_push(self, state: Hashable) -> tuple[int, int, int]:
        """The mirror image of a :meth:`push` state (the band stays)."""
        gamma, phi, band = cast(tuple[int, int, int], state)
        return (self.bearings.mirror(gamma), self.phi.mirror(phi), band)


class SteeringRules:
    """Case-by-case rules from discrete states to primitive actions.

    Each state stands for its sector's middle (the outer sectors for 120 deg); the rules
    read only the discrete state, as a learned table would.
    """

    def __init__(self, bearings: BearingStates, phi: BearingStates | None = None,
                 move_bearings: BearingStates | None = None,
                 move_phi: BearingStates | None = None) -> None:
        self.bearings = bearings
        self.phi = phi or bearings
        self._middle = [_representative(bearings, i) for i in range(bearings.size)]
        self._phi_middle = [_representative(self.phi, i) for i in range(self.phi.size)]
        mb, mp = move_bearings or bearings, move_phi or self.phi
        self._move_middle = [_representative(mb, i) for i in range(mb.size)]
        self._move_phi_middle = [_representative(mp, i) for i in range(mp.size)]

    def angle(self, index: int) -> float:
        """The representative bearing of a state, degrees."""
        return self._middle[index]

    def phi_angle(self, index: int) -> float:
        """The representative goal-minus-box angle of a phi state, degrees."""
        return self._phi_middle[index]

    @staticmethod
    def steer(aim_deg: float, *, fine: bool = False, turns: bool = True) -> str:
        """The primitive that heads toward a bearing (``turns``: may turn on the spot)."""
        straight = 4.0 if fine else 6.0
        left = aim_deg > 0
        size = abs(aim_deg)
        if size <= straight:
            return "moveF"
        if size <= 20.0:
            return "moveFFL" if left else "moveFFR"
        if size <= 70.0 or not turns:
            return "moveFL" if left else "moveFR"
        return "turnL" if left else "turnR"

    def move_to_position(self, p: Percept, state: Hashable) -> str:
        """Head off the box's bearing, away from the goal's, onto the line behind the box."""
        gamma, phi, band = cast(tuple[int, int, int], state)
        if UNKNOWN_INDEX in (gamma, phi):
            return "turnL"
        gain = 2.0 if band >= 2 else 3.0  # 0 touching, 1 near, 2 and beyond: far
        offset = max(-90.0, min(90.0, gain * self._move_phi_middle[phi]))
        return self.steer(self._move_middle[gamma] - offset)

    def turn(self, p: Percept, state: Hashable) -> str:
        """Turn on the spot toward the box."""
        gamma = cast(tuple[int, ...], state)[0]
        if gamma == UNKNOWN_INDEX:
            return "turnL"
        angle = self.angle(gamma)
        fast = abs(angle) > 40.0
        if angle > 0:
            return "turnLL" if fast else "turnL"
        return "turnRR" if fast else "turnR"

    def push(self, p: Percept, state: Hashable) -> str:
        """Drive into the box, steering to keep it on the line to the goal."""
        gamma, phi, _band = cast(tuple[int, int, int], state)
        if gamma == UNKNOWN_INDEX:
            return "moveF"
        offset = 0.0 if phi == UNKNOWN_INDEX else 0.7 * self.phi_angle(phi)
        return self.steer(self.angle(gamma) - offset, fine=True)


def _representative(states: BearingStates, index: int) -> float:
    low, high = states.bounds_deg(index)
    if index == states.centre_index:
        return 0.0
    if high >= 180.0:
        return 120.0
    if low <= -180.0:
        return -120.0
    return (low + high) / 2.0


def build_patterns(config: AsmConfig, bearings: BearingStates, *, pan_min_deg: float,
                   pan_max_deg: float, tilt_deg: float,
                   learners: dict[str, TabularLearner] | None,
                   repertoires: dict[str, tuple[int, ...]] | None = None,
                   geo: PbigGeometry | None = None,
                   keep_memory_of_failures: bool = True,
                   mirrored: tuple[str, ...] = (),
                   mirrored_primitive: dict[int, int] | None = None
                   ) -> dict[str, ActionPattern]:
    """Every action pattern by name; ``learners`` None means hand-coded PBIG patterns.

    ``repertoires`` gives each learned pattern's primitive indices (default: all of them).
    The learned patterns named in ``mirrored`` also learn each step as its mirror image,
    with ``mirrored_primitive`` (primitive index -> its mirror image's).
    """
    geo = geo or PbigGeometry(config)
    phi = BearingStates(tuple(float(e) for e in config.phi_edges_deg))
    move_bearings = BearingStates(tuple(float(e) for e in config.move_to_bearing_edges_deg))
    move_phi = BearingStates(tuple(float(e) for e in config.move_to_phi_edges_deg))
    states = PbigStates(bearings, phi, move_bearings, move_phi)
    rules = SteeringRules(bearings, phi, move_bearings, move_phi)
    search_kw: dict[str, Any] = {"pan_min_deg": pan_min_deg, "pan_max_deg": pan_max_deg,
                                 "tilt_deg": tilt_deg,
                                 "pan_speed_deg_s": config.search_pan_speed_deg_s}
    reward = {
        "move-to-the-position": geo.aligned,
        "turn": geo.facing,
        "push": geo.box_in_goal,
    }
    state_fn = {
        "move-to-the-position": states.move_to,
        "turn": states.turn,
        "push": states.push,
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
    mirror_state = {
        "move-to-the-position": states.mirror_move_to,
        "turn": states.mirror_turn,
        "push": states.mirror_push,
    }
    failure = {"move-to-the-position": _runs_into_box}
    for name in LEARNED_PBIG:
        if learners is None:
            patterns[name] = HandPattern(name, state_fn[name], reward[name], hand_rule[name])
        else:
            actions = None if repertoires is None else repertoires.get(name)
            mirror = None
            if name in mirrored:
                if mirrored_primitive is None:
                    raise ValueError(f"pattern {name!r} is mirrored, but no mirror image of "
                                     f"the primitives was given")
                mirror = Mirror(mirror_state[name], mirrored_primitive)
            patterns[name] = LearnedPattern(
                name, state_fn[name], reward[name], learners[name], actions,
                keep_memory_of_failures=keep_memory_of_failures, mirror=mirror)
            # Only a learner needs to be told: a hand-coded rule knows what it is doing.
            patterns[name].failure_fn = failure.get(name)
    return patterns


def _runs_into_box(p: Percept) -> bool:
    """Touching the box, in front: walking round it must not push it (move-to's failure)."""
    return p.band("box") == 0 and abs(p.bearing_deg("box")) <= 45.0
