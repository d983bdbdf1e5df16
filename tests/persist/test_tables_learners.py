"""With the real learners: what persist stores loads back into them, and merged tables too.

A second robot given the first one's tables by export and import (replace) reaches the goal
exactly as well as the first one, without learning again: the tabular counterpart of
``robotd experiment pbig --tables --no-learn``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from robotd.learn import SPQL, DynaQ, TabularLearner
from robotd.learn.envs import GridWorld
from robotd.learn.evaluate import optimal_steps, policy_steps, run_episode
from robotd.persist import TableSet, TableStore, export_tables, import_tables, merge_tables

from .tables_helpers import loaded

ROOM = ["S....", ".....", "..#..", ".....", "....G"]
SIGNATURE: dict[str, Any] = {"states": {"cell": 25}, "actions": ["N", "E", "S", "W"]}


def _trained(kind: type[TabularLearner], seed: int, episodes: int) -> TabularLearner:
    env = GridWorld(ROOM, seed=seed)
    agent = kind(n_actions=4, seed=seed)
    env.reset(seed=seed)
    for _ in range(episodes):
        run_episode(env, agent, max_steps=500)
    return agent


def _visits(state: dict[str, Any]) -> int:
    return sum(sum(row[2]) for row in state["q"])


@pytest.mark.parametrize("kind", [SPQL, DynaQ])
def test_a_second_robot_given_the_tables_does_the_task_without_learning(
        tmp_path: Path, kind: type[TabularLearner]) -> None:
    env = GridWorld(ROOM)
    first = _trained(kind, seed=1, episodes=60)
    assert policy_steps(env, first.greedy) == optimal_steps(env)  # it has learned the task
    TableStore(tmp_path / "a").save(TableSet(tables={"nav": first.state_dict()}, plan={},
                                             signature=SIGNATURE, robot_id="robot-a"))
    export_tables(tmp_path / "a", str(tmp_path / "a.rbt"))
    import_tables(tmp_path / "a.rbt", tmp_path / "b", "replace", robot_id="robot-b")

    second = kind(n_actions=4, seed=99)
    tables = loaded(TableStore(tmp_path / "b").load(expected_signature=SIGNATURE)).tables
    second.load_state_dict(tables.tables["nav"])
    assert policy_steps(env, second.greedy) == policy_steps(env, first.greedy)
    assert all(second.greedy(s) == first.greedy(s) for s in range(25))
    assert second.state_dict()["q"] == first.state_dict()["q"]


@pytest.mark.parametrize("kind", [SPQL, DynaQ])
def test_merged_tables_load_into_a_learner_and_pool_the_experience(
        kind: type[TabularLearner]) -> None:
    a, b = _trained(kind, seed=2, episodes=15), _trained(kind, seed=3, episodes=15)
    state_a, state_b = a.state_dict(), b.state_dict()
    merged, report = merge_tables(
        TableSet(tables={"nav": state_a}, plan={}, signature=SIGNATURE),
        TableSet(tables={"nav": state_b}, plan={}, signature=SIGNATURE))
    nav = dict(merged.tables["nav"])
    assert report.states_merged > 0
    assert _visits(nav) == _visits(state_a) + _visits(state_b)
    assert nav["counters"]["n_steps"] == (state_a["counters"]["n_steps"]
                                          + state_b["counters"]["n_steps"])
    if kind is SPQL:
        assert len(nav["ltm"]) >= max(len(state_a["ltm"]), len(state_b["ltm"]))
        goals = {tuple(g) if isinstance(g, list) else g for g in nav["goals"]}
        assert goals >= {g for g in state_a["goals"]} | {g for g in state_b["goals"]}
    pooled = kind(n_actions=4, seed=0)
    pooled.load_state_dict(nav)  # the learner accepts the merged table
    assert pooled.n_steps == nav["counters"]["n_steps"]
