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
        return _nearest_rank(sorted(self.values()), q)

    def summary_ms(self) -> dict[str, float]:
        """{p50, p99, max} of the held samples in milliseconds, from one sort."""
        held = sorted(self.values())
        return {"p50": _nearest_rank(held, 50) * 1e3, "p99": _nearest_rank(held, 99) * 1e3,
                "max": (held[-1] if held else 0.0) * 1e3}


def _nearest_rank(held: list[float], q: float) -> float:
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
        """Stage -> {p50, p99, max} in milliseconds over the held samples.

        One sort per stage (1.8 ms for all eight on the i386 stack here, ~20 ms on a C3, when
        each percentile sorted again): a caller that needs one stage asks :meth:`stage_ms`.
        """
        return {name: ring.summary_ms() for name, ring in self.rings.items()}

    def stage_ms(self, stage: str) -> dict[str, float]:
        """{p50, p99, max} of one stage in milliseconds (the ``health`` topic's ``total``)."""
        return self.rings[stage].summary_ms()
