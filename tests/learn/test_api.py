"""The learners' public API: construction, acting, validation, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotd.errors import RobotdError
from robotd.learn import SPQL, DynaQ, LearnError, QLearning

LEARNERS = [QLearning, SPQL, DynaQ]


@pytest.mark.parametrize("cls", LEARNERS)
def test_the_documented_call_works(cls):
    agent = cls(n_actions=4, alpha=0.1, gamma=0.95, epsilon=0.1, seed=0)
    a = agent.act("s0")
    assert isinstance(a, int) and 0 <= a < 4
    agent.update("s0", a, 0.0, "s1", False)
    agent.update("s1", 2, 1.0, "goal", True)
    # Q-learning moves alpha of the way; SPQL's pass and Dyna's planning go farther.
    assert agent.q_values("s1")[2] >= 0.1 - 1e-12
    assert max(agent.q_values("s1")[:2] + agent.q_values("s1")[3:]) == 0.0
    assert agent.greedy("s1") == 2
    assert agent.act("s1", explore=False) == 2
    assert agent.n_steps == 2
    assert agent.n_updates >= 2
    assert agent.visits("s1") == [0, 0, 1, 0]


@pytest.mark.parametrize("cls", LEARNERS)
def test_unseen_states_read_as_q_init(cls):
    agent = cls(n_actions=3, q_init=0.25)
    assert agent.q_values(("never", 1)) == [0.25] * 3
    assert agent.visits(("never", 1)) == [0, 0, 0]
    assert agent.greedy(("never", 1)) == 0  # ties: the lowest index
    assert len(agent) == 0  # reading creates nothing


def test_q_values_is_a_copy():
    agent = QLearning(n_actions=2)
    agent.update(0, 1, 1.0, 1, True)
    values = agent.q_values(0)
    values[1] = 99.0
    assert agent.q_values(0)[1] == pytest.approx(0.1)


def test_run_mode_breaks_ties_at_random_and_greedy_does_not():
    agent = QLearning(n_actions=4, seed=3)
    picks = {agent.act("unseen", explore=False) for _ in range(200)}
    assert picks == {0, 1, 2, 3}
    assert {agent.greedy("unseen") for _ in range(20)} == {0}


def test_epsilon_zero_is_greedy_and_epsilon_one_is_uniform():
    greedy = QLearning(n_actions=4, epsilon=0.0, seed=1)
    greedy.update("s", 3, 1.0, "t", True)
    assert {greedy.act("s") for _ in range(200)} == {3}
    uniform = QLearning(n_actions=4, epsilon=1.0, seed=1)
    uniform.update("s", 3, 1.0, "t", True)
    counts = np.bincount([uniform.act("s") for _ in range(4000)], minlength=4)
    assert counts.min() > 850  # ~1000 each


def test_softmax_prefers_higher_values_by_temperature():
    agent = QLearning(n_actions=2, exploration="softmax", temperature=0.1, seed=2, alpha=1.0)
    agent.update("s", 1, 0.2, "t", True)  # Q = [0, 0.2]: odds exp(2) ~ 7.4 : 1
    picks = [agent.act("s") for _ in range(5000)]
    share = sum(picks) / len(picks)
    assert share == pytest.approx(math.exp(2) / (1 + math.exp(2)), abs=0.03)
    hot = QLearning(n_actions=2, exploration="softmax", temperature=100.0, seed=2, alpha=1.0)
    hot.update("s", 1, 0.2, "t", True)
    assert sum(hot.act("s") for _ in range(5000)) / 5000 == pytest.approx(0.5, abs=0.03)


def test_softmax_survives_huge_values():
    agent = QLearning(n_actions=3, exploration="softmax", temperature=1e-3, alpha=1.0)
    agent.update("s", 2, 1e6, "t", True)
    assert agent.act("s") == 2


def _trajectory(cls, seed, **kwargs):
    agent = cls(n_actions=4, seed=seed, **kwargs)
    rng = np.random.default_rng(0)  # the same world for every agent
    state, actions = 0, []
    for _ in range(500):
        action = agent.act(state)
        actions.append(action)
        next_state = int(rng.integers(30))
        agent.update(state, action, float(next_state == 29), next_state, next_state == 29)
        state = 0 if next_state == 29 else next_state
    return actions, agent.state_dict()["q"]


@pytest.mark.parametrize("cls", LEARNERS)
@pytest.mark.parametrize("exploration", ["epsilon", "softmax"])
def test_a_seed_makes_a_learner_deterministic(cls, exploration):
    assert _trajectory(cls, 5, exploration=exploration) == \
        _trajectory(cls, 5, exploration=exploration)
    assert _trajectory(cls, 5, exploration=exploration)[0] != \
        _trajectory(cls, 6, exploration=exploration)[0]


@pytest.mark.parametrize("cls", LEARNERS)
@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"n_actions": 0}, "n_actions = 0"),
    ({"n_actions": -1}, "n_actions"),
    ({"n_actions": 2.5}, "n_actions"),
    ({"n_actions": True}, "n_actions"),
    ({"alpha": 0.0}, "alpha = 0.0: must be in (0, 1]"),
    ({"alpha": 1.5}, "alpha"),
    ({"alpha": math.nan}, "alpha"),
    ({"alpha": "0.1"}, "alpha"),
    ({"gamma": -0.1}, "gamma"),
    ({"gamma": 1.01}, "gamma"),
    ({"gamma": math.inf}, "gamma"),
    ({"epsilon": 1.5}, "epsilon"),
    ({"temperature": 0.0}, "temperature"),
    ({"q_init": math.nan}, "q_init"),
    ({"exploration": "greedy"}, "exploration"),
    ({"seed": -1}, "seed"),
])
def test_bad_parameters_are_clear_errors(cls, kwargs, fragment):
    args = {"n_actions": 4, **kwargs}
    with pytest.raises(LearnError, match=None) as info:
        cls(**args)
    assert fragment in str(info.value)
    assert isinstance(info.value, RobotdError) and isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"variant": "fig3"}, "variant"),
    ({"eta": 0.0}, "eta"),
    ({"eta": 1.5}, "eta"),
    ({"variant": "paper", "eta": -0.5}, "eta"),
    ({"max_ltm_edges": 0}, "max_ltm_edges"),
    ({"min_boost": 0.0}, "min_boost"),
    ({"reward_threshold": math.nan}, "reward_threshold"),
    ({"reliability_weighted": "no"}, "reliability_weighted = 'no': must be a bool"),
])
def test_bad_spql_parameters(kwargs, fragment):
    with pytest.raises(LearnError, match=fragment):
        SPQL(n_actions=4, **kwargs)


def test_bad_planning_steps():
    with pytest.raises(LearnError, match="planning_steps"):
        DynaQ(n_actions=4, planning_steps=-1)


@pytest.mark.parametrize("cls", LEARNERS)
@pytest.mark.parametrize(("step", "fragment"), [
    (("s", 4, 0.0, "t", False), "action = 4: out of range 0..3"),
    (("s", -1, 0.0, "t", False), "out of range"),
    (("s", 1.0, 0.0, "t", False), "action = 1.0: must be an int"),
    (("s", True, 0.0, "t", False), "action = True"),
    (("s", 1, math.nan, "t", False), "reward = nan"),
    (("s", 1, math.inf, "t", False), "reward = inf"),
    (("s", 1, -math.inf, "t", False), "reward"),
    (("s", 1, "1", "t", False), "reward"),
    (("s", 1, None, "t", False), "reward"),
    ((["s"], 1, 0.0, "t", False), "state ['s'] is not hashable"),
    (("s", 1, 0.0, {"t": 1}, False), "next_state {'t': 1} is not hashable"),
    # terminal: next_state is never looked up, but a refused step must still change nothing
    (("s", 1, 0.0, ["x"], True), "next_state ['x'] is not hashable"),
    (("s", 1, 0.0, np.array([1, 2]), True), "is not hashable"),
    (("s", 1, 0.0, "t", "no"), "done = 'no': must be a bool"),
    (("s", 1, 0.0, "t", None), "done = None"),
])
def test_bad_steps_are_clear_errors_and_change_nothing(cls, step, fragment):
    agent = cls(n_actions=4, seed=0, **({"max_ltm_edges": 3} if cls is SPQL else {}))
    agent.update("s", 0, 1.0, "t", True)
    before = agent.state_dict()
    with pytest.raises(LearnError) as info:
        agent.update(*step)
    assert fragment in str(info.value)
    assert agent.state_dict() == before
    for i in range(6):  # and it goes on learning (and saving) as before
        agent.update(i, 1, 0.0, i + 1, False)
    agent.state_dict()


def test_done_may_be_an_int_or_a_numpy_bool():
    agent = QLearning(n_actions=2, alpha=1.0)
    agent.update("s", 0, 1.0, "t", 1)
    agent.update("s", 1, 1.0, "t", np.bool_(True))
    assert agent.q_values("s") == [1.0, 1.0]


def test_unhashable_state_in_act():
    with pytest.raises(LearnError, match="not hashable"):
        QLearning(n_actions=2).act([1, 2])


def test_numpy_scalars_are_accepted():
    agent = SPQL(n_actions=4)
    agent.update(np.int64(3), np.int64(2), np.float32(1.0), np.int64(4), np.bool_(True))
    assert agent.q_values(3)[2] == pytest.approx(1.0)  # the pass: one certain hop to the goal
    assert agent.state_dict()["q"][0][0] == 3


def test_repr_names_the_parameters():
    text = repr(SPQL(n_actions=3, seed=7))
    assert text.startswith("SPQL(n_actions=3") and "seed=7" in text and "variant='path'" in text
