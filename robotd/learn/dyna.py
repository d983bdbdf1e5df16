"""Dyna-Q (Sutton & Barto, 2nd ed., section 8.2): Q-learning plus planning on a learned model.

After each real step the model remembers, for the (state, action) just taken, the reward, the
next state and whether it was terminal (the last outcome seen: the textbook's deterministic
model).  Then ``planning_steps`` times a previously seen (state, action) is drawn uniformly and
backed up from the model as if it had just happened.  Every backup, real or planned, counts in
``n_updates``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from robotd.learn.base import TabularLearner, check_int, check_number
from robotd.learn.codec import State, decode_state, encode_state
from robotd.learn.errors import LearnError
from robotd.learn.explore import Exploration

#: what the model predicts for a (state, action): (reward, next state, terminal)
_Outcome = tuple[float, State, bool]
_Key = tuple[State, int]


class DynaQ(TabularLearner):
    """Tabular Dyna-Q.

    Args:
        planning_steps: simulated backups per real step (``n`` in the textbook), >= 0.  With 0
            this is Q-learning.  10 lies between the textbook's 5 and 50; each planned backup
            costs as much as a real one.
        (others): as :class:`~robotd.learn.base.TabularLearner`.
    """

    kind = "dyna"

    def __init__(self, n_actions: int, *, alpha: float = 0.1, gamma: float = 0.95,
                 epsilon: float = 0.1, seed: int | None = 0, exploration: Exploration = "epsilon",
                 temperature: float = 0.1, q_init: float = 0.0, planning_steps: int = 10) -> None:
        super().__init__(n_actions, alpha=alpha, gamma=gamma, epsilon=epsilon, seed=seed,
                         exploration=exploration, temperature=temperature, q_init=q_init)
        self.planning_steps = check_int("planning_steps", planning_steps, 0)
        self._model: dict[_Key, _Outcome] = {}
        # The keys again, in a list, so that a uniform draw is O(1); _where maps key -> index.
        self._keys: list[_Key] = []
        self._where: dict[_Key, int] = {}
        self._journal: dict[_Key, _Outcome | None] | None = None

    def params(self) -> dict[str, Any]:
        """The constructor's parameters."""
        return {**super().params(), "planning_steps": self.planning_steps}

    def _learn(self, state: State, action: int, reward: float, next_state: State,
               done: bool) -> None:
        self._backup(state, action, reward, next_state, done)
        key = (state, action)
        journal = self._journal
        old = self._model.get(key)
        if old is None:
            self._keys.append(key)
            self._where[key] = len(self._keys) - 1
        if journal is not None and key not in journal:
            journal[key] = old
        self._model[key] = (reward, next_state, done)
        keys, model, uniform, backup = self._keys, self._model, self._uniform, self._backup
        n_keys = len(keys)
        for _ in range(self.planning_steps):
            s, a = keys[min(int(uniform() * n_keys), n_keys - 1)]
            r, s2, terminal = model[(s, a)]
            backup(s, a, r, s2, terminal, visit=False)

    def model(self, state: State, action: int) -> _Outcome | None:
        """What the model predicts for ``action`` in ``state``, or None if never tried."""
        return self._model.get((state, action))

    # --- episodes -----------------------------------------------------------------------------

    def _begin_extra(self) -> None:
        self._journal = {}

    def _commit_extra(self) -> None:
        self._journal = None

    def _rollback_extra(self) -> None:
        journal, self._journal = self._journal, None
        for key, old in (journal or {}).items():
            if old is not None:
                self._model[key] = old
                continue
            del self._model[key]
            # Swap-remove from the key list, keeping _where consistent.
            index = self._where.pop(key)
            last = self._keys.pop()
            if last != key:
                self._keys[index] = last
                self._where[last] = index

    # --- plain data ---------------------------------------------------------------------------

    def _export_extra(self) -> dict[str, Any]:
        journal = self._journal or {}
        rows: list[list[object]] = []
        for key in self._keys:
            outcome = journal[key] if key in journal else self._model[key]
            if outcome is None:
                continue
            reward, next_state, done = outcome
            rows.append([encode_state(key[0]), key[1], reward, encode_state(next_state), done])
        return {"model": rows}

    def _parse_extra(self, data: Mapping[str, Any]) -> Callable[[], None]:
        rows = data.get("model", [])
        if not isinstance(rows, list):
            raise LearnError(f"model: expected a list, got {type(rows).__name__}")
        model: dict[_Key, _Outcome] = {}
        for i, row in enumerate(rows):
            if not (isinstance(row, list | tuple) and len(row) == 5):
                raise LearnError(f"model[{i}]: expected [s, a, r, s', done], got {row!r:.80}")
            state, action, reward, next_state, done = row
            if not (type(action) is int and 0 <= action < self.n_actions):
                raise LearnError(f"model[{i}]: action {action!r} out of range")
            reward = check_number(f"model[{i}] reward", reward, math.isfinite, "finite")
            if not isinstance(done, bool):
                raise LearnError(f"model[{i}]: done {done!r} is not a bool")
            model[(decode_state(state, f"model[{i}]"), action)] = (
                reward, decode_state(next_state, f"model[{i}]"), done)

        def install() -> None:
            self._model = model
            self._keys = list(model)
            self._where = {key: i for i, key in enumerate(self._keys)}

        return install
