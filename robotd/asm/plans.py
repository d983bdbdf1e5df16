"""The plans the robot starts with: the two SBMs of IV.E, their gains, and the starting DBMs.

Both plans have the same two SBMs, one level, inhibiting each other:

* ``box-pushing``: the drive ``push``; its consummation ``box_in_goal``;
* ``battery-charging``: the drive ``battery``; the stimulus ``docked`` (being on the charger
  sustains the motivation until the battery is full); its consummation ``charged``.

Each SBM's goal filter enters Eq. 1 with ``-satisfied_gain``: a satisfied task lets go.  The
kinds of starting plan:

* ``designed``: both tasks with hand-designed DBM trees, one chain per task like the paper's
  Fig. 13(b) (the PBIG chain is the pre-designed tree of IV.D, which couples each perception
  filter to one action pattern); the daemon's default, which then learns the action patterns.
* ``pbig``: the box-pushing SBM alone with the designed PBIG chain (the Table I experiment).
* ``innate``: the two SBMs innately defined *without* DBMs: the robot learns the DBMs (the
  Table II experiment, ``robotd experiment plan``).

This module imports only the config and :mod:`robotd.asm.motivation` (``robotd plan show``
builds the plan without numpy or OpenCV).
"""

from __future__ import annotations

import itertools
from typing import Literal, get_args

from robotd.asm.motivation import DBM, SBM, ReactivePlan
from robotd.config import AsmConfig

PlanKind = Literal["designed", "pbig", "innate"]
PLAN_KINDS: tuple[str, ...] = get_args(PlanKind)

PUSH_SBM = "box-pushing"
CHARGE_SBM = "battery-charging"
PUSH_FILTERS = ("objects_lost", "box_seen", "in_position", "facing")
CHARGE_FILTERS = ("charger_lost", "charger_seen", "charger_near")
PUSH_GOAL = "box_in_goal"
CHARGE_GOAL = "docked"  # the end of the learned sequence; the motivation lets go at CHARGED
CHARGED = "charged"
#: the action patterns of each task (robotd.asm.pbig's names, spelled here so that this
#: module stays free of numpy): with ``[asm] plan_repertoire = "task"`` a task's DBMs link
#: its filters only to its own patterns
PUSH_REPERTOIRE = ("search", "move-to-the-position", "turn", "push")
CHARGE_REPERTOIRE = ("search-charger", "approach-charger", "dock")


def chain(*links: tuple[str, str], reliability: float = 1.0) -> list[DBM]:
    """DBMs each under the one before: ``[(pf, pattern), ...]`` as a one-element forest."""
    nodes = [DBM(pf, pattern, reliability, designed=True) for pf, pattern in links]
    for parent, child in itertools.pairwise(nodes):
        parent.children.append(child)
    return nodes[:1]


def designed_push_tree() -> list[DBM]:
    """The pre-designed PBIG chain (IV.D): search, move to the position, turn, push."""
    return chain(("objects_lost", "search"), ("box_seen", "move-to-the-position"),
                 ("in_position", "turn"), ("facing", "push"))


def designed_charge_tree() -> list[DBM]:
    """A hand-designed charging chain: find the charger, approach it, dock (and stay)."""
    return chain(("charger_lost", "search-charger"), ("charger_seen", "approach-charger"),
                 ("charger_near", "dock"))


def build_sbms(config: AsmConfig) -> tuple[SBM, SBM]:
    """The two SBMs of IV.E with the configured gains, without DBMs."""
    gain, weight, satisfied = config.inhibition_gain, config.feedback_weight, \
        config.satisfied_gain
    push = SBM(PUSH_SBM, {"push": 1.0}, {PUSH_GOAL: -satisfied}, PUSH_FILTERS, PUSH_GOAL,
               {CHARGE_SBM: gain}, weight)
    charge = SBM(CHARGE_SBM, {"battery": 1.0},
                 {CHARGE_GOAL: config.docked_gain, CHARGED: -satisfied}, CHARGE_FILTERS,
                 CHARGE_GOAL, {PUSH_SBM: gain}, weight)
    if config.plan_repertoire == "task":
        push.repertoire, charge.repertoire = PUSH_REPERTOIRE, CHARGE_REPERTOIRE
    return push, charge


def build_plan(kind: str, config: AsmConfig) -> ReactivePlan:
    """The starting plan of a kind."""
    if kind not in PLAN_KINDS:
        raise ValueError(f"no plan {kind!r} (have: {', '.join(PLAN_KINDS)})")
    push, charge = build_sbms(config)
    if kind == "pbig":
        push.inhibition = {}
        push.dbms = designed_push_tree()
        return ReactivePlan([push], epsilon=config.dbm_epsilon)
    if kind == "designed":
        push.dbms = designed_push_tree()
        charge.dbms = designed_charge_tree()
    return ReactivePlan([push, charge], epsilon=config.dbm_epsilon)
