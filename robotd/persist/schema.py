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
from collections.abc import Hashable, Iterator, Mapping
from typing import Any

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


def iter_q(state: Mapping[str, Any], where: str) -> Iterator[QEntry]:
    """The Q entries ``(frozen state, q values, visits)``, checked as they are read."""
    entries = state.get("q", [])
    n_actions = state.get("n_actions")
    if not isinstance(entries, list):
        raise CorruptTableError(f"{where}.q: must be a list")
    seen: set[Hashable] = set()
    for i, entry in enumerate(entries):
        at = f"{where}.q[{i}]"
        if not (isinstance(entry, list) and len(entry) == 3):
            raise CorruptTableError(f"{at}: expected [state, q values, visits], "
                                    f"got {describe(entry)}")
        raw_state, q_values, visits = entry
        key = _state(raw_state, at)
        if key in seen:
            raise CorruptTableError(f"{at}: state {describe(raw_state)} appears twice")
        seen.add(key)
        if not (isinstance(q_values, list) and all(_number(v) for v in q_values)):
            raise CorruptTableError(f"{at}: q values must be a list of numbers")
        if not (isinstance(visits, list) and all(_count(v) for v in visits)):
            raise CorruptTableError(f"{at}: visits must be a list of non-negative integers")
        if len(visits) != len(q_values) or (n_actions is not None
                                            and len(q_values) != n_actions):
            raise CorruptTableError(f"{at}: {len(q_values)} q values and {len(visits)} "
                                    f"visits for {n_actions} actions")
        yield key, q_values, visits


def iter_ltm(state: Mapping[str, Any], where: str) -> Iterator[LtmEdge]:
    """The LTM edges ``(s, a, s', reliability, count)`` with frozen states, checked."""
    edges = state.get("ltm", [])
    n_actions = state.get("n_actions")
    if not isinstance(edges, list):
        raise CorruptTableError(f"{where}.ltm: must be a list")
    seen: set[tuple[Hashable, int, Hashable]] = set()
    for i, edge in enumerate(edges):
        at = f"{where}.ltm[{i}]"
        if not (isinstance(edge, list) and len(edge) == 5):
            raise CorruptTableError(f"{at}: expected [s, a, s', reliability, count], "
                                    f"got {describe(edge)}")
        raw_s, action, raw_next, reliability, count = edge
        if not _count(action) or (n_actions is not None and action >= n_actions):
            raise CorruptTableError(f"{at}: action {describe(action)} out of range")
        if not (_number(reliability) and math.isfinite(reliability)):
            raise CorruptTableError(f"{at}: reliability {describe(reliability)} is not a "
                                    "finite number")
        if not _count(count):
            raise CorruptTableError(f"{at}: count {describe(count)} is not a non-negative "
                                    "integer")
        key = (_state(raw_s, at), action, _state(raw_next, at))
        if key in seen:
            raise CorruptTableError(f"{at}: edge {describe([raw_s, action, raw_next])} "
                                    "appears twice")
        seen.add(key)
        yield key[0], action, key[2], float(reliability), count


def node_key(node: Mapping[str, Any], where: str) -> tuple[Hashable, Hashable]:
    """The identity of a DBM node among its siblings: ``(pf, action_pattern)``."""
    return _state(node.get("pf"), where), _state(node.get("action_pattern"), where)


def check_plan(plan: Any, where: str) -> None:
    """Raise :class:`CorruptTableError` if the DBM trees are malformed."""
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
