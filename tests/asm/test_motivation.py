"""Eq. 1 (SBM values with inhibition and DBM feedback) and Eq. 2 (DBM values), and plans as data."""

from __future__ import annotations

import pytest

from robotd.asm.motivation import DBM, SBM, ReactivePlan
from robotd.asm.plans import (
    CHARGE_REPERTOIRE,
    PUSH_REPERTOIRE,
    build_plan,
    chain,
    designed_push_tree,
)
from robotd.config import AsmConfig
from robotd.persist.errors import CorruptTableError
from robotd.persist.schema import check_plan


def two(a_gain: float = 1.0, *, inhibition: float = 1.5, weight: float = 0.0) -> ReactivePlan:
    a = SBM("a", {"da": a_gain}, {}, ("pa",), "ga", {"b": inhibition}, weight)
    b = SBM("b", {"db": 1.0}, {}, ("pb",), "gb", {"a": inhibition}, weight)
    return ReactivePlan([a, b])


def test_eq1_sums_drives_and_filters_with_their_gains_and_clamps_at_zero() -> None:
    sbm = SBM("s", {"d1": 1.0, "d2": 0.5}, {"p": 2.0, "g": -1.0}, ("p",), "g")
    plan = ReactivePlan([sbm])
    plan.evaluate({"d1": 0.3, "d2": 0.4}, {"p": 0.25}, {"p"})
    assert sbm.value == pytest.approx(0.3 + 0.2 + 0.5)
    plan.evaluate({"d1": 0.3, "d2": 0.4}, {"p": 0.0, "g": 1.0}, {"g"})
    assert sbm.value == 0.0  # 0.5 - 1: a motivation is never negative


def test_eq1_inhibition_uses_the_other_sbm_value() -> None:
    plan = two(inhibition=0.5)
    a, b = plan.sbms
    a.value, b.value = 0.4, 0.2
    plan.task = a  # not from rest: one plain step of Eq. 1
    plan.evaluate({"da": 1.0, "db": 0.6}, {}, set())
    # in place: a first (against b's 0.2), then b against a's new value
    assert a.value == pytest.approx(1.0 - 0.5 * 0.2)
    assert b.value == pytest.approx(0.6 - 0.5 * a.value)


def test_first_evaluation_settles_from_rest_with_the_strongest_input_winning() -> None:
    for first, second in ((0.5, 0.6), (0.6, 0.5)):
        plan = two()
        selection = plan.evaluate({"da": first, "db": second}, {}, set())
        assert selection.task.name == ("a" if first > second else "b")
        loser = plan.sbms[1] if first > second else plan.sbms[0]
        assert loser.value == 0.0


def test_strong_mutual_inhibition_does_not_oscillate() -> None:
    # Equal inputs and I > 1: the synchronous form would flip between (0.7, 0.7) and (0, 0).
    plan = two()
    tasks = [plan.evaluate({"da": 0.7, "db": 0.7}, {}, set()).task.name for _ in range(50)]
    assert len(set(tasks)) == 1
    values = [s.value for s in plan.sbms]
    plan.evaluate({"da": 0.7, "db": 0.7}, {}, set())
    assert [s.value for s in plan.sbms] == pytest.approx(values)


def settled(plan: ReactivePlan, drives: dict[str, float], ticks: int = 30) -> str:
    """The task after Eq. 1 has run ``ticks`` ticks at constant drives."""
    name = ""
    for _ in range(ticks):
        name = plan.evaluate(drives, {}, set()).task.name
    return name


def test_inhibition_gives_hysteresis_between_two_sbms() -> None:
    plan = two(inhibition=1.5)
    a_drive = 0.5
    switches = []
    task = None
    levels = [i / 100 for i in range(101)] + [1 - i / 100 for i in range(101)]
    for b_drive in levels:
        name = settled(plan, {"da": a_drive, "db": b_drive})
        if name != task:
            switches.append((round(b_drive, 2), name))
            task = name
    # a -> b once b's drive exceeds I * a (0.75); b -> a once it falls below a / I (0.33)
    assert [name for _, name in switches] == ["a", "b", "a"]
    assert switches[1][0] == pytest.approx(0.76, abs=0.011)
    assert switches[2][0] == pytest.approx(0.33, abs=0.011)


def test_weak_inhibition_switches_at_the_same_point_both_ways() -> None:
    plan = two(inhibition=0.5)
    ups = [b for b in (i / 100 for i in range(101))
           if settled(plan, {"da": 0.5, "db": b}) == "b"]
    downs = [b for b in (1 - i / 100 for i in range(101))
             if settled(plan, {"da": 0.5, "db": b}) == "b"]
    assert min(ups) == pytest.approx(min(downs), abs=0.011)
    assert min(ups) == pytest.approx(0.51, abs=0.011)


def test_feedback_comes_from_the_best_released_dbm_only() -> None:
    sbm = SBM("s", {"d": 1.0}, {}, ("p", "q"), "g", {}, 0.5,
              [DBM("p", "x"), DBM("q", "y")])
    plan = ReactivePlan([sbm], epsilon=0.0)
    plan.evaluate({"d": 1.0}, {"p": 1.0}, {"p"})
    v1 = sbm.value  # settled: V = d + w (V + PF) -> V = (1 + 0.5) / 0.5
    assert v1 == pytest.approx(3.0, rel=1e-3)
    plan.evaluate({"d": 1.0}, {}, set())  # nothing released: no feedback
    assert sbm.value == pytest.approx(1.0)


