"""Merging by visit counts, and the diff that tells what a merge would combine."""

from __future__ import annotations

from typing import Any

import pytest

from robotd.persist import IncompatibleTableError, TableSet, diff_tables, merge_tables
from robotd.persist.merge import merge_learner, merge_nodes

from .tables_helpers import SIGNATURE, make_tables


def _learner(q: Any, ltm: Any = (), **extra: Any) -> dict[str, Any]:
    return {"kind": "spql", "n_actions": 2, "params": {"alpha": 0.1}, "q": [list(e) for e in q],
            "ltm": [list(e) for e in ltm], **extra}


def test_q_values_are_weighted_by_visits_and_visits_add() -> None:
    here = _learner([([1, 2], [0.8, 0.0], [30, 0]), ("only_here", [0.1, 0.2], [1, 1])])
    there = _learner([([1, 2], [0.2, 0.5], [10, 0]), ("only_there", [0.3, 0.4], [2, 0])])
    merged = merge_learner(here, there, "t")
    rows = {repr(row[0]): row for row in merged["q"]}
    state = rows["[1, 2]"]
    assert state[1][0] == pytest.approx(0.65)  # (0.8*30 + 0.2*10) / 40
    assert state[1][1] == pytest.approx(0.25)  # no visits on either side: the plain mean
    assert state[2] == [40, 0]
    assert rows["'only_here'"][1:] == [[0.1, 0.2], [1, 1]]
    assert rows["'only_there'"][1:] == [[0.3, 0.4], [2, 0]]


def test_ltm_edges_are_united_with_counts_added_and_reliabilities_weighted() -> None:
    here = _learner([], ltm=[(1, 0, 2, 0.9, 9), (1, 1, 3, 0.5, 0)])
    there = _learner([], ltm=[(1, 0, 2, 0.3, 3), (1, 1, 3, 0.1, 0), (2, 0, 1, 0.7, 4)])
    merged = {(e[0], e[1], e[2]): e[3:] for e in merge_learner(here, there, "t")["ltm"]}
    assert merged[(1, 0, 2)][0] == pytest.approx(0.75)  # (0.9*9 + 0.3*3) / 12
    assert merged[(1, 0, 2)][1] == 12
    assert merged[(1, 1, 3)] == [pytest.approx(0.3), 0]
    assert merged[(2, 0, 1)] == [0.7, 4]


def test_this_robots_params_and_unknown_keys_win_and_new_keys_are_taken() -> None:
    here = _learner([], n_updates=5, goals=[1])
    there = {**_learner([], n_updates=50, extra="from file"), "params": {"alpha": 0.5}}
    merged = merge_learner(here, there, "t")
    assert merged["params"] == {"alpha": 0.1}
    assert merged["n_updates"] == 5 and merged["goals"] == [1]
    assert merged["extra"] == "from file"


def test_learners_of_another_kind_or_size_are_not_merged() -> None:
    with pytest.raises(IncompatibleTableError, match=r"t: cannot merge: kind is 'spql' here"):
        merge_learner(_learner([]), {**_learner([]), "kind": "q"}, "t")
    with pytest.raises(IncompatibleTableError, match="n_actions is 2 here, 3 in the file"):
        merge_learner(_learner([]), {**_learner([]), "n_actions": 3}, "t")


def test_dbm_nodes_merge_by_their_path() -> None:
    here = [{"pf": "seen", "action_pattern": "approach", "reliability": 0.9, "count": 9,
             "children": [{"pf": "near", "action_pattern": "push", "reliability": 0.5,
                           "count": 1, "children": []}]}]
    there = [{"pf": "seen", "action_pattern": "approach", "reliability": 0.3, "count": 3,
              "children": [{"pf": "near", "action_pattern": "push", "reliability": 1.0,
                            "count": 1, "children": []},
                           {"pf": "far", "action_pattern": "circle", "reliability": 0.2,
                            "count": 2, "children": []}]},
             {"pf": "lost", "action_pattern": "circle", "reliability": 0.1, "count": 1}]
    merged = merge_nodes(here, there, "plan.pbig")
    assert [(n["pf"], n["count"]) for n in merged] == [("seen", 12), ("lost", 1)]
    assert merged[0]["reliability"] == pytest.approx(0.75)
    children = merged[0]["children"]
    assert [(n["pf"], n["count"]) for n in children] == [("near", 2), ("far", 2)]
    assert children[0]["reliability"] == pytest.approx(0.75)


def test_merge_tables_and_its_report() -> None:
    a, b = make_tables(1), make_tables(2, robot_id="robot-b")
    b = TableSet(tables={**b.tables, "charge": b.tables["push"]}, plan=b.plan,
                 signature=SIGNATURE, robot_id="robot-b")
    merged, report = merge_tables(a, b)
    assert merged.robot_id == "robot-a"
    assert set(merged.tables) == {"approach", "push", "plan", "charge"}
    assert (report.learners_merged, report.learners_added) == (3, 1)
    # Every visit of both robots is still counted once.
    for name in ("approach", "push", "plan"):
        total = sum(sum(row[2]) for row in merged.tables[name]["q"])
        assert total == (sum(sum(row[2]) for row in a.tables[name]["q"])
                         + sum(sum(row[2]) for row in b.tables[name]["q"]))
    assert report.nodes_merged > 0


def test_merging_with_empty_tables_is_the_identity() -> None:
    a = make_tables(3)
    empty = TableSet(tables={}, plan={}, signature=SIGNATURE)
    merged, _ = merge_tables(a, empty)
    assert diff_tables(a, merged)["identical"]
    merged, _ = merge_tables(empty, a)
    assert diff_tables(a, merged)["identical"]


def test_diff_of_identical_and_of_different_tables() -> None:
    a = make_tables(1)
    assert diff_tables(a, make_tables(1, robot_id="other")) == {
        "robot": ["robot-a", "other"], "identical": True}
    b = make_tables(1)
    b.tables["approach"]["q"][0][1] = [9.0, 0, 0, 0, 0]  # the best action is now 0
    b.tables["approach"]["q"].pop()
    b.tables["push"]["ltm"][0][3] = 0.123456
    b.tables["plan"]["params"]["alpha"] = 0.5
    b.plan["pbig"].pop()
    result = diff_tables(a, b)
    assert not result["identical"]
    q = result["learners"]["approach"]["q"]
    assert (q["states_only_a"], q["states_only_b"], q["states_changed"]) == (1, 0, 1)
    assert q["greedy_changed"] == (0 if a.tables["approach"]["q"][0][1].index(
        max(a.tables["approach"]["q"][0][1])) == 0 else 1)
    assert result["learners"]["push"]["ltm"]["edges_changed"] == 1
    assert result["learners"]["plan"]["params"] == {"alpha": [0.1, 0.5]}
    assert result["plan"]["only_a"] == ["pbig/box_lost:circle"]


def test_diff_reports_signature_differences_by_side() -> None:
    a = make_tables(1)
    b = TableSet(tables=a.tables, plan=a.plan,
                 signature={**SIGNATURE, "states": {**SIGNATURE["states"], "gamma": 11}})
    assert diff_tables(a, b)["signature"] == ["states.gamma: 12 in A, 11 in B"]
