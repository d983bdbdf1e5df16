"""What SPQL remembers of states besides transitions: the reward of entering each, and ends.

SPQL's shortest-path pass backs values up through the LTM's transition frequencies; for that it
needs the reward a transition gives, which it models, like the paper's goal ``g = s'``, as the
mean reward of *entering* a state, and whether a state ends an episode (terminal: nothing
follows it, its value is 0).  Per state this is two numbers, kept and stored
(:meth:`EntryRewards.export`) for every state entered: the count matters where the mean is 0
too (a state entered 100 times without a reward must not take its first reward at full
weight after a restart).  Undo journal as in :mod:`robotd.learn.table`.
"""

from __future__ import annotations

import math

from robotd.learn.base import check_int, check_number
from robotd.learn.codec import State, decode_state, encode_state
from robotd.learn.errors import LearnError


class EntryRewards:
    """Mean reward on entering each state, and the set of terminal states."""

    __slots__ = ("_entered", "_journal", "_terminal", "_terminal_added")

    def __init__(self) -> None:
        self._entered: dict[State, tuple[float, int]] = {}  # state -> (reward sum, entries)
        self._terminal: set[State] = set()
        self._journal: dict[State, tuple[float, int] | None] | None = None
        self._terminal_added: list[State] = []

    def add(self, state: State, reward: float, terminal: bool) -> None:
        """Record one entry into ``state`` with ``reward``."""
        old = self._entered.get(state)
        journal = self._journal
        if journal is not None and state not in journal:
            journal[state] = old
        self._entered[state] = (reward, 1) if old is None else (old[0] + reward, old[1] + 1)
        if terminal and state not in self._terminal:
            self._terminal.add(state)
            if journal is not None:
                self._terminal_added.append(state)

    def mean(self, state: State) -> float:
        """The mean reward of entering ``state`` (0 if never entered)."""
        total, count = self._entered.get(state, (0.0, 1))
        return total / count

    def is_terminal(self, state: State) -> bool:
        """Whether entering ``state`` ever ended an episode."""
        return state in self._terminal

    # --- episodes -----------------------------------------------------------------------------

    def begin(self) -> None:
        """Start journaling."""
        self._journal = {}
        self._terminal_added = []

    def commit(self) -> None:
        """Keep the changes since :meth:`begin`."""
        self._journal = None
        self._terminal_added = []

    def rollback(self) -> None:
        """Undo the changes since :meth:`begin`."""
        journal, self._journal = self._journal, None
        for state, old in (journal or {}).items():
            if old is None:
                del self._entered[state]
            else:
                self._entered[state] = old
        self._terminal.difference_update(self._terminal_added)
        self._terminal_added = []

    # --- plain data ---------------------------------------------------------------------------

    def export(self) -> tuple[list[list[object]], list[object]]:
        """``([[s, mean reward, entries], ...] for every state entered, [terminal s, ...])``."""
        journal = self._journal or {}
        rewards: list[list[object]] = []
        for state, live in self._entered.items():
            entry = journal.get(state, live)
            if entry is not None:
                rewards.append([encode_state(state), entry[0] / entry[1], entry[1]])
        added = set(self._terminal_added)
        terminals: list[object] = [encode_state(state) for state in self._terminal
                                   if state not in added]
        return rewards, terminals

    @staticmethod
    def parse(rewards: object, terminals: object) -> EntryRewards:
        """Check the :meth:`export` form and return the memory it describes."""
        if not isinstance(rewards, list):
            raise LearnError(f"rewards: expected a list, got {type(rewards).__name__}")
        if not isinstance(terminals, list):
            raise LearnError(f"terminals: expected a list, got {type(terminals).__name__}")
        parsed = EntryRewards()
        for i, row in enumerate(rewards):
            if not (isinstance(row, list | tuple) and len(row) == 3):
                raise LearnError(f"rewards[{i}]: expected [s, mean reward, entries], "
                                 f"got {row!r:.80}")
            mean = check_number(f"rewards[{i}] mean", row[1], math.isfinite, "finite")
            count = check_int(f"rewards[{i}] entries", row[2], 1)
            parsed._entered[decode_state(row[0], f"rewards[{i}]")] = (mean * count, count)
        parsed._terminal = {decode_state(state, f"terminals[{i}]")
                            for i, state in enumerate(terminals)}
        return parsed
