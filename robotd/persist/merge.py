"""Merging two robots' tables by visit counts (``robotd tables import --mode merge``).

The rule, per learner present in both (docs/tables.md has the worked example):

* Q: the union of states; for a state in both, per action, the Q values are averaged weighted
  by the visit counts, ``q = (q_here * n_here + q_file * n_file) / (n_here + n_file)``, and
  the counts add.  Where both counts are 0 (values no visit produced, such as SPQL's
  shortest-path boosts or the initial values) the plain mean is taken.
* LTM: the union of edges ``(s, a, s')``; an edge in both gets the counts added and the
  reliabilities averaged weighted by their counts (plain mean when both are 0).
* the other parts of the learners' format (``robotd.learn/1``, docs/learning.md):
  ``counters`` add (pooled experience); ``goals`` and ``terminals`` are united; ``rewards``
  rows ``[s, mean reward, entries]`` are weighted by entries (entries add); Dyna's ``model``
  rows ``[s, a, r, s', done]`` are united by ``(s, a)``, this robot's outcome winning.
* everything else (``params``, ``format``, keys persist does not know): this robot's value;
  a key only the file has is taken from the file.

Learners only one side has are kept as they are.  The DBM trees merge by the same rule: nodes
are matched by their path of ``(pf, action_pattern)`` keys, counts add, reliabilities are
weighted by counts, and children merge recursively; unmatched nodes are appended.

Weighting by counts pools the experience of both robots as if one robot had made all the
visits: a robot that tried an action 50 times outweighs one that tried it twice.  It assumes
both robots' rewards mean the same, which the matching signatures make plausible but cannot
prove.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping
from typing import Any

from robotd.persist.errors import IncompatibleTableError
from robotd.persist.format import TableSet
from robotd.persist.plain import describe, freeze, key_path, thaw
from robotd.persist.schema import iter_ltm, iter_q, node_key
from robotd.records import record


@record
class MergeReport:
    """What a merge combined and what it added, for the CLI's one-line summary."""

    learners_added: int = 0
    learners_merged: int = 0
    states_added: int = 0
    states_merged: int = 0
    edges_added: int = 0
    edges_merged: int = 0
    nodes_added: int = 0
    nodes_merged: int = 0


def _weighted(value_a: float, count_a: int, value_b: float, count_b: int) -> float:
    total = count_a + count_b
    if total == 0:
        return (value_a + value_b) / 2.0
    return (value_a * count_a + value_b * count_b) / total


def merge_learner(here: Mapping[str, Any], incoming: Mapping[str, Any], where: str,
                  report: MergeReport | None = None) -> dict[str, Any]:
    """One learner's state merged from ``here`` (this robot) and ``incoming`` (the file)."""
    report = MergeReport() if report is None else report
    for key in ("kind", "n_actions", "format"):
        if key in here and key in incoming and here[key] != incoming[key]:
            raise IncompatibleTableError(
                f"{where}: cannot merge: {key} is {describe(here[key])} here, "
                f"{describe(incoming[key])} in the file")
    merged = dict(incoming)
    merged.update(here)  # this robot's value wins for every key merged by no rule below
    if "q" in here or "q" in incoming:
        merged["q"] = _merge_q(here, incoming, where, report)
    if "ltm" in here or "ltm" in incoming:
        merged["ltm"] = _merge_ltm(here, incoming, where, report)
    for key, rule in _EXTRA_RULES.items():
        if key in here and key in incoming:
            merged[key] = rule(here[key], incoming[key], key_path(where, key))
    return merged


def _rows(value: Any, width: int, where: str) -> list[list[Any]]:
    if not (isinstance(value, list)
            and all(isinstance(row, list) and len(row) == width for row in value)):
        raise IncompatibleTableError(f"{where}: cannot merge: expected rows of {width} values")
    return value


def _frozen(value: Any, where: str) -> Hashable:
    try:
        return freeze(value)
    except TypeError as exc:
        raise IncompatibleTableError(f"{where}: cannot merge: {exc}") from None


def _union(here: Any, incoming: Any, where: str) -> list[Any]:
    if not (isinstance(here, list) and isinstance(incoming, list)):
        raise IncompatibleTableError(f"{where}: cannot merge: expected lists of states")
    merged = {_frozen(state, where): state for state in here}
    for state in incoming:
        merged.setdefault(_frozen(state, where), state)
    return list(merged.values())


def _counters(here: Any, incoming: Any, where: str) -> dict[str, Any]:
    if not (isinstance(here, Mapping) and isinstance(incoming, Mapping)):
        raise IncompatibleTableError(f"{where}: cannot merge: expected maps of counters")
    merged = dict(incoming)
    merged.update(here)
    for name in here.keys() & incoming.keys():
        a, b = here[name], incoming[name]
        if (isinstance(a, int) and isinstance(b, int)
                and not isinstance(a, bool) and not isinstance(b, bool)):
            merged[name] = a + b
    return merged


def _rewards(here: Any, incoming: Any, where: str) -> list[Any]:
    rows: dict[Hashable, list[Any]] = {}
    for row in _rows(here, 3, where):
        rows[_frozen(row[0], where)] = list(row)
    for state, mean, entries in _rows(incoming, 3, where):
        mine = rows.get(_frozen(state, where))
        if mine is None:
            rows[_frozen(state, where)] = [state, mean, entries]
        elif all(isinstance(v, int | float) for v in (mine[1], mine[2], mean, entries)):
            mine[1] = _weighted(mine[1], mine[2], mean, entries)
            mine[2] += entries
    return list(rows.values())


