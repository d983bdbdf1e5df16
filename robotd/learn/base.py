"""What every tabular learner shares: parameters, action selection, episodes, plain tables.

A learner sees a discrete problem only through ``act(state)`` and ``update(state, action,
reward, next_state, done)``: states are any hashable values, actions are ``0..n_actions-1``.
Subclasses implement :meth:`TabularLearner._learn` (one real step) and, if they keep more
than the Q table, the hooks that journal, export and load it.
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Callable, Hashable, Mapping
from typing import Any, ClassVar

from robotd.learn.codec import State
from robotd.learn.errors import LearnError
from robotd.learn.explore import (
    Exploration,
    Uniforms,
    epsilon_greedy,
    greedy_index,
    greedy_random_tie,
    softmax,
)
from robotd.learn.table import QTable

#: the ``format`` field of :meth:`TabularLearner.state_dict` (docs/learning.md)
STATE_FORMAT = "robotd.learn/1"


def check_number(name: str, value: object, ok: Callable[[float], bool], expected: str) -> float:
    """``value`` as a float if it is a real number and ``ok(value)``, else a LearnError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise LearnError(f"{name} = {value!r}: must be a real number, {expected}")
    number = float(value)
    if not ok(number):  # NaN fails every range test, so it lands here too
        raise LearnError(f"{name} = {value!r}: must be {expected}")
    return number


def check_int(name: str, value: object, minimum: int) -> int:
    """``value`` if it is an integer (not a bool) of at least ``minimum``, else a LearnError."""
    if isinstance(value, bool):
        raise LearnError(f"{name} = {value!r}: must be an integer >= {minimum}")
    try:
        number = operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise LearnError(f"{name} = {value!r}: must be an integer >= {minimum}") from None
    if number < minimum:
        raise LearnError(f"{name} = {value!r}: must be an integer >= {minimum}")
    return number


