"""The claim, policed: SPQL learns a near-optimal policy in fewer episodes than Q-learning and
in no more than Dyna-Q, with fewer value updates than Dyna-Q (a few seeds; the benchmark has
20).  Also: Dyna-Q without planning is Q-learning, step for step.

The slippery maze gets 20 seeds: its runs are bimodal (a learner either settles on the best
route within a few episodes or keeps a worse one to the episode limit), so the median of 5
seeds flips with the random streams; measured for every learner over 20 seeds and two sets of
streams (docs/learning.md)."""

from __future__ import annotations

import statistics

import pytest

from robotd.learn import SPQL, DynaQ, QLearning
from robotd.learn.envs import DYNA_MAZE, FOUR_ROOMS, GridWorld
from robotd.learn.evaluate import optimal_steps, run_episode, train

SEEDS = range(5)


def _median_runs(env, make, max_episodes, seeds=SEEDS):
    optimum = optimal_steps(env)
    runs = [train(env, make(seed), max_episodes=max_episodes, max_steps=20_000,
                  optimum=optimum, seed=seed) for seed in seeds]
    episodes = statistics.median(r.episodes or max_episodes + 1 for r in runs)
    updates = statistics.median(r.value_updates for r in runs)
    return episodes, updates


@pytest.mark.parametrize(("layout", "slip", "max_episodes", "seeds"), [
    (DYNA_MAZE, 0.0, 60, SEEDS), (FOUR_ROOMS, 0.0, 60, SEEDS), (DYNA_MAZE, 0.2, 80, range(20))])
def test_spql_beats_q_learning_and_matches_dyna_q(layout, slip, max_episodes, seeds):
    env = GridWorld(layout, slip=slip)
    spql = _median_runs(env, lambda s: SPQL(n_actions=4, seed=s), max_episodes, seeds)
    q = _median_runs(env, lambda s: QLearning(n_actions=4, seed=s), max_episodes, seeds)
    dyna = _median_runs(env, lambda s: DynaQ(n_actions=4, seed=s), max_episodes, seeds)
    assert spql[0] < q[0]
    assert spql[0] <= dyna[0]
    assert spql[1] < dyna[1]


def test_the_paper_variant_is_no_faster_than_the_default():
    env = GridWorld(DYNA_MAZE)
    default = _median_runs(env, lambda s: SPQL(n_actions=4, seed=s), 40)
    paper = _median_runs(env, lambda s: SPQL(n_actions=4, seed=s, variant="paper"), 40)
    assert default[0] < paper[0]


def test_dyna_without_planning_is_q_learning():
    env = GridWorld(DYNA_MAZE)
    q, dyna = QLearning(n_actions=4, seed=3), DynaQ(n_actions=4, seed=3, planning_steps=0)
    for agent in (q, dyna):
        env.reset(seed=3)
        for _ in range(5):
            run_episode(env, agent, 2000)
    assert q.state_dict()["q"] == dyna.state_dict()["q"]
    assert q.n_updates == dyna.n_updates


def test_dyna_planning_counts_updates_but_not_visits():
    agent = DynaQ(n_actions=2, planning_steps=7)
    agent.update(0, 1, 1.0, 1, True)
    agent.update(1, 0, 0.0, 0, False)
    assert agent.n_updates == 2 * 8
    assert sum(agent.visits(0)) + sum(agent.visits(1)) == 2
    assert agent.model(0, 1) == (1.0, 1, True)
