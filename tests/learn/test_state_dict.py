"""state_dict / load_state_dict: plain msgpack-able data, round trips, bad tables refused."""

from __future__ import annotations

import copy
import math

import msgpack
import numpy as np
import pytest

from robotd.learn import SPQL, STATE_FORMAT, DynaQ, LearnError, QLearning

from .helpers import LEARNERS, random_steps


def _through_msgpack(data):
    return msgpack.unpackb(msgpack.packb(data, use_bin_type=True), raw=False)


@pytest.mark.parametrize("cls", LEARNERS)
def test_round_trip_through_msgpack_keeps_everything(cls):
    agent = cls(n_actions=4, seed=2)
    random_steps(agent, 400, seed=2, tuple_states=True)
    data = agent.state_dict()
    assert data["format"] == STATE_FORMAT and data["kind"] == cls.kind
    assert data["n_actions"] == 4
    plain = _through_msgpack(data)
    restored = cls(n_actions=4, seed=2)
    restored.load_state_dict(plain)
    assert restored.state_dict()["q"] == data["q"]
    for section in ("ltm", "goals", "rewards", "terminals", "model"):
        assert _through_msgpack(restored.state_dict().get(section)) == plain.get(section)
    state = ("cell", 3, (0, "x"))  # tuples came back as tuples, nested ones too
    assert restored.q_values(state) == agent.q_values(state)
    assert restored.visits(state) == agent.visits(state)
    assert restored.n_updates == agent.n_updates


def test_restored_spql_keeps_learning_the_same_way():
    agent = SPQL(n_actions=3, seed=8)
    random_steps(agent, 300, seed=8)
    twin = SPQL(n_actions=3, seed=8)
    twin.load_state_dict(_through_msgpack(agent.state_dict()))
    assert twin.ltm.tries(0, 1) == agent.ltm.tries(0, 1)
    for learner in (agent, twin):
        learner.update(4, 2, 1.0, 19, True)
    # Equal up to Dijkstra's ties between equally short paths, which follow the order edges
    # were first seen in (not stored): the same policy, values within a hair.
    for (s, q, v), (s2, q2, v2) in zip(twin.state_dict()["q"], agent.state_dict()["q"],
                                       strict=True):
        assert (s, v) == (s2, v2)
        assert q == pytest.approx(q2, abs=1e-2)


def test_a_state_entered_often_without_reward_keeps_its_count_across_a_restore():
    warm = [(0, 0, 0.0, 1, False), (1, 0, 0.0, 2, False), (2, 0, 0.0, 3, False),
            (3, 1, 0.0, 2, False)] * 50
    later = [(2, 0, 1.0, 3, False), (3, 0, 0.0, 4, False), (4, 0, 1.0, 5, True)]
    agent = SPQL(n_actions=2)
    for step in warm:
        agent.update(*step)
    twin = SPQL(n_actions=2)
    twin.load_state_dict(_through_msgpack(agent.state_dict()))
    for learner in (agent, twin):
        for step in later:
            learner.update(*step)
    # State 3 was entered 50 times without a reward: one reward is 1/51 of its mean.
    assert agent.rewards.mean(3) == pytest.approx(1 / 51)
    assert twin.rewards.mean(3) == agent.rewards.mean(3)
    assert twin.q_values(0) == pytest.approx(agent.q_values(0), abs=1e-9)


def test_state_dict_is_plain_data_only():
    agent = SPQL(n_actions=2)
    random_steps(agent, 100, seed=1, tuple_states=True)

    def check(value):
        if isinstance(value, dict):
            assert all(isinstance(k, str) for k in value)
            for v in value.values():
                check(v)
        elif isinstance(value, list):
            for v in value:
                check(v)
        else:
            assert value is None or type(value) in (int, float, str, bool), repr(value)

    check(agent.state_dict())


def test_states_that_cannot_be_stored_are_refused_when_exporting():
    agent = QLearning(n_actions=2)
    agent.update(0.5, 0, 0.0, 1, False)  # a float state: fine to learn, not to store
    with pytest.raises(LearnError, match="float"):
        agent.state_dict()
    other = QLearning(n_actions=2)
    other.update(frozenset({1}), 0, 0.0, 1, False)
    with pytest.raises(LearnError, match="cannot be stored"):
        other.state_dict()


def test_numpy_int_states_export_as_int():
    agent = QLearning(n_actions=2)
    agent.update(np.int32(5), 0, 1.0, np.int32(6), True)
    assert agent.state_dict()["q"][0][0] == 5 and type(agent.state_dict()["q"][0][0]) is int