def _model(here: Any, incoming: Any, where: str) -> list[Any]:
    rows: dict[tuple[Hashable, Any], list[Any]] = {}
    for row in _rows(here, 5, where):
        rows[(_frozen(row[0], where), row[1])] = row
    for row in _rows(incoming, 5, where):
        rows.setdefault((_frozen(row[0], where), row[1]), row)
    return list(rows.values())


_EXTRA_RULES: dict[str, Callable[[Any, Any, str], Any]] = {
    "counters": _counters, "goals": _union, "terminals": _union, "rewards": _rewards,
    "model": _model,
}


def _merge_q(here: Mapping[str, Any], incoming: Mapping[str, Any], where: str,
             report: MergeReport) -> list[Any]:
    rows: dict[Hashable, list[Any]] = {}
    for key, q_values, visits in iter_q(here, f"{where} (here)"):
        rows[key] = [thaw(key), list(q_values), list(visits)]
    for key, q_values, visits in iter_q(incoming, f"{where} (file)"):
        row = rows.get(key)
        if row is None:
            rows[key] = [thaw(key), list(q_values), list(visits)]
            report.states_added += 1
            continue
        if len(row[1]) != len(q_values):
            raise IncompatibleTableError(f"{where}: state {describe(row[0])} has "
                                         f"{len(row[1])} actions here, {len(q_values)} in "
                                         "the file")
        row[1] = [_weighted(qa, na, qb, nb)
                  for qa, na, qb, nb in zip(row[1], row[2], q_values, visits, strict=True)]
        row[2] = [na + nb for na, nb in zip(row[2], visits, strict=True)]
        report.states_merged += 1
    return list(rows.values())


def _merge_ltm(here: Mapping[str, Any], incoming: Mapping[str, Any], where: str,
               report: MergeReport) -> list[Any]:
    edges: dict[tuple[Hashable, int, Hashable], list[Any]] = {}
    for s, a, s_next, reliability, count in iter_ltm(here, f"{where} (here)"):
        edges[(s, a, s_next)] = [thaw(s), a, thaw(s_next), reliability, count]
    for s, a, s_next, reliability, count in iter_ltm(incoming, f"{where} (file)"):
        edge = edges.get((s, a, s_next))
        if edge is None:
            edges[(s, a, s_next)] = [thaw(s), a, thaw(s_next), reliability, count]
            report.edges_added += 1
            continue
        edge[3] = _weighted(edge[3], edge[4], reliability, count)
        edge[4] += count
        report.edges_merged += 1
    return list(edges.values())


def merge_nodes(here: list[Any], incoming: list[Any], where: str,
                report: MergeReport | None = None) -> list[Any]:
    """Sibling DBM nodes merged by ``(pf, action_pattern)`` (see the module doc)."""
    report = MergeReport() if report is None else report
    merged: dict[tuple[Hashable, Hashable], dict[str, Any]] = {}
    for i, node in enumerate(here):
        merged[node_key(node, f"{where}[{i}]")] = dict(node)
    for i, node in enumerate(incoming):
        at = f"{where}[{i}]"
        key = node_key(node, at)
        mine = merged.get(key)
        if mine is None:
            merged[key] = dict(node)
            report.nodes_added += 1 + _count_nodes(node.get("children", []))
            continue
        count_a, count_b = mine.get("count", 0), node.get("count", 0)
        mine["reliability"] = _weighted(float(mine.get("reliability", 0.0)), count_a,
                                        float(node.get("reliability", 0.0)), count_b)
        mine["count"] = count_a + count_b
        children_a, children_b = mine.get("children", []), node.get("children", [])
        if children_a or children_b:
            mine["children"] = merge_nodes(children_a, children_b, f"{at}.children", report)
        report.nodes_merged += 1
    return list(merged.values())


def _count_nodes(nodes: list[Any]) -> int:
    total, stack = 0, list(nodes)
    while stack:
        node = stack.pop()
        total += 1
        stack.extend(node.get("children", []))
    return total


def merge_plans(here: Mapping[str, Any], incoming: Mapping[str, Any],
                report: MergeReport | None = None) -> dict[str, Any]:
    """The DBM trees of both robots, SBM by SBM."""
    report = MergeReport() if report is None else report
    merged = dict(here)
    for name, nodes in incoming.items():
        if name in merged:
            merged[name] = merge_nodes(merged[name], nodes, f"plan.{name}", report)
        else:
            merged[name] = nodes
            report.nodes_added += _count_nodes(nodes)
    return merged


def merge_tables(here: TableSet, incoming: TableSet) -> tuple[TableSet, MergeReport]:
    """Both robots' tables in one set; ``here``'s robot id, signature and history are kept."""
    report = MergeReport()
    tables: dict[str, Mapping[str, Any]] = dict(here.tables)
    for name, state in incoming.tables.items():
        if name in tables:
            tables[name] = merge_learner(tables[name], state, key_path("tables", name), report)
            report.learners_merged += 1
        else:
            tables[name] = state
            report.learners_added += 1
    plan = merge_plans(here.plan, incoming.plan, report)
    merged = TableSet(tables=tables, plan=plan, signature=here.signature,
                      robot_id=here.robot_id, history=list(here.history))
    return merged, report
