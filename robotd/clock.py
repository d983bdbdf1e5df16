"""The one clock of the daemon: real monotonic time, or simulated time for ``--fast`` runs.

Everything that needs "now" (the tick loop, the simulated world, telemetry stamps, debounced
saving) takes a :class:`Clock`, so a fast simulated run is the same code as a real-time one with
the sleeping taken out.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """A source of monotonic and wall time that can wait until a monotonic deadline."""

    def monotonic(self) -> float:
        """Seconds on a monotonic time base (never goes backwards)."""
        ...

    def wall(self) -> float:
        """Seconds since the Unix epoch, for stamps humans read."""
        ...

    def sleep_until(self, deadline_s: float) -> None:
        """Return once ``monotonic() >= deadline_s`` (at once if it already is)."""
        ...


class RealClock:
    """The system's clocks; ``sleep_until`` really sleeps."""

    def monotonic(self) -> float:
        """Return :func:`time.monotonic`."""
        return time.monotonic()

    def wall(self) -> float:
        """Return :func:`time.time`."""
        return time.time()

    def sleep_until(self, deadline_s: float) -> None:
        """Sleep until the deadline; a deadline in the past returns at once."""
        delay_s = deadline_s - time.monotonic()
        if delay_s > 0:
            time.sleep(delay_s)


class SimClock:
    """Simulated time: ``sleep_until`` jumps straight to the deadline.

    The wall clock is the real wall time at construction plus the simulated time elapsed, so
    stamps stay plausible in telemetry recorded from a fast run.
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = float(start_s)
        self._wall_offset_s = time.time() - self._now_s

    def monotonic(self) -> float:
        """Return the simulated time."""
        return self._now_s

    def wall(self) -> float:
        """Return the real wall time at start plus the simulated time since."""
        return self._wall_offset_s + self._now_s

    def sleep_until(self, deadline_s: float) -> None:
        """Advance simulated time to the deadline (never backwards)."""
        self._now_s = max(self._now_s, float(deadline_s))

    def advance(self, dt_s: float) -> None:
        """Advance simulated time by ``dt_s`` seconds."""
        if dt_s < 0:
            raise ValueError(f"cannot advance a clock by a negative time ({dt_s} s)")
        self._now_s += dt_s
