"""Real and simulated clocks."""

from __future__ import annotations

import time

import pytest

from robotd.clock import RealClock, SimClock


def test_sim_clock_jumps_to_deadlines_and_never_goes_back() -> None:
    clock = SimClock(start_s=5.0)
    clock.sleep_until(7.5)
    assert clock.monotonic() == 7.5
    clock.sleep_until(1.0)
    assert clock.monotonic() == 7.5
    clock.advance(0.5)
    assert clock.monotonic() == 8.0
    with pytest.raises(ValueError, match="negative"):
        clock.advance(-1.0)


def test_sim_clock_wall_time_moves_with_simulated_time() -> None:
    clock = SimClock()
    wall = clock.wall()
    clock.advance(100.0)
    assert clock.wall() - wall == pytest.approx(100.0)


def test_real_clock_sleeps_until_the_deadline() -> None:
    clock = RealClock()
    start = clock.monotonic()
    clock.sleep_until(start + 0.02)
    assert clock.monotonic() >= start + 0.02
    before = time.monotonic()
    clock.sleep_until(start - 1.0)  # in the past: returns at once
    assert time.monotonic() - before < 0.01
