"""What a tables file holds, counted: the learned part of ``robotd tables inspect``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from robotd.persist.format import TableFile
from robotd.persist.plain import key_path
from robotd.persist.schema import iter_ltm, iter_q


def learner_counts(state: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Sizes and experience of one learner: states, visited pairs, visits, LTM edges."""
    states = pairs = visits = 0
    for _, _, per_action in iter_q(state, where):
        states += 1
        pairs += sum(1 for n in per_action if n)
        visits += sum(per_action)
    edges = observations = 0
    for *_, count in iter_ltm(state, where):
        edges += 1
        observations += count
    return {"kind": state.get("kind"), "n_actions": state.get("n_actions"),
            "states": states, "pairs_visited": pairs, "visits": visits,
            "ltm_edges": edges, "ltm_observations": observations,
            "params": dict(state.get("params", {}))}


def plan_counts(plan: Mapping[str, Any]) -> dict[str, Any]:
    """Sizes of the DBM trees: SBMs, nodes, the deepest path and the summed counts."""
    nodes = depth = counts = 0
    stack: list[tuple[Any, int]] = [(node, 1) for tree in plan.values() for node in tree]
    while stack:
        node, level = stack.pop()
        nodes += 1
        depth = max(depth, level)
        counts += node.get("count", 0)
        stack.extend((child, level + 1) for child in node.get("children", []))
    return {"sbms": len(plan), "nodes": nodes, "depth": depth, "count": counts}


def file_summary(loaded: TableFile) -> dict[str, Any]:
    """Everything ``inspect`` shows, as JSON-able plain data."""
    header, tables = loaded.header, loaded.tables
    return {
        "file": loaded.source,
        "format_version": header.format_version,
        "migrated_from": loaded.migrated_from,
        "generation": header.generation,
        "robot": tables.robot_id,
        "created_s": header.created_s,
        "saved_s": header.saved_s,
        "bytes": {"file": loaded.file_bytes, "header": header.header_bytes,
                  "meta": header.meta_bytes, "body": header.body_bytes},
        "checksums": {"meta_crc32": f"{header.meta_crc32:08x}",
                      "body_crc32": f"{header.body_crc32:08x}"},
        "signature_sha256": header.signature_digest.hex(),
        "signature": tables.signature,
        "learners": {name: learner_counts(state, key_path("tables", name))
                     for name, state in tables.tables.items()},
        "plan": plan_counts(tables.plan),
        "history": tables.history,
    }
