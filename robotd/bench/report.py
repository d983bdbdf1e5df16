"""The bench's report: one document, as a table for people and as JSON for machines.

The document (``robotd.bench/1``)::

    {"schema": "robotd.bench/1", "robotd": "0.1.0", "quick": false,
     "started_at": "2026-01-01T12:00:00Z", "wall_s": 412.0, "argv": [...],
     "machine": {"cpu": ..., "cores": 2, "load_average": [...], "load_average_end": [...]},
     "libraries": {"numpy": ..., "opencv": ..., ...},
     "sections": {"tick": {"status": "ok", "wall_s": 9.1, "result": {...}},
                  "asm": {"status": "error", "error": "..."}, ...},
     "targets": [{"section": "tick", "name": "tick p50 (wall)", "value": 1.2, "limit": 1.5,
                  "unit": "ms", "cmp": "<=", "ok": true}, ...],
     "ok": true}

``targets`` gathers every section's verdicts: the sections written for the budget list their
own; for the others they are read from their results here (a missing figure gives no row).
Non-finite numbers become ``null`` (JSON has no NaN).
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Callable
from typing import Any

from robotd.bench.sections import BY_NAME

SCHEMA = "robotd.bench/1"

Target = dict[str, Any]


def target(name: str, value: float | None, limit: float, unit: str, *, cmp: str = "<=",
           figure_only: bool = False) -> Target:
    """One verdict row (``ok`` from ``value cmp limit``; None for a figure without a limit)."""
    ok: bool | None = None
    if not figure_only:
        ok = value is not None and math.isfinite(value) and (
            value <= limit if cmp == "<=" else value >= limit)
    return {"name": name, "value": value, "limit": limit, "unit": unit, "cmp": cmp, "ok": ok}


def _vision_targets(result: dict[str, Any]) -> list[Target]:
    targets = result.get("targets", {})
    part = result.get("one_thread") or result["default"]
    return [target("vision extraction + filters (1 thread)", part["us"]["tick"] / 1000.0,
                   targets.get("tick_ms", 1.0), "ms"),
            target("vision / bare OpenCV (1 thread)", part["ratio_tick_to_bare"],
                   targets.get("ratio", 1.3), "x")]


def _telemetry_targets(result: dict[str, Any]) -> list[Target]:
    worst_name, worst = max(result["scenarios"].items(), key=lambda kv: kv[1]["mean_us"])
    return [target(f"telemetry per tick, mean ({worst_name} subscriber, worst)",
                   worst["mean_us"] / 1000.0, result["budget_us"] / 1000.0, "ms")]


def _episodes(row: dict[str, Any]) -> float:
    return math.inf if row["episodes"] is None else float(row["episodes"])


def _learning_targets(result: dict[str, Any]) -> list[Target]:
    by_env: dict[str, dict[str, dict[str, Any]]] = {}
    for row in result["tabular"]:
        by_env.setdefault(row["env"], {})[row["learner"]] = row
    envs = [rows for rows in by_env.values() if {"spql", "q-learning", "dyna-q"} <= set(rows)]
    if not envs:
        return []
    n = len(envs)

    def count(check: Callable[[dict[str, dict[str, Any]]], bool]) -> int:
        return sum(1 for rows in envs if check(rows))

    checks = [
        ("SPQL: fewer episodes than Q-learning",
         lambda r: _episodes(r["spql"]) < _episodes(r["q-learning"])),
        ("SPQL: no more episodes than Dyna-Q",
         lambda r: _episodes(r["spql"]) <= _episodes(r["dyna-q"])),
        ("SPQL: fewer value updates than Dyna-Q",
         lambda r: r["spql"]["value_updates"] < r["dyna-q"]["value_updates"]),
        ("SPQL: less CPU than Dyna-Q", lambda r: r["spql"]["cpu_ms"] < r["dyna-q"]["cpu_ms"]),
    ]
    return [target(f"{name} (problems)", count(check), n, f"/{n}", cmp=">=")
            for name, check in checks]


def _persist_targets(result: dict[str, Any]) -> list[Target]:
    # Issue 6 asks for the figure, not a limit: reported without a verdict.
    return [target(f"save {result['tables']['ltm_edges']} LTM edges / raw durable write",
                   result["ratio_save_to_raw_durable"], math.inf, "x", figure_only=True)]


def _asm_targets(result: dict[str, Any]) -> list[Target]:
    us = result["us_per_tick"]
    return [target("ASM tick (learned plan, run mode)", us["tick learned"] / 1000.0,
                   result["target_ms"], "ms"),
            target("ASM tick (learning)", us["tick learning"] / 1000.0, math.inf, "ms",
                   figure_only=True)]


def _sim_targets(result: dict[str, Any]) -> list[Target]:
    return [target(f"simulator {name}", row["ticks_per_s"], row["target_ticks_per_s"],
                   "ticks/s", cmp=">=")
            for name, row in result.items() if "target_ticks_per_s" in row]


_ADAPTERS: dict[str, Callable[[dict[str, Any]], list[Target]]] = {
    "vision": _vision_targets, "asm": _asm_targets, "telemetry": _telemetry_targets,
    "learning": _learning_targets, "persist": _persist_targets, "sim": _sim_targets,
}


def section_targets(name: str, result: dict[str, Any]) -> list[Target]:
    """The verdicts of one section's result (its own list, else read by an adapter)."""
    own = result.get("targets")
    rows: list[Target] = [{"unit": "", "cmp": "<=", **row} for row in
                          (own if isinstance(own, list) else [])
                          if isinstance(row, dict) and {"name", "value", "limit"} <= set(row)]
    adapter = _ADAPTERS.get(name)
    if adapter is not None:
        # A section whose format changed: its table still shows, it just gets no verdict here.
        with contextlib.suppress(KeyError, TypeError, ValueError, ZeroDivisionError):
            rows.extend(adapter(result))
    return [{"section": name, **row} for row in rows]


