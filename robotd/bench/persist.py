"""Benchmark of saving the learned tables: the cost of a save against writing the bytes raw.

``run(quick)`` builds a realistic robot's tables in the learners' own format (5 learners: four
action patterns and the reactive plan, 3,000 Q rows of 8 actions, 10,000 LTM edges, a DBM
tree) and measures, side by side in one run (every repeat times every candidate in turn, so
the machine's noise falls on all of them alike), medians over the repeats:

* ``msgpack``: ``msgpack.packb`` of the body alone (the floor of any msgpack format);
* ``encode``: the tables to bytes (msgpack, the write-time checks, CRCs);
* ``save``: :meth:`TableStore.save` (encode, temp file, fsync, backup link, rename, fsync dir);
* ``raw_durable``: the same bytes with the same fsync discipline (temp, fsync, rename, fsync
  dir): what durability costs anyway;
* ``raw_plain``: the same bytes written with a plain ``open/write/close``, no fsync;
* ``load``: reading and checking the file back (what the daemon pays at start).

The two ratios ``save / raw_durable`` and ``save / raw_plain`` say what the format costs on
top of a durable write, and what a crash-safe save costs against a naive one.  The tick side:
``handoff`` is what ``maybe_save`` costs the tick thread when a save is due (the snapshot
hand-off, not the write), and ``tick_stretch`` how much a 1 ms piece of tick work is slowed
while the writer thread encodes and writes (the GIL), against the same work with no save.

``format_table(result)`` renders it; ``python -m robotd.bench.persist`` prints it.
``directory`` should be on the robot's state file system (fsync on tmpfs costs nothing; on a
CF card it dominates).
"""

from __future__ import annotations

import random
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgpack

from robotd.clock import RealClock
from robotd.persist import Autosaver, TableSet, TableStore, encode, read_file
from robotd.persist.fsutil import publish

N_PATTERNS = 4
Q_ROWS = 3000
N_ACTIONS = 8
LTM_EDGES = 10_000


def realistic_tables(seed: int = 0) -> TableSet:
    """A robot after weeks of learning, in the ``robotd.learn/1`` format."""
    rng = random.Random(seed)
    states = [[g, d, b] for g in range(12) for d in range(12) for b in range(4)]  # 576
    learners: dict[str, Any] = {}
    names = [f"pattern_{i}" for i in range(N_PATTERNS)] + ["reactive_plan"]
    for i, name in enumerate(names):
        rows = Q_ROWS // len(names)
        chosen = rng.sample(states * 2, rows)  # duplicates are fine as distinct tuples below
        q = [[[*s, j], [rng.uniform(0, 1) for _ in range(N_ACTIONS)],
              [rng.randrange(60) for _ in range(N_ACTIONS)]] for j, s in enumerate(chosen)]
        edges = LTM_EDGES // len(names)
        ltm: list[list[Any]] = []
        seen: set[tuple[str, int, str]] = set()
        while len(ltm) < edges:
            k = len(ltm)
            s, a, s2 = q[k % rows][0], rng.randrange(N_ACTIONS), q[rng.randrange(rows)][0]
            if (repr(s), a, repr(s2)) in seen:
                continue
            seen.add((repr(s), a, repr(s2)))
            count = rng.randrange(1, 40)
            ltm.append([s, a, s2, count / (count + rng.randrange(5)), count])
        learners[name] = {
            "format": "robotd.learn/1", "kind": "spql", "n_actions": N_ACTIONS,
            "params": {"alpha": 0.1, "gamma": 0.95, "epsilon": 0.1, "eta": 0.5, "seed": i},
            "counters": {"n_updates": 10**6, "n_steps": 10**6, "n_episodes": 3000,
                         "n_discarded": 40},
            "q": q, "ltm": ltm, "goals": [q[0][0], q[1][0]],
            "rewards": [[q[0][0], 1.0, 300]], "terminals": [q[0][0]],
        }
    plan = {"pbig": [{"pf": f"pf{i}", "action_pattern": f"pattern_{i % N_PATTERNS}",
                      "reliability": rng.random(), "count": rng.randrange(100),
                      "children": [{"pf": f"pf{i}.{j}", "action_pattern": "pattern_0",
                                    "reliability": rng.random(), "count": 3, "children": []}
                                   for j in range(4)]} for i in range(10)]}
    signature = {"states": {"gamma": 12, "delta": 12, "box_band": 4},
                 "actions": ["moveF", "moveFFL", "moveFFR", "moveFL", "moveFR", "moveB",
                             "turnL", "turnR"],
                 "patterns": names[:-1]}
    return TableSet(tables=learners, plan=plan, signature=signature, robot_id="bench")


