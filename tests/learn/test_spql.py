"""SPQL's shortest-path boost, variant by variant, on worlds small enough to check by hand."""

from __future__ import annotations

import math

import pytest

from robotd.learn import SPQL


def _walk_corridor(agent, length=5, step_reward=0.0):
    """States 0..length, action 0 steps right, the last state is the rewarding terminal goal."""
    for state in range(length):
        done = state + 1 == length
        agent.update(state, 0, 1.0 if done else step_reward, state + 1, done)


def test_path_variant_gives_the_whole_path_its_value_in_one_pass():
    agent = SPQL(n_actions=2, gamma=0.9)
    _walk_corridor(agent)
    assert agent.goals == [5]
    assert agent.n_path_runs == 1
    for state in range(5):
        assert agent.q_values(state)[0] == pytest.approx(0.9 ** (4 - state))
        assert agent.q_values(state)[1] == 0.0
        assert agent.greedy(state) == 0


def test_path_variant_counts_the_step_rewards_too():
    agent = SPQL(n_actions=2, gamma=0.9)
    _walk_corridor(agent, step_reward=-0.01)
    assert agent.q_values(4)[0] == pytest.approx(1.0)
    assert agent.q_values(3)[0] == pytest.approx(-0.01 + 0.9)
    assert agent.q_values(2)[0] == pytest.approx(-0.01 + 0.9 * (-0.01 + 0.9))


def test_bound_variant_matches_on_a_certain_path():
    agent = SPQL(n_actions=2, gamma=0.9, variant="bound")
    _walk_corridor(agent)
    for state in range(5):
        assert agent.q_values(state)[0] == pytest.approx(0.9 ** (4 - state))


def test_path_backup_uses_the_observed_frequencies():
    agent = SPQL(n_actions=2, gamma=0.9, alpha=0.5)
    agent.update("s", 0, 0.0, "pit", True)  # half the time a pit (terminal, 0) ...
    agent.update("s", 0, 1.0, "goal", True)  # ... half the time the goal
    assert agent.ltm.reliability("s", 0, "goal") == 0.5
    assert agent.q_values("s")[0] == pytest.approx(0.5)


def _gamble_or_walk(agent):
    """From "s": action 1 gambles (the goal once in three tries, else a pit), action 0 walks
    through "m" to the goal for sure; the walk, two certain hops, is the tree's path."""
    agent.update("s", 1, 0.0, "pit", True)
    agent.update("s", 1, 1.0, "goal", True)  # a boost: the gamble is the only path yet
    agent.update("s", 1, 0.0, "pit", True)
    agent.update("s", 0, 0.0, "m", False)
    agent.update("m", 0, 1.0, "goal", True)  # a boost: now the walk is the shortest path


@pytest.mark.parametrize("sweep", [True, False])
def test_path_backup_sweeps_every_tried_action_of_the_states_on_the_tree(sweep):
    agent = SPQL(n_actions=2, gamma=0.9, alpha=0.1, sweep=sweep)
    _gamble_or_walk(agent)
    assert agent.ltm.shortest_paths({"goal": 0.0}).tree["s"] == (0, "m")
    assert agent.q_values("s")[0] == pytest.approx(0.9)
    # The gamble is off the tree: the sweep gives it its value by the model (1/3), where the
    # tree's pair alone leaves it at the Q-learning backups' 0.5 - 0.1 * 0.5.
    assert agent.q_values("s")[1] == pytest.approx(1 / 3 if sweep else 0.45)


def test_path_backup_continues_after_a_goal_that_does_not_end_the_episode():
    agent = SPQL(n_actions=1, gamma=0.5, alpha=1.0)
    agent.update("g", 0, 0.0, "end", True)  # from g one more (unrewarded) step
    agent.update("a", 0, 1.0, "g", False)  # entering g pays 1, not terminal
    # Q(a) = R(g) + gamma * max Q(g) = 1 + 0.5 * 0
    assert agent.q_values("a")[0] == pytest.approx(1.0)
    agent.update("g", 0, 2.0, "end2", True)  # g itself can earn 2 now: end2 is a goal too
    assert set(agent.goals) == {"g", "end2"}


