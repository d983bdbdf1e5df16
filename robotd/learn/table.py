"""The Q table: action values and visit counts per state, with an undo journal for episodes.

A table is a dict from state to a list of ``n_actions`` floats (and a parallel list of visit
counts).  Plain dicts of lists beat numpy rows here: the learners touch one row per step, and
indexing a Python list is several times cheaper than indexing a numpy array element (see
``robotd.bench.learning``, section "table").  Rows are created on first write, so a table holds
only states the agent has met; reading an unseen state gives ``q_init`` for every action.

The journal makes an episode cheap to undo (the paper excludes failed trials from learning):
while an episode is open, the first write to a row saves a copy of the row as it was (or notes
that the row is new).  Rolling back restores those copies; committing drops them.  The cost is
one dict lookup per write, and memory proportional to the rows the episode touched.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

from robotd.learn.codec import State, decode_state, encode_state
from robotd.learn.errors import LearnError

#: a row saved in the journal: (values, visit counts) as they were, or None if it was new
_Saved = tuple[list[float], list[int]] | None


class QTable:
    """Action values ``Q(s, a)`` and visit counts ``N(s, a)`` of a discrete problem."""

    __slots__ = ("_journal", "_q", "_visits", "n_actions", "q_init")

    def __init__(self, n_actions: int, q_init: float) -> None:
        self.n_actions = n_actions
        self.q_init = q_init
        self._q: dict[State, list[float]] = {}
        self._visits: dict[State, list[int]] = {}
        self._journal: dict[State, _Saved] | None = None

    # --- reading ------------------------------------------------------------------------------

    def get(self, state: State) -> list[float] | None:
        """The live row of ``state`` (do not modify it), or None if the state is unseen."""
        return self._q.get(state)

    def values(self, state: State) -> list[float]:
        """A copy of the action values of ``state`` (``q_init`` each if it is unseen)."""
        row = self._q.get(state)
        return [self.q_init] * self.n_actions if row is None else row.copy()

    def visits(self, state: State) -> list[int]:
        """A copy of the visit counts of ``state``'s actions (zeros if it is unseen)."""
        row = self._visits.get(state)
        return [0] * self.n_actions if row is None else row.copy()

    def max_value(self, state: State) -> float:
        """``max_a Q(state, a)``."""
        row = self._q.get(state)
        return self.q_init if row is None else max(row)

    def __len__(self) -> int:
        return len(self._q)

    def __contains__(self, state: object) -> bool:
        return state in self._q

    def states(self) -> Iterator[State]:
        """Every state with a row."""
        return iter(self._q)

    # --- writing ------------------------------------------------------------------------------

    def rows(self, state: State) -> tuple[list[float], list[int]]:
        """The live (values, visits) rows of ``state`` for writing, created and journaled."""
        q_row = self._q.get(state)
        journal = self._journal
        if q_row is None:
            q_row = self._q[state] = [self.q_init] * self.n_actions
            v_row = self._visits[state] = [0] * self.n_actions
            if journal is not None:
                journal[state] = None
            return q_row, v_row
        v_row = self._visits[state]
        if journal is not None and state not in journal:
            journal[state] = (q_row.copy(), v_row.copy())
        return q_row, v_row

    # --- episodes -----------------------------------------------------------------------------

    @property
    def in_episode(self) -> bool:
        """Whether writes are being journaled."""
        return self._journal is not None

    def begin(self) -> None:
        """Start journaling writes."""
        self._journal = {}

    def commit(self) -> None:
        """Keep every write since :meth:`begin` and stop journaling."""
        self._journal = None

    def rollback(self) -> None:
        """Undo every write since :meth:`begin` and stop journaling."""
        journal, self._journal = self._journal, None
        for state, saved in (journal or {}).items():
            if saved is None:
                del self._q[state], self._visits[state]
            else:
                self._q[state], self._visits[state] = saved

    # --- plain data ---------------------------------------------------------------------------

    def export(self) -> list[list[object]]:
        """``[[state, [q...], [visits...]], ...]`` as committed (an open episode left out)."""
        journal = self._journal or {}
        out: list[list[object]] = []
        for state, live in self._q.items():
            if state in journal:
                saved = journal[state]
                if saved is None:
                    continue
                q_row, v_row = saved
            else:
                q_row, v_row = live, self._visits[state]
            out.append([encode_state(state), q_row.copy(), v_row.copy()])
        return out

    @staticmethod
    def parse(rows: object, n_actions: int) -> tuple[dict[State, list[float]],
                                                      dict[State, list[int]]]:
        """Check ``rows`` (the :meth:`export` form) and return the tables it describes."""
        if not isinstance(rows, list):
            raise LearnError(f"q: expected a list of rows, got {type(rows).__name__}")
        q: dict[State, list[float]] = {}
        visits: dict[State, list[int]] = {}
        for i, row in enumerate(rows):
            if not (isinstance(row, list | tuple) and len(row) == 3):
                raise LearnError(f"q[{i}]: expected [state, values, visits], got {row!r:.80}")
            state = decode_state(row[0], f"q[{i}]")
            values, counts = row[1], row[2]
            if not (isinstance(values, list | tuple) and len(values) == n_actions):
                raise LearnError(f"q[{i}]: expected {n_actions} values, got {values!r:.80}")
            if not (isinstance(counts, list | tuple) and len(counts) == n_actions):
                raise LearnError(f"q[{i}]: expected {n_actions} visit counts, got {counts!r:.80}")
            if not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and math.isfinite(v) for v in values):
                raise LearnError(f"q[{i}]: values must be finite numbers, got {values!r:.80}")
            if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0
                       for n in counts):
                raise LearnError(f"q[{i}]: visit counts must be ints >= 0, got {counts!r:.80}")
            if state in q:
                raise LearnError(f"q[{i}]: state {row[0]!r} appears twice")
            q[state] = [float(v) for v in values]
            visits[state] = list(counts)
        return q, visits

    def replace(self, q: dict[State, list[float]], visits: dict[State, list[int]]) -> None:
        """Replace the whole table (with what :meth:`parse` returned)."""
        if self._journal is not None:
            raise LearnError("cannot load a table while an episode is open")
        self._q, self._visits = q, visits
