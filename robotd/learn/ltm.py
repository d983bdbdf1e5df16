"""The long-term memory (LTM) of SPQL: a bounded graph of observed transitions (s, a, s').

Each edge counts how often taking ``a`` in ``s`` led to ``s'``; its *reliability* is that count
over the number of times ``a`` was tried in ``s`` (the observed transition frequency).  The
memory answers one question fast: the shortest paths from every state to a set of goal states
(Dijkstra with a binary heap over the reversed graph), where an edge costs a fixed ``hop_cost``
plus, optionally, ``-ln(reliability)``, so that an edge seen once in 50 tries costs about four
hops more than a certain one and a path's cost is minus the log of its probability of working.

The memory is bounded: past ``max_edges`` it drops the least useful tenth of its edges at once
(amortised O(log E) per insertion): edges not on the last shortest-path tree before those on
it, rarely seen before often seen, then the ones whose (s, a) was tried longest ago.

Like the Q table it keeps an undo journal while an episode is open: the first change to an
(s, a) saves its successors as they were.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable

from robotd.learn.codec import Plain, State, decode_state, encode_state
from robotd.learn.errors import LearnError

Key = tuple[State, int]
#: an (s, a) as it was: (successor counts, tries, last tried), or None if it was new
_Saved = tuple[dict[State, int], int, int] | None

#: the fraction of ``max_edges`` dropped when the bound is exceeded
_EVICT_FRACTION = 0.1


class ShortestPaths:
    """The result of :meth:`LTM.shortest_paths`.

    Attributes:
        order: the reached states in order of increasing cost (the goals first).
        cost: each reached state's cost to the nearest goal.
        tree: for each reached non-goal state, the first edge of its shortest path, as
            ``(action, next_state)``.
        relaxations: how many edges were examined (the work done).
    """

    __slots__ = ("cost", "order", "relaxations", "tree")

    def __init__(self, order: list[State], cost: dict[State, float],
                 tree: dict[State, tuple[int, State]], relaxations: int) -> None:
        self.order = order
        self.cost = cost
        self.tree = tree
        self.relaxations = relaxations

    def path(self, state: State) -> list[tuple[State, int, State]]:
        """The edges from ``state`` to its goal along the tree (empty for a goal/unreached)."""
        edges: list[tuple[State, int, State]] = []
        while state in self.tree:
            action, next_state = self.tree[state]
            edges.append((state, action, next_state))
            state = next_state
        return edges


class LTM:
    """A bounded memory of transitions with reliabilities, and shortest paths over it."""

    __slots__ = ("_journal", "_n_edges", "_order", "_out", "_protected", "_rev", "_step",
                 "_tried", "_tries", "max_edges")

    def __init__(self, max_edges: int) -> None:
        self.max_edges = max_edges
        self._out: dict[Key, dict[State, int]] = {}  # (s, a) -> {s': count}
        self._tries: dict[Key, int] = {}  # (s, a) -> times tried
        self._tried: dict[Key, int] = {}  # (s, a) -> step it was last tried (for eviction)
        self._rev: dict[State, dict[Key, None]] = {}  # s' -> (s, a) that led to it (a set)
        self._n_edges = 0
        self._step = 0
        self._protected: set[tuple[State, int, State]] = set()  # the last tree's edges
        self._journal: dict[Key, _Saved] | None = None
        # The order of the pairs and of each state's predecessors before the episode's first
        # eviction: restoring a pair an eviction deleted would put it last otherwise.
        self._order: tuple[list[Key], dict[State, list[Key]]] | None = None

    # --- reading ------------------------------------------------------------------------------

    def __len__(self) -> int:
        """The number of edges."""
        return self._n_edges

    def count(self, state: State, action: int, next_state: State) -> int:
        """How often ``action`` in ``state`` led to ``next_state`` (0 if never / forgotten)."""
        return self._out.get((state, action), {}).get(next_state, 0)

    def tries(self, state: State, action: int) -> int:
        """How often ``action`` was tried in ``state`` (while any of its edges is kept)."""
        return self._tries.get((state, action), 0)

    def reliability(self, state: State, action: int, next_state: State) -> float:
        """The observed frequency of ``next_state`` after ``action`` in ``state`` (0 if none)."""
        key = (state, action)
        tries = self._tries.get(key, 0)
        return self._out[key].get(next_state, 0) / tries if tries else 0.0

    def outcomes(self, state: State, action: int) -> list[tuple[float, State]]:
        """``[(reliability, next_state), ...]`` of ``action`` in ``state`` (empty if untried)."""
        key = (state, action)
        successors = self._out.get(key)
        if not successors:
            return []
        tries = self._tries[key]
        return [(count / tries, next_state) for next_state, count in successors.items()]

    def edges(self) -> Iterable[tuple[State, int, State, float, int]]:
        """Every edge as ``(s, a, s', reliability, count)``."""
        for (state, action), successors in self._out.items():
            tries = self._tries[(state, action)]
            for next_state, count in successors.items():
                yield state, action, next_state, count / tries, count

    # --- writing ------------------------------------------------------------------------------

    def _save(self, key: Key) -> None:
        journal = self._journal
        if journal is not None and key not in journal:
            successors = self._out.get(key)
            journal[key] = None if successors is None else \
                (successors.copy(), self._tries[key], self._tried[key])

    def add(self, state: State, action: int, next_state: State) -> None:
        """Record that ``action`` in ``state`` led to ``next_state`` once more."""
        key = (state, action)
        if self._journal is not None:
            self._save(key)
        successors = self._out.get(key)
        if successors is None:
            successors = self._out[key] = {}
            self._tries[key] = 0
        count = successors.get(next_state)
        if count is None:
            successors[next_state] = 1
            predecessors = self._rev.get(next_state)
            if predecessors is None:
                predecessors = self._rev[next_state] = {}
            predecessors[key] = None
            self._n_edges += 1
        else:
            successors[next_state] = count + 1
        self._tries[key] += 1
        self._tried[key] = self._step
        self._step += 1
        if self._n_edges > self.max_edges:
            self._evict(self._n_edges - max(1, int(self.max_edges * (1 - _EVICT_FRACTION))))

    def _remove(self, key: Key, next_state: State) -> None:
        self._save(key)
        successors = self._out[key]
        del successors[next_state]
        predecessors = self._rev[next_state]
        del predecessors[key]
        if not predecessors:
            del self._rev[next_state]
        if not successors:
            # Forget the tries too: with no edge left there is nothing they normalise.
            del self._out[key], self._tries[key], self._tried[key]
        self._n_edges -= 1

    def _evict(self, n_edges: int) -> None:
        if self._journal is not None and self._order is None:  # O(edges), as the eviction is
            self._order = (list(self._out), {s: list(keys) for s, keys in self._rev.items()})
        protected = self._protected
        candidates: list[tuple[bool, int, int, int, Key, State]] = []
        for key, successors in self._out.items():
            tried = self._tried[key]
            for next_state, count in successors.items():
                # Least useful first: off the last tree, then fewest observations, then
                # oldest; the running index keeps states (maybe not comparable) out of the sort.
                on_tree = (key[0], key[1], next_state) in protected
                candidates.append((on_tree, count, tried, len(candidates), key, next_state))
        for *_, key, next_state in heapq.nsmallest(n_edges, candidates):
            self._remove(key, next_state)

    # --- shortest paths -----------------------------------------------------------------------

    def shortest_paths(self, goals: dict[State, float], hop_cost: float = 1.0,
                       weighted: bool = True, max_cost: float = math.inf) -> ShortestPaths:
        """Shortest paths from every state to the nearest of ``goals`` (Dijkstra, reversed).

        ``goals`` maps each goal to its starting cost (0, or an offset that ranks goals).  An
        edge costs ``hop_cost`` plus ``-ln(reliability)`` if ``weighted``; states farther than
        ``max_cost`` are not expanded.  Ties go to the path found first (fewest hops at equal
        cost).  The edges of the resulting tree are protected from eviction until the next
        call.
        """
        if not hop_cost >= 0:
            raise LearnError(f"hop_cost = {hop_cost!r}: must be >= 0")
        cost: dict[State, float] = dict(goals)
        tree: dict[State, tuple[int, State]] = {}
        order: list[State] = []
        heap = [(start, i, goal) for i, (goal, start) in enumerate(goals.items())]
        heapq.heapify(heap)
        counter = len(heap)
        out, tries, rev, log, inf = self._out, self._tries, self._rev, math.log, math.inf
        cost_of = cost.get
        relaxations = 0
        push, pop = heapq.heappush, heapq.heappop
        while heap:
            here_cost, _, here = pop(heap)
            if here_cost > cost[here]:
                continue  # a stale entry: ``here`` was reached more cheaply since
            order.append(here)
            predecessors = rev.get(here)
            if predecessors is None:
                continue
            relaxations += len(predecessors)
            base = here_cost + hop_cost
            for key in predecessors:
                # -ln(count / tries), as ln(tries / count): one division, one log
                new_cost = base + log(tries[key] / out[key][here]) if weighted else base
                there = key[0]
                if new_cost < cost_of(there, inf) and new_cost <= max_cost:
                    cost[there] = new_cost
                    tree[there] = (key[1], here)
                    push(heap, (new_cost, counter, there))
                    counter += 1
        self._protected = {(state, action, next_state)
                           for state, (action, next_state) in tree.items()}
        return ShortestPaths(order, cost, tree, relaxations)

    # --- episodes -----------------------------------------------------------------------------

    def begin(self) -> None:
        """Start journaling changes."""
        self._journal = {}
        self._order = None

    def commit(self) -> None:
        """Keep the changes since :meth:`begin`."""
        self._journal = None
        self._order = None

    def rollback(self) -> None:
        """Undo every change since :meth:`begin`."""
        journal, self._journal = self._journal, None
        for key, saved in (journal or {}).items():
            before = {} if saved is None else saved[0]
            # Touch only the reverse entries that differ, so that the order of the rest (which
            # decides Dijkstra's ties) is what it was: undoing leaves no trace at all.
            for next_state in self._out.get(key, {}):
                if next_state not in before:
                    predecessors = self._rev[next_state]
                    del predecessors[key]
                    if not predecessors:
                        del self._rev[next_state]
            for next_state in before:
                if key not in self._rev.get(next_state, {}):
                    self._rev.setdefault(next_state, {})[key] = None
            self._n_edges += len(before) - len(self._out.get(key, {}))
            if saved is None:  # new in the episode (and maybe evicted again since)
                self._out.pop(key, None)
                self._tries.pop(key, None)
                self._tried.pop(key, None)
            else:
                self._out[key], self._tries[key], self._tried[key] = saved
        order, self._order = self._order, None
        if order is not None:  # an eviction deleted pairs: put everything back in its place
            # (The order was taken at the first eviction: what the episode had added by then,
            # now undone, is skipped; everything there at its start was there then too.)
            key_order, rev_order = order
            out = self._out
            self._out = {key: out[key] for key in key_order if key in out}
            rev = {state: {k: None for k in keys if k in out and state in out[k]}
                   for state, keys in rev_order.items()}
            self._rev = {state: keys for state, keys in rev.items() if keys}

    # --- plain data ---------------------------------------------------------------------------

    def export(self) -> list[list[object]]:
        """``[[s, a, s', reliability, count], ...]`` as committed (an open episode left out)."""
        journal = self._journal or {}
        rows: list[list[object]] = []
        encoded: dict[State, Plain] = {}  # a state is the successor of many edges
        keys = list(self._out)
        keys.extend(key for key, saved in journal.items()
                    if saved is not None and key not in self._out)  # evicted in the episode
        for key in keys:
            if key in journal:
                saved = journal[key]
                if saved is None:
                    continue
                successors, tries, _ = saved
            else:
                successors, tries = self._out[key], self._tries[key]
            state = encode_state(key[0])
            for next_state, count in successors.items():
                plain = encoded.get(next_state)
                if plain is None:
                    plain = encoded[next_state] = encode_state(next_state)
                # A copy per row: rows share no list a caller could change for all of them.
                rows.append([state, key[1], plain[:] if type(plain) is list else plain,
                             count / tries, count])
        return rows

    @staticmethod
    def parse(rows: object, n_actions: int) -> dict[Key, tuple[dict[State, int], int]]:
        """Check ``rows`` (the :meth:`export` form); return ``{(s, a): ({s': count}, tries)}``.

        The tries of an (s, a) come back from ``count / reliability``; where its edges disagree
        (a merge averages reliabilities by counts, which does not keep ``count / tries``
        exact), the largest estimate, and at least the sum of the counts, is taken.
        """
        if not isinstance(rows, list):
            raise LearnError(f"ltm: expected a list of edges, got {type(rows).__name__}")
        parsed: dict[Key, tuple[dict[State, int], int]] = {}
        for i, row in enumerate(rows):
            if not (isinstance(row, list | tuple) and len(row) == 5):
                raise LearnError(f"ltm[{i}]: expected [s, a, s', reliability, count], "
                                 f"got {row!r:.80}")
            state, action, next_state, reliability, count = row
            if not (type(action) is int and 0 <= action < n_actions):
                raise LearnError(f"ltm[{i}]: action {action!r} out of range 0..{n_actions - 1}")
            if not (type(count) is int and count >= 0):
                raise LearnError(f"ltm[{i}]: count {count!r} must be an int >= 0")
            if isinstance(reliability, bool) or not isinstance(reliability, int | float) \
                    or not 0 <= reliability <= 1:
                raise LearnError(f"ltm[{i}]: reliability {reliability!r} must be in [0, 1]")
            key = (decode_state(state, f"ltm[{i}]"), action)
            successors, tries = parsed.get(key, ({}, 0))
            target = decode_state(next_state, f"ltm[{i}]")
            if target in successors:
                raise LearnError(f"ltm[{i}]: edge {row[:3]!r} appears twice")
            if count == 0:
                continue  # never observed: nothing to remember (a hand-edited table, say)
            successors[target] = count
            estimate = round(count / reliability) if reliability > 0 else 0
            parsed[key] = (successors, max(tries, estimate, sum(successors.values())))
        return parsed

    def replace(self, parsed: dict[Key, tuple[dict[State, int], int]]) -> None:
        """Replace the whole memory (with what :meth:`parse` returned), then apply the bound."""
        if self._journal is not None:
            raise LearnError("cannot load a memory while an episode is open")
        self._out, self._tries, self._tried, self._rev = {}, {}, {}, {}
        self._n_edges, self._step, self._protected = 0, 0, set()
        for key, (successors, tries) in parsed.items():
            self._out[key] = dict(successors)
            self._tries[key] = tries
            self._tried[key] = self._step
            self._step += 1
            for next_state in successors:
                self._rev.setdefault(next_state, {})[key] = None
            self._n_edges += len(successors)
        if self._n_edges > self.max_edges:
            self._evict(self._n_edges - self.max_edges)
