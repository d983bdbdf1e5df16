"""Start-up cost of each ``robotd`` command: wall time, peak RSS and what it imports.

Every command runs as a fresh process of each stack's console script (what a user types),
interleaved (repeat -> command -> stack) so that the stacks are measured side by side under
the same load; the figures are medians over the repeats.  Peak RSS is the child's
``ru_maxrss`` from ``wait4``.  One more run per command and stack, with
``PYTHONPROFILEIMPORTTIME=1``, lists the modules it imported (is cv2 or numpy among them?).

    .venv/bin/python bench/startup.py                   # .venv and .venv-bookworm
    .venv/bin/python bench/startup.py --repeats 9 --json
    python3 bench/startup.py --stack i386=/opt/robotd/bin/python3   # inside the i386 root

Two reference rows frame the figures: ``python -c pass`` (the interpreter alone) and
``python -c "import numpy, cv2, zmq, msgpack, serial"`` (the robot's whole stack at once).
Only the standard library is used here, so it runs on any of the stacks.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
HEAVY = ("cv2", "numpy", "zmq", "msgpack")
BARE_STACK = "import numpy, cv2, zmq, msgpack, serial"
WATCH_TIMEOUT_S = 0.2  # `watch` and `record` against a dead endpoint wait this long


@dataclass(frozen=True)
class Stack:
    """One installation: its interpreter and, beside it, its ``robotd`` console script."""

    name: str
    python: Path

    @property
    def robotd(self) -> Path:
        return self.python.parent / "robotd"


@dataclass(frozen=True)
class Command:
    """One command line; ``python_args`` runs the interpreter itself instead of robotd."""

    name: str
    args: tuple[str, ...]
    python_args: bool = False
    note: str = ""
    before: Callable[[], None] | None = None  # runs before every timed run (clean outputs)

    def argv(self, stack: Stack) -> list[str]:
        head = [str(stack.python)] if self.python_args else [str(stack.robotd)]
        return [*head, *self.args]


@dataclass
class Sample:
    """One run: wall seconds, peak RSS in KiB, exit code."""

    wall_s: float
    rss_kb: int
    exit_code: int


@dataclass
class Row:
    """All runs of one command on one stack."""

    samples: list[Sample] = field(default_factory=list)
    modules: list[str] = field(default_factory=list)
    imports_ms: float = 0.0  # sum of the import times PYTHONPROFILEIMPORTTIME reports

    def summary(self) -> dict[str, object]:
        return {
            "wall_ms": round(statistics.median(s.wall_s for s in self.samples) * 1e3, 1),
            "rss_mb": round(statistics.median(s.rss_kb for s in self.samples) / 1024, 1),
            "exit_codes": sorted({s.exit_code for s in self.samples}),
            "imports_ms": round(self.imports_ms, 1),
            "modules": len(self.modules),
            **{f"imports_{name}": name in self.modules for name in HEAVY},
        }


def run_once(argv: Sequence[str], env: dict[str, str] | None = None) -> tuple[Sample, str]:
    """Run ``argv`` to completion; its wall time, peak RSS, exit code, and its stderr."""
    start = time.perf_counter()
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=env)
    assert proc.stderr is not None
    stderr = proc.stderr.read().decode(errors="replace")
    proc.stderr.close()
    # wait4, not proc.wait(): it gives this child's own rusage (peak RSS).
    _, status, usage = os.wait4(proc.pid, 0)
    wall_s = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    return Sample(wall_s, usage.ru_maxrss, proc.returncode), stderr


def imported_modules(argv: Sequence[str], env: dict[str, str]) -> tuple[list[str], float]:
    """The modules ``argv`` imports, and the sum of their own import times (ms)."""
    _, stderr = run_once(argv, {**env, "PYTHONPROFILEIMPORTTIME": "1"})
    modules: list[str] = []
    self_us = 0
    for line in stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        own, _, name = (part.strip() for part in line[len("import time:"):].split("|"))
        modules.append(name)
        self_us += int(own)
    return sorted(set(modules)), self_us / 1e3


def _fresh_env() -> dict[str, str]:
    env = {key: value for key, value in os.environ.items()
           if not key.startswith(("PYTHON", "NOTIFY_SOCKET", "WATCHDOG_", "ROBOTD_"))}
    env["LC_ALL"] = "C.UTF-8"
    return env


def make_state(stack: Stack, work: Path, env: dict[str, str]) -> Path:
    """A real state directory (tables written by the daemon) for the ``tables`` commands."""
    state = work / "state"
    argv = [str(stack.robotd), "run", "--hal", "sim://pbig", "--fast", "--ticks", "30",
            "--state-dir", str(state), "--telemetry", "tcp://127.0.0.1:*",
            "--control", "tcp://127.0.0.1:*"]
    result = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=300,
                            check=False)
    if result.returncode != 0 or not (state / "tables.rbt").exists():
        sys.exit(f"startup: could not make a state dir with {stack.name}: {result.stderr}")
    return state


def commands(work: Path, state: Path) -> list[Command]:
    """The commands measured: the light ones, then the heavy ones for comparison."""
    tables = str(state / "tables.rbt")
    exported = work / "exported.rbt"
    recording = work / "empty.rec"
    dead = "tcp://127.0.0.1:9"  # nothing listens on the discard port
    timeout = f"{WATCH_TIMEOUT_S:g}"

    def clean_export() -> None:
        exported.unlink(missing_ok=True)

    def clean_recording() -> None:
        recording.unlink(missing_ok=True)

    return [
        Command("python -c pass", ("-c", "pass"), python_args=True, note="interpreter alone"),
        Command("import stack", ("-c", BARE_STACK), python_args=True,
                note="numpy, cv2, zmq, msgpack, serial"),
        Command("--version", ("--version",)),
        Command("watch --help", ("watch", "--help")),
        Command("watch", ("watch", dead, "--count", "1", "--timeout", timeout),
                note=f"no daemon: exits 1 after {timeout} s"),
        Command("record", ("record", str(recording), dead, "--duration", timeout),
                note=f"records {timeout} s of nothing", before=clean_recording),
        Command("replay", ("replay", str(recording)), note="the empty recording"),
        Command("tables inspect", ("tables", "inspect", tables)),
        Command("tables diff", ("tables", "diff", tables, tables), note="a file with itself"),
        Command("tables export", ("tables", "export", "--state-dir", str(state),
                                  "-o", str(exported)), before=clean_export),
        Command("plan show", ("plan", "show")),
        Command("run 1 tick", ("run", "--hal", "sim://pbig", "--fast", "--ticks", "1",
                               "--state-dir", str(work / "run-state"),
                               "--telemetry", "tcp://127.0.0.1:*",
                               "--control", "tcp://127.0.0.1:*"), note="the daemon"),
    ]


def measure(stacks: Sequence[Stack], repeats: int, only: Sequence[str] = ()) -> dict[str, object]:
    """Every command on every stack, interleaved; medians per (command, stack)."""
    env = _fresh_env()
    work = Path(tempfile.mkdtemp(prefix="robotd-startup-"))
    try:
        state = make_state(stacks[0], work, env)
        # The recording `replay` reads: `record` writes it in its first run.
        run_once([str(stacks[0].robotd), "record", str(work / "empty.rec"),
                  "tcp://127.0.0.1:9", "--duration", "0.05"], env)
        todo = [c for c in commands(work, state) if not only or c.name in only]
        rows = {(c.name, s.name): Row() for c in todo for s in stacks}
        for command in todo:
            for stack in stacks:
                row = rows[command.name, stack.name]
                if command.before is not None:
                    command.before()
                row.modules, row.imports_ms = imported_modules(command.argv(stack), env)
        for _ in range(repeats):
            for command in todo:
                for stack in stacks:
                    if command.before is not None:
                        command.before()
                    sample, _ = run_once(command.argv(stack), env)
                    rows[command.name, stack.name].samples.append(sample)
        return {
            "repeats": repeats,
            "stacks": {s.name: str(s.python) for s in stacks},
            "commands": {c.name: {"note": c.note,
                                  **{s.name: rows[c.name, s.name].summary() for s in stacks}}
                         for c in todo},
        }
    finally:
        shutil.rmtree(work, ignore_errors=True)


def render(report: dict[str, object]) -> str:
    """The report as a table, one line per command, the stacks side by side."""
    stacks = list(report["stacks"])  # type: ignore[call-overload]
    head = f"{'command':<16}" + "".join(f"{s + ' ms':>14}{'imp ms':>8}{'MB':>7} {'imports':<22}"
                                        for s in stacks)
    lines = [head, "-" * len(head)]
    for name, row in report["commands"].items():  # type: ignore[attr-defined]
        cells = []
        for stack in stacks:
            cell = row[stack]
            heavy = ",".join(h for h in HEAVY if cell[f"imports_{h}"]) or "-"
            codes = "" if cell["exit_codes"] == [0] else f" rc{cell['exit_codes']}"
            cells.append(f"{cell['wall_ms']:>14.1f}{cell['imports_ms']:>8.1f}{cell['rss_mb']:>7.1f}"
                         f" {heavy + codes:<22}")
        note = f"  ({row['note']})" if row["note"] else ""
        lines.append(f"{name:<16}" + "".join(cells) + note)
    lines.append(f"ms: process start to exit, median over {report['repeats']} runs, interleaved;"
                 " imp ms: its imports (PYTHONPROFILEIMPORTTIME, one run); MB: peak RSS (MiB);")
    lines.append("imports: the heavy modules it loaded (cv2, numpy, zmq, msgpack); rc: exit codes")
    return "\n".join(lines)


def _default_stacks() -> list[Stack]:
    found = [Stack(name, REPO / venv / "bin" / "python")
             for name, venv in (("latest", ".venv"), ("bookworm", ".venv-bookworm"))]
    return [s for s in found if s.python.exists()]


def _stack(text: str) -> Stack:
    name, sep, python = text.partition("=")
    if not sep or not name or not python:
        raise argparse.ArgumentTypeError(f"expected NAME=PYTHON, got {text!r}")
    path = Path(python)
    if not (path.parent / "robotd").exists():
        raise argparse.ArgumentTypeError(f"no robotd console script beside {python}")
    return Stack(name, path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stack", action="append", type=_stack, metavar="NAME=PYTHON",
                        help="a stack to measure (repeatable; default .venv and .venv-bookworm)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--only", action="append", default=[], metavar="COMMAND",
                        help="only this command (repeatable), e.g. --only=--version")
    parser.add_argument("--json", action="store_true", help="one JSON document on stdout")
    parser.add_argument("--json-out", type=Path, metavar="FILE",
                        help="also write the JSON document here (with the table on stdout)")
    args = parser.parse_args(argv)
    stacks = args.stack or _default_stacks()
    if not stacks:
        parser.error("no stack found: give --stack NAME=PYTHON")
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    report = measure(stacks, args.repeats, args.only)
    print(json.dumps(report, indent=1) if args.json else render(report))
    if args.json_out is not None:
        args.json_out.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # Ctrl-C: the children got it too; no traceback
        sys.exit(130)