def test_a_q_table_loads_into_another_kind_of_learner():
    source = SPQL(n_actions=3, seed=1)
    random_steps(source, 200, seed=1)
    target = QLearning(n_actions=3)
    target.load_state_dict(source.state_dict())
    assert target.q_values(0) == source.q_values(0)
    dyna = DynaQ(n_actions=3)
    dyna.load_state_dict(source.state_dict())  # no model in it: an empty model
    assert dyna.model(0, 0) is None


def _good():
    agent = SPQL(n_actions=2, seed=0)
    random_steps(agent, 50, seed=0, n_states=6)
    return agent.state_dict()


def _mutate(path, value):
    def apply(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        if value is KeyError:
            del target[path[-1]]
        else:
            target[path[-1]] = value
    return apply


@pytest.mark.parametrize(("mutation", "fragment"), [
    (_mutate(["format"], "robotd.learn/9"), "format"),
    (_mutate(["format"], KeyError), "format"),
    (_mutate(["n_actions"], 3), "n_actions=3"),
    (_mutate(["q"], "rows"), "q: expected a list"),
    (_mutate(["q", 0], [1, [0.0, 0.0]]), "q[0]"),
    (_mutate(["q", 0, 1], [0.0]), "expected 2 values"),
    (_mutate(["q", 0, 1], [math.nan, 0.0]), "finite"),
    (_mutate(["q", 0, 2], [-1, 0]), "visit counts"),
    (_mutate(["q", 0, 0], 1.5), "q[0]: stored state 1.5"),
    (_mutate(["ltm", 2, 2], None), "ltm[2]: stored state None"),
    (_mutate(["goals", 0], 2.5), "goals[0]: stored state 2.5"),
    (_mutate(["ltm", 0], [0, 1, 2]), "ltm[0]"),
    (_mutate(["ltm", 0, 1], 7), "action 7 out of range"),
    (_mutate(["ltm", 0, 3], 1.5), "reliability"),
    (_mutate(["ltm", 0, 4], -2), "count"),
    (_mutate(["goals"], {"g": 1}), "goals"),
    (_mutate(["rewards"], [[5, "big", 1]]), "rewards[0]"),
    (_mutate(["counters", "n_updates"], -5), "counters.n_updates"),
])
def test_bad_tables_are_refused_and_change_nothing(mutation, fragment):
    agent = SPQL(n_actions=2, seed=3)
    random_steps(agent, 80, seed=3, n_states=6)
    before = agent.state_dict()
    data = copy.deepcopy(_good())
    mutation(data)
    with pytest.raises(LearnError) as info:
        agent.load_state_dict(data)
    assert fragment in str(info.value), str(info.value)
    assert agent.state_dict() == before


def test_duplicate_states_and_edges_are_refused():
    data = _good()
    data["q"].append(copy.deepcopy(data["q"][0]))
    with pytest.raises(LearnError, match="twice"):
        SPQL(n_actions=2).load_state_dict(data)
    data = _good()
    data["ltm"].append(copy.deepcopy(data["ltm"][0]))
    with pytest.raises(LearnError, match="twice"):
        SPQL(n_actions=2).load_state_dict(data)


def test_not_a_mapping():
    with pytest.raises(LearnError, match="mapping"):
        QLearning(n_actions=2).load_state_dict([1, 2])  # type: ignore[arg-type]


def test_merged_ltm_counts_come_back_consistent():
    # persist merges edges by adding counts and count-weighting reliabilities; the tries are
    # re-derived so that reliabilities stay <= 1 and the edges of an (s, a) stay comparable.
    data = _good()
    data["ltm"] = [[0, 0, 1, 0.82, 10], [0, 0, 2, 0.2, 2]]
    agent = SPQL(n_actions=2)
    agent.load_state_dict(data)
    assert agent.ltm.tries(0, 0) == 12
    assert agent.ltm.reliability(0, 0, 1) == pytest.approx(10 / 12)


def test_loading_more_edges_than_the_bound_keeps_the_most_observed():
    data = _good()
    data["ltm"] = [[i, 0, i + 1, 1.0, 1 + (i % 2) * 10] for i in range(40)]
    agent = SPQL(n_actions=2, max_ltm_edges=20)
    agent.load_state_dict(data)
    assert len(agent.ltm) == 20
    assert all(count == 11 for *_, count in agent.ltm.edges())
