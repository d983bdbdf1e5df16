"""The plans the robot starts with: SBMs, their gains, and (optionally) designed DBM trees.

* ``designed``: both tasks with hand-designed DBM trees (the PBIG tree is the paper's
  pre-designed one of IV.D, which couples each perception filter to one action pattern); the
  default of the daemon, which then learns the action patterns.
* ``pbig``: the box-pushing SBM alone with the designed PBIG tree (the Table I experiment).
* ``innate``: the two SBMs of IV.E, innately defined, *without* DBMs: the robot must learn the
  DBMs (the Table II experiment).
"""

from __future__ import annotations

from typing import Literal

from robotd.asm.motivation import DBM, SBM, ReactivePlan
from robotd.config import AsmConfig

PlanKind = Literal["designed", "pbig", "innate"]

PUSH_FILTERS = ("objects_lost", "box_seen", "in_position", "facing")
CHARGE_FILTERS = ("charger_lost", "charger_seen", "charger_near", "docked")


def _push_tree() -> list[DBM]:
    return [DBM("objects_lost", "search", 1.0), DBM("box_seen", "move-to-the-position", 1.0),
            DBM("in_position", "turn", 1.0), DBM("facing", "push", 1.0)]


def _charge_tree() -> list[DBM]:
    return [DBM("charger_lost", "search-charger", 1.0),
            DBM("charger_seen", "approach-charger", 1.0),
            DBM("charger_near", "dock", 1.0), DBM("docked", "dock", 1.0)]


def build_plan(kind: PlanKind, config: AsmConfig) -> ReactivePlan:
    """The starting plan of a kind."""
    gain, weight = config.inhibition_gain, config.feedback_weight
    push = SBM("box-pushing", ("push",), PUSH_FILTERS, "box_in_goal",
               {"battery-charging": gain}, weight)
    charge = SBM("battery-charging", ("battery",), CHARGE_FILTERS, "charged",
                 {"box-pushing": gain}, weight)
    if kind == "pbig":
        push.inhibition = {}
        push.dbms = _push_tree()
        return ReactivePlan([push])
    if kind == "designed":
        push.dbms = _push_tree()
        charge.dbms = _charge_tree()
    return ReactivePlan([push, charge])
