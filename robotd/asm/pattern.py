"""Action patterns: tables of (sensory state, motor action, reliability) tuples (paper III.C).

An action pattern maps the sensory state it reads to one of the primitive motor actions.  A
*learned* pattern keeps its tuples in a tabular learner (:mod:`robotd.learn`): the learner's
``Q(s, a)`` is the reliability of the tuple (s, a).  Its two modes are the paper's:

* run mode: the tuples whose sensory state equals the current one are selected; one tuple is
  performed; among several, the one of highest reliability (ties at random, so an unlearned
  state does not always turn the same way);
* learning mode: among several, the action is chosen by the exploration strategy (epsilon-
  greedy or softmax over the reliabilities), and on a reward signal the reliabilities are
  updated by SPQL (or Q-learning / Dyna-Q, for comparison).

A *hand-coded* pattern has the same interface with a fixed rule in place of the table.  Each
pattern also names its *reward state*: the situation in which the robot rewards itself for
the pattern (a human observer cannot perceive state exactly as the robot does, IV.D).
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Hashable, Mapping
from typing import Any

from robotd.asm.percept import Percept
from robotd.learn.base import TabularLearner
from robotd.records import record

StateFn = Callable[[Percept], Hashable]
RewardFn = Callable[[Percept], bool]


class ActionPattern(abc.ABC):
    """One action pattern: its sensory state, its reward state, and its choice of action."""

    learned: bool = False

    def __init__(self, name: str, state_fn: StateFn, reward_fn: RewardFn) -> None:
        self.name = name
        self._state_fn = state_fn
        self._reward_fn = reward_fn

    def state(self, percept: Percept) -> Hashable:
        """The pattern's sensory state in this percept."""
        return self._state_fn(percept)

    #: the pattern's failure state, if it has one (see :meth:`failed`)
    failure_fn: RewardFn | None = None

    def reached(self, percept: Percept) -> bool:
        """Whether the percept is this pattern's reward state."""
        return self._reward_fn(percept)

    def failed(self, percept: Percept) -> bool:
        """Whether the percept is a state in which the pattern has failed its purpose.

        ``move-to-the-position`` fails when it runs into the box (it would push it away from
        where it was walking to).  A failure ends the firing as a terminal transition without
        reward: the learner learns that the action leads nowhere.
        """
        return self.failure_fn is not None and self.failure_fn(percept)

    @abc.abstractmethod
    def choose(self, percept: Percept, state: Hashable, explore: bool) -> int | str:
        """The primitive to perform: an index into the primitive set, or a name."""

    def learn(self, state: Hashable, action: int, reward: float, next_state: Hashable,
              done: bool) -> None:
        """Update the tuples' reliabilities (learned patterns only)."""

    def begin_episode(self) -> None:
        """A trial begins (learned patterns journal it, to discard a failed one)."""

    def end_episode(self, keep: bool) -> None:
        """A trial ended; ``keep=False`` discards what it taught (an escape)."""

    def reset(self) -> None:
        """Forget transient state (e.g. a sweep in progress), not what was learned."""

    def head(self, percept: Percept) -> tuple[float, float] | None:
        """The head angles this pattern wants, or None to let the gaze controller choose."""
        return None

    def table_size(self) -> int:
        """How many sensory states have tuples (0 for a hand-coded pattern)."""
        return 0


@record(frozen=True)
class Mirror:
    """A pattern's left-right mirror image: of its sensory states and of the primitives."""

    state: Callable[[Hashable], Hashable]  # a sensory state -> its mirror image
    primitive: Mapping[int, int]  # a primitive index -> its mirror image's


class LearnedPattern(ActionPattern):
    """A pattern whose tuples a tabular learner holds.

    ``actions`` are the primitive indices of the pattern's repertoire; the learner's action
    ``i`` is the primitive ``actions[i]``.  With a ``mirror`` every step is learned twice, as
    it happened and as its mirror image (a step that is its own mirror image, once).
    """

    learned = True

    def __init__(self, name: str, state_fn: StateFn, reward_fn: RewardFn,
                 learner: TabularLearner, actions: tuple[int, ...] | None = None, *,
                 keep_memory_of_failures: bool = True, mirror: Mirror | None = None) -> None:
        super().__init__(name, state_fn, reward_fn)
        self.learner = learner
        self.keep_memory_of_failures = keep_memory_of_failures
        self.actions = actions if actions is not None else tuple(range(learner.n_actions))
        if len(self.actions) != learner.n_actions:
            raise ValueError(f"pattern {name!r}: {len(self.actions)} actions for a learner "
                             f"of {learner.n_actions}")
        self._slot = {primitive: i for i, primitive in enumerate(self.actions)}
        self.mirror = mirror
        if mirror is not None:
            missing = [a for a in self.actions if mirror.primitive.get(a) not in self._slot]
            if missing:
                raise ValueError(f"pattern {name!r}: the mirror images of primitives "
                                 f"{missing} are not in its repertoire")

    def choose(self, percept: Percept, state: Hashable, explore: bool) -> int:
        """Run mode: the most reliable tuple; learning mode: the exploration strategy."""
        return self.actions[self.learner.act(state, explore=explore)]

    def learn(self, state: Hashable, action: int, reward: float, next_state: Hashable,
              done: bool) -> None:
        """One learning step (SPQL's shortest-path boost happens inside, on reward)."""
        self.learner.update(state, self._slot[action], reward, next_state, done)
        mirror = self.mirror
        if mirror is None:
            return
        twin = (mirror.state(state), mirror.primitive[action], mirror.state(next_state))
        if twin != (state, action, next_state):
            self.learner.update(twin[0], self._slot[twin[1]], reward, twin[2], done)

    def begin_episode(self) -> None:
        """Open the learner's episode journal."""
        if not self.learner.episode_open:
            self.learner.begin_episode()

    def end_episode(self, keep: bool) -> None:
        """Commit or roll back the trial (a rolled-back one may leave its observations)."""
        if self.learner.episode_open:
            self.learner.end_episode(keep=keep, keep_memory=self.keep_memory_of_failures)

    def table_size(self) -> int:
        """States with tuples."""
        return len(self.learner)

    def state_dict(self) -> dict[str, Any]:
        """The learner's tables as plain data."""
        return self.learner.state_dict()


class HandPattern(ActionPattern):
    """A pattern with a fixed rule instead of a table (the paper's hand-coded comparison)."""

    def __init__(self, name: str, state_fn: StateFn, reward_fn: RewardFn,
                 rule: Callable[[Percept, Hashable], str]) -> None:
        super().__init__(name, state_fn, reward_fn)
        self._rule = rule

    def choose(self, percept: Percept, state: Hashable, explore: bool) -> str:
        """The rule's primitive for this state."""
        return self._rule(percept, state)