def _plain_write(path: Path, data: bytes) -> None:
    with open(path, "wb") as stream:
        stream.write(data)


def _median_ms(samples: list[float]) -> float:
    return statistics.median(samples) * 1e3


def _interleaved(candidates: dict[str, Callable[[], object]], repeats: int,
                 ) -> dict[str, list[float]]:
    times: dict[str, list[float]] = {name: [] for name in candidates}
    for _ in range(repeats):
        for name, fn in candidates.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return times


def _tick_work(duration_s: float) -> None:
    # Pure-Python work, as the ASM's per-tick decisions are (the GIL is what is measured).
    end = time.perf_counter() + duration_s
    x = 0
    while time.perf_counter() < end:
        x += 1


def _tick_stretch(store: TableStore, tables: TableSet, ticks: int) -> dict[str, float]:
    """A 1 ms piece of tick work at 100 Hz, timed with and without saves in the background."""
    work_s = 0.001

    def loop(saver: Autosaver | None) -> list[float]:
        took = []
        for _ in range(ticks):
            if saver is not None:
                saver.flush(0.0)
                saver.mark_dirty(0.0)
                saver.maybe_save(1e9, lambda: tables)  # always due: keep the writer busy
            start = time.perf_counter()
            _tick_work(work_s)
            took.append(time.perf_counter() - start)
            time.sleep(0.009)
        return took

    quiet = loop(None)
    saver = Autosaver(store, debounce_s=0.0, max_interval_s=0.0, clock=RealClock())
    try:
        busy = loop(saver)
    finally:
        saver.close()
    quiet.sort()
    busy.sort()

    def p99(values: list[float]) -> float:
        return values[min(len(values) - 1, int(len(values) * 0.99))]

    return {"work_ms": work_s * 1e3, "saves": float(saver.saves),
            "quiet_median_ms": _median_ms(quiet), "quiet_p99_ms": p99(quiet) * 1e3,
            "saving_median_ms": _median_ms(busy), "saving_p99_ms": p99(busy) * 1e3,
            "saving_max_ms": busy[-1] * 1e3}


def _handoff(store: TableStore, tables: TableSet, repeats: int) -> dict[str, float]:
    saver = Autosaver(store, debounce_s=5.0, max_interval_s=60.0, clock=RealClock())
    idle, due = [], []
    try:
        for _ in range(repeats):
            start = time.perf_counter()
            saver.mark_dirty(0.0)
            saver.maybe_save(1.0, lambda: tables)  # not due yet
            idle.append(time.perf_counter() - start)
            start = time.perf_counter()
            saver.maybe_save(10.0, lambda: tables)  # due: hand the snapshot over
            due.append(time.perf_counter() - start)
            saver.flush(30.0)
    finally:
        saver.close()
    return {"not_due_us": statistics.median(idle) * 1e6,
            "due_us": statistics.median(due) * 1e6, "due_max_us": max(due) * 1e6}


def run(quick: bool, directory: str | None = None) -> dict[str, Any]:
    """Measure (see the module doc); ``quick``: fewer repeats, a shorter tick test."""
    return measure(realistic_tables(), repeats=5 if quick else 21,
                   ticks=60 if quick else 300, directory=directory)


