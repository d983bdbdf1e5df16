"""Episodes: end_episode(keep=False) undoes everything the episode learned, cheaply."""

from __future__ import annotations

import pytest

from robotd.learn import SPQL, LearnError

from .helpers import LEARNERS, random_steps


@pytest.mark.parametrize("cls", LEARNERS)
def test_a_discarded_episode_leaves_no_trace(cls):
    agent = cls(n_actions=3, seed=1)
    random_steps(agent, 300, seed=1)
    before = agent.state_dict()
    agent.begin_episode()
    random_steps(agent, 300, seed=2)  # new states, new edges, goals, model entries
    assert agent.state_dict()["q"] == before["q"]  # an open episode is not exported
    agent.end_episode(keep=False)
    after = agent.state_dict()
    for section in ("q", "ltm", "goals", "rewards", "terminals", "model"):
        assert after.get(section) == before.get(section), section
    assert agent.n_discarded == 1 and agent.n_episodes == 0
    assert after["counters"]["n_steps"] == before["counters"]["n_steps"] + 300  # work stays


@pytest.mark.parametrize("cls", LEARNERS)
def test_a_kept_episode_is_the_same_as_no_episode(cls):
    plain, journaled = cls(n_actions=3, seed=4), cls(n_actions=3, seed=4)
    random_steps(plain, 200, seed=3)
    journaled.begin_episode()
    random_steps(journaled, 200, seed=3)
    journaled.end_episode(keep=True)
    a, b = plain.state_dict(), journaled.state_dict()
    a["counters"].pop("n_episodes"), b["counters"].pop("n_episodes")
    assert a == b
    assert journaled.n_episodes == 1


def test_rollback_then_learning_again_matches_a_learner_that_never_saw_it():
    # After undoing an episode the learner must be *usable*: the same as one that skipped it
    # (up to the random stream, which the episode consumed: both skip the same draws here).
    undone, fresh = SPQL(n_actions=3, seed=9), SPQL(n_actions=3, seed=9)
    random_steps(undone, 150, seed=5)
    random_steps(fresh, 150, seed=5)
    undone.begin_episode()
    random_steps(undone, 150, seed=6)
    undone.end_episode(keep=False)
    for agent in (undone, fresh):
        agent.update(0, 1, 1.0, 19, True)
    assert undone.state_dict()["q"] == fresh.state_dict()["q"]
    assert undone.state_dict()["ltm"] == fresh.state_dict()["ltm"]
    assert len(undone.ltm) == len(fresh.ltm)


def test_rollback_restores_evicted_edges():
    agent = SPQL(n_actions=2, max_ltm_edges=30, seed=0)
    random_steps(agent, 60, seed=1, n_states=12)
    before = agent.state_dict()["ltm"]
    agent.begin_episode()
    random_steps(agent, 400, seed=2, n_states=40)  # forces evictions of old edges
    assert len(agent.ltm) <= 30
    # the committed memory, evicted edges included
    assert sorted(map(str, agent.state_dict()["ltm"])) == sorted(map(str, before))
    agent.end_episode(keep=False)
    assert sorted(map(str, agent.state_dict()["ltm"])) == sorted(map(str, before))


@pytest.mark.parametrize("cls", LEARNERS)
def test_episode_calls_out_of_order_are_errors(cls):
    agent = cls(n_actions=2)
    with pytest.raises(LearnError, match="no episode is open"):
        agent.end_episode()
    agent.begin_episode()
    assert agent.episode_open
    with pytest.raises(LearnError, match="already open"):
        agent.begin_episode()
    with pytest.raises(LearnError, match="episode is open"):
        agent.load_state_dict(agent.state_dict())
    agent.end_episode(keep=True)
    assert not agent.episode_open


@pytest.mark.parametrize("cls", LEARNERS)
def test_keep_memory_discards_the_values_but_keeps_the_observations(cls):
    agent = cls(n_actions=3, seed=1)
    random_steps(agent, 300, seed=1)
    before = agent.state_dict()
    agent.begin_episode()
    random_steps(agent, 300, seed=2)
    observed = agent.state_dict()  # the open episode is not exported: read the memory now
    agent.end_episode(keep=False, keep_memory=True)
    after = agent.state_dict()
    assert after["q"] == before["q"]  # values: as if the episode never happened
    if "ltm" in after:
        assert len(after["ltm"]) > len(before["ltm"])
    if "model" in after:
        assert len(after["model"]) > len(before["model"])
    assert observed["q"] == before["q"]
