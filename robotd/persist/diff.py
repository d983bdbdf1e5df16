"""What differs between two tables files (``robotd tables diff A B``).

States, LTM edges and DBM nodes are matched by the same keys the merge uses, so the diff
tells what a merge would combine.  The figure that matters most for behaviour is
``greedy_changed``: in how many states both robots know, the best action differs.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping
from typing import Any

from robotd.persist.format import TableSet
from robotd.persist.plain import key_path, thaw
from robotd.persist.schema import iter_ltm, iter_q, node_key
from robotd.persist.signature import signature_differences

# Q values and reliabilities closer than this are the same (a merge's float rounding).
TOLERANCE = 1e-9


def _close(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= TOLERANCE * max(1.0, abs(a), abs(b))


def _argmax(values: list[float]) -> int:
    return max(range(len(values)), key=lambda i: values[i]) if values else -1


def _diff_q(a: Mapping[str, Any], b: Mapping[str, Any], where: str) -> dict[str, Any]:
    rows_a = {key: (q, n) for key, q, n in iter_q(a, f"A {where}")}
    rows_b = {key: (q, n) for key, q, n in iter_q(b, f"B {where}")}
    both = rows_a.keys() & rows_b.keys()
    changed = greedy_changed = 0
    max_diff = 0.0
    for key in both:
        (qa, na), (qb, nb) = rows_a[key], rows_b[key]
        if len(qa) != len(qb):
            changed += 1
            greedy_changed += 1
            continue
        diffs = [abs(x - y) for x, y in zip(qa, qb, strict=True) if not _close(x, y)]
        if diffs or na != nb:
            changed += 1
        if diffs:
            max_diff = max(max_diff, *diffs)
        if _argmax(qa) != _argmax(qb):
            greedy_changed += 1
    return {"states_only_a": len(rows_a.keys() - both), "states_only_b": len(rows_b.keys() - both),
            "states_both": len(both), "states_changed": changed,
            "greedy_changed": greedy_changed, "max_abs_q_diff": max_diff,
            "visits_a": sum(sum(n) for _, n in rows_a.values()),
            "visits_b": sum(sum(n) for _, n in rows_b.values())}


def _diff_ltm(a: Mapping[str, Any], b: Mapping[str, Any], where: str) -> dict[str, Any]:
    edges_a = {(s, act, s2): (r, c) for s, act, s2, r, c in iter_ltm(a, f"A {where}")}
    edges_b = {(s, act, s2): (r, c) for s, act, s2, r, c in iter_ltm(b, f"B {where}")}
    both = edges_a.keys() & edges_b.keys()
    changed = 0
    max_diff = 0.0
    for key in both:
        (ra, ca), (rb, cb) = edges_a[key], edges_b[key]
        if not _close(ra, rb) or ca != cb:
            changed += 1
            max_diff = max(max_diff, abs(ra - rb))
    return {"edges_only_a": len(edges_a.keys() - both), "edges_only_b": len(edges_b.keys() - both),
            "edges_both": len(both), "edges_changed": changed,
            "max_abs_reliability_diff": max_diff,
            "observations_a": sum(c for _, c in edges_a.values()),
            "observations_b": sum(c for _, c in edges_b.values())}


def _diff_learner(a: Mapping[str, Any], b: Mapping[str, Any], where: str) -> dict[str, Any]:
    result: dict[str, Any] = {}
    for key in ("kind", "n_actions"):
        if a.get(key) != b.get(key):
            result[key] = [a.get(key), b.get(key)]
    params_a, params_b = a.get("params", {}), b.get("params", {})
    params = {k: [params_a.get(k), params_b.get(k)] for k in sorted(params_a.keys()
              | params_b.keys()) if params_a.get(k) != params_b.get(k)}
    if params:
        result["params"] = params
    q = _diff_q(a, b, where)
    if q["states_only_a"] or q["states_only_b"] or q["states_changed"]:
        result["q"] = q
    ltm = _diff_ltm(a, b, where)
    if ltm["edges_only_a"] or ltm["edges_only_b"] or ltm["edges_changed"]:
        result["ltm"] = ltm
    others = sorted(k for k in a.keys() | b.keys()
                    if k not in ("kind", "n_actions", "params", "q", "ltm")
                    and a.get(k) != b.get(k))
    if others:
        result["other_keys_changed"] = others
    return result


def _diff_nodes(a: list[Any], b: list[Any], path: str, out: dict[str, list[str]]) -> None:
    nodes_a = {node_key(n, path): n for n in a}
    nodes_b = {node_key(n, path): n for n in b}
    for key in nodes_a.keys() | nodes_b.keys():
        here = f"{path}/{_label(key)}"
        if key not in nodes_b:
            out["only_a"].append(here)
        elif key not in nodes_a:
            out["only_b"].append(here)
        else:
            na, nb = nodes_a[key], nodes_b[key]
            if (not _close(float(na.get("reliability", 0.0)), float(nb.get("reliability", 0.0)))
                    or na.get("count", 0) != nb.get("count", 0)):
                out["changed"].append(here)
            _diff_nodes(na.get("children", []), nb.get("children", []), here, out)


def _label(key: tuple[Hashable, Hashable]) -> str:
    pf, pattern = (thaw(k) for k in key)
    return f"{pf}:{pattern}"


def diff_tables(a: TableSet, b: TableSet) -> dict[str, Any]:
    """The differences of ``b`` from ``a`` as JSON-able data; ``identical`` sums them up."""
    result: dict[str, Any] = {}
    if a.robot_id != b.robot_id:
        result["robot"] = [a.robot_id, b.robot_id]
    signature = signature_differences(a.signature, b.signature, here="in A", there="in B")
    if signature:
        result["signature"] = signature
    learners: dict[str, Any] = {}
    for name in sorted(a.tables.keys() | b.tables.keys()):
        if name not in b.tables:
            learners[name] = {"only_in": "a"}
        elif name not in a.tables:
            learners[name] = {"only_in": "b"}
        else:
            changed = _diff_learner(a.tables[name], b.tables[name], key_path("tables", name))
            if changed:
                learners[name] = changed
    if learners:
        result["learners"] = learners
    plan: dict[str, list[str]] = {"only_a": [], "only_b": [], "changed": []}
    for name in sorted(a.plan.keys() | b.plan.keys()):
        _diff_nodes(a.plan.get(name, []), b.plan.get(name, []), name, plan)
    if any(plan.values()):
        result["plan"] = {k: sorted(v) for k, v in plan.items()}
    # A robot id alone does not make two robots' knowledge differ.
    result["identical"] = not (set(result) - {"robot"})
    return result
