"""Tick statistics: one sort per stage gives the same figures as asking each percentile."""

from __future__ import annotations

import random

from robotd.tickstats import Ring, TickStats


def test_summary_matches_the_percentiles_of_each_ring() -> None:
    stats = TickStats(size=64)
    rng = random.Random(3)
    for _ in range(100):  # more than the ring holds: the oldest are overwritten
        for ring in stats.rings.values():
            ring.add(rng.random() / 100)
    summary = stats.summary_ms()
    for name, ring in stats.rings.items():
        assert summary[name] == {"p50": ring.percentile(50) * 1e3,
                                 "p99": ring.percentile(99) * 1e3,
                                 "max": max(ring.values()) * 1e3}
        assert stats.stage_ms(name) == summary[name]


def test_nearest_rank_and_an_empty_ring() -> None:
    ring = Ring(8)
    assert ring.summary_ms() == {"p50": 0.0, "p99": 0.0, "max": 0.0}
    for value in (0.004, 0.001, 0.003, 0.002, 0.005):
        ring.add(value)
    assert ring.percentile(50) == 0.003
    assert ring.summary_ms() == {"p50": 3.0, "p99": 5.0, "max": 5.0}
