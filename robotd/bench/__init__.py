"""The performance budget: one section per subsystem, measured side by side (``robotd bench``).

``robotd bench [--json] [--plot OUT.png] [--quick] [--only SECTION ...]`` runs the sections of
:mod:`robotd.bench.sections` in turn (one process; the real-time, growth and READY=1 sections
start their own daemons), then prints one report: the machine, every target's verdict, and
each section's table (:mod:`robotd.bench.report`), or with ``--json`` the same as one JSON
document.  ``--plot`` draws the tick-time distribution and the learning curves.

A section that fails is reported as such and the others still run (exit code 1); the figures
measured so far are never lost, not even to Ctrl-C (the partial report is printed, exit 130).
A missed target is a finding, not a failure: the exit code stays 0.  Bad arguments (an
unknown section, a plot path that cannot be written, no matplotlib for ``--plot``) are
refused before anything runs.

This module imports nothing heavy: each section imports what it measures when it runs.
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import UTC, datetime
from typing import Any

from robotd.bench.procfs import BenchError

__all__ = ["BenchError", "cmd_bench", "run_sections"]


def run_sections(names: list[str] | None, *, quick: bool,
                 argv: list[str] | None = None) -> tuple[dict[str, Any], bool]:
    """Run the sections asked for; (the report document, whether it was interrupted)."""
    from robotd._version import __version__
    from robotd.bench.procfs import (
        bytecode_note,
        library_versions,
        load_average,
        machine,
        require_linux,
    )
    from robotd.bench.progress import BenchProgress
    from robotd.bench.report import SCHEMA, all_targets, overall_ok
    from robotd.bench.sections import resolve

    require_linux()
    chosen = resolve(names)
    started = time.perf_counter()
    document: dict[str, Any] = {
        "schema": SCHEMA, "robotd": __version__, "quick": quick,
        "started_at": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "argv": argv or [], "machine": machine(), "sections": {},
    }
    progress = BenchProgress({s.name: s.quick_s if quick else s.full_s for s in chosen})
    interrupted = False
    try:
        for section in chosen:
            progress.start(section.name)
            section_started = time.perf_counter()
            entry: dict[str, Any]
            try:
                result = section.run(quick, progress=progress.update)
                entry = {"status": "ok", "result": result}
            except KeyboardInterrupt:
                document["sections"][section.name] = {"status": "interrupted",
                                                      "error": "Ctrl-C"}
                interrupted = True
                break
            except BenchError as exc:
                entry = {"status": "error", "error": str(exc)}
            except Exception as exc:  # one broken section must not cost the others' figures
                entry = {"status": "error", "error": f"{type(exc).__name__}: {exc}"}
            entry["wall_s"] = time.perf_counter() - section_started
            document["sections"][section.name] = entry
            progress.finish(section.name)
    finally:
        progress.close()
    document["wall_s"] = time.perf_counter() - started
    document["machine"]["load_average_end"] = load_average()
    document["bytecode"] = bytecode_note()
    try:
        document["libraries"] = library_versions()
    except ImportError as exc:
        document["libraries"] = {"error": str(exc)}
    document["targets"] = all_targets(document["sections"])
    document["ok"] = overall_ok(document) and not interrupted
    return document, interrupted


def cmd_bench(args: argparse.Namespace) -> int:
    """``robotd bench``: run, print the report (or JSON), draw the plot; see the module doc."""
    from robotd.bench.plot import check_plot_path, write_plot
    from robotd.bench.report import format_report, to_json
    from robotd.bench.sections import resolve

    resolve(args.only)  # an unknown section is refused before anything runs
    from robotd.crash import enable_crash_tracebacks

    # A section that crashes in C (once: libzmq's session_base.cpp:233 assertion, section
    # unknown) then says where, with every thread's stack.
    enable_crash_tracebacks()
    plot_path = check_plot_path(args.plot) if args.plot else None
    argv = ["robotd", "bench", *(["--quick"] if args.quick else []),
            *(["--json"] if args.json else []), *(["--plot", args.plot] if args.plot else []),
            *[f"--only={name}" for name in args.only or []]]
    document, interrupted = run_sections(args.only, quick=args.quick, argv=argv)
    print(to_json(document) if args.json else format_report(document), flush=True)
    if plot_path is not None and not interrupted:
        write_plot(document, plot_path)
        if not args.json:
            print(f"plot: {plot_path}")
    if interrupted:
        return 130
    failed = [n for n, e in document["sections"].items() if e.get("status") != "ok"]
    if failed:
        print(f"robotd: bench sections failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0
