"""Tables to test with: deterministic, plain, shaped like the learners' state_dict()."""

from __future__ import annotations

import random
import struct
import zlib
from collections.abc import Callable
from typing import Any, cast

from robotd.persist import LoadResult, TableFile, TableSet
from robotd.persist.format import _HEADER, HEADER_BYTES

SIGNATURE: dict[str, Any] = {
    "states": {"gamma": 12, "delta": 12, "box_band": 4},
    "actions": ["moveF", "moveFFL", "moveFFR", "turnL", "turnR"],
    "patterns": ["approach", "push", "circle"],
}


def make_learner(seed: int = 0, *, n_states: int = 6, n_actions: int = 5, n_edges: int = 12,
                 kind: str = "spql") -> dict[str, Any]:
    """A learner state with tuple states, Q values, visit counts and LTM edges."""
    rng = random.Random(seed)
    states = [(g, d, rng.choice(["near", "far"])) for g, d in
              rng.sample([(g, d) for g in range(12) for d in range(12)], n_states)]
    q = [[s, [round(rng.uniform(-1, 1), 6) for _ in range(n_actions)],
          [rng.randrange(0, 20) for _ in range(n_actions)]] for s in states]
    edges: set[tuple[Any, int, Any]] = set()
    while len(edges) < n_edges:
        edges.add((rng.choice(states), rng.randrange(n_actions), rng.choice(states)))
    ltm = [[s, a, s2, round(rng.random(), 6), rng.randrange(0, 30)]
           for s, a, s2 in sorted(edges, key=repr)]
    return {"kind": kind, "n_actions": n_actions,
            "params": {"alpha": 0.1, "gamma": 0.95, "epsilon": 0.1},
            "q": q, "ltm": ltm, "n_updates": rng.randrange(1000)}


def make_plan(seed: int = 0) -> dict[str, Any]:
    rng = random.Random(seed)

    def node(pf: str, pattern: str, children: list[Any]) -> dict[str, Any]:
        return {"pf": pf, "action_pattern": pattern, "reliability": round(rng.random(), 6),
                "count": rng.randrange(1, 50), "children": children}

    return {"pbig": [node("box_seen", "approach", [node("box_near", "push", [])]),
                     node("box_lost", "circle", [])],
            "charge": [node("charger_seen", "approach", [])]}


def make_tables(seed: int = 0, *, robot_id: str = "robot-a", **learner_kw: Any) -> TableSet:
    return TableSet(
        tables={"approach": make_learner(seed, **learner_kw),
                "push": make_learner(seed + 1, **learner_kw),
                "plan": make_learner(seed + 2, kind="q", **learner_kw)},
        plan=make_plan(seed), signature=SIGNATURE, robot_id=robot_id)


def plain(value: Any) -> Any:
    """What msgpack gives back: tuples as lists."""
    if isinstance(value, tuple | list):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


def rewrite_header(data: bytes, **fields: Any) -> bytes:
    """``data`` with some version-1 header fields replaced and the header CRC fixed."""
    names = ["magic", "version", "header_bytes", "flags", "generation", "created_s",
             "saved_s", "meta_bytes", "body_bytes", "meta_crc", "body_crc", "digest", "crc"]
    values = dict(zip(names, _HEADER.unpack_from(data), strict=True))
    values.update(fields)
    header = _HEADER.pack(*(values[n] for n in names))[:-4]
    return header + struct.pack("<I", zlib.crc32(header)) + data[HEADER_BYTES:]


def loaded(result: LoadResult) -> TableFile:
    """The file a load found (the test fails if it found none)."""
    assert result.file is not None, result.events
    return result.file


def learner_of(tables: TableSet, name: str) -> dict[str, Any]:
    """A learner state of test tables, to change in place."""
    return cast(dict[str, Any], tables.tables[name])


def snap(tag: str) -> Callable[[], TableSet]:
    """A snapshot function returning tables tagged by their robot id."""
    return lambda: TableSet(tables={}, plan={}, signature=SIGNATURE, robot_id=tag)