def test_eq2_values_down_the_tree_and_the_deepest_present_sequence_wins() -> None:
    leaf = DBM("c", "z")
    mid = DBM("b", "y", children=[leaf])
    root = DBM("a", "x", children=[mid])
    other = DBM("c", "w")  # the same stimulus at the top level
    sbm = SBM("s", {"d": 1.0}, {}, ("a", "b", "c"), "g", dbms=[root, other],
              feedback_weight=0.0)
    plan = ReactivePlan([sbm], epsilon=0.001)
    selection = plan.evaluate({"d": 1.0}, {"a": 1.0, "b": 1.0, "c": 1.0}, {"a", "b", "c"})
    assert root.value == pytest.approx(1.0 + 1.0 - 0.001)
    assert mid.value == pytest.approx(root.value + 1.0 - 0.001)
    assert leaf.value == pytest.approx(mid.value + 1.0 - 0.001)
    assert selection.dbm is leaf  # its stimuli along the way are present
    selection = plan.evaluate({"d": 1.0}, {"c": 1.0}, {"c"})
    assert selection.dbm is other  # alone, the shallower one wins by epsilon


def test_equal_dbm_values_go_to_the_more_reliable() -> None:
    low, high = DBM("p", "x", reliability=0.4), DBM("p", "y", reliability=0.9)
    sbm = SBM("s", {"d": 1.0}, {}, ("p",), "g", dbms=[low, high], feedback_weight=0.0)
    assert ReactivePlan([sbm]).evaluate({"d": 1.0}, {"p": 1.0}, {"p"}).dbm is high


def test_no_dbm_for_a_stimulus_that_is_absent() -> None:
    sbm = SBM("s", {"d": 1.0}, {}, ("p",), "g", dbms=[DBM("p", "x")])
    assert ReactivePlan([sbm]).evaluate({"d": 1.0}, {"p": 0.2}, set()).dbm is None


def test_plan_validation() -> None:
    with pytest.raises(ValueError, match="at least one"):
        ReactivePlan([])
    s = SBM("s", {}, {}, (), "g")
    with pytest.raises(ValueError, match="duplicate"):
        ReactivePlan([s, SBM("s", {}, {}, (), "g")])
    with pytest.raises(ValueError, match="unknown"):
        ReactivePlan([SBM("t", {}, {}, (), "g", {"nobody": 1.0})])
    with pytest.raises(KeyError):
        ReactivePlan([s]).sbm("nope")


def test_trees_as_plain_data_pass_the_persist_schema_and_round_trip() -> None:
    plan = build_plan("designed", AsmConfig())
    plain = plan.trees_plain()
    check_plan(plain, "plan")
    again = build_plan("innate", AsmConfig())
    assert again.dbm_count() == 0
    again.load_trees(plain)
    assert again.trees_plain() == plain
    assert again.dbm_count() == plan.dbm_count() == 7


def test_bad_trees_are_refused_and_leave_the_plan_as_it_was() -> None:
    plan = build_plan("designed", AsmConfig())
    before = plan.trees_plain()
    for bad in ({"box-pushing": "x"}, {"box-pushing": [{"pf": "a"}]},
                {"box-pushing": [{"pf": 1, "action_pattern": "x"}]}, {"box-pushing": [3]}):
        with pytest.raises(ValueError):
            plan.load_trees(bad)
        assert plan.trees_plain() == before
    plan.load_trees({"someone-else": []})  # a task this config has not: ignored
    assert plan.trees_plain() == before
    with pytest.raises(CorruptTableError):
        check_plan({"box-pushing": [{"pf": "a", "action_pattern": "b", "count": -1}]}, "p")


def test_deep_trees_load_without_recursion() -> None:
    node: dict[str, object] = {"pf": "p", "action_pattern": "x", "children": []}
    root = node
    for _ in range(5000):
        child: dict[str, object] = {"pf": "p", "action_pattern": "x", "children": []}
        node["children"] = [child]
        node = child
    assert sum(1 for _ in DBM.from_plain(root).walk()) == 5001


def test_the_starting_plans() -> None:
    config = AsmConfig()
    innate = build_plan("innate", config)
    assert [s.name for s in innate.sbms] == ["box-pushing", "battery-charging"]
    push, charge = innate.sbms
    assert push.inhibition == {"battery-charging": config.inhibition_gain}
    assert charge.inhibition == {"box-pushing": config.inhibition_gain}
    assert charge.pf_gains == {"docked": config.docked_gain, "charged": -config.satisfied_gain}
    assert push.repertoire == PUSH_REPERTOIRE and charge.repertoire == CHARGE_REPERTOIRE
    pbig = build_plan("pbig", config)
    assert [s.name for s in pbig.sbms] == ["box-pushing"]
    assert pbig.sbms[0].inhibition == {}
    assert [(d.pf, d.pattern) for _, d in designed_push_tree()[0].walk()] == [
        ("objects_lost", "search"), ("box_seen", "move-to-the-position"),
        ("in_position", "turn"), ("facing", "push")]
    assert build_plan("innate", AsmConfig(plan_repertoire="all")).sbms[0].repertoire == ()
    with pytest.raises(ValueError, match="no plan"):
        build_plan("other", config)
    assert chain() == []


def test_the_repertoires_name_real_patterns() -> None:
    from robotd.asm.pbig import CHARGE_PATTERNS, PBIG_PATTERNS

    assert set(PUSH_REPERTOIRE) == set(PBIG_PATTERNS)
    assert set(CHARGE_REPERTOIRE) == set(CHARGE_PATTERNS)
