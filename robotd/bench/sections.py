"""The sections of ``robotd bench``: what each measures, how to run it, how to show it.

Each section is a module with ``run(quick) -> dict`` and ``format_table(result) -> str``,
imported only when it runs (most import OpenCV and numpy).  The sections written for the
performance budget also take a ``progress`` callback; the others are called as they are.
Two live outside the package and are optional: ``asm`` (robotd/bench/asm.py, when present)
and ``sim`` (the repository's bench/sim_speed.py, found beside the package in a checkout).
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

from robotd.bench.procfs import BenchError
from robotd.records import record

Progress = Callable[[float], None]
SIM_SPEED_PATH = Path(__file__).resolve().parent.parent.parent / "bench" / "sim_speed.py"


@record(frozen=True)
class Section:
    """One section: its name, what it measures, its module, its usual durations."""

    name: str
    title: str
    module: str  # a module name, or "file:" and a path
    quick_s: float  # usual seconds with --quick (weights of the progress bar)
    full_s: float

    def load(self) -> ModuleType:
        """The section's module; BenchError if it is not available here."""
        if self.module.startswith("file:"):
            path = Path(self.module[5:])
            spec = importlib.util.spec_from_file_location(f"robotd_bench_{self.name}", path)
            if not path.exists() or spec is None or spec.loader is None:
                raise BenchError(f"section {self.name} needs {path}, which is not here (a "
                                 "source checkout has it)")
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            return module
        if importlib.util.find_spec(self.module) is None:
            raise BenchError(f"section {self.name} needs {self.module}, which is not installed")
        return importlib.import_module(self.module)

    def available(self) -> bool:
        """Whether the section's module exists (without importing it)."""
        if self.module.startswith("file:"):
            return Path(self.module[5:]).exists()
        return importlib.util.find_spec(self.module) is not None

    def run(self, quick: bool, progress: Progress | None = None) -> dict[str, Any]:
        """Run the section; its result is plain data."""
        module = self.load()
        run = module.run
        if progress is not None and "progress" in inspect.signature(run).parameters:
            result = run(quick, progress=progress)
        else:
            result = run(quick)
        if self.name == "learning":
            result = {**result, "curves": _curves(quick)}
        if not isinstance(result, dict):
            raise BenchError(f"section {self.name} returned {type(result).__name__}, not a dict")
        return result

    def format(self, result: dict[str, Any]) -> str:
        """The section's own table for people."""
        if self.name == "sim":
            return format_sim(result)
        module = self.load()
        text = module.format_table(result)
        if self.name == "learning" and "curves" in result:
            text += "\n" + format_curves(result["curves"])
        return str(text)


def _curves(quick: bool) -> dict[str, Any]:
    from robotd.bench.curves import learning_curves

    return learning_curves(episodes=30 if quick else 60, seeds=5 if quick else 10)


SECTIONS: tuple[Section, ...] = (
    Section("tick", "the tick, stage by stage, vs the bare vision kernels",
            "robotd.bench.tick", 5, 30),
    Section("vision", "extraction + filters vs bare OpenCV (synthetic frame)",
            "robotd.bench.vision", 3, 30),
    Section("asm", "ASM tick cost", "robotd.bench.asm", 5, 30),
    Section("telemetry", "publish cost per tick", "robotd.bench.telemetry", 3, 8),
    Section("learning", "SPQL vs Q-learning vs Dyna-Q, same seeds",
            "robotd.bench.learning", 8, 75),
    Section("persist", "saving tables: time and bytes", "robotd.bench.persist", 4, 16),
    Section("sim", "simulator speed (not the robot's budget)", f"file:{SIM_SPEED_PATH}", 3, 12),
    Section("realtime", "CPU share and peak RSS of robotd run in real time",
            "robotd.bench.realtime", 18, 70),
    Section("growth", "RSS and tables over 100k fast ticks", "robotd.bench.growth", 20, 300),
    Section("ready", "start to READY=1 vs bare imports", "robotd.bench.ready", 5, 35),
)
#: other names people use for a section
ALIASES = {"cpu": "realtime", "memory": "realtime", "rss": "realtime", "startup": "ready",
           "start": "ready", "learn": "learning", "save": "persist", "tables": "persist"}
BY_NAME = {s.name: s for s in SECTIONS}


def resolve(names: list[str] | None) -> list[Section]:
    """The sections asked for (all available ones for none), in the bench's order."""
    if not names:
        return [s for s in SECTIONS if s.available()]
    wanted: set[str] = set()
    for raw in names:
        for part in raw.split(","):
            name = part.strip().lower()
            if not name:
                continue
            name = ALIASES.get(name, name)
            if name not in BY_NAME:
                known = ", ".join(s.name for s in SECTIONS)
                raise BenchError(f"no bench section {part.strip()!r} (known: {known}; "
                                 "cpu and memory are realtime)")
            wanted.add(name)
    if not wanted:
        raise BenchError("--only needs a section name")
    chosen = [s for s in SECTIONS if s.name in wanted]
    for section in chosen:
        if not section.available():
            section.load()  # raises the BenchError that says what is missing
    return chosen


def format_sim(result: dict[str, Any]) -> str:
    """bench/sim_speed.py's rows (it has no format_table of its own)."""
    lines = ["simulator: ticks per second of simulated time (the world, not the robot)",
             f"  {'row':<22}{'ticks/s':>9}{'ms/tick':>9}{'target':>8}"]
    for name, row in result.items():
        target = row.get("target_ticks_per_s")
        lines.append(f"  {name:<22}{row['ticks_per_s']:9.0f}{row['ms_per_tick']:9.3f}"
                     f"{(f'{target:.0f}' if target else '-'):>8}")
    return "\n".join(lines)


def format_curves(curves: dict[str, Any]) -> str:
    """The learning curves, a few episodes of each."""
    steps = curves["steps"]
    episodes = curves["episodes"]
    shown = [e for e in (1, 2, 3, 5, 10, 20, 30, 40, 60) if e <= episodes]
    head = "".join(f"{'ep ' + str(e):>9}" for e in shown)
    lines = [f"Learning curves on {curves['env']} (optimum {curves['optimal_steps']:.0f} steps): "
             f"median steps per episode over {curves['seeds']} seeds", f"  {'':<14}{head}"]
    for name, values in steps.items():
        lines.append(f"  {name:<14}" + "".join(f"{values[e - 1]:9.0f}" for e in shown))
    return "\n".join(lines)
