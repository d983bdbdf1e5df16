"""The bench's progress bar: sections weighted by how long they usually take, on a TTY only."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class BenchProgress:
    """``[######......] 41% tick (3/10) eta 95 s`` on stderr, redrawn in place.

    Each section has a weight (its usual seconds); a section may report its own fraction
    done, so a five-minute section still moves the bar.  Silent when the stream is not a
    terminal, so ``--json`` output piped to a file or a test stays clean.
    """

    def __init__(self, weights: dict[str, float], *, stream: TextIO | None = None,
                 width: int = 28) -> None:
        self.weights = dict(weights)
        self.total = sum(self.weights.values()) or 1.0
        self.stream = stream or sys.stderr
        self.width = width
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self._done = 0.0  # weight of the finished sections
        self._current = ""
        self._fraction = 0.0
        self._index = 0
        self._started = time.monotonic()
        self._last_draw = 0.0

    def start(self, name: str) -> None:
        """A section begins."""
        self._current = name
        self._fraction = 0.0
        self._index += 1
        self._draw(force=True)

    def update(self, fraction: float) -> None:
        """The current section is ``fraction`` (0..1) done."""
        self._fraction = min(1.0, max(0.0, fraction))
        self._draw()

    def finish(self, name: str) -> None:
        """A section ended (whatever its outcome)."""
        self._done += self.weights.get(name, 0.0)
        self._fraction = 0.0
        self._draw(force=True)

    def close(self) -> None:
        """Clear the bar's line."""
        if self.enabled:
            self.stream.write("\r" + " " * (self.width + 60) + "\r")
            self.stream.flush()

    def fraction(self) -> float:
        """The whole run's fraction done."""
        current = self.weights.get(self._current, 0.0) * self._fraction
        return min(1.0, (self._done + current) / self.total)

    def _draw(self, *, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last_draw < 0.2:  # a terminal needs no more than 5 Hz
            return
        self._last_draw = now
        done = self.fraction()
        elapsed = now - self._started
        eta = f"eta {elapsed / done * (1.0 - done):4.0f} s" if done > 0.02 else "eta    ? s"
        filled = round(self.width * done)
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(f"\r[{bar}] {done:4.0%} {self._current} "
                          f"({self._index}/{len(self.weights)}) {eta}   ")
        self.stream.flush()
