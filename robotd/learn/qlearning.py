"""Plain one-step Q-learning (Watkins), the baseline SPQL and Dyna-Q are measured against."""

from __future__ import annotations

from robotd.learn.base import TabularLearner
from robotd.learn.codec import State


class QLearning(TabularLearner):
    """Tabular Q-learning: ``Q(s,a) += alpha [r + gamma max_a' Q(s',a') - Q(s,a)]``.

    Parameters as :class:`~robotd.learn.base.TabularLearner`; the defaults (``q_init=0``,
    epsilon-greedy with ``epsilon=0.1``) are the initialisation the paper's SPQL starts from,
    so that a comparison measures the shortest-path boost and nothing else.
    """

    kind = "q"

    def _learn(self, state: State, action: int, reward: float, next_state: State,
               done: bool) -> None:
        self._backup(state, action, reward, next_state, done)
