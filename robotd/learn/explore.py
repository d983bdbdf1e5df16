"""Exploration strategies: epsilon-greedy and softmax (Boltzmann), from one seeded generator.

Every random number a learner uses comes from one ``random.Random`` (CPython's Mersenne
Twister, in C), so a learner is deterministic for its seed.  Not a ``numpy.random.Generator``:
a learner draws one scalar at a time, which ``random.random()`` does in ~30 ns against ~1 us
for a Generator call, and on numpy 2 ``numpy.random`` is a lazy import that costs ~5 ms and
6.5 MB of resident memory (its extension modules, and the OpenSSL that its ``secrets`` import
maps), measured against the bare imports; the ``random`` module is already loaded by numpy
itself.  That was a third of the daemon's resident memory above the bare imports.
"""

from __future__ import annotations

import math
import random
from typing import Literal

Exploration = Literal["epsilon", "softmax"]


class Uniforms:
    """Uniform floats in [0, 1) from a seeded Mersenne Twister (``seed=None``: OS entropy)."""

    __slots__ = ("_random",)

    def __init__(self, seed: int | None) -> None:
        self._random = random.Random(seed).random

    def __call__(self) -> float:
        """The next uniform number."""
        return self._random()

    def index(self, n: int) -> int:
        """A uniform integer in ``0..n-1``."""
        return min(int(self._random() * n), n - 1)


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
