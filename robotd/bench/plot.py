"""``robotd bench --plot OUT.png``: the tick-time distribution and the learning curves.

matplotlib is the optional ``plot`` extra (``pip install 'robotd[plot]'``, Debian's
python3-matplotlib); :func:`robotd.plotpath.check_plot_path` says so before a long run
starts, not after.
Drawn without a display (the Agg backend), from the report document alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from robotd.bench.procfs import BenchError
from robotd.bench.tick import TARGET_P50_MS, TARGET_P99_MS
from robotd.plotpath import check_plot_path

__all__ = ["check_plot_path", "write_plot"]


def _tick_axes(ax: Any, tick: dict[str, Any] | None) -> None:
    ax.set_title("Tick time at 320x240 (simulated time)")
    if tick is None:
        ax.text(0.5, 0.5, "the tick section did not run", ha="center", va="center",
                transform=ax.transAxes)
        return
    hist = tick["histogram"]
    edges = hist["edges_ms"]
    for name, counts in hist["counts"].items():
        total = sum(counts) or 1
        ax.stairs([c / total for c in counts], edges, label=name, linewidth=1.5)
    ax.axvline(TARGET_P50_MS, color="grey", linestyle="--", linewidth=1)
    ax.axvline(TARGET_P99_MS, color="grey", linestyle=":", linewidth=1)
    ax.text(TARGET_P50_MS, ax.get_ylim()[1] * 0.95, " p50 target", color="grey", fontsize=8)
    ax.text(TARGET_P99_MS, ax.get_ylim()[1] * 0.85, " p99 target", color="grey", fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("ms per tick (log)")
    ax.set_ylabel("fraction of ticks")
    total = tick["stages"]["total"]
    ax.legend(title=f"p50 {total['p50_ms']:.2f} ms, p99 {total['p99_ms']:.2f} ms",
              fontsize=8)


def _learning_axes(ax: Any, curves: dict[str, Any] | None) -> None:
    ax.set_title("Learning curves" + (f" ({curves['env']})" if curves else ""))
    if curves is None:
        ax.text(0.5, 0.5, "the learning section did not run", ha="center", va="center",
                transform=ax.transAxes)
        return
    for name, steps in curves["steps"].items():
        ax.plot(range(1, len(steps) + 1), steps, label=name, linewidth=1.5)
    ax.axhline(curves["optimal_steps"], color="grey", linestyle="--", linewidth=1,
               label="optimum")
    ax.set_yscale("log")
    ax.set_xlabel("episode")
    ax.set_ylabel(f"steps (median of {curves['seeds']} seeds, log)")
    ax.legend(fontsize=8)


def write_plot(document: dict[str, Any], path: Path) -> None:
    """Draw the document's tick distribution and learning curves into ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sections = document["sections"]

    def result(name: str) -> dict[str, Any] | None:
        entry = sections.get(name, {})
        return entry.get("result") if entry.get("status") == "ok" else None

    learning = result("learning")
    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5))
    try:
        _tick_axes(left, result("tick"))
        _learning_axes(right, learning.get("curves") if learning else None)
        figure.suptitle(f"robotd bench ({document['machine']['cpu']}, "
                        f"{document['started_at']})", fontsize=9)
        figure.tight_layout()
        try:
            figure.savefig(path, dpi=110)
        except OSError as exc:
            raise BenchError(f"--plot {path}: cannot write the plot: {exc}") from None
    finally:
        plt.close(figure)
