"""Shared helpers of the learner tests: drive a learner through a small world."""

from __future__ import annotations

import numpy as np

from robotd.learn import SPQL, DynaQ, QLearning, TabularLearner

LEARNERS = [QLearning, SPQL, DynaQ]


def random_steps(agent: TabularLearner, n_steps: int, seed: int, n_states: int = 20,
                 tuple_states: bool = False) -> None:
    """``n_steps`` updates on a random world whose last state is a rewarding terminal goal."""
    rng = np.random.default_rng(seed)

    def name(i: int) -> object:
        return ("cell", i, (i % 3, "x")) if tuple_states else i

    state = 0
    for _ in range(n_steps):
        action = agent.act(name(state))
        next_state = int(rng.integers(n_states))
        done = next_state == n_states - 1
        agent.update(name(state), action, 1.0 if done else 0.0, name(next_state), done)
        state = 0 if done else next_state
