"""The LTM graph: reliabilities, the bound, and Dijkstra checked against brute force."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotd.learn import LTM, LearnError

# A random LTM: observations (s, a, s') over a few states, some repeated (so counts differ).
observations = st.lists(st.tuples(st.integers(0, 7), st.integers(0, 2), st.integers(0, 7)),
                        min_size=1, max_size=60)


def _ltm(obs, max_edges=10_000):
    ltm = LTM(max_edges)
    for s, a, s2 in obs:
        ltm.add(s, a, s2)
    return ltm


def _weight(ltm, edge, hop_cost, weighted):
    s, a, s2 = edge
    return hop_cost + (-math.log(ltm.reliability(s, a, s2)) if weighted else 0.0)


def _bellman_ford(ltm, goals, hop_cost, weighted):
    cost = dict(goals)
    edges = list(ltm.edges())
    for _ in range(len(edges) + 1):
        changed = False
        for s, a, s2, _, _ in edges:
            if s2 in cost:
                candidate = cost[s2] + _weight(ltm, (s, a, s2), hop_cost, weighted)
                if candidate < cost.get(s, math.inf) - 1e-12:
                    cost[s] = candidate
                    changed = True
        if not changed:
            break
    return cost


@settings(max_examples=150, deadline=None)
@given(obs=observations, goal_list=st.lists(st.integers(0, 7), min_size=1, max_size=3,
                                            unique=True),
       hop_cost=st.sampled_from([0.0, 0.05, 1.0]), weighted=st.booleans())
def test_dijkstra_matches_brute_force(obs, goal_list, hop_cost, weighted):
    ltm = _ltm(obs)
    goals = {g: 0.1 * i for i, g in enumerate(goal_list)}  # different start costs too
    paths = ltm.shortest_paths(goals, hop_cost=hop_cost, weighted=weighted)
    expected = _bellman_ford(ltm, goals, hop_cost, weighted)
    assert set(paths.cost) == set(expected) == set(paths.order)
    for state, cost in expected.items():
        assert paths.cost[state] == pytest.approx(cost, abs=1e-9)
    # The order is by cost, and the tree's first edges realise the costs.
    costs_in_order = [paths.cost[s] for s in paths.order]
    assert costs_in_order == sorted(costs_in_order)
    for state, (action, next_state) in paths.tree.items():
        assert ltm.count(state, action, next_state) > 0
        assert paths.cost[state] == pytest.approx(
            paths.cost[next_state] + _weight(ltm, (state, action, next_state), hop_cost, weighted),
            abs=1e-9)
        assert state not in goals or paths.cost[state] < goals[state]
    # Every reached non-goal state has a path that ends at a goal.
    for state in paths.order:
        path = paths.path(state)
        assert (path[-1][2] if path else state) in goals


@settings(max_examples=60, deadline=None)
@given(obs=observations, max_cost=st.floats(0.0, 5.0))
def test_max_cost_prunes_exactly_the_far_states(obs, max_cost):
    ltm = _ltm(obs)
    full = ltm.shortest_paths({0: 0.0}, hop_cost=1.0)
    cut = ltm.shortest_paths({0: 0.0}, hop_cost=1.0, max_cost=max_cost)
    assert set(cut.cost) == {s for s, c in full.cost.items() if c <= max_cost}
    for state, cost in cut.cost.items():
        assert cost == pytest.approx(full.cost[state])


def test_reliability_is_the_observed_frequency_and_costs_more_when_low():
    ltm = LTM(100)
    for _ in range(49):
        ltm.add("s", 0, "t")
    ltm.add("s", 0, "u")
    ltm.add("s", 1, "u")
    assert ltm.tries("s", 0) == 50
    assert ltm.reliability("s", 0, "t") == pytest.approx(0.98)
    assert ltm.reliability("s", 0, "u") == pytest.approx(0.02)
    assert ltm.outcomes("s", 0) == [(0.98, "t"), (0.02, "u")]
    paths = ltm.shortest_paths({"u": 0.0}, hop_cost=1.0)
    assert paths.tree["s"] == (1, "u")  # the certain action, not the 1-in-50 slip
    assert paths.cost["s"] == pytest.approx(1.0)
    unweighted = ltm.shortest_paths({"u": 0.0}, hop_cost=1.0, weighted=False)
    assert unweighted.tree["s"] == (0, "u")  # hops only: the first edge found wins the tie


def test_ties_go_to_fewest_hops_even_at_zero_cost():
    ltm = LTM(100)
    for s, s2 in [(0, 1), (1, 2), (2, 3), (0, 3)]:
        ltm.add(s, 0 if s2 == s + 1 else 1, s2)
    paths = ltm.shortest_paths({3: 0.0}, hop_cost=0.0)
    assert paths.tree[0] == (1, 3)


def test_the_bound_is_kept_and_the_least_useful_edges_go():
    ltm = LTM(100)
    for _ in range(5):
        ltm.add("home", 0, "goal")  # often seen: kept
    for i in range(300):
        ltm.add(i, 0, i + 1)  # seen once each
        assert len(ltm) <= 100
    assert ltm.count("home", 0, "goal") == 5
    # Of the edges seen once, the newest are kept.
    assert ltm.count(299, 0, 300) == 1 and ltm.count(0, 0, 1) == 0


def test_the_last_tree_is_protected_from_eviction():
    ltm = LTM(50)
    for i in range(10):
        ltm.add(i, 0, i + 1)  # a chain to 10, seen once each: the oldest edges
    ltm.shortest_paths({10: 0.0})
    for i in range(200):
        for _ in range(2):
            ltm.add(("noise", i), 1, ("noise", i + 1))  # seen twice: "more useful" by count
    assert all(ltm.count(i, 0, i + 1) == 1 for i in range(10))
    assert len(ltm) <= 50


def test_forgetting_all_edges_of_a_pair_forgets_its_tries():
    ltm = LTM(10)
    ltm.add("old", 0, "x")
    for i in range(30):
        ltm.add(i, 0, i + 1)
    assert ltm.tries("old", 0) == 0 and ltm.count("old", 0, "x") == 0


def test_negative_hop_cost_is_refused():
    with pytest.raises(LearnError, match="hop_cost"):
        LTM(10).shortest_paths({0: 0.0}, hop_cost=-1.0)


def test_export_parse_round_trip():
    ltm = _ltm([(0, 0, 1), (0, 0, 1), (0, 0, 2), (("t", 1), 1, 0)])
    rows = ltm.export()
    assert [0, 0, 1, pytest.approx(2 / 3), 2] in rows
    assert [["t", 1], 1, 0, 1.0, 1] in rows
    again = LTM(100)
    again.replace(LTM.parse(rows, n_actions=2))
    assert sorted(map(str, again.export())) == sorted(map(str, rows))
    assert again.tries(0, 0) == 3 and again.tries(("t", 1), 1) == 1


def _predecessors(ltm):
    """Every successor state's predecessors, in Dijkstra's order (which decides its ties)."""
    return {s2: ltm.predecessors(s2) for _, _, s2, _, _ in ltm.edges()}


def test_a_rollback_after_an_eviction_restores_the_order_too():
    ltm = LTM(30)
    for i in range(30):
        ltm.add(i % 7, i % 3, (i * 5) % 11)
    ltm.shortest_paths({0: 0.0})
    before = (list(ltm.edges()), _predecessors(ltm), len(ltm))
    ltm.begin()
    ltm.add(100, 0, 101)  # new before the eviction
    for i in range(40):  # evictions delete whole pairs that existed at the start
        ltm.add(200 + i, 1, 300 + i)
    ltm.rollback()
    after = (list(ltm.edges()), _predecessors(ltm), len(ltm))
    assert after == before  # the same edges, counts, and order (Dijkstra's ties)