def all_targets(sections: dict[str, dict[str, Any]]) -> list[Target]:
    """Every verdict of the sections that ran."""
    rows: list[Target] = []
    for name, entry in sections.items():
        if entry.get("status") == "ok":
            rows.extend(section_targets(name, entry["result"]))
    return rows


def overall_ok(document: dict[str, Any]) -> bool:
    """Every section ran and no verdict is a miss (rows without a verdict do not count)."""
    ran = all(entry.get("status") == "ok" for entry in document["sections"].values())
    return ran and all(row["ok"] is not False for row in document["targets"])


# --- for people --------------------------------------------------------------------------


def _value(row: Target) -> str:
    value = row["value"]
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    if isinstance(value, int) or (float(value).is_integer() and abs(value) >= 10):
        return f"{value:.0f}"
    return f"{value:.3g}" if abs(value) < 100 else f"{value:.0f}"


def format_targets(targets: list[Target]) -> str:
    """The verdicts as one table."""
    if not targets:
        return "targets: none measured in this run"
    width = max(len(row["name"]) for row in targets) + 2
    lines = [f"{'section':<10}{'target':<{width}}{'measured':>10}  {'limit':<18}verdict"]
    for row in targets:
        limit = row["limit"]
        if row["ok"] is None or limit is None or (isinstance(limit, float)
                                                  and math.isinf(limit)):
            bound = "(figure only)"
        else:
            bound = f"{row['cmp']} {_value({'value': limit})} {row['unit']}".rstrip()
        verdict = {True: "met", False: "MISSED", None: "-"}[row["ok"]]
        lines.append(f"{row.get('section', ''):<10}{row['name']:<{width}}{_value(row):>10}  "
                     f"{bound:<18}{verdict}")
    return "\n".join(lines)


def format_machine(document: dict[str, Any]) -> str:
    """Where and when it ran."""
    m, libs = document["machine"], document.get("libraries", {})
    lib_text = ", ".join(f"{k} {v}" for k, v in libs.items())
    # "full" is the sections' length, not that every section ran: --only names the ones that did
    only = any(str(a).startswith("--only") for a in document.get("argv", []))
    scope = f" of {', '.join(document.get('sections', {}))}" if only else ""
    return "\n".join([
        f"robotd {document['robotd']} bench, {'quick' if document['quick'] else 'full'} run"
        f"{scope}, "
        f"started {document['started_at']}, {document['wall_s']:.0f} s",
        f"machine: {m['cpu']}, {m['cores']} cores ({m['usable_cores']} usable), "
        f"{m['memory_mb']} MB, {m['arch']} Linux {m['kernel']}, Python {m['python']}",
        f"load average (1/5/15 min) at start {m['load_average']}, at end "
        f"{m.get('load_average_end', [])}",
        f"libraries: {lib_text}",
        f"bytecode of the measured processes: {document.get('bytecode', '?')}",
    ])


def format_report(document: dict[str, Any]) -> str:
    """The whole report for a terminal: machine, verdicts, then every section's table."""
    parts = [format_machine(document), "", format_targets(document["targets"])]
    for name, entry in document["sections"].items():
        section = BY_NAME.get(name)
        title = section.title if section else name
        parts += ["", f"== {name}: {title} " + "=" * max(0, 70 - len(name) - len(title))]
        status = entry.get("status")
        if status == "ok":
            try:
                text = section.format(entry["result"]) if section else json.dumps(entry)
            except Exception as exc:  # a section's formatter must not lose the other tables
                text = f"(cannot format this section's result: {type(exc).__name__}: {exc}; " \
                       "--json has it)"
            parts.append(text)
            parts.append(f"({entry['wall_s']:.1f} s)")
        else:
            parts.append(f"{status}: {entry.get('error', '')}")
    if not document.get("targets"):
        verdict = "no target measured"
    else:
        verdict = "every target met" if document["ok"] else "NOT every target met (see above)"
    parts += ["", f"robotd bench: {verdict}"]
    return "\n".join(parts)


# --- for machines --------------------------------------------------------------------------


def plain(value: Any) -> Any:
    """``value`` as JSON-ready data: NaN and infinities to None, tuples to lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if value is None or isinstance(value, bool | int | str):
        return value
    return str(value)


def to_json(document: dict[str, Any]) -> str:
    """The document as one JSON text (strict: no NaN)."""
    return json.dumps(plain(document), indent=1, allow_nan=False)


def main(argv: list[str] | None = None) -> int:
    """``python -m robotd.bench.report RUN.json``: the table of a saved ``--json`` document."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="python -m robotd.bench.report",
                                     description="Print the table of a saved robotd bench "
                                     "--json document (and optionally draw its plot).")
    parser.add_argument("document", metavar="RUN.json")
    parser.add_argument("--plot", metavar="OUT.png")
    args = parser.parse_args(argv)
    try:
        with open(args.document, encoding="utf-8") as stream:
            document = json.load(stream)
        if not isinstance(document, dict) or document.get("schema") != SCHEMA:
            raise ValueError(f"not a {SCHEMA} document")
    except (OSError, ValueError) as exc:
        print(f"robotd: error: {args.document}: {exc}", file=sys.stderr)
        return 2
    print(format_report(document))
    if args.plot:
        from robotd.bench.plot import check_plot_path, write_plot
        from robotd.bench.procfs import BenchError

        try:
            write_plot(document, check_plot_path(args.plot))
        except BenchError as exc:
            print(f"robotd: error: {exc}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
