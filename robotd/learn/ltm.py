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
(s, a) saves its tries and successor counts as they were, and what the episode appended is cut
off again.  An eviction inside an episode first sets aside a copy of the memory as it was at
the episode's start (undoing the journal on the copy), which a rollback then puts back.

The edges live in flat ``array`` columns rather than in a dict per (s, a): a dict with one
entry is 224 bytes in CPython 3.11, and most pairs have one or two successors.  An edge costs
~24 bytes of columns, an (s, a) ~130 bytes (its key and a dict slot), a successor state ~150;
the dict-per-pair layout took ~310 bytes per edge, and as the robot learned for hours its
tables grew by a third of a megabyte per thousand edges (docs/performance.md).  The orders
that decide Dijkstra's ties are those of insertion, as before: pairs in the order first
tried, each pair's successors and each state's predecessors in the order first seen.
"""

from __future__ import annotations

import copy
import heapq
import math
from array import array
from collections.abc import Iterable

from robotd.learn.codec import Plain, State, decode_state, encode_state
from robotd.learn.errors import LearnError

Key = tuple[State, int]
#: an (s, a) as it was at the episode's start: (tries, last tried, last edge, edge counts)
_Saved = tuple[int, int, int, list[int]]

#: the attributes that hold the memory itself (what _clear makes, _copy copies, _take takes)
_MEMORY = ("_pairs", "_pair_key", "_tries", "_tried", "_first", "_last", "_ids", "_states",
           "_rev", "_pair", "_target", "_count", "_link")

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

    __slots__ = ("_base", "_count", "_first", "_ids", "_journal", "_last", "_link", "_mark",
                 "_pair", "_pair_key", "_pairs", "_protected", "_rev", "_states", "_step",
                 "_target", "_tried", "_tries", "max_edges")

    def __init__(self, max_edges: int) -> None:
        self.max_edges = max_edges
        self._step = 0
        self._protected: set[tuple[State, int, State]] = set()  # the last tree's edges
        self._journal: dict[int, _Saved] | None = None  # pair -> as it was, while journaling
        self._mark = (0, 0, 0)  # edges, pairs, states at the episode's start
        self._base: LTM | None = None  # the memory at the episode's start, after an eviction
        self._clear()

    def _clear(self) -> None:
        # (s, a) pairs, in the order first tried
        self._pairs: dict[Key, int] = {}  # (s, a) -> pair index
        self._pair_key: list[Key] = []  # pair index -> (s, a)
        self._tries = array("q")  # times tried
        self._tried = array("q")  # step last tried (for eviction)
        self._first = array("i")  # first edge of the pair's chain, -1 none
        self._last = array("i")  # last edge of the chain (where the next successor links)
        # successor states, in the order first seen
        self._ids: dict[State, int] = {}  # state -> state index
        self._states: list[State] = []  # state index -> state
        self._rev: list[array[int]] = []  # state index -> edges into it, in insertion order
        # edges, in insertion order
        self._pair = array("i")  # edge -> its (s, a)
        self._target = array("i")  # edge -> its s' (state index)
        self._count = array("q")  # edge -> times a in s led to s'
        self._link = array("i")  # edge -> the next edge of the same pair, -1 none

    # --- reading ------------------------------------------------------------------------------

    def __len__(self) -> int:
        """The number of edges."""
        return len(self._count)

    def _edge(self, pair: int, target: int) -> int:
        """The edge of ``pair`` into state index ``target``, or -1."""
        edge, link, targets = self._first[pair], self._link, self._target
        while edge != -1 and targets[edge] != target:
            edge = link[edge]
        return edge

    def _chain(self, pair: int) -> list[int]:
        """The edges of ``pair``, in insertion order."""
        edges: list[int] = []
        edge, link = self._first[pair], self._link
        while edge != -1:
            edges.append(edge)
            edge = link[edge]
        return edges

    def _chains(self) -> list[list[int]]:
        """Every pair's edges, in insertion order (a chain's edges increase: one pass)."""
        chains: list[list[int]] = [[] for _ in self._pair_key]
        for edge, pair in enumerate(self._pair):
            chains[pair].append(edge)
        return chains

    def count(self, state: State, action: int, next_state: State) -> int:
        """How often ``action`` in ``state`` led to ``next_state`` (0 if never / forgotten)."""
        pair, target = self._pairs.get((state, action)), self._ids.get(next_state)
        if pair is None or target is None:
            return 0
        edge = self._edge(pair, target)
        return 0 if edge == -1 else self._count[edge]

    def tries(self, state: State, action: int) -> int:
        """How often ``action`` was tried in ``state`` (while any of its edges is kept)."""
        pair = self._pairs.get((state, action))
        return 0 if pair is None else self._tries[pair]

    def reliability(self, state: State, action: int, next_state: State) -> float:
        """The observed frequency of ``next_state`` after ``action`` in ``state`` (0 if none)."""
        tries = self.tries(state, action)
        return self.count(state, action, next_state) / tries if tries else 0.0

    def outcomes(self, state: State, action: int) -> list[tuple[float, State]]:
        """``[(reliability, next_state), ...]`` of ``action`` in ``state`` (empty if untried)."""
        pair = self._pairs.get((state, action))
        if pair is None:
            return []
        tries, count, states, targets = self._tries[pair], self._count, self._states, \
            self._target
        return [(count[edge] / tries, states[targets[edge]]) for edge in self._chain(pair)]

    def edges(self) -> Iterable[tuple[State, int, State, float, int]]:
        """Every edge as ``(s, a, s', reliability, count)``."""
        count, states, targets = self._count, self._states, self._target
        for pair, chain in enumerate(self._chains()):
            state, action = self._pair_key[pair]
            tries = self._tries[pair]
            for edge in chain:
                yield state, action, states[targets[edge]], count[edge] / tries, count[edge]

    def predecessors(self, state: State) -> list[Key]:
        """The ``(s, a)`` with an edge into ``state``, in the order Dijkstra examines them."""
        target = self._ids.get(state)
        if target is None:
            return []
        pair_key, pairs = self._pair_key, self._pair
        return [pair_key[pairs[edge]] for edge in self._rev[target]]

    # --- writing ------------------------------------------------------------------------------

    def _new_pair(self, key: Key) -> int:
        pair = self._pairs[key] = len(self._pair_key)
        self._pair_key.append(key)
        self._tries.append(0)
        self._tried.append(0)
        self._first.append(-1)
        self._last.append(-1)
        return pair

    def _state_index(self, state: State) -> int:
        target = self._ids.get(state)
        if target is None:
            target = self._ids[state] = len(self._states)
            self._states.append(state)
            self._rev.append(array("i"))
        return target

    def _new_edge(self, pair: int, target: int, count: int) -> None:
        edge = len(self._count)
        self._pair.append(pair)
        self._target.append(target)
        self._count.append(count)
        self._link.append(-1)
        last = self._last[pair]
        if last == -1:
            self._first[pair] = edge
        else:
            self._link[last] = edge
        self._last[pair] = edge
        self._rev[target].append(edge)

    def add(self, state: State, action: int, next_state: State) -> None:
        """Record that ``action`` in ``state`` led to ``next_state`` once more."""
        key = (state, action)
        pair = self._pairs.get(key)
        if pair is None:
            pair = self._new_pair(key)
        elif self._journal is not None and pair < self._mark[1] and pair not in self._journal:
            self._journal[pair] = (self._tries[pair], self._tried[pair], self._last[pair],
                                   [self._count[edge] for edge in self._chain(pair)])
        target = self._state_index(next_state)
        edge = self._edge(pair, target)
        if edge == -1:
            self._new_edge(pair, target, 1)
        else:
            self._count[edge] += 1
        self._tries[pair] += 1
        self._tried[pair] = self._step
        self._step += 1
        if len(self._count) > self.max_edges:
            self._evict(len(self._count) - max(1, int(self.max_edges * (1 - _EVICT_FRACTION))))

    def _evict(self, n_edges: int) -> None:
        if self._journal is not None:  # the first eviction of an episode: set its start aside
            self._base = self._copy()
            self._base._undo_journal(self._journal, self._mark)
            self._journal = None
        on_tree: set[int] = set()  # the last tree's edges, by index
        for state, action, next_state in self._protected:
            pair, target = self._pairs.get((state, action)), self._ids.get(next_state)
            if pair is not None and target is not None:
                on_tree.add(self._edge(pair, target))
        tried, pairs = self._tried, self._pair
        # Least useful first: off the last tree, then fewest observations, then oldest; the
        # edge index keeps states (maybe not comparable) out of the sort (only edges of one
        # pair can tie before it: each pair has its own step).
        candidates = [(edge in on_tree, edge_count, tried[pair], edge)
                      for edge, (pair, edge_count) in enumerate(zip(pairs, self._count,
                                                                    strict=True))]
        dropped = {candidate[3] for candidate in heapq.nsmallest(n_edges, candidates)}
        self._rebuild([edge for edge in range(len(pairs)) if edge not in dropped])

    def _rebuild(self, kept: list[int]) -> None:
        """Keep only the edges ``kept`` (in increasing order): orders stay, gaps close.

        Column by column rather than edge by edge through :meth:`_new_edge`: an eviction of
        20k edges took twice as long as the dict layout's that way.
        """
        old_pair, old_target, old_states = self._pair, self._target, self._states
        old_keys, old_tries, old_tried = self._pair_key, self._tries, self._tried
        # The pairs in their order (which a pair's first kept edge need not give); a pair left
        # without edges is forgotten, tries and all: they normalise nothing.
        kept_pairs = sorted({old_pair[edge] for edge in kept})
        pair_of = {old: new for new, old in enumerate(kept_pairs)}
        self._pair_key = [old_keys[old] for old in kept_pairs]
        self._pairs = {key: pair for pair, key in enumerate(self._pair_key)}
        self._tries = array("q", [old_tries[old] for old in kept_pairs])
        self._tried = array("q", [old_tried[old] for old in kept_pairs])
        self._count = array("q", [self._count[edge] for edge in kept])
        pairs = self._pair = array("i", [pair_of[old_pair[edge]] for edge in kept])
        # The successor states in the order first seen among the kept edges.
        ids: dict[State, int] = {}
        for edge in kept:
            ids.setdefault(old_states[old_target[edge]], len(ids))
        self._ids, self._states = ids, list(ids)
        targets = self._target = array("i", [ids[old_states[old_target[edge]]]
                                             for edge in kept])
        rev: list[array[int]] = [array("i") for _ in ids]
        first = array("i", [-1]) * len(kept_pairs)
        last = array("i", [-1]) * len(kept_pairs)
        link = array("i", [-1]) * len(kept)
        for edge, pair in enumerate(pairs):
            before = last[pair]
            if before == -1:
                first[pair] = edge
            else:
                link[before] = edge
            last[pair] = edge
            rev[targets[edge]].append(edge)
        self._first, self._last, self._link, self._rev = first, last, link, rev

    def _copy(self) -> LTM:
        other = LTM(self.max_edges)
        other._step, other._protected = self._step, set(self._protected)
        for name in _MEMORY:  # dicts, lists and arrays: a shallow copy each ...
            setattr(other, name, copy.copy(getattr(self, name)))
        other._rev = [array("i", edges) for edges in self._rev]  # ... but one per state
        return other

    def _undo_journal(self, journal: dict[int, _Saved], mark: tuple[int, int, int]) -> None:
        """Put the memory back as it was at ``mark`` (no eviction since: only appends)."""
        n_edges, n_pairs, n_states = mark
        for pair, (tries, tried, last, counts) in journal.items():
            self._tries[pair], self._tried[pair], self._last[pair] = tries, tried, last
            self._link[last] = -1  # what the episode linked after it is cut off below
            for edge, count in zip(self._chain(pair), counts, strict=True):
                self._count[edge] = count
        for edge in range(len(self._count) - 1, n_edges - 1, -1):
            self._rev[self._target[edge]].pop()  # appended last, so at the end
        for column in (self._pair, self._target, self._count, self._link):
            del column[n_edges:]
        for key in self._pair_key[n_pairs:]:
            del self._pairs[key]
        for pair_column in (self._pair_key, self._tries, self._tried, self._first, self._last):
            del pair_column[n_pairs:]
        for state in self._states[n_states:]:
            del self._ids[state]
        del self._states[n_states:], self._rev[n_states:]

    def _take(self, other: LTM) -> None:
        """Become ``other`` (the memory set aside at an episode's start)."""
        for name in _MEMORY:
            setattr(self, name, getattr(other, name))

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
        ids, rev, pair_of, pair_key = self._ids, self._rev, self._pair, self._pair_key
        tries, count, log, inf = self._tries, self._count, math.log, math.inf
        cost_of = cost.get
        relaxations = 0
        push, pop = heapq.heappush, heapq.heappop
        while heap:
            here_cost, _, here = pop(heap)
            if here_cost > cost[here]:
                continue  # a stale entry: ``here`` was reached more cheaply since
            order.append(here)
            target = ids.get(here)
            if target is None:
                continue
            predecessors = rev[target]
            relaxations += len(predecessors)
            base = here_cost + hop_cost
            for edge in predecessors:
                pair = pair_of[edge]
                # -ln(count / tries), as ln(tries / count): one division, one log
                new_cost = base + log(tries[pair] / count[edge]) if weighted else base
                there, action = pair_key[pair]
                if new_cost < cost_of(there, inf) and new_cost <= max_cost:
                    cost[there] = new_cost
                    tree[there] = (action, here)
                    push(heap, (new_cost, counter, there))
                    counter += 1
        self._protected = {(state, action, next_state)
                           for state, (action, next_state) in tree.items()}
        return ShortestPaths(order, cost, tree, relaxations)

    # --- episodes -----------------------------------------------------------------------------

    def begin(self) -> None:
        """Start journaling changes."""
        self._journal = {}
        self._mark = (len(self._count), len(self._pair_key), len(self._states))
        self._base = None

    def commit(self) -> None:
        """Keep the changes since :meth:`begin`."""
        self._journal = None
        self._base = None

    def rollback(self) -> None:
        """Undo every change since :meth:`begin` (orders too: undoing leaves no trace)."""
        journal, base = self._journal, self._base
        self._journal, self._base = None, None
        if base is not None:
            self._take(base)
        elif journal is not None:
            self._undo_journal(journal, self._mark)

    # --- plain data ---------------------------------------------------------------------------

    def export(self) -> list[list[object]]:
        """``[[s, a, s', reliability, count], ...]`` as committed (an open episode left out).

        Rows share the plain forms of their states: copy a state before changing it in place.
        """
        if self._base is not None:
            return self._base.export()
        n_edges = len(self)
        saved_tries: dict[int, int] = {}  # pair -> tries, and edge -> count, at begin()
        saved_counts: dict[int, int] = {}
        if self._journal is not None:
            n_edges = self._mark[0]  # the episode's new edges come after, and are left out
            for pair, (tries, _, _, counts) in self._journal.items():
                saved_tries[pair] = tries
                # its first edges are the old ones (the episode's were linked after them)
                saved_counts.update(zip(self._chain(pair), counts, strict=False))
        rows: list[list[object]] = []
        encoded: dict[State, Plain] = {}  # a state is the successor of many edges
        pair_of, count, states, targets = self._pair, self._count, self._states, self._target
        last_pair, plain_state, action, tries = -1, None, 0, 1
        # the edges grouped by pair in pair order, each pair's in insertion order (stable)
        for edge in sorted(range(n_edges), key=pair_of.__getitem__):
            pair = pair_of[edge]
            if pair != last_pair:
                last_pair, (state, action) = pair, self._pair_key[pair]
                plain_state = encode_state(state)
                tries = saved_tries.get(pair, self._tries[pair])
            edge_count = saved_counts.get(edge, count[edge])
            next_state = states[targets[edge]]
            plain = encoded.get(next_state)
            if plain is None:
                plain = encoded[next_state] = encode_state(next_state)
            # The rows of one state share its plain form (as those of one pair share its s):
            # a copy per row was ~40 % of a save's snapshot, which every autosave holds.
            rows.append([plain_state, action, plain, edge_count / tries, edge_count])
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
        if self._journal is not None or self._base is not None:
            raise LearnError("cannot load a memory while an episode is open")
        self._clear()
        self._step, self._protected = 0, set()
        for key, (successors, tries) in parsed.items():
            if not successors:
                continue
            pair = self._new_pair(key)
            for next_state, count in successors.items():
                self._new_edge(pair, self._state_index(next_state), count)
            self._tries[pair] = tries
            self._tried[pair] = self._step
            self._step += 1
        if len(self) > self.max_edges:
            self._evict(len(self) - self.max_edges)