class TabularLearner:
    """A value-based learner over a table ``Q(s, a)``; see the subclasses.

    Args:
        n_actions: how many actions (``0..n_actions-1``); at least 1.
        alpha: step size in (0, 1].
        gamma: discount factor in [0, 1].
        epsilon: probability of a random action with ``exploration="epsilon"``, in [0, 1].
        seed: seed of the learner's one random generator (None: fresh entropy).
        exploration: ``"epsilon"`` (epsilon-greedy) or ``"softmax"`` (Boltzmann).
        temperature: softmax temperature, > 0, in units of Q.
        q_init: the value of every (state, action) before it is first updated.
    """

    kind: ClassVar[str] = "tabular"

    def __init__(self, n_actions: int, *, alpha: float = 0.1, gamma: float = 0.95,
                 epsilon: float = 0.1, seed: int | None = 0, exploration: Exploration = "epsilon",
                 temperature: float = 0.1, q_init: float = 0.0) -> None:
        self.n_actions = check_int("n_actions", n_actions, 1)
        self.alpha = check_number("alpha", alpha, lambda x: 0 < x <= 1, "in (0, 1]")
        self.gamma = check_number("gamma", gamma, lambda x: 0 <= x <= 1, "in [0, 1]")
        self.epsilon = check_number("epsilon", epsilon, lambda x: 0 <= x <= 1, "in [0, 1]")
        self.temperature = check_number("temperature", temperature,
                                        lambda x: 0 < x < math.inf, "> 0 and finite")
        self.q_init = check_number("q_init", q_init, math.isfinite, "finite")
        if exploration not in ("epsilon", "softmax"):
            raise LearnError(f"exploration = {exploration!r}: must be 'epsilon' or 'softmax'")
        self.exploration: Exploration = exploration
        if seed is not None:
            seed = check_int("seed", seed, 0)
        self.seed = seed
        self._uniform = Uniforms(seed)
        self._table = QTable(self.n_actions, self.q_init)
        self._default_row = [self.q_init] * self.n_actions  # read-only: unseen states
        self._episode_open = False
        #: value writes: Q-learning backups, planning backups, path boosts (work, not undone)
        self.n_updates = 0
        #: calls of :meth:`update`, i.e. real environment steps (not undone either)
        self.n_steps = 0
        #: episodes ended with ``keep=True`` / ``keep=False``
        self.n_episodes = 0
        self.n_discarded = 0

    # --- acting -------------------------------------------------------------------------------

    def _row(self, state: State) -> list[float]:
        try:
            row = self._table.get(state)
        except TypeError:
            raise LearnError(f"state {state!r} is not hashable") from None
        return self._default_row if row is None else row

    def act(self, state: State, explore: bool = True) -> int:
        """The action to take in ``state``: exploring (learning mode) or greedy (run mode).

        With ``explore=False`` this is the run mode of the paper: the action of highest value,
        ties broken at random (so a robot on an unlearned state does not always turn left).
        """
        row = self._row(state)
        if not explore:
            return greedy_random_tie(row, self._uniform)
        if self.exploration == "softmax":
            return softmax(row, self.temperature, self._uniform)
        return epsilon_greedy(row, self.epsilon, self._uniform)

    def greedy(self, state: State) -> int:
        """The action of highest value; ties go to the lowest index (no randomness used)."""
        return greedy_index(self._row(state))

    def q_values(self, state: State) -> list[float]:
        """A copy of ``Q(state, a)`` for every action (``q_init`` each for an unseen state)."""
        return self._row(state).copy()

    def visits(self, state: State) -> list[int]:
        """How often each action was updated from ``state`` (as committed or in the episode)."""
        self._row(state)  # the hashability check
        return self._table.visits(state)

    def __len__(self) -> int:
        """How many states have a row in the table."""
        return len(self._table)

    # --- learning -----------------------------------------------------------------------------

    def update(self, state: State, action: int, reward: float, next_state: State,
               done: bool) -> None:
        """Learn from one step: ``action`` in ``state`` gave ``reward`` and led to ``next_state``.

        ``done`` means ``next_state`` is terminal (nothing follows it); a time limit is not.
        """
        if type(action) is not int or not 0 <= action < self.n_actions:
            action = self._check_action(action)
        if type(reward) is not float:
            reward = check_number("reward", reward, math.isfinite, "finite")
        elif not math.isfinite(reward):
            raise LearnError(f"reward = {reward!r}: must be finite")
        if type(done) is not bool:  # an int or a numpy bool from an environment, say
            done = _check_done(done)  # type: ignore[unreachable]
        try:  # before anything changes: a refused step must leave the learner as it was
            hash(state)
            hash(next_state)
        except TypeError:
            for which, value in (("state", state), ("next_state", next_state)):
                if not isinstance(value, Hashable) or _unhashable(value):
                    raise LearnError(f"{which} {value!r} is not hashable") from None
            raise
        self._learn(state, action, reward, next_state, done)
        self.n_steps += 1

    def _check_action(self, action: object) -> int:
        if isinstance(action, bool):
            raise LearnError(f"action = {action!r}: must be an int in 0..{self.n_actions - 1}")
        try:
            index = operator.index(action)  # type: ignore[arg-type]
        except TypeError:
            raise LearnError(
                f"action = {action!r}: must be an int in 0..{self.n_actions - 1}") from None
        if not 0 <= index < self.n_actions:
            raise LearnError(f"action = {action!r}: out of range 0..{self.n_actions - 1}")
        return index

    def _learn(self, state: State, action: int, reward: float, next_state: State,
               done: bool) -> None:
        raise NotImplementedError

    def _backup(self, state: State, action: int, reward: float, next_state: State,
                done: bool, *, visit: bool = True) -> None:
        """The Q-learning backup ``Q(s,a) += alpha [r + gamma max Q(s',.) - Q(s,a)]``.

        ``visit`` counts it in the visit counts: real steps do, simulated ones (planning) do
        not, so that the counts stay the experience a merge of two robots weighs.
        """
        table = self._table
        target = reward if done else reward + self.gamma * table.max_value(next_state)
        q_row, v_row = table.rows(state)
        q_row[action] += self.alpha * (target - q_row[action])
        if visit:
            v_row[action] += 1
        self.n_updates += 1

    # --- episodes -----------------------------------------------------------------------------

    @property
    def episode_open(self) -> bool:
        """Whether :meth:`begin_episode` was called and :meth:`end_episode` not yet."""
        return self._episode_open

    def begin_episode(self) -> None:
        """Start recording every change, so that :meth:`end_episode` can undo the episode."""
        if self._episode_open:
            raise LearnError("begin_episode: an episode is already open (end it first)")
        self._table.begin()
        self._begin_extra()
        self._episode_open = True

    def end_episode(self, keep: bool = True, *, keep_memory: bool = False) -> None:
        """Close the episode: keep what it learned, or (``keep=False``) undo all of it.

        Undoing restores the values, visit counts and memories exactly as they were at
        :meth:`begin_episode`; the work counters (``n_updates``, ``n_steps``) stay, because the
        work was done.  With ``keep_memory=True`` an undone episode's *observations* stay
        (SPQL's LTM, rewards and goals; Dyna-Q's model) while its values go: what the world
        did is true even of a failed trial, what the agent concluded from it is not kept.
        """
        if not self._episode_open:
            raise LearnError("end_episode: no episode is open (call begin_episode first)")
        if keep:
            self._table.commit()
            self._commit_extra()
            self.n_episodes += 1
        else:
            self._table.rollback()
            if keep_memory:
                self._commit_extra()
            else:
                self._rollback_extra()
            self.n_discarded += 1
        self._episode_open = False

    def _begin_extra(self) -> None:
        """Start journaling what the subclass keeps besides the Q table."""

    def _commit_extra(self) -> None:
        """Keep the subclass's journaled changes."""

    def _rollback_extra(self) -> None:
        """Undo the subclass's journaled changes."""

    # --- plain data ---------------------------------------------------------------------------

    def params(self) -> dict[str, Any]:
        """The constructor's parameters (the seed too), as plain data."""
        return {"alpha": self.alpha, "gamma": self.gamma, "epsilon": self.epsilon,
                "seed": self.seed, "exploration": self.exploration,
                "temperature": self.temperature, "q_init": self.q_init}

    def state_dict(self) -> dict[str, Any]:
        """Everything learned, as plain msgpack-able data (see docs/learning.md).

        While an episode is open this is the table as it was at :meth:`begin_episode`: an
        autosave never stores half an episode that may yet be undone.
        """
        data: dict[str, Any] = {
            "format": STATE_FORMAT,
            "kind": self.kind,
            "n_actions": self.n_actions,
            "params": self.params(),
            "counters": {"n_updates": self.n_updates, "n_steps": self.n_steps,
                         "n_episodes": self.n_episodes, "n_discarded": self.n_discarded},
            "q": self._table.export(),
        }
        data.update(self._export_extra())
        return data

    def load_state_dict(self, data: Mapping[str, Any]) -> None:
        """Replace what was learned with ``data`` (from :meth:`state_dict`, maybe merged).

        Everything is checked before anything changes: a bad table raises LearnError and leaves
        the learner as it was.  The learner's parameters stay those it was built with.  Tables
        of another learner kind load too (their Q values; parts this learner lacks are ignored,
        parts that are missing start empty).
        """
        if self._episode_open:
            raise LearnError("load_state_dict: an episode is open (end it first)")
        if not isinstance(data, Mapping):
            raise LearnError(f"learner table: expected a mapping, got {type(data).__name__}")
        if data.get("format") != STATE_FORMAT:
            raise LearnError(f"learner table: format {data.get('format')!r} is not "
                             f"{STATE_FORMAT!r}")
        if data.get("n_actions") != self.n_actions:
            raise LearnError(f"learner table: made for n_actions={data.get('n_actions')!r}, "
                             f"this learner has {self.n_actions}")
        q, visits = QTable.parse(data.get("q", []), self.n_actions)
        counters = data.get("counters", {})
        if not isinstance(counters, Mapping):
            raise LearnError("learner table: counters must be a mapping")
        parsed_counters = {name: check_int(f"counters.{name}", counters.get(name, 0), 0)
                           for name in ("n_updates", "n_steps", "n_episodes", "n_discarded")}
        install_extra = self._parse_extra(data)
        # Nothing has changed so far; from here on nothing can fail.
        self._table.replace(q, visits)
        install_extra()
        for name, value in parsed_counters.items():
            setattr(self, name, value)

    def _export_extra(self) -> dict[str, Any]:
        """The subclass's sections of :meth:`state_dict`."""
        return {}

    def _parse_extra(self, data: Mapping[str, Any]) -> Callable[[], None]:
        """Check the subclass's sections of ``data``; return the function that installs them."""
        return lambda: None

    def __repr__(self) -> str:
        params = ", ".join(f"{key}={value!r}" for key, value in self.params().items())
        return f"{type(self).__name__}(n_actions={self.n_actions}, {params})"


def _check_done(done: object) -> bool:
    """``done`` as a bool from an int 0 or 1 or a numpy bool (what an environment may return)."""
    if isinstance(done, int) and done in (0, 1):
        return bool(done)
    try:
        import numpy as np

        if isinstance(done, np.bool_):
            return bool(done)
    except ImportError:  # pragma: no cover - numpy is a dependency
        pass
    raise LearnError(f"done = {done!r}: must be a bool")


def _unhashable(value: object) -> bool:
    try:
        hash(value)
    except TypeError:
        return True
    return False
