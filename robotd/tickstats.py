"""Timing of the tick and its stages: fixed-size ring buffers, percentiles on demand.

Nothing here allocates per tick: each stage owns a preallocated ``array('d')`` ring; the
percentiles (for the ``health`` topic and ``robotd bench``) are computed only when asked.
"""

from __future__ import annotations

import time
from array import array
from collections.abc import Iterable

STAGES: tuple[str, ...] = ("camera", "vision", "filters", "asm", "learn", "telemetry",
                           "hal_write", "total")


class Ring:
    """The last ``size`` samples of one quantity."""

    def __init__(self, size: int) -> None:
        self._data = array("d", bytes(8 * size))
        self._size = size
        self._count = 0

    def add(self, value: float) -> None:
        """Record one sample (overwrites the oldest when full)."""
        self._data[self._count % self._size] = value
        self._count += 1

    def values(self) -> list[float]:
        """The samples held, oldest first is not guaranteed (order does not matter here)."""
        return list(self._data[: min(self._count, self._size)])

    @property
    def count(self) -> int:
        """Samples recorded since creation (not only those held)."""
        return self._count

    def percentile(self, q: float) -> float:
        """The ``q`` (0..100) percentile of the held samples (nearest rank); 0 when empty."""
        held = sorted(self.values())
        if not held:
            return 0.0
        rank = min(len(held) - 1, max(0, round(q / 100.0 * (len(held) - 1))))
        return held[rank]


class TickStats:
    """Per-stage durations of the recent ticks, in seconds."""

    def __init__(self, size: int = 1024, stages: Iterable[str] = STAGES) -> None:
        self.rings = {name: Ring(size) for name in stages}
        self.overruns = 0
        self.ticks = 0
        self._stage_start = 0.0
        self._tick_start = 0.0

    def begin_tick(self) -> None:
        """Start timing a tick."""
        self._tick_start = self._stage_start = time.perf_counter()

    def lap(self, stage: str) -> None:
        """End the current stage (named ``stage``) and start the next."""
        now = time.perf_counter()
        self.rings[stage].add(now - self._stage_start)
        self._stage_start = now

    def end_tick(self) -> float:
        """End the tick; returns its duration."""
        duration = time.perf_counter() - self._tick_start
        self.rings["total"].add(duration)
        self.ticks += 1
        return duration

    def summary_ms(self) -> dict[str, dict[str, float]]:
        """Stage -> {p50, p99, max} in milliseconds over the held samples."""
        out: dict[str, dict[str, float]] = {}
        for name, ring in self.rings.items():
            held = ring.values()
            out[name] = {
                "p50": ring.percentile(50) * 1e3,
                "p99": ring.percentile(99) * 1e3,
                "max": (max(held) if held else 0.0) * 1e3,
            }
        return out
