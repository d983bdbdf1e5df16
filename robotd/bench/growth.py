"""No growth: the daemon's resident set and its tables over many fast ticks.

``run(quick)`` starts a child interpreter (``python -m robotd.bench.growth --child``) that
sets up a real :class:`~robotd.daemon.Daemon` on ``sim://pbig`` with a
:class:`~robotd.clock.SimClock` (``robotd run --fast``'s loop: no sleeping, the simulator
rendering every exposure, learning online, autosaving, publishing telemetry) and runs it for
100k ticks (6k with ``quick``).  Every 10k ticks (1k) it reports one line of JSON:

* ``rss_kb`` / ``hwm_kb`` from ``/proc/self/status`` (VmRSS, VmHWM);
* the tables: Q-table states and LTM edges of every learner (the three learned action
  patterns and the plan's), DBMs in the reactive plan;
* the bytes of the tables' Python objects (the learners), and of one plain-data snapshot of
  them as a save takes (alive while a save encodes it);
* leak indicators: Python objects the collector tracks and ``sys.getallocatedblocks()``.

A child of its own, so the figures are the daemon's alone (not the bench's heap).  The growth
reported is between the sample at 20k ticks (2k), once the caches and the first episodes'
tables are in place, and the last: target <= 1 MB of RSS, with the LTM bounded by
``[learn] max_ltm_edges``.  While the robot still learns its tables grow, legitimately, so
the growth they do not explain (RSS growth minus the tables' and the snapshot's) is the leak
indicator; and their bytes per LTM edge, times the bound, say what a full memory will cost.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import BuiltinFunctionType, FunctionType, MethodType, ModuleType
from typing import Any

from robotd.bench.procfs import BenchError, clean_env, parse_status, warm_bytecode

TARGET_GROWTH_KB = 1024
FULL = {"ticks": 100_000, "every": 10_000, "baseline": 20_000}
QUICK = {"ticks": 6_000, "every": 1_000, "baseline": 2_000}

Progress = Callable[[float], None]


_NOT_DATA = (type, ModuleType, FunctionType, BuiltinFunctionType, MethodType)


def deep_size(*roots: object) -> int:
    """Bytes of the objects reachable from ``roots`` (each counted once; code is not data)."""
    seen: set[int] = set()
    stack = list(roots)
    total = 0
    while stack:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, _NOT_DATA):
            continue
        seen.add(id(obj))
        total += sys.getsizeof(obj)
        stack.extend(gc.get_referents(obj))
    return total


def _sample(daemon: Any, started: float, *, sizes: bool = True) -> dict[str, Any]:
    """One sample of the child's memory and tables (their bytes only with ``sizes``).

    Measuring the tables' bytes walks every object and builds a snapshot, in the daemon's
    own heap: done at every sample it left some of that resident (0.2-0.3 MB over 100k ticks),
    so it is done where the growth is read, at the baseline and at the end.
    """
    memory = parse_status(Path("/proc/self/status").read_text())
    brain = daemon.brain
    learners = {name: pattern.learner for name, pattern in brain.learned_patterns().items()}
    learners["plan"] = brain.plan_learner.learner
    return {
        # The live tables' Python objects, and one plain-data snapshot of them as a save
        # takes (alive while the writer encodes it).
        "tables_kb": deep_size(*learners.values()) // 1024 if sizes else None,
        "snapshot_kb": deep_size(brain.state_dict()) // 1024 if sizes else None,
        "tick": daemon.tick_count,
        "sim_s": round(daemon.clock.monotonic(), 1),
        "wall_s": round(time.perf_counter() - started, 2),
        "rss_kb": memory.rss_kb,
        "hwm_kb": memory.hwm_kb,
        "threads": memory.threads,
        "q_states": {name: len(learner) for name, learner in learners.items()},
        "ltm_edges": {name: len(getattr(learner, "ltm", ())) for name, learner in
                      learners.items()},
        "dbms": brain.plan.dbm_count(),
        "episodes": daemon.episode,
        "gc_objects": len(gc.get_objects()),
        "allocated_blocks": sys.getallocatedblocks(),
    }


def child(ticks: int, every: int, state_dir: Path, baseline: int = 0) -> None:
    """Run the daemon and print one JSON line per sample (the child's side)."""
    from robotd.bench.rig import SilentNotifier, bench_config
    from robotd.clock import SimClock
    from robotd.daemon import Daemon

    config = bench_config(state_dir)
    daemon = Daemon(config, clock=SimClock(), notifier=SilentNotifier())
    started = time.perf_counter()
    try:
        daemon.setup()
        print(json.dumps({"setup": _sample(daemon, started),
                          "max_ltm_edges": config.learn.max_ltm_edges}), flush=True)
        while daemon.tick_count < ticks:
            daemon.max_ticks = min(ticks, daemon.tick_count + every)
            daemon.run()  # Daemon.run's own loop on simulated time, as ``--fast``
            # the tables' bytes where the growth is read: the first sample at or after the
            # baseline (as _result takes it), and the last
            tick = daemon.tick_count
            sizes = tick >= ticks or tick - every < baseline <= tick
            print(json.dumps(_sample(daemon, started, sizes=sizes)), flush=True)
    finally:
        daemon.close()


def measure(ticks: int, every: int, baseline: int, *,
            progress: Progress | None = None) -> dict[str, Any]:
    """Run the child and collect its samples; see the module docstring."""
    if not 0 < every <= baseline < ticks:
        raise ValueError(f"need 0 < every <= baseline < ticks, got {every}, {baseline}, {ticks}")
    warm_bytecode()  # no measured start compiles robotd from source
    with tempfile.TemporaryDirectory(prefix="robotd-bench-growth-") as folder:
        argv = [sys.executable, "-m", "robotd.bench.growth", "--child", "--ticks", str(ticks),
                "--every", str(every), "--baseline", str(baseline),
                "--state-dir", str(Path(folder) / "state")]
        log_path = Path(folder) / "child.log"
        with open(log_path, "w") as log:
            process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=log, text=True,
                                       env=clean_env())
            assert process.stdout is not None
            samples: list[dict[str, Any]] = []
            head: dict[str, Any] = {}
            try:
                for line in process.stdout:
                    record = json.loads(line)
                    if "setup" in record:
                        head = record
                        continue
                    samples.append(record)
                    if progress is not None:
                        progress(record["tick"] / ticks)
                code = process.wait()
            finally:
                if process.poll() is None:
                    process.kill()
                    process.wait()
        if code != 0 or not head or not samples:
            tail = log_path.read_text()[-500:].strip()
            raise BenchError(f"the growth child exited {code}: {tail or 'no output'}")
    return _result(head, samples, baseline=baseline, ticks=ticks)


