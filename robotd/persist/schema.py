"""The shapes persist relies on inside the plain data: learner states and DBM trees.

persist stores what the learners' ``state_dict()`` returns without knowing the learners, but
merging, diffing and counting read three parts of it (docs/learning.md has the full format):

* ``kind`` (str), ``n_actions`` (int >= 1), ``params`` (map);
* ``q``: a list of ``[state, [q per action], [visits per action]]``;
* ``ltm``: a list of ``[state, action, next_state, reliability, count]``.

Any of them may be absent (a hand-written learner has no ``ltm``); other keys pass through
untouched.  The plan is ``{sbm_name: [node, ...]}`` with nodes ``{"pf", "action_pattern",
"reliability", "count", "children": [node, ...]}``.

The same checks run when a file is written and when it is read, so the daemon can never
write a file it would then refuse to load.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Hashable, Iterator, Mapping
from typing import Any, cast

from robotd.persist.errors import CorruptTableError
from robotd.persist.plain import describe, freeze, key_path

QEntry = tuple[Hashable, list[float], list[int]]
LtmEdge = tuple[Hashable, int, Hashable, float, int]


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _state(value: Any, where: str) -> Hashable:
    try:
        return freeze(value)
    except TypeError as exc:
        raise CorruptTableError(f"{where}: {exc}") from None


def _fast_state(value: Any) -> Hashable | None:
    """The frozen state for the common shapes (an int, a str, a flat list), else ``None``."""
    kind = type(value)
    if kind is list:
        flat = tuple(value)
        try:
            hash(flat)
        except TypeError:
            return None
        return flat
    if kind is int or kind is str:
        return cast(Hashable, value)
    return None


def check_learner_state(state: Any, where: str) -> None:
    """Raise :class:`CorruptTableError` if the parts persist reads are malformed."""
    if not isinstance(state, Mapping):
        raise CorruptTableError(f"{where}: a learner state must be a map, "
                                f"not {type(state).__name__}")
    kind = state.get("kind")
    if kind is not None and not isinstance(kind, str):
        raise CorruptTableError(f"{where}.kind: must be a string, not {describe(kind)}")
    n_actions = state.get("n_actions")
    if n_actions is not None and not (_count(n_actions) and n_actions >= 1):
        raise CorruptTableError(f"{where}.n_actions: must be a positive integer, "
                                f"not {describe(n_actions)}")
    params = state.get("params")
    if params is not None and not isinstance(params, Mapping):
        raise CorruptTableError(f"{where}.params: must be a map")
    if "q" in state:
        for _ in iter_q(state, where):
            pass
    if "ltm" in state:
        for _ in iter_ltm(state, where):
            pass


_NUMBER_TYPES = frozenset({int, float})
_INT_TYPES = frozenset({int})


def _numbers(values: Any) -> bool:
    # A set of the element types is much faster than all(isinstance(...)) per element, and
    # type() (not isinstance) keeps bools out, as msgpack gives exact types.
    return type(values) is list and {type(v) for v in values} <= _NUMBER_TYPES


def _counts(values: Any) -> bool:
    return (type(values) is list and {type(v) for v in values} <= _INT_TYPES
            and (not values or min(values) >= 0))


def iter_q(state: Mapping[str, Any], where: str) -> Iterator[QEntry]:
    """The Q entries ``(frozen state, q values, visits)``, checked as they are read."""
    entries = state.get("q", [])
    n_actions = state.get("n_actions")
    if not isinstance(entries, list):
        raise CorruptTableError(f"{where}.q: must be a list")
    seen: set[Hashable] = set()
    for i, entry in enumerate(entries):
        if not (type(entry) is list and len(entry) == 3):
            raise CorruptTableError(f"{where}.q[{i}]: expected [state, q values, visits], "
                                    f"got {describe(entry)}")
        raw_state, q_values, visits = entry
        key = _fast_state(raw_state)
        if key is None:
            key = _state(raw_state, f"{where}.q[{i}]")
        problem = None
        if key in seen:
            problem = f"state {describe(raw_state)} appears twice"
        elif not _numbers(q_values):
            problem = "q values must be a list of numbers"
        elif not all(map(math.isfinite, q_values)):  # a learner refuses a NaN or an inf
            problem = f"q values must be finite, got {describe(q_values)}"
        elif not _counts(visits):
            problem = "visits must be a list of non-negative integers"
        elif len(visits) != len(q_values) or (n_actions is not None
                                              and len(q_values) != n_actions):
            problem = (f"{len(q_values)} q values and {len(visits)} visits for "
                       f"{n_actions} actions")
        if problem is not None:
            raise CorruptTableError(f"{where}.q[{i}]: {problem}")
        seen.add(key)
        yield key, q_values, visits


def iter_ltm(state: Mapping[str, Any], where: str) -> Iterator[LtmEdge]:
    """The LTM edges ``(s, a, s', reliability, count)`` with frozen states, checked."""
    edges = state.get("ltm", [])
    n_actions = state.get("n_actions")
    if not isinstance(edges, list):
        raise CorruptTableError(f"{where}.ltm: must be a list")
    max_action = n_actions if isinstance(n_actions, int) else None
    # What a save holds while it checks grows with the LTM, so per edge only an int is kept:
    # each distinct state is numbered once (the rows of one state share its list, so its
    # tuple is made once per list, not twice per row), and an edge is the int of its numbers.
    # Three tuples per edge made this check the largest thing alive in a save.
    number: dict[Hashable, int] = {}
    frozen_of: dict[int, Hashable] = {}  # id(a row's state list) -> its tuple
    seen: set[Hashable] = set()
    for i, edge in enumerate(edges):
        if not (type(edge) is list and len(edge) == 5):
            raise CorruptTableError(f"{where}.ltm[{i}]: expected [s, a, s', reliability, "
                                    f"count], got {describe(edge)}")
        raw_s, action, raw_next, reliability, count = edge
        problem = None
        if type(action) is not int or action < 0 or (max_action is not None
                                                     and action >= max_action):
            problem = f"action {describe(action)} out of range"
        elif type(reliability) not in _NUMBER_TYPES or not 0 <= reliability <= 1:
            problem = f"reliability {describe(reliability)} is not a number in [0, 1]"
        elif type(count) is not int or count < 0:
            problem = f"count {describe(count)} is not a non-negative integer"
        if problem is not None:
            raise CorruptTableError(f"{where}.ltm[{i}]: {problem}")
        # Inlined freeze() for the common flat states: this loop runs 10k times per save.
        s_key, next_key = raw_s, raw_next
        if type(raw_s) is list:
            s_key = frozen_of.get(id(raw_s))
            if s_key is None:
                s_key = frozen_of[id(raw_s)] = tuple(raw_s)
        if type(raw_next) is list:
            next_key = frozen_of.get(id(raw_next))
            if next_key is None:
                next_key = frozen_of[id(raw_next)] = tuple(raw_next)
        try:
            i_state = number.setdefault(s_key, len(number))
            i_next = number.setdefault(next_key, len(number))
        except TypeError:  # nested lists (or maps) inside a state: the general path
            s_key = _state(raw_s, f"{where}.ltm[{i}]")
            next_key = _state(raw_next, f"{where}.ltm[{i}]")
            i_state = number.setdefault(s_key, len(number))
            i_next = number.setdefault(next_key, len(number))
        # one int per edge; an action past 32 bits (n_actions unknown) as a tuple apart
        edge_key: Hashable = ((i_state << 64) | (action << 32) | i_next if action < 1 << 32
                              else (i_state, action, i_next))
        if edge_key in seen:
            raise CorruptTableError(f"{where}.ltm[{i}]: edge "
                                    f"{describe([raw_s, action, raw_next])} appears twice")
        seen.add(edge_key)
        yield s_key, action, next_key, reliability, count


def node_key(node: Mapping[str, Any], where: str) -> tuple[Hashable, Hashable]:
    """The identity of a DBM node among its siblings: ``(pf, action_pattern)``."""
    return _state(node.get("pf"), where), _state(node.get("action_pattern"), where)


def check_plan(plan: Any, where: str, *, patterns: Collection[str] | None = None,
               filters: Collection[str] | None = None) -> None:
    """Raise :class:`CorruptTableError` if the DBM trees are malformed.

    ``patterns`` and ``filters`` (from the tables' own signature, where it names them) are
    the names a node may fire and be released by: a node naming another was not written by
    the robot the signature describes, and would fire nothing (or fail every tick) there.
    """
    if not isinstance(plan, Mapping):
        raise CorruptTableError(f"{where}: the plan must be a map of SBM name to DBM nodes")
    # Iterative: a plan's depth is small, but a damaged file's need not be.
    stack: list[tuple[Any, str]] = [(nodes, key_path(where, name)) for name, nodes in plan.items()]
    while stack:
        nodes, at = stack.pop()
        if not isinstance(nodes, list):
            raise CorruptTableError(f"{at}: DBM nodes must be a list")
        seen: set[tuple[Hashable, Hashable]] = set()
        for i, node in enumerate(nodes):
            here = f"{at}[{i}]"
            if not isinstance(node, Mapping):
                raise CorruptTableError(f"{here}: a DBM node must be a map")
            for name, known in (("pf", filters), ("action_pattern", patterns)):
                # what the plan fires, and on what
                if not isinstance(node.get(name), str):
                    raise CorruptTableError(f"{here}.{name}: must be a name, not "
                                            f"{describe(node.get(name))}")
                if known is not None and node[name] not in known:
                    what = "perception filter" if name == "pf" else "action pattern"
                    raise CorruptTableError(f"{here}.{name}: {node[name]!r} is no {what} of "
                                            "the robot these tables are for (their "
                                            "signature)")
            if not isinstance(node.get("designed", False), bool):
                raise CorruptTableError(f"{here}.designed: must be true or false")
            key = node_key(node, here)
            if key in seen:
                raise CorruptTableError(f"{here}: node {describe(list(key))} appears twice")
            seen.add(key)
            reliability = node.get("reliability", 0.0)
            if not (_number(reliability) and math.isfinite(reliability)):
                raise CorruptTableError(f"{here}.reliability: not a finite number")
            if not _count(node.get("count", 0)):
                raise CorruptTableError(f"{here}.count: not a non-negative integer")
            stack.append((node.get("children", []), f"{here}.children"))
