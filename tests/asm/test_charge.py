"""The charging task's perception filters and hand-coded action patterns."""

from __future__ import annotations

import itertools

import pytest

from robotd.asm.charge import ChargeRules, charger_state
from robotd.asm.filters import charge_filters
from robotd.asm.pbig import SteeringRules, build_patterns
from robotd.asm.plans import CHARGE_FILTERS, CHARGE_GOAL, CHARGED
from robotd.config import AsmConfig

from asm_helpers import BEARINGS, percept

CONFIG = AsmConfig()
FILTERS = charge_filters(CONFIG)


def released(p) -> set[str]:
    return {name for name, f in FILTERS.items() if f.value(p) >= f.threshold}


@pytest.mark.parametrize(("charger", "charging"), list(itertools.product(
    [(None, None), (30.0, 1.5), (-5.0, 0.4), (2.0, 0.1), (80.0, 0.15)], [False, True])))
def test_the_situation_filters_are_exhaustive_and_exclusive(charger, charging) -> None:
    p = percept(charger=charger, charging=charging, battery=0.5)
    situations = released(p) & {*CHARGE_FILTERS, CHARGE_GOAL}
    assert len(situations) == 1
    if charging:
        assert situations == {CHARGE_GOAL}


def test_each_filter_names_its_situation() -> None:
    assert released(percept(battery=0.5)) == {"charger_lost"}
    assert released(percept(charger=(20.0, 1.5), battery=0.5)) == {"charger_seen"}
    assert released(percept(charger=(3.0, 0.1), battery=0.5)) == {"charger_near"}
    assert released(percept(charger=(3.0, 0.1), battery=0.5, charging=True)) == {"docked"}
    full = released(percept(charger=(3.0, 0.1), battery=0.97, charging=True))
    assert full == {"docked", CHARGED}


def test_charge_state_and_rules() -> None:
    rules = ChargeRules(SteeringRules(BEARINGS))
    lost = percept(battery=0.5)
    assert charger_state(lost) == (-1, -1)
    assert rules.approach(lost, charger_state(lost)) == "turnL"  # look for it
    assert rules.dock(lost, charger_state(lost)) == "moveF"
    left = percept(charger=(60.0, 1.5), battery=0.5)
    assert rules.approach(left, charger_state(left)) in ("turnL", "moveFL")
    right = percept(charger=(-60.0, 1.5), battery=0.5)
    assert rules.approach(right, charger_state(right)) in ("turnR", "moveFR")
    ahead = percept(charger=(0.0, 0.2), battery=0.5)
    assert rules.dock(ahead, charger_state(ahead)) == "moveF"
    on = percept(charger=(0.0, 0.1), battery=0.5, charging=True)
    assert rules.dock(on, charger_state(on)) == "stop"


def test_charge_patterns_reward_states() -> None:
    patterns = build_patterns(CONFIG, BEARINGS, pan_min_deg=-90, pan_max_deg=90,
                              tilt_deg=-20, learners=None)
    lost = percept(battery=0.5)
    seen = percept(charger=(10.0, 1.5), battery=0.5)
    near = percept(charger=(0.0, 0.1), battery=0.5)
    docked = percept(charger=(0.0, 0.1), battery=0.5, charging=True)
    assert not patterns["search-charger"].reached(lost)
    assert patterns["search-charger"].reached(seen)
    assert not patterns["approach-charger"].reached(seen)
    assert patterns["approach-charger"].reached(near)
    assert not patterns["dock"].reached(near)
    assert patterns["dock"].reached(docked)
