"""Tabular learners for any discrete problem: Q-learning, SPQL, Dyna-Q, and the LTM graph.

States are any hashable values (ints, strs or tuples of those if the table is to be saved);
actions are ``0..n_actions-1``.  Nothing here knows about robots, and nothing imports OpenCV::

    agent = SPQL(n_actions=4, alpha=0.1, gamma=0.95, epsilon=0.1, seed=0)
    a = agent.act(state)
    agent.update(state, a, reward, next_state, done)

See docs/learning.md for the algorithms, the parameters and the plain table format.
"""

from robotd.learn.base import STATE_FORMAT, TabularLearner
from robotd.learn.dyna import DynaQ
from robotd.learn.errors import LearnError
from robotd.learn.ltm import LTM, ShortestPaths
from robotd.learn.qlearning import QLearning
from robotd.learn.spql import SPQL

__all__ = ["LTM", "SPQL", "STATE_FORMAT", "DynaQ", "LearnError", "QLearning", "ShortestPaths",
           "TabularLearner"]