def _result(head: dict[str, Any], samples: list[dict[str, Any]], *, baseline: int,
            ticks: int) -> dict[str, Any]:
    base = next((s for s in samples if s["tick"] >= baseline), samples[0])
    last = samples[-1]
    max_edges = head["max_ltm_edges"]
    largest_ltm = max((max(s["ltm_edges"].values(), default=0) for s in samples), default=0)
    result: dict[str, Any] = {
        "ticks": last["tick"],
        "requested_ticks": ticks,
        "sim_hours": round(last["sim_s"] / 3600.0, 2),
        "wall_s": last["wall_s"],
        "ms_per_tick": (last["wall_s"] - head["setup"]["wall_s"]) / max(1, last["tick"]) * 1e3,
        "after_setup": head["setup"],
        "samples": samples,
        "baseline_tick": base["tick"],
        "rss_growth_kb": last["rss_kb"] - base["rss_kb"],
        "hwm_growth_kb": last["hwm_kb"] - base["hwm_kb"],
        "gc_objects_growth": last["gc_objects"] - base["gc_objects"],
        "allocated_blocks_growth": last["allocated_blocks"] - base["allocated_blocks"],
        "ltm_edges_growth": sum(last["ltm_edges"].values()) - sum(base["ltm_edges"].values()),
        "tables_growth_kb": last["tables_kb"] - base["tables_kb"],
        "snapshot_growth_kb": last["snapshot_kb"] - base["snapshot_kb"],
        "q_states_growth": sum(last["q_states"].values()) - sum(base["q_states"].values()),
        "max_ltm_edges": max_edges,
        "largest_ltm": largest_ltm,
    }
    # What the tables' own growth does not explain: the leak indicator.
    result["unexplained_growth_kb"] = (result["rss_growth_kb"] - result["tables_growth_kb"]
                                       - result["snapshot_growth_kb"])
    # Live tables plus a snapshot per LTM edge added (the Q rows grow along, and are in it);
    # times the bound, what a full memory will cost.
    added = result["ltm_edges_growth"]
    per_edge = ((result["tables_growth_kb"] + result["snapshot_growth_kb"]) * 1024 / added
                if added > 0 else math.nan)
    n_learners = len(last["ltm_edges"])
    result["bytes_per_ltm_edge"] = per_edge
    result["tables_at_bound_mb"] = per_edge * max_edges * n_learners / 2**20
    result["targets"] = [
        {"name": f"RSS growth {_ticks(base['tick'])}..{_ticks(last['tick'])} ticks",
         "value": result["rss_growth_kb"] / 1024, "limit": TARGET_GROWTH_KB / 1024,
         "unit": "MB", "ok": result["rss_growth_kb"] <= TARGET_GROWTH_KB},
        {"name": "RSS growth beyond the tables' own", "value":
         result["unexplained_growth_kb"] / 1024, "limit": TARGET_GROWTH_KB / 1024, "unit": "MB",
         "ok": result["unexplained_growth_kb"] <= TARGET_GROWTH_KB},
        {"name": "largest LTM / max_ltm_edges", "value": largest_ltm / max_edges,
         "limit": 1.0, "unit": "x", "ok": largest_ltm <= max_edges},
    ]
    return result


