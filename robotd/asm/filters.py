"""Perception filters (PF): named stimuli, valued 0..1, that release action patterns.

A perception filter reads the :class:`~robotd.asm.percept.Percept` and says how strongly its
stimulus is present; it *releases* (its DBMs may fire) when its value reaches its threshold.
The filters of one task are designed to be mutually exclusive situations, so the one released
filter of a task names the situation (the plan learner's state, paper III.B step 4).

The PBIG task (paper Fig. 6, 9) and the charging task (Fig. 12):

==================  ============================================================  ==========
filter              released when                                                 task
==================  ============================================================  ==========
``objects_lost``    the box or the goal is not known                              box
``box_seen``        both known, the robot not yet on the goal-box line            box
``in_position``     on the line (box between robot and goal), not yet facing it   box
``facing``          in position and the box straight ahead: ready to push         box
``box_in_goal``     the box is in the goal (the task's consummation)              box
``charger_lost``    the charger is not known (and not charging)                   charge
``charger_seen``    known, not yet touching, not charging                         charge
``charger_near``    touching distance, not charging                               charge
``docked``          charging: the end of the learned sequence (the task's goal)   charge
``charged``         the charge reads ``charged_fraction`` or more: the SBM lets   charge
                    go (on the dock the reading includes the charging current)
==================  ============================================================  ==========

The charging filters are exhaustive and, but for ``charged``, mutually exclusive.  Once
docked, the robot rests (no pattern runs) until ``charged``: resting is the consummatory act,
which needs no learning, and a plan learner rewarded only at a full battery would have to
keep still by chance through minutes of charging.

The geometry (tolerances, distances) is ``[asm]`` in the config.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from robotd.asm.percept import Percept, angle_diff_deg
from robotd.config import AsmConfig
from robotd.records import record

FilterFn = Callable[[Percept], float]


@record(frozen=True)
class PerceptionFilter:
    """A named stimulus and the value at which it releases."""

    name: str
    fn: FilterFn
    threshold: float = 0.5

    def value(self, percept: Percept) -> float:
        """The stimulus strength, 0..1."""
        return self.fn(percept)


class PbigGeometry:
    """The geometric predicates of the PBIG task, shared by filters and reward states.

    *Aligned* and *facing* are Schmitt triggers: once true they stay true until the error
    exceeds ``hysteresis`` times the tolerance (for *facing* with the box touching, the
    alignment's: a pushed box slips sideways on the bumper).  Estimates of bearings jitter by
    a few degrees (more when the box is off to the side, seen by a turning head), and without
    the latch the ``in_position`` stimulus would flicker on and off as the robot turns toward
    the box, handing the robot back and forth between ``turn`` and ``move-to-the-position``.  One
    instance per brain (its latches are state); :meth:`reset` at each new episode.
    """

    def __init__(self, config: AsmConfig, *, hysteresis: float = 1.6) -> None:
        self.config = config
        self.hysteresis = hysteresis
        self._aligned = False
        self._facing = False
        self._seen: Percept | None = None

    def reset(self) -> None:
        """Forget the latches (a new episode)."""
        self._aligned = self._facing = False
        self._seen = None

    def _update(self, p: Percept) -> None:
        if p is self._seen:
            return  # filters and reward states ask about the same percept several times
        self._seen = p
        if not p.known("box", "goal"):
            self._aligned = self._facing = False
            return
        cfg = self.config
        widen = self.hysteresis
        gap = abs(angle_diff_deg(p.bearing_deg("box"), p.bearing_deg("goal")))
        box_m, goal_m = p.distance_m("box"), p.distance_m("goal")
        nearer = not (math.isfinite(box_m) and math.isfinite(goal_m)) or box_m < goal_m
        reach = cfg.position_distance_m * (1.2 if self._aligned else 1.0)
        close = not math.isfinite(box_m) or box_m <= reach
        tol = cfg.align_tol_deg * (widen if self._aligned else 1.0)
        self._aligned = gap <= tol and nearer and close
        face = cfg.face_tol_deg * (widen if self._facing else 1.0)
        if self._facing and p.band("box") == 0:
            # Pushing: with the box against the bumper a few centimetres of sideways slip
            # swing its bearing by tens of degrees, and the push (which steers to keep the
            # line) still works; only losing the line (aligned) ends "facing" then.
            face = max(face, cfg.align_tol_deg * widen)
        self._facing = self._aligned and abs(p.bearing_deg("box")) <= face

    def aligned(self, p: Percept) -> bool:
        """The box lies on the robot's line of sight to the goal, nearer than the goal."""
        self._update(p)
        return self._aligned

    def facing(self, p: Percept) -> bool:
        """Aligned, and the box straight ahead."""
        self._update(p)
        return self._facing

    @staticmethod
    def box_in_goal(p: Percept) -> bool:
        """The box is in the goal: the arena's verdict where there is one, else perceived.

        Perceived: the box touching the robot, on the goal's bearing, and the goal itself
        within touching-or-near distance (the box then covers the goal's floor patch).
        """
        if p.box_in_goal is not None:
            return p.box_in_goal
        if not p.known("box", "goal"):
            return False
        box_band, goal_band = p.band("box"), p.band("goal")
        return (box_band == 0 and goal_band is not None and goal_band <= 1
                and abs(angle_diff_deg(p.bearing_deg("box"), p.bearing_deg("goal"))) <= 10.0)


def pbig_filters(config: AsmConfig, geo: PbigGeometry | None = None
                 ) -> dict[str, PerceptionFilter]:
    """The perception filters of the box-pushing task (over ``geo``'s shared latches)."""
    geo = geo or PbigGeometry(config)

    def objects_lost(p: Percept) -> float:
        return 0.0 if p.known("box", "goal") or geo.box_in_goal(p) else 1.0

    def box_seen(p: Percept) -> float:
        ok = p.known("box", "goal") and not geo.aligned(p) and not geo.box_in_goal(p)
        return 1.0 if ok else 0.0

    def in_position(p: Percept) -> float:
        ok = geo.aligned(p) and not geo.facing(p) and not geo.box_in_goal(p)
        return 1.0 if ok else 0.0

    def facing(p: Percept) -> float:
        return 1.0 if geo.facing(p) and not geo.box_in_goal(p) else 0.0

    def box_in_goal(p: Percept) -> float:
        return 1.0 if geo.box_in_goal(p) else 0.0

    return {f.name: f for f in (
        PerceptionFilter("objects_lost", objects_lost),
        PerceptionFilter("box_seen", box_seen),
        PerceptionFilter("in_position", in_position),
        PerceptionFilter("facing", facing),
        PerceptionFilter("box_in_goal", box_in_goal),
    )}


def charge_filters(config: AsmConfig) -> dict[str, PerceptionFilter]:
    """The perception filters of the battery-charging task."""

    def charger_lost(p: Percept) -> float:
        return 0.0 if p.known("charger") or p.charging else 1.0

    def charger_seen(p: Percept) -> float:
        return 1.0 if p.known("charger") and p.band("charger") != 0 and not p.charging else 0.0

    def charger_near(p: Percept) -> float:
        return 1.0 if p.known("charger") and p.band("charger") == 0 and not p.charging else 0.0

    def docked(p: Percept) -> float:
        return 1.0 if p.charging else 0.0

    def charged(p: Percept) -> float:
        return 1.0 if p.battery >= config.charged_fraction else 0.0

    return {f.name: f for f in (
        PerceptionFilter("charger_lost", charger_lost),
        PerceptionFilter("charger_seen", charger_seen),
        PerceptionFilter("charger_near", charger_near),
        PerceptionFilter("docked", docked),
        PerceptionFilter("charged", charged),
    )}


def all_filters(config: AsmConfig, geo: PbigGeometry | None = None
                ) -> dict[str, PerceptionFilter]:
    """Every perception filter the ASM knows, by name."""
    return {**pbig_filters(config, geo), **charge_filters(config)}


def released(filters: Mapping[str, PerceptionFilter], values: Mapping[str, float]
             ) -> list[str]:
    """The names of the filters whose value reaches their threshold."""
    return [name for name, f in filters.items() if values.get(name, 0.0) >= f.threshold]
