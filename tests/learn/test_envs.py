"""The benchmark's problems and their exact evaluation."""

from __future__ import annotations

import math

import pytest

from robotd.learn import LearnError
from robotd.learn.envs import DYNA_MAZE, Chain, GridWorld, standard_envs
from robotd.learn.evaluate import optimal_steps, policy_steps


@pytest.mark.parametrize(("name", "optimum"), [
    ("open-10x10", 18), ("dyna-maze", 14), ("four-rooms", 20), ("chain-20", 19)])
def test_known_optima(name, optimum):
    env = next(e for e in standard_envs() if e.name == name)
    assert optimal_steps(env) == pytest.approx(optimum)


def test_slip_makes_the_optimum_longer_and_transitions_sum_to_one():
    env = GridWorld(DYNA_MAZE, slip=0.2)
    assert 14 < optimal_steps(env) < 25
    for state in env.states():
        for action in range(4):
            assert sum(p for p, *_ in env.transitions(state, action)) == pytest.approx(1.0)


def test_the_discounted_optimum_is_near_the_fewest_steps():
    # The learners maximise discounted reward, the benchmark counts steps: on the slippery
    # maze the gamma-optimal policy must pass the 10 % test, or the test would be unfair.
    env = GridWorld(DYNA_MAZE, slip=0.2)
    gamma, values = 0.95, dict.fromkeys(env.states(), 0.0)

    def q(state, action):
        return sum(p * (r + (0.0 if done else gamma * values[s2]))
                   for p, s2, r, done in env.transitions(state, action))

    for _ in range(500):
        for state in env.states():
            values[state] = max(q(state, a) for a in range(4))
    policy = {s: max(range(4), key=lambda a, s=s: q(s, a)) for s in env.states()}
    assert policy_steps(env, policy.__getitem__) <= 1.1 * optimal_steps(env)


def test_policy_steps_of_simple_policies():
    chain = Chain(5)
    assert policy_steps(chain, lambda s: s % 2) == 4  # always the "right" action
    assert policy_steps(chain, lambda s: 0) == math.inf  # stuck between 1 and 2
    grid = GridWorld(["S.G"])
    assert policy_steps(grid, lambda s: 1) == 2
    assert policy_steps(grid, lambda s: 0) == math.inf  # bumping into the wall forever


def test_steps_follow_the_model_and_the_seed():
    env = GridWorld(DYNA_MAZE, slip=0.5)
    runs = []
    for _ in range(2):
        env.reset(seed=11)
        runs.append([env.step(1) for _ in range(30)])
    assert runs[0] == runs[1]
    env.reset(seed=12)
    assert [env.step(1) for _ in range(30)] != runs[0]


def test_goal_pays_and_ends():
    env = GridWorld(["SG"])
    assert env.reset() == 0
    assert env.step(3) == (0, 0.0, False)
    assert env.step(1) == (1, 1.0, True)


@pytest.mark.parametrize("layout", [[], ["S.", "."], ["..", ".."], ["SS", "GG"]])
def test_bad_layouts(layout):
    with pytest.raises(LearnError):
        GridWorld(layout)


def test_bad_slip_and_chain():
    with pytest.raises(LearnError, match="slip"):
        GridWorld(["SG"], slip=1.0)
    with pytest.raises(LearnError, match="length"):
        Chain(1)