def test_paper_variant_multiplies_the_pairs_on_the_path():
    agent = SPQL(n_actions=2, gamma=0.9, alpha=0.5, variant="paper", eta=0.5)
    _walk_corridor(agent)  # first pass: only Q(4, 0) = 0.5 is non-zero, then * 1.5
    assert agent.q_values(4)[0] == pytest.approx(0.75)
    assert [agent.q_values(s)[0] for s in range(4)] == [0.0] * 4  # 1.5 * 0 is 0
    agent.update(3, 0, 0.0, 4, False)  # Q(3,0) = 0.5 * 0.9 * 0.75
    agent.update(4, 0, 1.0, 5, True)  # Q(4,0) = 0.75 + 0.5 (1 - 0.75) = 0.875, then boosts
    assert agent.q_values(4)[0] == pytest.approx(0.875 * 1.5)
    assert agent.q_values(3)[0] == pytest.approx(0.5 * 0.9 * 0.75 * 1.5)


def test_paper_variant_boosts_stay_bounded():
    agent = SPQL(n_actions=1, gamma=0.9, alpha=0.5, variant="paper", eta=5.0)
    for _ in range(200):
        agent.update("s", 0, 1.0, "g", True)
    assert agent.q_values("s")[0] <= 1.0 / (1 - 0.9) + 1e-9


def test_paper_variant_never_lowers_a_value():
    # Step costs make Q negative; (1 + eta) Q would push the path's pairs below the others.
    agent = SPQL(n_actions=2, gamma=0.9, alpha=0.5, variant="paper", eta=0.5)
    agent.update(0, 1, -0.1, 1, False)  # right, toward the goal: Q(0, 1) = -0.05
    agent.update(0, 0, -0.1, 0, False)  # into the wall: Q(0, 0) = -0.05
    agent.update(1, 1, 1.0, "G", True)  # the goal: a pass over 0 -> 1 -> G
    assert agent.q_values(0) == pytest.approx([-0.05, -0.05])  # not -0.075 on the path
    assert agent.q_values(1)[1] == pytest.approx(0.5 * 1.5)  # a positive value is raised


def test_bound_variant_raises_nothing_toward_a_goal_that_does_not_pay():
    # A threshold below 0 makes a goal of an entry paying 0; the bound would be exp(0) = 1.
    for variant in ("bound", "path"):
        agent = SPQL(n_actions=2, gamma=0.9, alpha=0.1, variant=variant, reward_threshold=-0.5)
        for _ in range(3):
            agent.update(0, 0, -1.0, 1, False)
            agent.update(1, 0, 0.0, 2, True)
        assert agent.goals == [2]
        assert agent.q_values(1)[0] == pytest.approx(0.0), variant  # its true value
        assert agent.q_values(0)[0] < 0.0, variant  # a step cost and nothing after it
    assert agent.q_values(0)[0] == pytest.approx(-1.0)  # path: the model's backup, exactly


def test_rewards_at_or_below_the_threshold_make_no_goal():
    agent = SPQL(n_actions=2, reward_threshold=0.5)
    agent.update(0, 0, 0.5, 1, True)
    assert agent.goals == [] and agent.n_path_runs == 0
    agent.update(0, 0, 0.6, 2, True)
    assert agent.goals == [2] and agent.n_path_runs == 1


@pytest.mark.parametrize("gamma", [0.0, 1.0])
def test_extreme_discounts_stay_finite(gamma):
    agent = SPQL(n_actions=2, gamma=gamma)
    _walk_corridor(agent)
    values = [agent.q_values(s)[0] for s in range(5)]
    assert all(math.isfinite(v) for v in values)
    assert values[4] == pytest.approx(1.0)
    assert values[0] == pytest.approx(1.0 if gamma == 1.0 else 0.0)


def test_min_boost_stops_the_pass_far_from_the_goal():
    agent = SPQL(n_actions=1, gamma=0.5, min_boost=0.1)
    _walk_corridor(agent, length=8)
    reached = agent.shortest_paths().order
    # 0.5^k >= 0.1 for k <= 3 hops beyond the last step into the goal
    assert set(reached) == {8, 7, 6, 5, 4}
    assert agent.q_values(0)[0] == 0.0


def test_the_known_goals_are_kept_and_used_together():
    agent = SPQL(n_actions=2, gamma=0.9)
    agent.update("a", 0, 1.0, "g1", True)
    agent.update("b", 1, 1.0, "g2", True)
    agent.update("c", 0, 0.0, "a", False)
    agent.update("c", 1, 0.0, "b", False)
    agent.update("d", 0, 0.0, "b", False)
    agent.update("a", 0, 1.0, "g1", True)  # a pass from g1 finds c and d through g2 too
    assert set(agent.goals) == {"g1", "g2"}
    assert agent.q_values("d")[0] == pytest.approx(0.9)