def measure(tables: TableSet, *, repeats: int, ticks: int,
            directory: str | None = None) -> dict[str, Any]:
    """The figures of :func:`run` for any tables (the test suite uses small ones)."""
    with tempfile.TemporaryDirectory(prefix="robotd-bench-", dir=directory) as folder:
        root = Path(folder)
        store = TableStore(root / "state")
        store.save(tables)  # the backup link needs a current file, as on a running robot
        data = encode(tables, generation=1, created_s=0.0, saved_s=0.0)
        raw_durable, raw_plain = root / "raw_durable.bin", root / "raw_plain.bin"
        times = _interleaved({
            "msgpack": lambda: msgpack.packb({"tables": tables.tables, "plan": tables.plan},
                                             use_bin_type=True),
            "encode": lambda: encode(tables, generation=1, created_s=0.0, saved_s=0.0),
            "save": lambda: store.save(tables),
            "raw_durable": lambda: publish(data, raw_durable),
            "raw_plain": lambda: _plain_write(raw_plain, data),
            "load": lambda: read_file(store.main_path),
        }, repeats)
        medians = {name: _median_ms(samples) for name, samples in times.items()}
        handoff = _handoff(store, tables, repeats)
        stretch = _tick_stretch(store, tables, ticks)
    q_rows = sum(len(state.get("q", [])) for state in tables.tables.values())
    edges = sum(len(state.get("ltm", [])) for state in tables.tables.values())
    actions = max((state.get("n_actions", 0) for state in tables.tables.values()), default=0)
    return {
        "repeats": repeats,
        "tables": {"learners": len(tables.tables), "q_rows": q_rows, "actions": actions,
                   "ltm_edges": edges},
        "bytes": len(data),
        "bytes_per_ltm_edge_and_q_row": len(data) / max(1, edges + q_rows),
        "ms": medians,
        "ratio_save_to_raw_durable": medians["save"] / medians["raw_durable"],
        "ratio_save_to_raw_plain": medians["save"] / medians["raw_plain"],
        "tick": {"handoff": handoff, "stretch": stretch},
        "directory": directory or tempfile.gettempdir(),
    }


def format_table(result: dict[str, Any]) -> str:
    """The result for a terminal."""
    ms, t = result["ms"], result["tables"]
    handoff, stretch = result["tick"]["handoff"], result["tick"]["stretch"]
    lines = [
        f"tables: {t['learners']} learners, {t['q_rows']} Q rows x {t['actions']} actions, "
        f"{t['ltm_edges']} LTM edges -> {result['bytes']} bytes "
        f"({result['bytes_per_ltm_edge_and_q_row']:.0f} B per edge or row); "
        f"medians of {result['repeats']} in {result['directory']}",
        f"  {'msgpack alone':<28}{ms['msgpack']:8.2f} ms",
        f"  {'encode (msgpack + checks)':<28}{ms['encode']:8.2f} ms",
        f"  {'save (crash-safe)':<28}{ms['save']:8.2f} ms",
        f"  {'raw, same fsync discipline':<28}{ms['raw_durable']:8.2f} ms",
        f"  {'raw, plain write':<28}{ms['raw_plain']:8.2f} ms",
        f"  {'load (read + check)':<28}{ms['load']:8.2f} ms",
        f"  save / raw with fsync: {result['ratio_save_to_raw_durable']:.2f}x; "
        f"save / plain write: {result['ratio_save_to_raw_plain']:.1f}x",
        f"tick thread: maybe_save {handoff['not_due_us']:.1f} us when not due, "
        f"{handoff['due_us']:.1f} us (max {handoff['due_max_us']:.0f}) to hand a due save over",
        f"  1 ms of tick work while saving: median {stretch['saving_median_ms']:.2f} ms, "
        f"p99 {stretch['saving_p99_ms']:.2f}, max {stretch['saving_max_ms']:.2f} "
        f"(quiet: median {stretch['quiet_median_ms']:.2f}, p99 {stretch['quiet_p99_ms']:.2f}; "
        f"{stretch['saves']:.0f} saves)",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m robotd.bench.persist [--quick] [--dir D] [--json]``."""
    import argparse
    import json

    parser = argparse.ArgumentParser(prog="python -m robotd.bench.persist",
                                     description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--dir", metavar="D", help="measure on this file system")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    result = run(args.quick, args.dir)
    print(json.dumps(result, indent=2) if args.json else format_table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