def _kb(value: int | None) -> str:
    return "-" if value is None else str(value)


def _ticks(n: int) -> str:
    return f"{n // 1000}k" if n >= 1000 and n % 1000 == 0 else str(n)


def run(quick: bool = False, progress: Progress | None = None) -> dict[str, Any]:
    """The growth section: 100k ticks sampled every 10k (``quick``: 6k every 1k)."""
    return measure(**(QUICK if quick else FULL), progress=progress)


def format_table(result: dict[str, Any]) -> str:
    """The samples for a terminal."""
    lines = [f"growth: {result['ticks']} fast ticks ({result['sim_hours']} h simulated) in "
             f"{result['wall_s']:.0f} s ({result['ms_per_tick']:.2f} ms per tick with the "
             "simulator), a child process",
             f"  {'tick':>8}{'RSS MB':>9}{'HWM MB':>9}{'Q states':>10}{'LTM edges':>11}"
             f"{'tables KB':>11}{'snap KB':>9}{'DBMs':>6}{'episodes':>10}{'gc objects':>12}"
             f"{'blocks':>10}"]
    lines.extend(f"  {s['tick']:>8}{s['rss_kb'] / 1024:9.1f}{s['hwm_kb'] / 1024:9.1f}"
                 f"{sum(s['q_states'].values()):>10}{sum(s['ltm_edges'].values()):>11}"
                 f"{_kb(s['tables_kb']):>11}{_kb(s['snapshot_kb']):>9}"
                 f"{s['dbms']:>6}{s['episodes']:>10}{s['gc_objects']:>12}"
                 f"{s['allocated_blocks']:>10}"
                 for s in [result["after_setup"], *result["samples"]])
    lines.append(f"  from tick {result['baseline_tick']} to {result['ticks']}: RSS "
                 f"{result['rss_growth_kb'] / 1024:+.2f} MB, gc objects "
                 f"{result['gc_objects_growth']:+d}, blocks "
                 f"{result['allocated_blocks_growth']:+d}, "
                 f"LTM edges {result['ltm_edges_growth']:+d}, Q states "
                 f"{result['q_states_growth']:+d}; largest LTM {result['largest_ltm']} of "
                 f"max_ltm_edges {result['max_ltm_edges']}")
    lines.append(f"  the tables grew {result['tables_growth_kb']:+d} KB and a save's snapshot "
                 f"{result['snapshot_growth_kb']:+d} KB: RSS growth beyond them "
                 f"{result['unexplained_growth_kb'] / 1024:+.2f} MB; "
                 f"{result['bytes_per_ltm_edge']:.0f} B of tables + snapshot per LTM edge "
                 f"added, so {result['tables_at_bound_mb']:.0f} MB with every learner's LTM "
                 "at max_ltm_edges")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m robotd.bench.growth [--quick]``, or the child with ``--child``."""
    parser = argparse.ArgumentParser(prog="python -m robotd.bench.growth")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--ticks", type=int, default=FULL["ticks"])
    parser.add_argument("--every", type=int, default=FULL["every"])
    parser.add_argument("--baseline", type=int, default=FULL["baseline"])
    parser.add_argument("--state-dir", type=Path)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    if args.child:
        if args.state_dir is None:
            parser.error("--child needs --state-dir")
        child(args.ticks, args.every, args.state_dir, args.baseline)
        return 0
    print(format_table(run(args.quick)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
