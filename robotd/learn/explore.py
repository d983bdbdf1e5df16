"""Exploration strategies: epsilon-greedy and softmax (Boltzmann), from one seeded Generator.

Every random number a learner uses comes from one ``numpy.random.Generator``, so a learner is
deterministic for its seed.  Drawing scalars from a Generator costs about a microsecond each
(the call, not the arithmetic), so uniforms are drawn 1024 at a time and handed out from a
list; the sequence is still a pure function of the seed.  The Generator is made at the first
draw: ``numpy.random`` (numpy 2 loads it lazily; ~5 ms and ~2 MB with the OpenSSL it pulls in)
is then loaded only by a learner that explores, never by a robot in run mode, and not on the
way to READY=1.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    import numpy as np

Exploration = Literal["epsilon", "softmax"]

_BATCH = 1024


class Uniforms:
    """Uniform floats in [0, 1) from a seeded Generator, drawn in batches."""

    __slots__ = ("_buffer", "_next", "_rng", "_seed")

    def __init__(self, seed: int | None) -> None:
        self._seed = seed
        self._rng: np.random.Generator | None = None
        self._buffer: list[float] = []
        self._next = 0

    @property
    def rng(self) -> np.random.Generator:
        """The Generator, made from the seed at the first draw (the same sequence as at once)."""
        if self._rng is None:
            import numpy.random

            self._rng = numpy.random.default_rng(self._seed)
        return self._rng

    def __call__(self) -> float:
        """The next uniform number."""
        i = self._next
        if i == len(self._buffer):
            self._buffer = self.rng.random(_BATCH).tolist()
            i = 0
        self._next = i + 1
        return self._buffer[i]

    def index(self, n: int) -> int:
        """A uniform integer in ``0..n-1``."""
        return min(int(self() * n), n - 1)


def greedy_index(row: list[float]) -> int:
    """The first action of highest value (deterministic: ties go to the lowest index)."""
    return row.index(max(row))


def greedy_random_tie(row: list[float], uniform: Uniforms) -> int:
    """An action of highest value, ties broken uniformly at random."""
    best = max(row)
    if row.count(best) == 1:
        return row.index(best)
    ties = [i for i, value in enumerate(row) if value == best]
    return ties[uniform.index(len(ties))]


def epsilon_greedy(row: list[float], epsilon: float, uniform: Uniforms) -> int:
    """A random action with probability ``epsilon``, else a greedy one (random among ties)."""
    if uniform() < epsilon:
        return uniform.index(len(row))
    return greedy_random_tie(row, uniform)


def softmax(row: list[float], temperature: float, uniform: Uniforms) -> int:
    """An action drawn with probability proportional to ``exp(Q / temperature)``."""
    best = max(row)
    # Shifting by the maximum keeps exp() from overflowing for large values / small temperatures.
    weights = [math.exp((value - best) / temperature) for value in row]
    threshold = uniform() * sum(weights)
    total = 0.0
    for action, weight in enumerate(weights):
        total += weight
        if threshold < total:
            return action
    return len(row) - 1  # rounding left the threshold at the very top
